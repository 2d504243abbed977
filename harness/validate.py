"""``validate``: inspect an FMU, run the scenarios, apply the checks, and collect a report."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from . import checks
from .fmu_interface import SwimmerFMU, inspect_fmu
from .reference import Linearisation, contact_angle, describe, linearise, paper_verdicts
from .scenarios import EPSILONS, Outcome, run_all, run_one, scenarios_for

#: default parameter points, stable for the linear check: ``{links: (b, k per hinge)}``
DEFAULT_POINTS = {1: (2.0, 0.0), 2: (0.1, 0.35), 3: (0.1, 0.6)}
FALLBACK_POINT = (0.1, 0.6)


class ValidationError(RuntimeError):
    """The FMU could not be validated at all (it does not start, hangs or crashes)."""


@dataclass
class Report:
    """Everything a validation found: the checks, the runs, the linearisation and the timings."""

    fmu: SwimmerFMU
    b: float
    k: list[float]
    checks: list[checks.Check]
    outcomes: dict[str, Outcome]
    linearisation: Linearisation
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    reference: str = ""

    @property
    def passed(self) -> bool:
        return all(c.passed is not False for c in self.checks)

    def as_dict(self) -> dict:
        return {"fmu": str(self.fmu.path), "model": self.fmu.model_name, "links": self.fmu.n_links,
                "b": self.b, "k": self.k, "l": self.fmu.l, "passed": self.passed, "reference": self.reference,
                "checks": [c.as_dict() for c in self.checks], "timings_s": self.timings, "notes": self.notes,
                "linear": {"stable": self.linearisation.stable, "frequencies": self.linearisation.frequencies}}


def parameter_point(fmu: SwimmerFMU, b: float | None, k: list[float] | None) -> tuple[float, list[float]]:
    """``(b, k)`` for the scenarios: the given ones (one ``k`` serves every hinge), else the default."""
    default_b, default_k = DEFAULT_POINTS.get(fmu.n_links, FALLBACK_POINT)
    b = default_b if b is None else b
    if k is None:
        k = [default_k] * fmu.n
    elif len(k) == 1:
        k = list(k) * fmu.n
    if len(k) != fmu.n:
        raise ValueError(f"{fmu.model_name} has {fmu.n} hinge(s): give one k or {fmu.n}, got {len(k)}")
    if not b > 0 or any(not v >= 0 for v in k):
        raise ValueError(f"b must be > 0 and every k >= 0, got b={b}, k={k}")
    return float(b), [float(v) for v in k]


def validate(path, b: float | None = None, k: list[float] | None = None, timeout: float = 60.0,
             workers: int = 2, progress: bool = True) -> Report:
    """Validate the FMU at ``path`` (see ``harness.scenarios`` and ``harness.checks``).

    Raises
    ------
    InterfaceError
        Not an FMU, or not the swimmer interface.
    ValidationError
        The FMU does not start (its log is in the message), hangs or crashes.
    """
    started = time.perf_counter()
    fmu = inspect_fmu(path)
    b, k = parameter_point(fmu, b, k)
    lin = linearise(b, fmu.l, fmu.n_links, k)
    directions = lin.directions if lin.stable else []
    verdicts = paper_verdicts(fmu.l) if fmu.n_links == 2 else {}
    timings = {"linearisation": time.perf_counter() - started}
    scenarios = scenarios_for(fmu, b, k, directions, contact_angle(b, fmu.l))
    base = run_one(fmu, scenarios[0], timeout)  # first and alone: an FMU that cannot run stops here
    if base.failure is not None or (base.result["error"] or {}).get("call", "").startswith(
            ("fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitialization")):
        log = "\n".join(f"  [{s}] {c}: {m}" for s, c, m in (base.result or {}).get("log", []))
        raise ValidationError(f"{fmu.path}: the FMU could not run: {base.problem()}"
                              + (f"\nits log:\n{log}" if log else "")
                              + (f"\nits stderr:\n{base.stderr.strip()}" if base.stderr.strip() else ""))
    outcomes = {"base": base, **run_all(fmu, scenarios[1:], timeout, workers, progress)}
    timings["scenarios (wall)"] = time.perf_counter() - started - timings["linearisation"]
    timings["stepping in the FMU (sum over runs)"] = sum(o.seconds for o in outcomes.values())
    found = checks.conservation(base, fmu, "paper perturbation")
    found += checks.conservation(outcomes["large"], fmu, "large perturbation")
    for mode in range(len(directions)):
        runs = {eps: outcomes[f"linear/mode{mode + 1}/{eps:g}"] for eps in EPSILONS}
        found.append(checks.linear(runs, fmu, lin, mode))
    if not lin.stable:
        found.append(checks.Check("linearised reference", "-", None, "-", None,
                                  f"skipped: the coast is linearly unstable at b={b:g}, k={k}"))
    found += checks.symmetry(base, outcomes["symmetry"], fmu)
    found.append(checks.steps(base, outcomes["steps"], fmu))
    found += checks.state(outcomes["state"])
    for (pb, pk), stable in verdicts.items():
        found.append(checks.paper(outcomes[f"paper/b={pb:g}/k={pk:g}"], fmu, stable))
    found.append(checks.clean_exits(list(outcomes.values())))
    timings["total"] = time.perf_counter() - started
    notes = []
    return Report(fmu, b, k, found, outcomes, lin, timings, notes, describe())
