"""SIGINT and SIGTERM at every moment of the commands, and a sweep's cluster lost (issue 22, "The first
seconds, and signals around Dask").

Each interrupt lands at a moment chosen by an event, not by a delay: a line of the child's import
times on stderr (``PYTHONPROFILEIMPORTTIME``: ``import time: .. | numpy`` once numpy is imported, so
the signal comes while the imports go on), or a file of the command's appearing. Where the line the
command must say depends on the phase the signal lands in (while starting, or once ``main`` has taken
over), the child also pauses right after the module's import (``paused_after``), so that a loaded
machine cannot let it run past the end of that phase before the signal comes. Every case must
end with exit status ``128 + signum``, exactly one line on stderr (besides the import times) and no
traceback, whatever the moment; a sweep whose scheduler or workers are lost ends with status 3 and
one line that says so.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swimmer import cli
from swimmer.studies import sweep
from swimmer_fmu import ssp as ssp_writer
from swimmer_fmu.build import build_controller

BIN = Path(sys.executable).parent
SWIMMER_SCRIPT, HARNESS_SCRIPT = str(BIN / "swimmer"), str(BIN / "harness")
LONG_RUN = ["simulate", "--links", "2", "--b", "0.1", "--k", "0.35", "--theta", "0.1", "--t-end", "100000",
            "--no-progress", "--csv", "run.csv"]
#: twelve chunks of one point each, none departing early (tests/test_sweep.py's SLOW, on one worker)
SWEEP = ["sweep", "nonlinear", "--links", "2", "--b", "0.1:0.2:0.05", "--k", "0.25:0.34:0.03", "--eps", "0.01",
         "--t-end", "40", "--chunk-points", "1", "--no-progress", "--store", "s.zarr"]
STARTING = "{prog}: interrupted by {name} while starting; kept: nothing (no output had been written yet)"


def environment(**extra) -> dict:
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPROFILEIMPORTTIME="1", **extra)


#: ``sitecustomize`` of ``paused_after``: once the module ``$PAUSE_AFTER`` has been imported (its code
#: run), it creates the file ``$PAUSED`` and sleeps there, until the signal ends the process. In short
#: sleeps: a signal that lands after Python's last look for one and before ``time.sleep`` enters the
#: kernel does not cut that sleep short, and is acted on only when it ends (one long sleep hung 2 of 30
#: children under load).
PAUSE_HOOK = """
import os, sys, time

class _PauseAfter:
    def find_spec(self, name, path, target=None):
        if name != os.environ.get("PAUSE_AFTER"):
            return None
        sys.meta_path.remove(self)
        del os.environ["PAUSE_AFTER"]  # (not in the processes this one starts)
        spec = next((s for f in sys.meta_path if hasattr(f, "find_spec")
                     for s in [f.find_spec(name, path, target)] if s is not None), None)
        if spec is not None:
            run = spec.loader.exec_module
            def exec_module(module):
                run(module)
                open(os.environ["PAUSED"], "w").close()
                until = time.monotonic() + 300
                while time.monotonic() < until:  # short sleeps: see below
                    time.sleep(0.02)
            spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, _PauseAfter())
