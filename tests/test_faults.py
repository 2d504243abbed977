"""The hostile survey of the command line and the caches, as a table: each fault class a user can
run into, the exit status it must give and what its message must say. No class may give a
traceback, hang, or lose output; the count of classes here can only go up (the harness's classes
are in ``test_harness_faults.py``, the cache files' own in ``test_cache.py``).

Every command runs as a user would run it: ``python -m swimmer.cli`` in a fresh process, with a
private cache (``SWIMMER_CACHE``).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from swimmer.tools import output_paths as outputs
from test_cache import tamper, truncate  # (the cache files' own faults)

TWO = ["--links", "2", "--b", "0.1", "--k", "0.35"]
SHORT = ["--t-end", "0.5", "--no-progress"]


@dataclass(frozen=True)
class Fault:
    """One class of the survey: ``argv`` (``{tmp}``, ``{file}`` and ``{ro}`` are a fresh folder, a
    regular file in it and an unwritable folder), the exit status, patterns the standard error must
    match and must not match, and files that must (``made``) or must not (``absent``) exist after."""

    argv: list[str]
    status: int
    says: tuple[str, ...]
    never: tuple[str, ...] = ()
    made: tuple[str, ...] = ()
    absent: tuple[str, ...] = ()
    unwritable: bool = field(default=False)


def simulate(*extra: str) -> list[str]:
    return ["simulate", *TWO, *SHORT, *extra]


FAULTS = {
    # output paths, checked before the work starts
    "simulate --csv in a folder that cannot be created": Fault(
        simulate("--csv", "{file}/run.csv"), 2, (r"--csv .*: .*is a file, not a folder",)),
    "simulate --csv in an unwritable folder": Fault(
        simulate("--csv", "{ro}/run.csv"), 2, (r"--csv .*cannot write in the folder",), unwritable=True),
    "simulate --csv is a folder": Fault(simulate("--csv", "{tmp}"), 2, (r"--csv .*is a folder; give a file name",)),
    "simulate --csv in a missing folder (created)": Fault(
        simulate("--csv", "{tmp}/new/deeper/run.csv"), 0, (), made=("new/deeper/run.csv",)),
    "simulate --plot in an unwritable folder": Fault(
        simulate("--csv", "{tmp}/run.csv", "--plot", "{ro}/run"), 2, (r"--plot .*cannot write",),
        absent=("run.csv",), unwritable=True),
    "map --out in an unwritable folder": Fault(
        ["map", "--links", "2", "--b", "0.1:0.2:0.1", "--k", "0:1:0.5", "--out", "{ro}/m.nc", "--no-progress"], 2,
        (r"--out .*cannot write",), absent=("cache",), unwritable=True),
    "map --png where a file is in the way": Fault(
        ["map", "--links", "2", "--b", "0.1:0.2:0.1", "--k", "0:1:0.5", "--out", "{tmp}/m.nc", "--png",
         "{file}/m.png", "--no-progress"], 2, (r"--png .*is a file, not a folder",), absent=("m.nc", "cache")),
    "stability --plot in an unwritable folder": Fault(
        ["stability", *TWO, "--plot", "{ro}/mode.png"], 2, (r"--plot .*cannot write",), unwritable=True),
    "paper-runs --out where a file is in the way": Fault(
        ["paper-runs", "--out", "{file}/paper", "--t-end", "0.1"], 2, (r"--out .*is a file, not a folder",)),
    # honest limits
    "stability with 12 links": Fault(["stability", "--links", "12", "--b", "0.1", "--k", *["0.5"] * 11], 2,
                                     (r"number of links must be an integer in \[1, 5\] for the linearisation",)),
    "stability with 6 links": Fault(["stability", "--links", "6", "--b", "0.1", "--k", *["0.5"] * 5], 2,
                                    (r"\[1, 5\] for the linearisation .*9\^\(N-1\)",)),
    "rtol below what the integrator honours": Fault(simulate("--rtol", "1e-14", "--csv", "{tmp}/r.csv"), 2,
                                                    (r"rtol must be in \[2\.22e-14, 0\.01\]",)),
    "rtol at the smallest honoured value": Fault(simulate("--rtol", "2.3e-14", "--csv", "{tmp}/r.csv"), 0, (),
                                                 never=("warning", "UserWarning"), made=("r.csv",)),
    "very stiff springs (k = 1e12) stall": Fault(
        ["simulate", "--links", "2", "--b", "0.1", "--k", "1e12", "--theta", "0.1", "--t-end", "80",
         "--max-seconds", "2", "--no-progress", "--csv", "{tmp}/k.csv"], 3,
        (r"stopped by the watchdog: .*over the limit of 2 s: the integrator's step size is",), made=("k.csv",)),
    "a huge velocity (u = 1e10) stalls": Fault(
        simulate("--u", "1e10", "--max-seconds", "2", "--csv", "{tmp}/u.csv"), 3, (r"stopped by the watchdog",),
        made=("u.csv",)),
    "three links outside the surrogate's box stall": Fault(
        ["simulate", "--links", "3", "--b", "0.1", "--k", "0.6", "0.6", "--theta", "0.3", "0", "--theta-range",
         "0.05", "--t-end", "80", "--max-seconds", "2", "--no-progress", "--csv", "{tmp}/box.csv"], 3,
        (r"watchdog: .*left the added-mass surrogate's box \|theta\| <= 0\.05 rad",), made=("box.csv",)),
    "bie:64 approaching contact stalls": Fault(
        ["simulate", "--links", "2", "--b", "0.1", "--k", "0", "--theta", "2.6", "--dtheta", "0.5", "--added-mass",
         "bie:64", "--t-end", "80", "--max-seconds", "2", "--no-progress", "--csv", "{tmp}/c.csv"], 3,
        (r"watchdog: .*every right-hand side needs 5 direct fluid solves \(bie:64",), made=("c.csv",)),
    "six links (direct solves) stall": Fault(
        ["simulate", "--links", "6", "--b", "0.1", "--k", *["0.5"] * 5, "--theta", "0.1", "0", "0", "0", "0",
         "--t-end", "80", "--max-seconds", "2", "--no-progress", "--csv", "{tmp}/six.csv"], 3,
        (r"watchdog: .*needs 21 direct fluid solves",), made=("six.csv",)),
    # messages that say what is true
    "a straight bluff chain (b = 10)": Fault(
        ["simulate", "--links", "2", "--b", "10", "--k", "0.35", *SHORT, "--csv", "{tmp}/b.csv"], 2,
        (r"added mass not resolved", r"the links are bluff \(b=10\)", r"'bie:Q'",
         r"warning: b=10 lies outside \[0\.01, 2\]"), never=("looser tol", "clearance")),
    "a straight chain of very thin links (b = 1e-5)": Fault(
        ["simulate", "--links", "2", "--b", "1e-05", "--k", "0.35", *SHORT, "--csv", "{tmp}/b.csv"], 2,
        (r"the links are very thin \(b=1e-05\)",), never=("e+13", "looser tol")),
    "b = 1e6 warns that it is not validated": Fault(
        ["stability", "--links", "1", "--b", "1e6"], 0, (r"warning: b=1e\+06 lies outside \[0\.01, 2\]",)),
    "a map beyond b = 2 warns once, not once per b (nor per worker)": Fault(
        ["map", "--links", "2", "--b", "1.9:2.3:0.1", "--k", "0:0.5:0.1", "--workers", "2", "--no-progress",
         "--out", "{tmp}/m.nc"], 0,
        (r"\Aswimmer: warning: b from 1\.9 to 2\.3 reaches outside \[0\.01, 2\][^\n]*\n(?![\s\S]*not validated)",),
        made=("m.nc",)),
    "a repeated --k": Fault(simulate("--k", "0.5", "--csv", "{tmp}/k.csv"), 2, (r"--k given twice",),
                            absent=("k.csv",)),
    "a negative k reads as a plain number": Fault(
        ["simulate", "--links", "2", "--b", "0.1", "--k", "-0.35", *SHORT, "--csv", "{tmp}/k.csv"], 2,
        (r"k1 \(spring stiffness\) must be >= 0, got -0\.35$",), never=("np.float64",)),
}


def command(argv: list[str]) -> list[str]:
    return [sys.executable, "-m", "swimmer.cli", *argv]


def environment(cache: Path) -> dict:
    return dict(os.environ, SWIMMER_CACHE=str(cache), OPENBLAS_NUM_THREADS="1")


@pytest.mark.slow
@pytest.mark.parametrize("name", FAULTS)
def test_fault_class(name, tmp_path, request):
    fault = FAULTS[name]
    (tmp_path / "a-file").write_text("in the way\n")
    ro = request.getfixturevalue("unwritable_folder") if fault.unwritable else tmp_path / "unused"
    argv = [a.format(tmp=tmp_path, file=tmp_path / "a-file", ro=ro) for a in fault.argv]
    run = subprocess.run(command(argv), cwd=tmp_path, env=environment(tmp_path / "cache"), capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == fault.status, run.stderr
    assert "Traceback" not in run.stderr
    for pattern in fault.says:
        assert re.search(pattern, run.stderr, re.MULTILINE), (pattern, run.stderr)
    for text in fault.never:
        assert text not in run.stderr, run.stderr
    for path in fault.made:
        assert (tmp_path / path).is_file(), path
    for path in fault.absent:
        assert not (tmp_path / path).exists() or not any((tmp_path / path).iterdir()), path


# -- the caches, through the commands ----------------------------------------------------------------

def _csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1)


CACHE_FAULTS = {"truncated": (truncate, r"discarding cache file .*"), "tampered (x 1.01)": (tamper, r"checksum")}
RUNS = {
    "surrogate": (["simulate", *TWO, "--theta", "0.1", "--t-end", "10", "--no-progress", "--csv", "{out}"],
                  "surrogate_*.npz"),
    "map": (["map", "--links", "2", "--b", "0.1:0.3:0.1", "--k", "0:1:0.05", "--out", "{out}", "--no-progress",
             "--workers", "1"], "coast_*.npz"),
}


@pytest.mark.slow
@pytest.mark.parametrize("which", RUNS)
@pytest.mark.parametrize("fault", CACHE_FAULTS)
def test_a_damaged_cache_is_rebuilt_with_one_warning_and_the_same_result(which, fault, tmp_path):
    argv, pattern = RUNS[which]
    damage, says = CACHE_FAULTS[fault]
    cache, suffix = tmp_path / "cache", ".csv" if which == "surrogate" else ".nc"
    clean = tmp_path / f"clean{suffix}"
    first = subprocess.run(command([a.format(out=clean) for a in argv]), env=environment(cache), cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert first.returncode == 0 and "warning" not in first.stderr, first.stderr
    files = sorted(cache.glob(pattern))
    assert files
    for path in files:
        damage(path, None)
    again = tmp_path / f"again{suffix}"
    run = subprocess.run(command([a.format(out=again) for a in argv]), env=environment(cache), cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    warnings = [line for line in run.stderr.splitlines() if "warning" in line]
    assert len(warnings) == len(files) and all(re.search(says, w) for w in warnings), run.stderr
    if which == "surrogate":
        assert np.array_equal(_csv(clean), _csv(again))  # the same numbers as without the damage
    else:
        import xarray as xr

        with xr.open_dataset(clean, engine="scipy") as a, xr.open_dataset(again, engine="scipy") as b:
            assert np.array_equal(a["stable"].values, b["stable"].values)
            assert np.array_equal(a["max_real"].values, b["max_real"].values)


@pytest.mark.parametrize("where", ["unwritable folder", "a file"])
def test_simulate_with_an_unusable_cache_runs_with_one_warning(where, tmp_path, request):
    cache = request.getfixturevalue("unwritable_folder") if where == "unwritable folder" else tmp_path / "a-file"
    if where == "a file":
        cache.write_text("in the way\n")
    run = subprocess.run(command(["simulate", *TWO, *SHORT, "--csv", str(tmp_path / "run.csv")]),
                         env=environment(cache), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    (warning,) = [line for line in run.stderr.splitlines() if "warning" in line]
    assert str(cache) in warning and "not cached" in warning
    assert (tmp_path / "run.csv").is_file()


# -- interrupts: what was computed is kept ----------------------------------------------------------

def _interrupt(argv: list[str], signum: int, ready, tmp_path: Path) -> subprocess.CompletedProcess:
    """Start the command, wait until ``ready()`` (at most 120 s), send ``signum``; its result."""
    process = subprocess.Popen(command(argv), env=environment(tmp_path / "cache"), cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not ready() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the command ended before it was interrupted"
    process.send_signal(signum)
    out, err = process.communicate(timeout=120)
    return subprocess.CompletedProcess(argv, process.returncode, out, err)


def _rows(path: Path) -> int:
    return max(0, len(path.read_text().splitlines()) - 1) if path.is_file() else 0


def _streamed(path: Path) -> int:
    """The rows of ``path`` so far: it grows under a temporary name until the run ends (``output_paths.AtomicFile``)."""
    return max([_rows(path), *(_rows(p) for p in outputs.temporaries(path))])


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.07, 0.19])  # (to land at different points of writing a chunk)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_run_keeps_its_csv(signum, delay, tmp_path):
    """The CSV holds exactly the samples the line says: a chunk is written whole or not at all
    (``interrupts.held``; before it, 1 interrupt in 8 cut a chunk, counted as not written)."""
    out = tmp_path / "long.csv"
    argv = ["simulate", *TWO, "--theta", "0.1", "--t-end", "100000", "--no-progress", "--csv", str(out)]
    run = _interrupt(argv, signum, lambda: _streamed(out) >= 1000 and time.sleep(delay) is None, tmp_path)
    assert run.returncode == 128 + signum, run.stderr
    assert "Traceback" not in run.stderr
    (line,) = [line for line in run.stderr.splitlines() if line.strip()]
    kept = _rows(out)
    name = signal.Signals(signum).name
    sidecar = out.with_name(out.name + ".json")
    assert line == (f"swimmer: interrupted by {name}; kept: {out}: {kept} samples, every one computed "
                    f"(described in {sidecar})")
    data = _csv(out)
    assert kept > 1000 and np.all(np.diff(data[:, 0]) > 0) and np.isfinite(data).all()
    result = json.loads(sidecar.read_text())["result"]
    assert result == {"samples": kept, "last_time": data[-1, 0], "complete": False, "stopped": "interrupted"}


def test_an_interrupted_map_keeps_its_fluid_solves(tmp_path):
    cache = tmp_path / "cache"
    argv = ["map", "--links", "3", "--b", "0.1:0.4:0.05", "--k", "0:2:0.1", "--out", str(tmp_path / "m.nc"),
            "--no-progress", "--workers", "1"]
    run = _interrupt(argv, signal.SIGINT, lambda: len(list(cache.glob("coast_*.npz"))) >= 2, tmp_path)
    assert run.returncode == 130 and "Traceback" not in run.stderr, run.stderr
    assert f"kept: the finished fluid solves, in the cache {cache}" in run.stderr
    kept = len(list(cache.glob("coast_*.npz")))
    assert 2 <= kept < 7 and not list(cache.glob(".*.tmp"))


@pytest.mark.slow
def test_interrupted_paper_runs_write_the_summary_of_those_finished(tmp_path):
    out = tmp_path / "paper"
    argv = ["paper-runs", "--out", str(out), "--t-end", "400", "--no-progress"]
    run = _interrupt(argv, signal.SIGTERM, lambda: bool(outputs.temporaries(out / "b0.1_k0.35.csv")), tmp_path)
    assert run.returncode == 143 and "Traceback" not in run.stderr, run.stderr
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("b,k,status") and len(summary) == 2  # the first run, finished
    assert "the 1 of 6 runs finished" in run.stderr


# -- the caches, through an FMU ---------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("fault", ["truncated", "tampered (x 1.01)", "unwritable"])
def test_the_fmu_rebuilds_a_damaged_cache_with_one_warning(fault, fmus, tmp_path, monkeypatch, request):
    """A damaged surrogate in the cache is a warning in the FMU's log and a rebuild, never an error;
    an unwritable cache a warning and no cache."""
    from conftest import run_scenario

    spec = {"fmu": fmus[2], "stop_time": 2, "start_values": {"b": 0.1, "k1": 0.35, "theta1_start": 0.1}}
    cache = tmp_path / "cache"
    monkeypatch.setenv("SWIMMER_CACHE", str(cache))
    clean, _ = run_scenario(spec, tmp_path)
    if fault == "unwritable":
        monkeypatch.setenv("SWIMMER_CACHE", str(request.getfixturevalue("unwritable_folder")))
        says = "results are not cached there"
    else:
        damage, says = CACHE_FAULTS[fault]
        for path in cache.glob("surrogate_*.npz"):
            damage(path, None)
    result, stderr = run_scenario(spec, tmp_path)
    assert result["error"] is None and "Traceback" not in stderr
    warnings = [m for status, _, m in result["log"] if status == "warning"]
    assert len(warnings) == 1 and re.search(says, warnings[0]), warnings
    assert result["values"] == clean["values"]  # the same numbers as from the intact cache


@pytest.mark.parametrize("setting, says", [
    ("2", r"stopped by the watchdog: .*over the limit of 2 s: the integrator's step size is"),
    ("soon", r"SWIMMER_FMU_STEP_SECONDS \(wall-clock limit of one fmi2DoStep\) must be a number of seconds > 0, "
             r"got 'soon'"),
])
def test_an_fmu_step_that_stalls_ends_with_an_error_that_says_why(setting, says, fmus, tmp_path, monkeypatch):
    """Very stiff springs (k = 1e16) need steps of 1e-9: one communication step of 0.01 takes 1e7 steps,
    minutes even in the compiled kernel."""
    from conftest import run_scenario

    monkeypatch.setenv("SWIMMER_FMU_STEP_SECONDS", setting)
    spec = {"fmu": fmus[2], "stop_time": 1, "start_values": {"k1": 1e16, "theta1_start": 0.1}}
    result, stderr = run_scenario(spec, tmp_path)
    errors = [m for status, _, m in result["log"] if status == "error"]
    assert result["error"] is not None and len(errors) == 1 and re.search(says, errors[0]), result["log"]
    assert "Traceback" not in stderr


def test_an_interrupt_waits_for_a_held_section_to_end():
    """``interrupts.held``: the signal arrives inside, the exception is raised when the section ends."""
    from swimmer.tools import interrupts

    done = []
    with pytest.raises(interrupts.Interrupted) as caught, interrupts.handled():
        with interrupts.held():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # (Python runs handlers between bytecodes: by now it has)
            done.append("rest of the section")
    assert done == ["rest of the section"] and caught.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handled() restored the handler
