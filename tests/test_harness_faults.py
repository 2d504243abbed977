"""Faults of the harness itself, found by a survey (numbered as in it): for each, ``harness
validate`` gives the right exit status, a message that names what is wrong, and no traceback.

1. two FMUs with one model name (and one file given twice); 2. a model description whose GUID the
binary refuses; 3. a directory given as the FMU; 4. a model description fmpy cannot read; 5. a
linearly unstable point; 6. an FMU without state support; 7. output paths that cannot be written;
8. SIGINT / SIGTERM during a run (``test_an_interrupt_writes_a_partial_report``).
9. ``--scenarios``: a selection runs those (and base) and says it is not complete; one that matches
   nothing is refused.

The FMUs are modified copies (zipfile) of the session's ``fmus``; Swimmer1 where it shows the
fault (it validates in about 6 s).
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from planted_faults import FAULTS

HARNESS = [sys.executable, "-m", "harness.cli", "validate"]
GUID = "{00000000-dead-beef-0000-000000000000}"


def harness(*args, cwd, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([*HARNESS, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def fmu_copy(source: Path, target: Path, description=None, resources=None, drop=()) -> Path:
    """A copy of the FMU ``source`` at ``target``: ``description`` edits modelDescription.xml (text
    to text), ``resources`` is ``{member: (old, new)}`` (one occurrence each), ``drop`` members left out."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            if item.filename in drop:
                continue
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml" and description is not None:
                data = description(data.decode()).encode()
            if item.filename in (resources or {}):
                old, new = resources[item.filename]
                assert data.decode().count(old) == 1, (item.filename, old)
                data = data.decode().replace(old, new).encode()
            out.writestr(item, data)
    return target


def _one(pattern: str, repl: str, text: str, flags=0) -> str:
    out, n = re.subn(pattern, repl, text, count=1, flags=flags)
    assert n == 1, pattern
    return out


def loose_integrator(fmus, tmp):  # a copy of Swimmer1 (same model name) that fails conservation
    file, old, new = FAULTS["too-loose integrator"]
    return fmu_copy(fmus[1], tmp / "broken" / "Swimmer1.fmu", resources={f"resources/swimmer/{file}": (old, new)})


def no_state(text: str) -> str:
    text = _one(r'canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"', text)
    return _one(r'canSerializeFMUstate="true"', 'canSerializeFMUstate="false"', text)


def _extracted(fmus, tmp):
    with zipfile.ZipFile(fmus[1]) as z:
        z.extractall(tmp / "Swimmer1")
    return tmp / "Swimmer1"


def _json(tmp):
    return json.loads((tmp / "r.json").read_text())


def then_same_names(run, tmp, fmus):
    report = _json(tmp)
    assert report["layout"] == 3 and report["passed"] is False and report["exit_status"] == 1
    good, bad = report["fmus"]
    assert (good["fmu"], good["model"], good["passed"]) == (str(fmus[1].resolve()), "Swimmer1", True)
    assert (bad["fmu"], bad["model"], bad["passed"]) == (str((tmp / "broken" / "Swimmer1.fmu").resolve()),
                                                         "Swimmer1", False)
    for folder, verdict in (("Swimmer1", "PASS"), ("Swimmer1-2", "FAIL")):
        assert f"Swimmer1: {verdict}" in (tmp / "html" / folder / "index.html").read_text()
    assert bad["html"] == str(tmp / "html" / "Swimmer1-2" / "index.html")


def then_no_work(run, tmp, fmus):
    assert run.stdout == "" and not (tmp / "r.json").exists()


def then_one_line(run):
    assert run.stdout == "" and run.stderr.count("\n") == 1, run.stderr


def then_unstable(run, tmp, fmus):
    entry = _json(tmp)["fmus"][0]
    assert entry["linear_reference_checked_at"] == {"b": 2.0, "k": [], "requested": False}
    assert "checked at b=2 instead" in entry["linear_reference_note"]
    checks = {c["check"]: c for c in entry["checks"]}
    assert checks["linearised reference at b=0.5"]["status"] == "skip"
    linear = [c for name, c in checks.items() if name.startswith("linearised reference at b=2: mode 1")]
    assert len(linear) == 1 and linear[0]["status"] == "pass" and 3.9 < linear[0]["value"] < 4.1
    assert "linear at b=2/mode1/0.001" in entry["scenarios"]


