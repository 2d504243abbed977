"""The checks: each turns scenario outcomes into a figure, a threshold and a verdict.

Thresholds (the README explains them):

- conservation, ``DRIFT = 1e-8`` for every quantity: relative drift of ``E`` against ``|E(0)|``;
  of ``(px, py)`` against ``|p(0)|``; of ``h`` against ``|p(0)|`` times the body length
  ``2 (N-1) l + 2``. These runs use rtol = 1e-12. The drift of a correct model is integration
  error, proportional to rtol: at rtol = 1e-10 it reached 2.9e-8 for thin links (b = 0.01) with a
  large perturbation, whose small ``|p(0)|`` magnifies the momenta's relative drift, and 5e-10 at
  1e-12. So 1e-8 at 1e-12 leaves a margin of 20 over the worst case seen, while a model that does
  not conserve drifts by O(1) and an integrator that ignores rtol (1e-6) by more than 1e-7.
- linearised reference, ``RATIO = (3.5, 4.5)``: the largest deviation from ``expm(A t)`` over
  T = 80 must fall by a factor near 4 when ``eps`` halves (error ``O(eps^2)``); a model whose
  linear dynamics differ has an ``O(eps)`` error, a ratio near 2.
- symmetry and communication steps, ``SAME = 1e-9`` relative to each variable's scale
  ``max(1, max |value|)``: the same trajectory, to about ten times the integration tolerance.
- state: a restored run must repeat every output exactly (bit for bit). Not applicable
  (status ``n/a``) to an FMU whose model description says it cannot get and set or serialise
  its state (``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` "false"): conforming, untested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swimmer.geometry import body_length
from swimmer.simulate import drift

from .fmu_interface import SwimmerFMU
from .reference import Linearisation
from .scenarios import EPSILONS, SHIFTED_POSE, Outcome

DRIFT = 1e-8
RATIO = (3.5, 4.5)
SAME = 1e-9
GROWTH = 2.0  #: "bounded": max |theta1| over the second half at most this times that over the first


@dataclass
class Check:
    """One check's result: ``passed`` is ``None`` for a check that was not run: skipped (the
    point does not allow it), or not applicable (``applicable`` false: the FMU declares it does
    not offer what the check tests); ``figure`` is ``None`` when its run did not complete."""

    name: str
    scenario: str
    figure: float | None
    threshold: str
    passed: bool | None
    note: str = ""
    applicable: bool = True

    @property
    def status(self) -> str:
        if self.passed is None:
            return "skip" if self.applicable else "n/a"
        return "pass" if self.passed else "FAIL"

    def as_dict(self) -> dict:
        return {"check": self.name, "scenario": self.scenario, "figure": self.figure, "threshold": self.threshold,
                "passed": self.passed, "status": self.status, "note": self.note}


def _incomplete(name: str, outcome: Outcome, threshold: str) -> Check:
    return Check(name, outcome.scenario.name, None, threshold, False, f"run did not complete: {outcome.problem()}")


def drifts(outcome: Outcome, fmu: SwimmerFMU) -> dict[str, float]:
    """Largest relative drifts of ``E``, ``p`` and ``h`` over the run (see the module docstring),
    by the core's definition (``swimmer.simulate.drift``)."""
    return drift(outcome["E"], outcome["px"], outcome["py"], outcome["h"], body_length(fmu.n_links, fmu.l))


def conservation(outcome: Outcome, fmu: SwimmerFMU, label: str) -> list[Check]:
    """Energy, linear and angular momentum drift of one run."""
    names = {"E": "energy E", "p": "linear momentum (px, py)", "h": "angular momentum h"}
    threshold = f"<= {DRIFT:g}"
    if not outcome.ok:
        if outcome.result is None or len(outcome.result["time"]) < 2:
            return [_incomplete(f"conservation: {names[q]} ({label})", outcome, threshold) for q in names]
        d = drifts(outcome, fmu)  # what it conserved while it ran
        note = f"run incomplete ({outcome.problem()}); drift up to t={outcome['time'][-1]:g}"
        return [Check(f"conservation: {names[q]} ({label})", outcome.scenario.name, d[q], threshold, False, note)
                for q in names]
    d = drifts(outcome, fmu)
    return [Check(f"conservation: {names[q]} ({label})", outcome.scenario.name, d[q], threshold, d[q] <= DRIFT,
                  "relative drift over the run") for q in names]


