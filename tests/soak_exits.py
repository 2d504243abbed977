"""Count how the host processes of the swimmer FMUs exit, over many fresh processes per host.

    .venv/bin/python tests/soak_exits.py --runs 200 [--hosts fmpy runner libcosimpy c] [--dist dist]

Each run is a fresh process that loads an FMU, works it and exits; a crash at exit (after the work
is done) counts as a failure like any other non-zero exit status. Hosts:

- ``fmpy``: ``simulate_fmu`` of Swimmer1/2/3 in turn (T = 2);
- ``runner``: ``harness.runner`` in turn with a state saved, restored into the same and a new
  instance and repeated; with a bad parameter (an error); and the test suite's loop of 20 errors,
  each followed by ``fmi2Reset``, then a run;
- ``libcosimpy``: Swimmer2 in an OSP co-simulation (T = 2);
- ``c``: the C host of the tests (``tests/data/fmi2_host.c``) under ``env -i``, Swimmer1/2/3 in turn.

Prints one line per host (runs, clean exits, the other exit codes) and exits 1 unless every run
exited with status 0. This is a measurement for docs/findings.md and the closing notes, not a test: 200
runs per host take 15 to 25 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import zipfile
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from test_fmu import COSIM, RECOVER, compile_c_host, host_arguments  # noqa: E402

SIMULATE = "import sys; from fmpy import simulate_fmu; simulate_fmu(sys.argv[1], stop_time=2.0, output_interval=0.01)"


def commands(host: str, runs: int, dist: Path, tmp: Path) -> list[tuple[list[str], dict | None]]:
    """The ``runs`` command lines (and environments) of ``host``."""
    fmus = [dist / f"Swimmer{n}.fmu" for n in (1, 2, 3)]
    python = sys.executable
    if host == "fmpy":
        return [([python, "-c", SIMULATE, str(fmus[i % 3])], None) for i in range(runs)]
    if host == "libcosimpy":
        return [([python, "-c", COSIM, str(fmus[1]), "x,E"], None) for _ in range(runs)]
    if host == "runner":
        specs = [{"fmu": str(fmus[1]), "stop_time": 2, "save_at": 1},
                 {"fmu": str(fmus[1]), "stop_time": 1, "start_values": {"b": -1.0}}]
        for i, spec in enumerate(specs):
            (tmp / f"spec{i}.json").write_text(json.dumps(spec))
        cycle = [[python, "-m", "harness.runner", str(tmp / "spec0.json"), str(tmp / "result0.json")],
                 [python, "-m", "harness.runner", str(tmp / "spec1.json"), str(tmp / "result1.json")],
                 [python, "-c", RECOVER, str(fmus[1])]]
        return [(cycle[i % 3], None) for i in range(runs)]
    if host == "c":
        executable = compile_c_host(tmp / "host")
        argument_lists = []
        for fmu in fmus:
            folder = tmp / fmu.stem
            with zipfile.ZipFile(fmu) as z:
                z.extractall(folder)
            argument_lists.append(host_arguments(executable, folder, fmu, 1.0))
        return [(["env", "-i", *argument_lists[i % 3]], None) for i in range(runs)]
    raise ValueError(f"unknown host {host!r}")


def soak(host: str, runs: int, dist: Path) -> Counter:
    """Exit statuses of ``runs`` fresh processes of ``host``."""
    with tempfile.TemporaryDirectory(prefix=f"soak_{host}_") as tmp:
        jobs = commands(host, runs, dist, Path(tmp))

        def one(job):
            argv, env = job
            return subprocess.run(argv, cwd=tmp, env=env, capture_output=True, timeout=600).returncode

        with ThreadPoolExecutor(2) as pool:
            return Counter(pool.map(one, jobs))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--hosts", nargs="+", default=["fmpy", "runner", "libcosimpy", "c"])
    parser.add_argument("--dist", type=Path, default=HERE.parent / "dist")
    args = parser.parse_args()
    clean = True
    for host in args.hosts:
        codes = soak(host, args.runs, args.dist.resolve())
        others = {code: count for code, count in codes.items() if code != 0}
        clean &= not others
        print(f"{host:>10}: {args.runs} runs, {codes.get(0, 0)} exited with status 0"
              + (f", others: {others}" if others else ""), flush=True)
    return 0 if clean else 1


if __name__ == "__main__":
    sys.exit(main())