def then_no_state(run, tmp, fmus):
    entry = _json(tmp)["fmus"][0]
    assert entry["passed"] is True and entry["capabilities"] == {"canGetAndSetFMUstate": False,
                                                                 "canSerializeFMUstate": False}
    state = [c for c in entry["checks"] if "state saved and restored" in c["check"]]
    assert [(c["status"], c["passed"]) for c in state] == [("n/a", None)] * 2
    assert all('canGetAndSetFMUstate="false"' in c["note"] for c in state)
    assert "state" not in entry["scenarios"]  # the only scenario that saves a state (fmi2GetFMUstate)
    exits = next(c for c in entry["checks"] if c["check"] == "the host process exits cleanly")
    assert exits["value"] == len(entry["scenarios"])


def then_selected(run, tmp, fmus):
    document = _json(tmp)
    entry = document["fmus"][0]
    assert (entry["complete"], entry["passed"], entry["scenarios"]) == (False, True, ["base", "steps"])
    assert entry["scenarios_selected"] == ["steps"] and (document["complete"], document["passed"]) == (False, False)
    names = [c["check"] for c in entry["checks"]]
    assert any(n.startswith("consistency: communication steps") for n in names)
    assert not any("symmetry" in n for n in names)
    page = tmp / "html" / "Swimmer1"  # the base run's figures; no linear runs, so no figure of them
    assert "Not a full validation: only the scenarios selected by --scenarios steps ran (2 of 7" in (
        page / "index.html").read_text()
    assert {p.name for p in page.glob("*.png")} == {"trajectory.png", "angles.png", "energy.png"}


