"""Finite perturbations of the coast: does a body started off its course by ``theta1(0) = eps`` keep it?

One run (``finite_run``) starts the chain straight but for hinge 1 at ``eps``, coasting at
``u = 1`` (the paper's experiment, with any amplitude), and integrates to ``t_end`` (default 80,
the paper's). It records, sampled every ``SAMPLE_DT``:

- ``max_beta``: max ``|beta(t) - beta(0)|``, the largest turn of link 0 (rad);
- ``max_theta``: max ``|theta_i(t)|`` over the hinges (rad);
- ``heading_change``: the direction of link 0's velocity at the end (``beta + atan2(v, u)``) minus
  at the start (rad; the end is where the run stopped);
- ``energy_drift``: ``|E(end) - E(0)| / E(0)``, the integration's error;
- ``t_reached`` and ``status`` (``STATUS``).

The hinges carry a zero torque, as the FMU's inputs do: the work ``W`` is then part of the state
and of DOP853's error control, so the steps, and every bit, are the FMU's (the same runs through an
FMU, for ``swimmer sweep nonlinear --fmu``, are ``harness.fmu_runs.FiniteRun``: they keep their
records with ``new_record`` and ``record_sample``, as ``finite_run`` does).

**Departure.** The run *departs* when ``max_beta`` exceeds ``departure`` (default ``DEPARTURE``,
pi/2: link 0 has turned broadside to its course) and stops there, since nothing after it changes
the verdict. A body that leaves its course tumbles, its turn growing past 2 rad within ``t = 80``;
one that keeps it turns much less: on the 64 x 64 two-link map at ``eps = 0.01``
(docs/findings.md#finite-perturbations) the runs that kept their course turned by 0.13 rad in
the median (at most 0.90 rad where the coast is linearly stable, 1.55 on the soft-spring side,
where the instability saturates), and moving the threshold anywhere from pi/4 to pi/2 changes 9
verdicts of 4096. Two more ways to leave the coast end a run: contact between links
(``contact``), and a hinge bent beyond ``BEND_FRACTION`` (0.7) of the contact-free bend
(``bend_limit``, from ``fluid.surrogate.contact_free_half_width``; ``bent``): a body bent that
far is far from the straight coast whatever its heading (on that map a linearly stable run bent by
0.5 rad at most), and near it every right-hand side would need direct fluid solves (the
surrogate's box ends at 0.8), which made such runs 100 times slower and ended some at the watchdog.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..fluid.surrogate import CONTACT_MARGIN, contact_free_half_width
from ..model.defaults import RTOL, L
from ..motion.equations import Swimmer
from ..motion.integrator import SimulationError, Stepper, Watchdog, output_times

DEPARTURE = math.pi / 2  #: the turn of link 0 (rad) beyond which a run has departed from its course
SAMPLE_DT = 0.05  #: sampling interval of the maxima (units a/U)
MAX_SECONDS = 300.0  #: wall-clock limit of one run (a run that would take longer is "failed")
#: a hinge bent beyond this fraction of the contact-free bend has left the coast: inside the surrogate's box
#: (``CONTACT_MARGIN``, 0.8) by the integrator's step past the last sample, which the run does not see
BEND_FRACTION = CONTACT_MARGIN - 0.1
STATUS = ("stayed", "departed", "contact", "failed", "bent")  #: the ``status`` codes 0..4
METRICS = ("max_beta", "max_theta", "heading_change", "energy_drift", "t_reached", "status")


def finite_run(b: float, k, eps: float, l: float = L, t_end: float = 80.0, rtol: float = RTOL,
               departure: float = DEPARTURE, dt: float = SAMPLE_DT, max_seconds: float = MAX_SECONDS) -> dict:
    """One run from ``theta1(0) = eps`` (other hinges straight, ``u = 1``): the ``METRICS`` as a dict."""
    swimmer = Swimmer(b, list(k), l, torque=[0.0] * len(k))  # as the FMU, its torque inputs at 0: the same steps
    n, layout = swimmer.n, swimmer.layout
    y0 = swimmer.state(theta=[eps] + [0.0] * (n - 1))
    ibeta = layout.pose.start + 2
    bend = bend_limit(b, l, n)
    heading0 = y0[ibeta] + math.atan2(y0[1], y0[0])
    out = new_record(eps)
    y = y0
    try:
        stepper = Stepper(swimmer, y0, rtol)
    except ValueError:  # links already touching at t = 0
        stepper, out["status"] = None, 2
    if stepper is not None:
        stepper.watchdog = Watchdog(max_seconds, 0.0, t_end)
        for t in output_times(t_end, dt)[1:]:
            try:
                y = stepper.advance(t)
            except SimulationError as err:
                y, out["t_reached"] = stepper.y, float(err.time)
                out["status"] = 2 if err.kind == "contact" else 3
                break
            if record_sample(out, float(t), abs(y[ibeta] - y0[ibeta]), float(np.abs(y[layout.theta]).max()),
                             departure, bend):
                break
    first, last = (float(swimmer.conserved(state[None, :]).E[0]) for state in (y0, y))  # one at a time, as the FMU
    out["energy_drift"] = abs(last - first) / first
    out["heading_change"] = float(y[ibeta] + math.atan2(y[1], y[0]) - heading0)
    return out


@lru_cache(maxsize=256)
def bend_limit(b: float, l: float, n: int) -> float:
    """The hinge angle (rad) beyond which a run of a chain with ``n`` hinges is ``bent``:
    ``BEND_FRACTION`` of the contact-free bend."""
    return BEND_FRACTION * contact_free_half_width(b, l, n)


def new_record(eps: float) -> dict:
    """The record of a run from ``theta1(0) = eps`` before its first sample: ``max_beta``, ``max_theta``
    (rad), ``status`` and ``t_reached`` (``record_sample`` keeps them)."""
    return {"max_beta": 0.0, "max_theta": abs(eps), "status": 0, "t_reached": 0.0}


def record_sample(out: dict, t: float, turn: float, bent: float, departure: float, bend: float) -> bool:
    """Record one sample at ``t`` (link 0's turn and the largest hinge angle, rad) in ``out``; true
    when the run has left the coast there (``status`` set: 1 departed, 4 bent, beyond ``departure``
    and ``bend`` rad) and stops."""
    out["t_reached"] = t
    out["max_beta"] = max(out["max_beta"], turn)
    out["max_theta"] = max(out["max_theta"], bent)
    if out["max_beta"] > departure:
        out["status"] = 1
    elif out["max_theta"] > bend:
        out["status"] = 4
    return out["status"] != 0


def departed(status) -> np.ndarray:
    """Whether runs with these ``status`` codes left the coast (departed, contact or bent)."""
    status = np.asarray(status)
    return (status == 1) | (status == 2) | (status == 4)
