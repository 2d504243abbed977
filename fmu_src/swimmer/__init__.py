"""An elastic articulated swimmer in an ideal fluid (Jing & Kanso 2012): the physics core.

The public face, imported from ``swimmer`` alone::

    from swimmer import Swimmer, simulate, coast_data, jacobian, analyse

    swimmer = Swimmer(b=0.1, k=[0.35])                        # two links, l = 1.1
    run = simulate(swimmer, swimmer.state(theta=[0.1]), t_end=80.0)
    A = jacobian(coast_data(0.1, 1.1, 2), k=[0.35])           # the coast's Jacobian
    print(analyse(A).stable)

The layers, each importing only those below it: ``tools`` (cache, Chebyshev series, signals,
output paths) -> ``model`` (defaults, checks, the chain, the state, geometry, the hinge control
law) -> ``fluid`` (added mass by boundary integrals or panels, the mass matrix, its surrogate) ->
``motion`` (the equations, the compiled kernel that integrates them, trajectories) -> ``stability``
(linearisation, maps, finite perturbations) -> ``io`` (run and map files) -> ``plots`` -> ``studies`` (sweeps, the
paper's figures, the generated pages) -> ``cli``. Nothing here knows about FMI.

Everything is nondimensional: lengths in the link semi-axis ``a``, masses in ``rho pi a^2``, times
in ``a / U``, angles in radians. The names below load their modules on first use, so that
``import swimmer`` stays cheap (the command line installs its signal handling first).
"""

import importlib
import os

# The matrices here are small (at most a few thousand rows); BLAS threads only add contention on
# small machines and made per-call times jump by 30x under load. Must precede the numpy import.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .tools import interrupts  # noqa: E402 -- light (signal, threading): SIGINT and SIGTERM during the imports

interrupts.starting("swimmer", "swimmer.cli")

__version__ = "0.1.0"

#: each public name and the module that defines it
_PUBLIC = {
    "Chain": "swimmer.model.chain",
    "Swimmer": "swimmer.motion.equations",
    "simulate": "swimmer.motion.integrator",
    "Stepper": "swimmer.motion.integrator",
    "SimulationError": "swimmer.motion.integrator",
    "Trajectory": "swimmer.motion.trajectory",
    "InertiaModel": "swimmer.fluid.surrogate",
    "added_mass": "swimmer.fluid.added_mass",
    "coast_data": "swimmer.stability.linear",
    "jacobian": "swimmer.stability.linear",
    "analyse": "swimmer.stability.linear",
    "Stability": "swimmer.stability.linear",
    "stability_map": "swimmer.stability.maps",
}
__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    """Load a public name's module on first use (PEP 562)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'swimmer' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