#: fault, how to make the command line (fmus, tmp) -> args, exit status, pattern (stdout + stderr), more checks
CASES = {
    "1 same model name twice": (  # (the scenario that catches the loose integrator: the names are the question)
        lambda f, t: [f[1], loose_integrator(f, t), "--json", t / "r.json", "--html", t / "html", "--timeout", 10,
                      "--scenarios", "large"],
        1, r"summary: Swimmer1 \(.*Swimmer1\.fmu\) PASS \(selected scenarios only\), "
           r"Swimmer1 \(.*broken/Swimmer1\.fmu\) FAIL \(selected scenarios only\)", then_same_names),
    "1 same file twice": (
        lambda f, t: [f[1], (t / "link.fmu", (t / "link.fmu").symlink_to(f[1]))[0], "--json", t / "r.json"],
        2, r"harness: error: \S+/link\.fmu: the same file is given twice \(as \S+/Swimmer1\.fmu and \S+/link\.fmu\): "
           r"give each FMU once",
        then_no_work),
    "2 GUID refused": (
        lambda f, t: [fmu_copy(f[2], t / "Swimmer2.fmu", lambda x: _one(r'guid="[^"]*"', f'guid="{GUID}"', x))],
        2, r"^harness: error: \S+Swimmer2\.fmu: the binary refuses the model description's GUID "
           + re.escape(GUID) + r": fmi2Instantiate: GUID .* does not match ", lambda run, t, f: then_one_line(run)),
    "3 a directory": (
        lambda f, t: [t], 2, r"harness: error: \S+: is a directory, not an \.fmu file", None),
    "3 an extracted FMU": (
        lambda f, t: [_extracted(f, t)], 2,
        r"harness: error: \S+Swimmer1: is a directory \(an extracted FMU: it has modelDescription\.xml\), "
        r"not an \.fmu file: give the \.fmu archive itself", None),
    "4 variable E removed": (
        lambda f, t: [fmu_copy(f[1], t / "Swimmer1.fmu", lambda x: _one(
            r'\s*<ScalarVariable name="E".*?</ScalarVariable>', "", x, re.S))],
        2, r"cannot read its modelDescription\.xml: <ModelStructure> refers to variable index (\d+) but there are "
           r"only \d+ ScalarVariables .*; it lacks variables of the swimmer interface: E\n", None),
    "4 malformed XML": (
        lambda f, t: [fmu_copy(f[1], t / "Swimmer1.fmu", lambda x: _one("</ModelVariables>", "</ModelVariable>", x))],
        2, r"cannot read its modelDescription\.xml: not well-formed XML: mismatched tag: line \d+, column \d+", None),
    "4 no modelDescription.xml": (
        lambda f, t: [fmu_copy(f[1], t / "Swimmer1.fmu", drop=("modelDescription.xml",))],
        2, r"cannot read its modelDescription\.xml: the archive has no file of that name \(its files: binaries/",
        None),
    "5 unstable point": (
        lambda f, t: [f[1], "--b", 0.5, "--json", t / "r.json"], 0,
        r"Swimmer1: PASS \(linear reference not checked at b=0\.5: the coast is linearly unstable there; "
        r"checked at b=2 instead\)", then_unstable),
    "6 no state support": (
        lambda f, t: [fmu_copy(f[1], t / "Swimmer1.fmu", no_state), "--json", t / "r.json"], 0,
        r"n/a +consistency: state saved and restored \(new instance\).*\n.*not applicable: the model description "
        r'says canGetAndSetFMUstate="false" and canSerializeFMUstate="false"', then_no_state),
    "7 --json in a file": (
        lambda f, t: [f[1], "--json", (t / "file.txt", (t / "file.txt").write_text("x"))[0] / "r.json"], 2,
        r"^harness: error: --json \S+/file\.txt/r\.json: \S+/file\.txt is a file, not a folder\n$", then_no_work),
    "7 --html in a file": (
        lambda f, t: [f[1], "--html", (t / "file.txt", (t / "file.txt").write_text("x"))[0] / "a" / "b"], 2,
        r"^harness: error: --html \S+/file\.txt/a/b: \S+/file\.txt is a file, not a folder\n$", then_no_work),
    "7 --json a folder that cannot be created": (
        lambda f, t: [f[1], "--json", "/proc/harness-test/r.json"], 2,
        r"^harness: error: --json /proc/harness-test/r\.json: cannot create the folder /proc/harness-test: ",
        then_no_work),
    "9 scenarios selected": (
        lambda f, t: [f[1], "--scenarios", "steps", "--json", t / "r.json", "--html", t / "html"], 0,
        r"Swimmer1: PASS \(selected scenarios only: 2 of 7\)", then_selected),
    "9 a selection that matches nothing": (
        lambda f, t: [f[1], "--scenarios", "steps", "paper/*"], 2,
        r"^harness: error: --scenarios paper/\*: matches no scenario of this FMU; its scenarios are base, large, ",
        None),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_a_fault_gives_a_clear_result(fmus, tmp_path, case):
    make, status, pattern, then = CASES[case]
    cwd = tmp_path / "cwd"  # nothing importable in it (python -m puts it on sys.path)
    cwd.mkdir()
    started = time.perf_counter()
    run = harness(*make(fmus, tmp_path), "--quiet", cwd=cwd)
    seconds = time.perf_counter() - started
    assert run.returncode == status, run.stdout + run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    assert re.search(pattern, run.stdout + run.stderr, re.M), run.stdout + run.stderr
    if status == 2 and then is then_no_work:
        assert seconds < 20  # refused before any scenario ran
    if then is not None:
        then(run, tmp_path, fmus)


def test_the_runner_refuses_to_save_the_state_of_an_fmu_without_state_support(fmus, tmp_path):
    fmu = fmu_copy(fmus[1], tmp_path / "Swimmer1.fmu", no_state)
    spec = {"fmu": str(fmu), "start_values": {"b": 2.0}, "stop_time": 1.0, "steps": [0.1], "save_at": 0.5}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    run = subprocess.run([sys.executable, "-m", "harness.runner", "spec.json", "result.json"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    result = json.loads((tmp_path / "result.json").read_text())
    assert "canGetAndSetFMUstate and canSerializeFMUstate false" in result["setup_error"]


def _alive_with(tag: str) -> list[int]:
    """Processes (not zombies) whose environment holds ``tag``."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if tag.encode() in Path(f"/proc/{pid}/environ").read_bytes() and \
                    Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                found.append(int(pid))
        except (OSError, IndexError):
            pass
    return found


def _parent_and_command(pid: int) -> tuple[int, bytes] | None:
    """``(parent pid, command line)`` of ``pid``; ``None`` once it has gone."""
    try:
        parent = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        return parent, Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").strip()
    except (OSError, IndexError, ValueError):
        return None


def _describe(pids: list[int]) -> str:
    """``pid (parent p): command line`` of each of ``pids``, for a failure message."""
    return "; ".join(f"{pid} (parent {seen[0]}): {seen[1].decode(errors='replace')}" if seen else f"{pid} (gone)"
                     for pid in pids for seen in [_parent_and_command(pid)])


def _scenario_processes(tag: str, harness_pid: int) -> list[int]:
    """The scenario processes among ``_alive_with(tag)``: those forked by the harness's launcher
    (its child running ``harness.launcher``), or started by the harness as ``harness.runner``. Not
    any other process the harness or a library starts: fmpy's import runs ``ldconfig -p``
    (``ctypes.util.find_library``), and taking that for a scenario sent the signal mid-import."""
    seen = {pid: _parent_and_command(pid) for pid in _alive_with(tag)}
    launchers = {pid for pid, s in seen.items() if s and s[0] == harness_pid and b"harness.launcher" in s[1]}
    return [pid for pid, s in seen.items()
            if s and (s[0] in launchers or (s[0] == harness_pid and b"harness.runner" in s[1]))]


def _wait_for(condition, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


@pytest.mark.slow
@pytest.mark.parametrize("name, when", [("SIGINT", "second FMU's scenarios"), ("SIGTERM", "first FMU's base run")])
def test_an_interrupt_writes_a_partial_report(fmus, tmp_path, name, when):
    """8. The signal arrives while scenarios run: exit 128 + signal, one line on stderr, the JSON
    with the FMUs done and the interrupted one incomplete (never passed), no scenario process left."""
    tag = f"harness-interrupt-test-{os.getpid()}-{name}"
    out, err = tmp_path / "stdout", tmp_path / "stderr"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    with out.open("w") as stdout, err.open("w") as stderr:
        process = subprocess.Popen([*HARNESS, str(fmus[1]), str(fmus[2]), "--json", str(tmp_path / "r.json"),
                                    "--quiet"], cwd=cwd, stdout=stdout, stderr=stderr,
                                   env={**os.environ, "HARNESS_TEST_TAG": tag})
    try:
        if when == "second FMU's scenarios":
            _wait_for(lambda: "Swimmer1: PASS" in out.read_text(), 120, "Swimmer1's verdict")
            _wait_for(lambda: len(_scenario_processes(tag, process.pid)) >= 2, 120,
                      "two scenario processes of Swimmer2")
        else:
            _wait_for(lambda: len(_scenario_processes(tag, process.pid)) >= 1, 60, "Swimmer1's base run")
        children = _scenario_processes(tag, process.pid)
        sent = time.monotonic()
        process.send_signal(getattr(signal, name))
        code = process.wait(timeout=30)
        assert time.monotonic() - sent < 10
    finally:
        if process.poll() is None:
            process.kill()
    stderr = err.read_text()
    assert code == {"SIGINT": 130, "SIGTERM": 143}[name], stderr
    assert "Traceback" not in stderr, stderr
    assert stderr == f"harness: interrupted ({name}): partial report written to {tmp_path / 'r.json'}\n"
    report = json.loads((tmp_path / "r.json").read_text())
    assert (report["passed"], report["complete"], report["interrupted"], report["exit_status"]) == (
        False, False, name, code)
    first, second = report["fmus"]
    if when == "second FMU's scenarios":
        assert (first["complete"], first["passed"]) == (True, True)
        assert (second["complete"], second["passed"]) == (False, False)
        assert second["verdict"] == f"incomplete: interrupted by {name}"
        assert f"Swimmer2: INCOMPLETE (interrupted by {name})" in out.read_text()
    else:
        assert (first["complete"], first["passed"], first["verdict"]) == (
            False, False, f"incomplete: interrupted by {name}")
        assert second["verdict"] == f"not started: interrupted by {name}"
    assert children
    left = _alive_with(tag)
    assert not left, f"processes outlived the harness: {_describe(left)}"


def test_the_summary_gives_each_fmu_its_word(capsys):
    """``summary:``, printed for two FMUs or more: PASS / FAIL for a full validation, with "(selected
    scenarios only)" after a ``--scenarios`` run, else the first word of an unfinished entry's verdict."""
    from harness import cli
    from harness.report import unfinished_entry

    full = {"complete": True, "passed": True, "verdict": "PASS"}
    selected = {"complete": False, "passed": False, "scenarios_selected": ["large"], "verdict": "FAIL (1 of 9 checks)"}
    entries = [full, {**full, "passed": False}, selected,
               unfinished_entry(Path("c.fmu"), "C", "incomplete: interrupted by SIGINT"),
               unfinished_entry(Path("d.fmu"), "D", "not started: interrupted by SIGINT"),
               unfinished_entry(Path("e.fmu"), None, "UNUSABLE", "no such file")]
    cli._summary(entries, list("ABCDEF"))
    assert capsys.readouterr().out == ("summary: A PASS, B FAIL, C FAIL (selected scenarios only), D INCOMPLETE, "
                                       "E NOT STARTED, F UNUSABLE\n")
    cli._summary([full], ["A"])
    assert capsys.readouterr().out == ""