def linear_error(outcome: Outcome, fmu: SwimmerFMU, lin: Linearisation, direction: np.ndarray,
                 eps: float) -> np.ndarray:
    """Largest deviation (over the state's components) of the run from ``expm(A t) eps d``, per time."""
    t = outcome["time"]
    n = 2 * fmu.n + 3
    measured = np.column_stack([outcome[name] for name in fmu.state_names])
    measured[:, 0] -= 1.0  # u about the coast speed
    measured[:, n] -= t  # x about the coast's x = t
    reference = lin.deviations(eps * direction, t)
    return np.max(np.abs(measured - reference), axis=1)


def linear(runs: dict[float, Outcome], fmu: SwimmerFMU, lin: Linearisation, mode: int, at: str = "") -> Check:
    """``O(eps^2)`` agreement with the linearised model along mode ``mode`` (0-based); ``at``
    names the point in the check's name when it is not the requested one (``b=.., k=..``)."""
    lo, hi = RATIO
    name = (f"linearised reference{f' at {at}' if at else ''}: mode {mode + 1} "
            f"(frequency {lin.frequencies[mode]:.5g}), error ratio as eps halves")
    big, small = (runs[eps] for eps in EPSILONS)
    for outcome in (big, small):
        if not outcome.ok:
            return _incomplete(name, outcome, f"in [{lo:g}, {hi:g}]")
    errors = [float(np.max(linear_error(run, fmu, lin, lin.directions[mode], eps)))
              for eps, run in zip(EPSILONS, (big, small), strict=True)]
    ratio = errors[0] / errors[1] if errors[1] > 0 else math.inf
    note = (f"max error {errors[0]:.3e} at eps={EPSILONS[0]:g}, {errors[1]:.3e} at eps={EPSILONS[1]:g}; "
            f"error/eps^2 = {errors[0] / EPSILONS[0] ** 2:.3g}, {errors[1] / EPSILONS[1] ** 2:.3g}")
    return Check(name, small.scenario.name.rsplit("/", 1)[0], ratio, f"in [{lo:g}, {hi:g}]", lo <= ratio <= hi, note)


def _scaled_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(a)))))


def symmetry(base: Outcome, shifted: Outcome, fmu: SwimmerFMU) -> list[Check]:
    """A translated and rotated start: the same shape and velocity history, the pose moved rigidly."""
    threshold = f"<= {SAME:g}"
    names = ("symmetry: same shape and body-frame velocities", "symmetry: pose moved by the rigid motion")
    for outcome in (base, shifted):
        if not outcome.ok:
            return [_incomplete(n, outcome, threshold) for n in names]
    shape = max(_scaled_difference(base[n], shifted[n]) for n in fmu.state_names[: 2 * fmu.n + 3])
    x0, y0, beta0 = SHIFTED_POSE
    c, s = math.cos(beta0), math.sin(beta0)
    expected = {"x": x0 + c * base["x"] - s * base["y"], "y": y0 + s * base["x"] + c * base["y"],
                "beta": beta0 + base["beta"]}
    pose = max(_scaled_difference(expected[n], shifted[n]) for n in expected)
    note = f"start pose {SHIFTED_POSE}; difference relative to each variable's scale"
    return [Check(names[0], shifted.scenario.name, shape, threshold, shape <= SAME, note),
            Check(names[1], shifted.scenario.name, pose, threshold, pose <= SAME, note)]


def steps(base: Outcome, other: Outcome, fmu: SwimmerFMU) -> Check:
    """Communication steps 0.01 and 0.037: the same values where their times coincide."""
    name, threshold = "consistency: communication steps 0.01 and 0.037 give one trajectory", f"<= {SAME:g}"
    for outcome in (base, other):
        if not outcome.ok:
            return _incomplete(name, outcome, threshold)
    tb, to = base["time"], other["time"]
    index = np.clip(np.searchsorted(tb, to), 0, len(tb) - 1)
    common = np.abs(tb[index] - to) <= 1e-9
    names = fmu.state_names + ["E", "px", "py", "h"]
    figure = max(_scaled_difference(base[n][index[common]], other[n][common]) for n in names)
    return Check(name, other.scenario.name, figure, threshold, figure <= SAME,
                 f"compared at the {int(common.sum())} common times")


