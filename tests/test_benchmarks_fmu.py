"""FMU speed (pytest-benchmark): Swimmer2 through fmpy against the core's own run of the same
trajectory, and the per-step cost of the FMU layer itself.

Target from the issue, read off the table (group ``swimmer2-T80``), not asserted: the FMU's run
(T = 80, communication step 0.01, rtol 1e-10) at most 1.5 times the core's ``simulate`` of the
same trajectory, which also computes the energy and momenta at every sample. Both run in this
process, warm (imports done, added-mass surrogate built): the FMU then uses this process's copy
of the core, which is the code it bundles. ``test_bench_fmu_layer_per_step`` times a pythonfmu
FMU with Swimmer2's 21 outputs whose step does nothing: the cost of pythonfmu and fmpy alone.
"""

import subprocess
import sys

import pytest

from swimmer.dynamics import Swimmer
from swimmer.simulate import simulate
from swimmer_fmu import interface

STEPS = 8000  # T = 80 at 0.01

NULL_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

_SPARE_REFS = [globals()] * 100_000


class NullSwimmer2(Fmi2Slave):
    """Swimmer2's outputs, and a step that does nothing."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values = [0.0] * {count}
        for i, name in enumerate({names!r}):
            self.register_variable(Real(name, causality=Fmi2Causality.output, getter=lambda i=i: self.values[i]))

    def do_step(self, current_time, step_size):
        return True
'''


@pytest.fixture(scope="module")
def null_fmu(tmp_path_factory):
    """Built in a fresh process: once an FMU has run here, ``pythonfmu`` may be its bundled copy,
    which has no binaries to build with."""
    folder = tmp_path_factory.mktemp("null_fmu")
    names = [v.name for v in interface.outputs(2)]
    script = folder / "NullSwimmer2.py"
    script.write_text(NULL_SLAVE.format(count=len(names), names=names))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(folder / "dist")],
                   cwd=folder, check=True, capture_output=True)
    return folder / "dist" / "NullSwimmer2.fmu"


@pytest.mark.parametrize("which", ["fmu", "core"])
def test_bench_swimmer2_T80(benchmark, fmus, which):
    from fmpy import simulate_fmu

    benchmark.group = "swimmer2-T80"
    swimmer = Swimmer(0.1, [0.35])
    if which == "fmu":
        simulate_fmu(str(fmus[2]), stop_time=1.0, output_interval=0.01)  # warm: imports, surrogate

        def run():
            return simulate_fmu(str(fmus[2]), stop_time=80.0, output_interval=0.01)["time"]
    else:
        swimmer.conserved(swimmer.state())  # warm

        def run():
            return simulate(swimmer, swimmer.state(theta=[0.1]), 80.0, 0.01, 1e-10).t

    times = benchmark.pedantic(run, rounds=3, iterations=1)
    assert len(times) == STEPS + 1 and times[-1] == 80.0


def test_bench_fmu_layer_per_step(benchmark, null_fmu):
    from fmpy import simulate_fmu

    simulate_fmu(str(null_fmu), stop_time=1.0, output_interval=0.01)
    result = benchmark.pedantic(simulate_fmu, args=(str(null_fmu),), rounds=3, iterations=1,
                                kwargs={"stop_time": 80.0, "output_interval": 0.01})
    benchmark.extra_info["steps"] = STEPS
    benchmark.extra_info["median per step (us)"] = round(benchmark.stats.stats.median / STEPS * 1e6, 2)
    assert len(result) == STEPS + 1
