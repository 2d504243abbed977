"""Interrupt ``swimmer simulate`` at random moments, many times, and count what it kept.

    .venv/bin/python tests/soak_interrupts.py --runs 60

Each run starts a long two-link run in a fresh process (its own fresh cache), waits until its CSV
has 200 samples plus a random 0 to 0.3 s, sends SIGINT or SIGTERM at random, and checks that the
command exits with 130 or 143, prints no traceback, and that its line "kept: PATH: N samples"
matches the CSV (N rows). Prints the count and exits 1 unless every run did. A measurement for the
closing notes, not a test (about 1.5 s per run); ``test_faults.py`` interrupts at fixed delays.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def rows(path: Path) -> int:
    """Samples in the CSV (its lines less the header), 0 if there is none yet."""
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


def one_run(folder: Path, rng: random.Random) -> str | None:
    """One interrupted run in ``folder``; ``None`` if all was as it should be, else what was not."""
    out = folder / "run.csv"
    command = [sys.executable, "-m", "swimmer.cli", "simulate", "--links", "2", "--b", "0.1", "--k", "0.35",
               "--theta", "0.1", "--t-end", "100000", "--no-progress", "--csv", str(out)]
    env = dict(os.environ, SWIMMER_CACHE=str(folder / "cache"), OPENBLAS_NUM_THREADS="1")
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while rows(out) < 200 and process.poll() is None:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.3))
    signum = rng.choice([signal.SIGINT, signal.SIGTERM])
    process.send_signal(signum)
    _, err = process.communicate(timeout=120)
    said = re.search(r"kept: \S+: (\d+) samples", err)
    if process.returncode != 128 + signum or "Traceback" in err or not said or int(said.group(1)) != rows(out):
        return f"{signal.Signals(signum).name}: exit {process.returncode}, {rows(out)} rows: {err.strip()[-300:]}"
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=60)
    parser.add_argument("--seed", type=int, default=20261215)
    args = parser.parse_args()
    rng, bad = random.Random(args.seed), 0
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory(prefix="soak_interrupts_") as tmp:
            problem = one_run(Path(tmp), rng)
        if problem:
            bad += 1
            print(problem)
    print(f"{args.runs - bad} of {args.runs} interrupted runs kept exactly what they said")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