def state(outcome: Outcome) -> list[Check]:
    """The state saved at t = 30 and restored repeats the rest of the run exactly."""
    out = []
    for key, label in (("restored_same", "same instance"), ("restored_new", "new instance")):
        name = f"consistency: state saved and restored ({label}) repeats the run bit for bit"
        if not outcome.ok:
            out.append(_incomplete(name, outcome, "== 0"))
            continue
        repeat = outcome.result[key]
        if repeat["error"] is not None:
            out.append(Check(name, outcome.scenario.name, None, "== 0", False,
                             f"{repeat['error']['call']} failed: {repeat['error']['message']}"))
            continue
        start = len(outcome["time"]) - len(repeat["time"])
        figure = max(float(np.max(np.abs(np.array(v) - outcome[n][start:]))) for n, v in repeat["values"].items())
        exact = all(v == outcome.result["values"][n][start:] for n, v in repeat["values"].items())
        out.append(Check(name, outcome.scenario.name, figure, "== 0", exact,
                         f"{len(repeat['time'])} communication points after t={repeat['time'][0]:g}"))
    return out


def state_not_applicable(fmu: SwimmerFMU) -> list[Check]:
    """The two state checks, not applicable: the model description says the state cannot be
    saved or serialised (``fmu.missing_state_support`` names the flag); the scenario is not run."""
    return [Check(f"consistency: state saved and restored ({label}) repeats the run bit for bit", "state", None,
                  "== 0", None, f"not applicable: the model description says {fmu.missing_state_support}",
                  applicable=False)
            for label in ("same instance", "new instance")]


def clean_exits(outcomes: list[Outcome]) -> Check:
    """Every scenario's host process (an fmpy host in a fresh process) exited with status 0. A
    process that crashes after its work is done fails a host that checks exit codes (CI jobs,
    batch tools, the FMI Compliance Checker), so this check does not forgive it."""
    finished = [o for o in outcomes if o.result is not None]
    clean = sum(o.exit_code == 0 for o in finished)
    codes = sorted({o.exit_code for o in finished if o.exit_code != 0})
    return Check("the host process exits cleanly", "all", float(clean), f"== {len(finished)} (all runs)",
                 clean == len(finished), f"{clean} of {len(finished)} processes exited with status 0"
                 + (f"; exit codes {codes}" if codes else ""))


def bounded(outcome: Outcome) -> tuple[bool, float]:
    """Nonlinear verdict of a two-link run: did ``|theta1|`` stay bounded (growth ratio, see ``GROWTH``)?"""
    t, theta = outcome["time"], np.abs(outcome["theta1"])
    half = t <= t[-1] / 2
    growth = float(np.max(theta[~half]) / max(np.max(theta[half]), 1e-300))
    return growth <= GROWTH, growth


def paper(outcome: Outcome, fmu: SwimmerFMU, linear_stable: bool) -> Check:
    """One of the paper's runs: it completes and conserves energy; the two verdicts side by side."""
    name = f"paper run {outcome.scenario.name[6:]}: completes, energy conserved"
    threshold = f"<= {DRIFT:g}"
    if not outcome.ok:
        return _incomplete(name, outcome, threshold)
    energy = drifts(outcome, fmu)["E"]
    is_bounded, growth = bounded(outcome)
    peak = float(np.max(np.abs(outcome["theta1"])))
    note = (f"nonlinear: {'bounded' if is_bounded else 'growing'} (max |theta1| {peak:.3g} rad; second half / "
            f"first half {growth:.3g}); linear: {'stable' if linear_stable else 'unstable'}; "
            f"{'agree' if is_bounded == linear_stable else 'DISAGREE'}")
    return Check(name, outcome.scenario.name, energy, threshold, energy <= DRIFT, note)
