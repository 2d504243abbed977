"""Deliberately broken variants of the physics core, to show that the harness catches them.

Each fault is a text substitution in one file of a copy of the ``swimmer`` package; the FMU built
from that copy must fail ``harness validate``, and ``CAUGHT_BY`` names the check expected to fail.
The harness's planted-fault tests build their copies with ``bounded_core``, which also plants
``LEAVE_THE_BOX_AND_STOP``: what bounds a broken run is then its own state, not a wall clock.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import swimmer

FAULTS = {
    "flipped Kirchhoff moment": (
        "motion/kernel.c", "force[2] += v * g[0] - u * g[1];", "force[2] -= v * g[0] - u * g[1];"),
    "missing dM/dTheta term": (
        "motion/kernel.c", "force[3 + m] += 0.5 * s - mo->k[m] * theta[m];", "force[3 + m] += -mo->k[m] * theta[m];"),
    "isolated-ellipse added mass": (
        "fluid/bie.py",
        "            dx = points_f[j, None, :, 0] - x[:, None, 0]  # y - x, shape (nodes, fine)\n",
        "            D[rows, cols], rhs[rows, modes] = 0.0, 0.0  # planted fault: links do not see each other\n"
        "            continue\n"),
    "too-loose integrator": (
        "motion/integrator.py", "self.rtol, ATOL_RATIO * self.rtol,", "1e-6, 1e-8,"),
    "flipped hinge torque": ("motion/kernel.c", "force[3 + m] += tau[m];", "force[3 + m] -= tau[m];"),
    "torque work not integrated": (
        "motion/kernel.c", "w += (driven ? tau[m] : 0.0)", "w += 0.0 * (driven ? tau[m] : 0.0)"),
    "crash at exit": (  # right physics, but the host process dies after its work (as pythonfmu's binary did);
        # armed by ARM_CRASH in the environment, so that the build's own reference run of the FMU passes
        "__init__.py", "import os\n",
        "import os\nimport atexit\n\nif os.environ.get('SWIMMER_PLANTED_CRASH'):\n    atexit.register(os.abort)\n"),
}

ARM_CRASH = {"SWIMMER_PLANTED_CRASH": "1"}  #: the environment in which "crash at exit" crashes

#: the check (name prefix) each fault must fail
CAUGHT_BY = {
    "flipped Kirchhoff moment": "conservation: energy",
    "missing dM/dTheta term": "conservation: energy",
    "isolated-ellipse added mass": "linearised reference",
    "too-loose integrator": "conservation: energy",
    "flipped hinge torque": "energy balance: constant torques",
    "torque work not integrated": "conservation: energy E - W",
    "crash at exit": "the host process exits cleanly",
}

#: what ``harness validate --scenarios`` runs for each fault (``base`` runs always): the scenarios of the
#: check in ``CAUGHT_BY``; the intact control runs them all
SCENARIOS = {
    "flipped Kirchhoff moment": ["large"],
    "missing dM/dTheta term": ["large"],
    "isolated-ellipse added mass": ["linear/*"],
    "too-loose integrator": ["large"],
    "flipped hinge torque": ["driven/constant"],
    "torque work not integrated": ["driven/constant"],
    "crash at exit": ["base"],
}


#: planted with each fault, and in the intact control, by ``bounded_core``: a run whose shape leaves
#: the added-mass surrogate's box ends at its first direct fluid solve (a ValueError in the right-hand
#: side: fmi2Error) instead of going on with them. Those solves are what makes a broken run slow: a
#: fault that pumps energy in ("missing dM/dTheta term", "flipped Kirchhoff moment") swings the hinge
#: past the box (|theta| <= 2.17 at b = 0.1), where every right-hand side is a boundary-integral solve
#: whose automatic resolution climbs to 512 nodes per link as the links near contact. ("missing
#: dM/dTheta term", its base run in the core alone: t = 28 in 0.7 s, out of the box near t = 30, then
#: 106 s more to t = 34, where the solve gives up; in the harness all its runs but one ran into the
#: default 60 s --timeout, two of them killed as hung.) A correct FMU stays inside the box in every
#: scenario of the harness: the control passes every check with this planted too. It is planted in
#: the motion layer, which no cache key names, so that the copies share the build's cached surrogates.
LEAVE_THE_BOX_AND_STOP = (
    "motion/kernel.py", "            value = self.model.evaluate(theta)\n",
    "            if isinstance(self.model, HybridInertia):\n"
    "                raise ValueError(\"planted stop: the shape left the added-mass surrogate's box (no direct \"\n"
    "                                 \"solves in this copy)\")\n"
    "            value = self.model.evaluate(theta)\n")


def core_copy(folder: Path) -> Path:
    """A copy of the core in ``folder/swimmer``; its path."""
    core = folder / "swimmer"
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copytree(Path(swimmer.__file__).parent, core, ignore=shutil.ignore_patterns("__pycache__"))
    return core


def _plant(core: Path, substitution: tuple[str, str, str], label: str) -> None:
    """Replace ``old`` by ``new`` in the file ``relative`` of ``core``; ``old`` must occur once."""
    relative, old, new = substitution
    path = core / relative
    text = path.read_text()
    if text.count(old) != 1:
        raise AssertionError(f"the text to change for {label} occurs {text.count(old)} times in {relative}")
    path.write_text(text.replace(old, new))


def broken_core(fault: str | tuple[str, str, str], folder: Path) -> Path:
    """A copy of the core in ``folder/swimmer`` with ``fault`` planted; its path. ``fault`` is a name
    of ``FAULTS`` or a substitution ``(file, old, new)`` of its own (``old`` must occur once)."""
    core = core_copy(folder)
    _plant(core, FAULTS[fault] if isinstance(fault, str) else fault, repr(fault))
    return core


def bounded_core(fault: str | None, folder: Path) -> Path:
    """The copy of the core in ``folder/swimmer`` that the harness's planted-fault tests build: the
    fault named ``fault`` (none for the intact control) and ``LEAVE_THE_BOX_AND_STOP`` planted."""
    core = core_copy(folder) if fault is None else broken_core(fault, folder)
    _plant(core, LEAVE_THE_BOX_AND_STOP, "the surrogate's box")
    return core