"""


def paused_after(name: str, tmp_path: Path) -> tuple:
    """``(ready, env)`` for ``interrupt``: the child stops right after importing ``name`` (the module's
    code has run), and is ready once it has stopped there."""
    hook = tmp_path / "pause_hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(PAUSE_HOOK)
    paused = tmp_path / "pause_hook" / "paused"
    path = os.pathsep.join(p for p in (str(hook), os.environ.get("PYTHONPATH")) if p)
    ready = exists(paused)
    ready.__name__ = f"paused after importing {name}"
    return ready, {"PYTHONPATH": path, "PAUSE_AFTER": name, "PAUSED": str(paused)}


def imported(name: str, after_starts: int = 1):
    """Ready once the process started ``after_starts``-th (1: the command, 2: its child) has imported ``name``."""
    def ready(lines: list[str]) -> bool:
        starts = [i for i, line in enumerate(lines) if line.rsplit("|", 1)[-1].strip() == "site"]
        return len(starts) >= after_starts and any(
            line.rsplit("|", 1)[-1].strip() == name for line in lines[starts[after_starts - 1]:])
    ready.__name__ = f"{name} imported"
    return ready


def exists(path: Path):
    def ready(lines: list[str]) -> bool:
        return path.exists()
    ready.__name__ = f"{path.name} written"
    return ready


def chunks_done(store: Path, at_least: int):
    def ready(lines: list[str]) -> bool:
        import zarr
        try:
            return int(np.sum(zarr.open_group(str(store), mode="r")["chunk_done"][:])) >= at_least
        except Exception:  # noqa: BLE001 -- not there yet
            return False
    ready.__name__ = f"{at_least} chunks done"
    return ready


def interrupt(command: list[str], signum: int, ready, cwd: Path, timeout: float = 120,
              env: dict | None = None) -> tuple[int, list[str]]:
    """Start ``command`` (``env``: more environment variables), send ``signum`` once ``ready(stderr lines so
    far)``; its exit status and its stderr lines other than the import times."""
    process = subprocess.Popen(command, cwd=cwd, env=environment(**(env or {})), stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    changed = threading.Condition()

    def read():
        for line in process.stderr:
            with changed:
                lines.append(line.rstrip("\n"))
                changed.notify_all()
        with changed:
            changed.notify_all()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout
    with changed:  # woken by each line; a file is looked for at least every 20 ms
        while not ready(lines) and process.poll() is None and time.monotonic() < deadline:
            changed.wait(0.02)
    assert process.poll() is None, f"the command ended before {ready.__name__}: {lines[-5:]}"
    assert ready(lines), f"timed out waiting for {ready.__name__}"
    process.send_signal(signum)
    status = process.wait(timeout=timeout)
    reader.join(timeout=30)
    said = [line for line in lines if line.strip() and not line.startswith("import time:")]
    return status, said


def one_line(status: int, said: list[str], signum: int) -> str:
    assert status == 128 + signum, said
    assert not any("Traceback" in line for line in said), "\n".join(said)
    assert len(said) == 1, "\n".join(said)
    return said[0]


# -- 1. the first seconds: the imports of swimmer and harness ------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("command, marker, signum", [
    ([SWIMMER_SCRIPT, *LONG_RUN], "swimmer", signal.SIGINT),  # (its __init__, where the guard is installed)
    ([SWIMMER_SCRIPT, *LONG_RUN], "argparse", signal.SIGTERM),
    ([SWIMMER_SCRIPT, *LONG_RUN], "numpy", signal.SIGINT),
    ([SWIMMER_SCRIPT, *LONG_RUN], "swimmer.stability.linear", signal.SIGTERM),
    ([SWIMMER_SCRIPT, *LONG_RUN], "swimmer.studies.paper_figures", signal.SIGINT),
    ([sys.executable, "-m", "swimmer.cli", *LONG_RUN], "numpy", signal.SIGINT),
    ([sys.executable, "-m", "swimmer.cli", *LONG_RUN], "swimmer.cli.sweep", signal.SIGTERM),
], ids=lambda v: v if isinstance(v, str) else None)
def test_swimmer_interrupted_while_it_imports_exits_with_one_line(command, marker, signum, tmp_path):
    """Before: a KeyboardInterrupt traceback and death by the signal (-2), or rc 1."""
    ready, env = paused_after(marker, tmp_path)
    status, said = interrupt(command, signum, ready, tmp_path, env=env)
    assert one_line(status, said, signum) == STARTING.format(prog="swimmer", name=signal.Signals(signum).name)
    assert not (tmp_path / "run.csv").exists()


@pytest.mark.slow
@pytest.mark.parametrize("marker, signum, line", [
    ("argparse", signal.SIGINT, STARTING.format(prog="harness", name="SIGINT")),
    ("harness.fmu_interface", signal.SIGTERM, STARTING.format(prog="harness", name="SIGTERM")),
    ("json", signal.SIGINT, "harness: interrupted (SIGINT) before the first FMU: nothing was written"),
    ("matplotlib.figure", signal.SIGTERM, "harness: interrupted (SIGTERM) before the first FMU: nothing was written"),
    ("swimmer.motion.trajectory", signal.SIGINT,
     "harness: interrupted (SIGINT) before the first FMU: nothing was written"),
])
def test_harness_validate_interrupted_while_it_imports_exits_with_one_line(fmus, marker, signum, line, tmp_path):
    """Before: a traceback (6 of 7), rc 1 or -2. The JSON report is not written at all."""
    command = [HARNESS_SCRIPT, "validate", str(fmus[1]), "--json", "report.json", "--quiet"]
    ready, env = paused_after(marker, tmp_path)
    status, said = interrupt(command, signum, ready, tmp_path, env=env)
    assert one_line(status, said, signum) == line
    assert not list(tmp_path.glob("report.json*"))


@pytest.mark.slow
def test_harness_validate_interrupted_at_work_writes_its_json_whole(fmus, tmp_path):
    status, said = interrupt([HARNESS_SCRIPT, "validate", str(fmus[1]), "--json", "report.json", "--quiet"],
                             signal.SIGTERM, imported("multiprocessing"), tmp_path)
    assert said[-1] == "harness: interrupted (SIGTERM): partial report written to report.json", said
    assert status == 143 and not any("Traceback" in line for line in said), said
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["exit_status"] == 143 and not report["fmus"][0]["complete"]


# -- 2. harness cosim: while it starts, and just after result.csv -----------------------------------------------------

@pytest.fixture(scope="module")
def ssp(fmus, tmp_path_factory):
    folder = tmp_path_factory.mktemp("system")
    return ssp_writer.write_ssp(folder / "ActiveSwimmer2.ssp", fmus[2], build_controller(2, folder))


NOTHING = "harness cosim: interrupted ({name}): the FMUs were freed, nothing was written"


@pytest.mark.slow
@pytest.mark.parametrize("ready, signum, lines", [
    (imported("harness.fmu_interface"), signal.SIGINT, [STARTING.format(prog="harness", name="SIGINT"),
                                                        NOTHING.format(name="SIGINT")]),
    (imported("xml.etree", after_starts=2), signal.SIGTERM, [NOTHING.format(name="SIGTERM")]),
    (imported("numpy.lib", after_starts=2), signal.SIGINT, [NOTHING.format(name="SIGINT")]),
    (imported("numpy.__config__", after_starts=2), signal.SIGTERM, [NOTHING.format(name="SIGTERM")]),
], ids=["harness.fmu_interface", "child: xml.etree", "child: numpy.lib", "child: numpy.__config__"])
def test_cosim_interrupted_while_it_starts_exits_with_one_line(ssp, ready, signum, lines, tmp_path):
    """Before: exit 254 or 241 (-2, -15 by sys.exit) with no message, or a traceback."""
    status, said = interrupt([HARNESS_SCRIPT, "cosim", str(ssp), "--master", "fmpy", "--out", "out",
                              "--stop-time", "2"], signum, ready, tmp_path)
    assert one_line(status, said, signum) in lines
    assert not (tmp_path / "out" / "result.csv").exists()


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_cosim_interrupted_once_result_csv_is_there_says_what_it_kept(ssp, signum, tmp_path):
    out = tmp_path / "out"
    status, said = interrupt([HARNESS_SCRIPT, "cosim", str(ssp), "--master", "fmpy", "--out", "out",
                              "--stop-time", "2"], signum, exists(out / "result.csv"), tmp_path)
    line = one_line(status, said, signum)
    steps = len((out / "result.csv").read_text().splitlines()) - 2  # (the header, the start)
    figures = ", no figures" if not (out / "trajectory.png").exists() else " and the figures listed"
    assert line == (f"harness cosim: interrupted ({signal.Signals(signum).name}) after the run; kept: "
                    f"out/result.csv ({steps} steps){figures}")
    assert steps == 160


# -- 3. swimmer sweep: while the cluster starts, once the store is there, mid-sweep ---------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("moment, signum", [
    (lambda store: imported("distributed.deploy.local"), signal.SIGINT),  # the cluster starting: no store yet
    (lambda store: exists(store / "chunk_done"), signal.SIGTERM),
    (lambda store: chunks_done(store, 2), signal.SIGINT),
], ids=["cluster starting", "store created", "two chunks done"])
def test_an_interrupted_sweep_says_in_one_line_what_it_kept(moment, signum, tmp_path):
    """Before: Dask tracebacks (Status.init, CommClosedError) in 4 and 7 of 10 runs, SIGTERM exiting 0 with
    an Interrupted traceback, "kept the finished chunks" with no store."""
    import zarr

    store = tmp_path / "s.zarr"
    ready = moment(store)
    status, said = interrupt([SWIMMER_SCRIPT, *SWEEP, "--workers", "1"], signum, ready, tmp_path)
    line = one_line(status, said, signum)
    name = signal.Signals(signum).name
    if not store.exists():
        assert ready.__name__ == "distributed.deploy.local imported"
        assert line == f"swimmer: interrupted by {name}; kept: nothing (no output had been written yet)"
        return
    done = int(np.sum(zarr.open_group(str(store), mode="r")["chunk_done"][:]))
    assert line == (f"swimmer: interrupted by {name}; kept: {done} of 12 chunks, in {store.name}: the same "
                    "command resumes the sweep")


# -- 4, 5. a sweep on a scheduler started apart: the scheduler killed, every worker killed -------------------------

@pytest.fixture
def scheduler(tmp_path):
    """A scheduler and two workers (each with its nanny), each a process group of its own on 127.0.0.1:
    ``(address, [scheduler, worker, worker])``."""
    from distributed import Client

    info = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True,
             "env": dict(os.environ, OPENBLAS_NUM_THREADS="1")}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--scheduler-file", str(info), "--no-dashboard"], **quiet)]
    try:
        deadline = time.monotonic() + 60
        while not (info.exists() and info.read_text().strip()) and time.monotonic() < deadline:
            time.sleep(0.05)
        address = json.loads(info.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                                           "1", "--no-dashboard", "--host", "127.0.0.1"], **quiet))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, procs
    finally:
        for proc in procs[::-1]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


@pytest.mark.slow
def test_a_sweep_whose_scheduler_is_killed_says_so_in_one_line(scheduler, tmp_path):
    """Before: rc 3 (right), but a CancelledError traceback and "chunk 13 failed after 2 retries"."""
    address, procs = scheduler
    store = tmp_path / "s.zarr"
    run = subprocess.Popen([SWIMMER_SCRIPT, *SWEEP, "--scheduler", address], cwd=tmp_path, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    ready = chunks_done(store, 1)
    deadline = time.monotonic() + 120
    while not ready([]) and run.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert run.poll() is None and ready([]), "the sweep ended, or did no chunk, before the scheduler was killed"
    os.killpg(procs[0].pid, signal.SIGKILL)
    _, err = run.communicate(timeout=120)
    said = [line for line in err.splitlines() if line.strip() and not line.startswith("import time:")]
    assert run.returncode == 3, said
    assert not any("Traceback" in line or "retries" in line for line in said), "\n".join(said)
    assert len(said) == 1, "\n".join(said)
    line = said[0]
    assert line.startswith(f"swimmer: error: lost the scheduler ({address})"), line
    assert line.endswith("the chunks done are kept, the same command resumes"), line


@pytest.mark.slow
@pytest.mark.parametrize("how", ["the client gave up before wait", "a result's gather found the connection closed"])
def test_a_sweep_that_learns_of_its_lost_scheduler_late_says_so_in_one_line(how, scheduler, tmp_path, monkeypatch,
                                                                            capfd):
    """The two ways the test above failed on a loaded machine (3 runs in 11), made to happen: the client
    gave up reconnecting just before ``distributed.wait``, which then finds no client (ValueError "No
    clients found": rc 2 and Dask's advice to start one); or fetching a finished chunk's result met
    the closed connection (CommClosedError: "chunk 3 failed after 2 retries")."""
    import distributed
    from distributed.comm.core import CommClosedError

    store = tmp_path / "s.zarr"
    address = scheduler[0]
    ready, real_wait, real_result = chunks_done(store, 1), distributed.wait, distributed.Future.result

    def wait_after_giving_up(*args, **kwargs):
        if ready([]):
            distributed.default_client().close()  # what the client does once reconnecting failed
        return real_wait(*args, **kwargs)

    def result_over_a_closed_connection(future, *args, **kwargs):
        if ready([]):
            raise CommClosedError("in <TCP (closed) ConnectionPool.gather local=tcp://127.0.0.1:1 remote=" + address
                                  + ">: Stream is closed")
        return real_result(future, *args, **kwargs)

    if how == "the client gave up before wait":
        monkeypatch.setattr(distributed, "wait", wait_after_giving_up)
    else:
        monkeypatch.setattr(distributed.Future, "result", result_over_a_closed_connection)
    status = cli.main([*SWEEP[:-1], str(store), "--scheduler", address])
    said = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert status == 3 and said == [f"swimmer: error: lost the scheduler ({address}): the connection to it closed, "
                                    "and Dask cancelled the chunks not done; the chunks done are kept, the same "
                                    "command resumes"], said
    assert ready([])


@pytest.mark.slow
def test_a_sweep_with_every_worker_killed_stops_after_a_bounded_wait(scheduler, tmp_path, monkeypatch, capfd):
    """Before: it waited silently (at least 95 s). Now "no workers" once, then exit 3 after ``NO_WORKERS_SECONDS``."""
    address, procs = scheduler
    store = tmp_path / "s.zarr"
    monkeypatch.setattr(sweep, "NO_WORKERS_SECONDS", 2.0)
    ready = chunks_done(store, 1)

    def kill_the_workers():
        while not ready([]):
            time.sleep(0.05)
        for proc in procs[1:]:  # each worker with its nanny
            os.killpg(proc.pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_the_workers, daemon=True)
    killer.start()
    started = time.monotonic()
    status = cli.main([*SWEEP[:-1], str(store), "--scheduler", address])
    killer.join(timeout=1)
    err = capfd.readouterr().err
    said = [line for line in err.splitlines() if line.strip()]
    assert status == 3 and not any("Traceback" in line for line in said), err
    assert said == ["swimmer: the scheduler has no workers: waiting up to 2 s for one",
                    "swimmer: error: the scheduler has had no workers for 2 s; the chunks done are kept, the same "
                    "command resumes"], said
    assert time.monotonic() - started < 60
    assert ready([])  # the chunk done before the workers were lost is kept
