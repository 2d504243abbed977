"""The compiled kernel beside the path every run took before it (scipy's DOP853 on numpy's right-hand
side, ``oracle.py``), in one pytest-benchmark run: read the ratios off the table of each group.

Targets (issue 24): the two-link paper run (T = 80, rtol 1e-10, samples every 0.01) at most 20 ms and
at least 15 times faster than scipy's path; the three-link one at least 5 times faster; a fresh
process's first run at most 1 s over its second (``extra_info``: ``first`` and ``warm``).
"""

import numpy as np
import pytest
from scipy.integrate import DOP853, solve_ivp

import oracle
from swimmer.model.defaults import PAPER_THETA1
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import output_times, simulate

RUNS = {"two links": (0.1, [0.35]), "three links": (0.2, [0.3, 0.3])}


def _scipy_path(swimmer: Swimmer, y0: np.ndarray) -> np.ndarray:
    times = output_times(80.0, 0.01)
    solution = solve_ivp(lambda t, y: oracle.rhs(swimmer, t, y), (0.0, 80.0), y0, method=DOP853, rtol=1e-10,
                         atol=1e-12, t_eval=times)
    states = solution.y.T
    oracle.conserved(swimmer, states)  # (simulate gives the conserved quantities of every sample too)
    return states


@pytest.mark.parametrize("name", RUNS)
@pytest.mark.parametrize("path", ["kernel", "scipy"])
def test_bench_paper_run(benchmark, name, path):
    b, k = RUNS[name]
    swimmer = Swimmer(b, k)
    y0 = swimmer.state(theta=[PAPER_THETA1] + [0.0] * (len(k) - 1))
    benchmark.group = f"paper run, {name}"
    if path == "kernel":
        simulate(swimmer, y0, 1.0)  # (the kernel loaded and the model's series handed over)
        run = benchmark.pedantic(simulate, args=(swimmer, y0, 80.0, 0.01, 1e-10), rounds=5, iterations=1)
        states = run.y
    else:
        states = benchmark.pedantic(_scipy_path, args=(swimmer, y0), rounds=2, iterations=1)
    assert states.shape == (8001, swimmer.layout.size)


@pytest.mark.parametrize("path", ["kernel", "numpy"])
def test_bench_rhs(benchmark, path):
    """One right-hand side of the two-link swimmer (the kernel's through ctypes, with numpy arrays)."""
    swimmer = Swimmer(0.1, [0.35])
    y = swimmer.state(theta=[0.1], dtheta=[0.05])
    benchmark.group = "right-hand side, two links"
    function = swimmer.rhs if path == "kernel" else (lambda t, y: oracle.rhs(swimmer, t, y))
    assert benchmark(function, 0.0, y).shape == y.shape


FIRST_RUN = """
import json, time
started = time.perf_counter()
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import simulate
imported = time.perf_counter()
swimmer = Swimmer(0.1, [0.35])
run = simulate(swimmer, swimmer.state(theta=[0.1]), 80.0)
first = time.perf_counter()
simulate(swimmer, swimmer.state(theta=[0.1]), 80.0)
print(json.dumps({"imports": imported - started, "first": first - imported, "warm": time.perf_counter() - first}))
"""


def test_bench_first_run_in_a_fresh_process(benchmark):
    """A fresh process's first two-link paper run (the kernel loaded, the surrogate read from the cache and
    handed over) against its second; target: at most 1 s more (the imports are timed apart)."""
    import json
    import subprocess
    import sys

    subprocess.run([sys.executable, "-c", FIRST_RUN], check=True, capture_output=True)  # (the cache filled)
    times = []

    def fresh():
        out = subprocess.run([sys.executable, "-c", FIRST_RUN], check=True, capture_output=True, text=True)
        times.append(json.loads(out.stdout))

    benchmark.pedantic(fresh, rounds=3, iterations=1)
    benchmark.extra_info.update({key: round(min(t[key] for t in times), 4) for key in times[0]})
    assert times and all(min(t.values()) > 0 for t in times)  # (once, untimed, under pytest-xdist)
