"""The documented scenarios, and running them: each in a fresh process (``harness.runner``), with
a timeout, two at a time.

Scenarios (``scenarios_for``; T = 80 and communication step 0.01 unless said). The runs whose
conservation is checked (``base``, ``large``, ``paper``) use rtol = 1e-12, so that what they
measure is the model's conservation, not the integrator's error; the others use rtol = 1e-10.

- ``base``: the paper's perturbation ``theta1 = 0.1`` (one link: ``v = 0.1``) at the chosen
  ``b, k``; the reference for ``symmetry``, ``steps`` and ``state``.
- ``large``: a large perturbation: ``theta1 = dtheta1 = bend`` and for three links
  ``theta2 = -0.6 bend``, with ``bend = min(0.5, 0.4 x`` the hinge's contact angle), so that
  bluff links neither start nor swing into contact (one link: ``v = Omega = 0.5``).
- ``symmetry``: ``base`` started from the pose ``(3, -2, 0.7)``.
- ``steps``: ``base`` with communication step 0.037.
- ``state``: ``base`` to T = 50, its state saved at t = 30 and restored (same and new instance).
- ``linear/<mode>/<eps>``: the coast plus ``eps`` along the real part of each oscillatory
  eigenvector of the linearisation, ``eps`` = 2e-3 and 1e-3.
- ``paper/b=../k=..`` (two links): ``b`` in {0.1, 0.2}, ``k`` in {0.2, 0.35, 0.5}, ``theta1 = 0.1``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmu_interface import SwimmerFMU

RTOL = 1e-10  #: integrator tolerance of the runs that compare trajectories
RTOL_CONSERVATION = 1e-12  #: of the runs whose conservation is checked
T_END, STEP, ODD_STEP = 80.0, 0.01, 0.037
EPSILONS = (2e-3, 1e-3)
PAPER_B, PAPER_K = (0.1, 0.2), (0.2, 0.35, 0.5)
SHIFTED_POSE = (3.0, -2.0, 0.7)
STATE_RUN, SAVE_AT = 50.0, 30.0


@dataclass(frozen=True)
class Scenario:
    """One run: a name, start values, and how to step it (see ``harness.runner``)."""

    name: str
    start_values: dict
    stop_time: float = T_END
    steps: tuple = (STEP,)
    save_at: float | None = None
    outputs: tuple | None = None

    def spec(self, fmu: SwimmerFMU) -> dict:
        spec = {"fmu": str(fmu.path), "start_values": self.start_values, "stop_time": self.stop_time,
                "steps": list(self.steps), "debug_logging": True}
        if self.save_at is not None:
            spec["save_at"] = self.save_at
        if self.outputs is not None:
            spec["outputs"] = list(self.outputs)
        return spec


@dataclass
class Outcome:
    """What a scenario produced: the runner's result, or why there is none (``failure``)."""

    scenario: Scenario
    result: dict | None = None
    failure: str | None = None
    stderr: str = ""
    seconds: float = 0.0
    exit_code: int = 0  #: non-zero with a complete result: the process crashed at exit, after its work
    arrays: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """It ran to the end without a failed FMI call."""
        return self.failure is None and self.result.get("error") is None

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.arrays:
            self.arrays[name] = np.array(self.result["time"] if name == "time" else self.result["values"][name])
        return self.arrays[name]

    def problem(self) -> str:
        """One line on why the run did not complete ('' if it did)."""
        if self.failure is not None:
            return self.failure
        error = self.result.get("error")
        if error is None:
            return ""
        if error["call"] == "deadline":
            return error["message"]
        logged = [m for status, _, m in self.result.get("log", []) if status in ("error", "fatal")]
        stderr = self.stderr.strip().splitlines()
        why = f": {logged[0]}" if logged else (f": {stderr[-1]}" if stderr else "")
        return f"{error['call']} failed at t={error['time']:.6g} ({error['message']}){why}"


def start_values(fmu: SwimmerFMU, b: float, k: list[float], rtol: float = RTOL, **extra) -> dict:
    """Start values for ``fmu``: ``b``, ``k1..``, ``rtol``, and ``extra``."""
    values = {"b": b, "rtol": rtol, **{f"k{i + 1}": float(v) for i, v in enumerate(k)}}
    values.update(extra)
    return values


def perturbations(fmu: SwimmerFMU, contact_angle: float) -> tuple[dict, dict]:
    """The paper's perturbation and a large one (module docstring), as start values;
    ``contact_angle`` (rad) is where neighbouring links touch."""
    if fmu.n == 0:
        return {"v_start": 0.1}, {"v_start": 0.5, "Omega_start": 0.5}
    bend = min(0.5, 0.4 * contact_angle)
    large = {"theta1_start": bend, "dtheta1_start": bend}
    if fmu.n >= 2:
        large["theta2_start"] = -0.6 * bend
    return {"theta1_start": min(0.1, bend)}, large


def linear_start(fmu: SwimmerFMU, direction: np.ndarray, eps: float) -> dict:
    """Start values for the coast ``eta_e = (1, 0, ..)`` plus ``eps * direction`` (order of ``state_names``)."""
    names = fmu.state_names[: 2 * fmu.n + 3]
    values = {f"{name}_start": eps * float(d) for name, d in zip(names, direction, strict=True)}
    values["u_start"] += 1.0
    return values


def scenarios_for(fmu: SwimmerFMU, b: float, k: list[float], directions: list[np.ndarray],
                  contact_angle: float) -> list[Scenario]:
    """The scenario list (module docstring); ``directions`` are the linear check's mode directions."""
    paper, large = perturbations(fmu, contact_angle)
    base = start_values(fmu, b, k, RTOL_CONSERVATION, **paper)
    x0, y0, beta0 = SHIFTED_POSE
    out = [
        Scenario("base", base),
        Scenario("large", start_values(fmu, b, k, RTOL_CONSERVATION, **large)),
        Scenario("symmetry", {**base, "x_start": x0, "y_start": y0, "beta_start": beta0}),
        Scenario("steps", base, steps=(ODD_STEP,)),
        Scenario("state", base, stop_time=STATE_RUN, save_at=SAVE_AT),
    ]
    state = tuple(fmu.state_names)
    for j, direction in enumerate(directions):
        for eps in EPSILONS:
            out.append(Scenario(f"linear/mode{j + 1}/{eps:g}",
                                start_values(fmu, b, k, **linear_start(fmu, direction, eps)), outputs=state))
    if fmu.n_links == 2:
        for pb in PAPER_B:
            for pk in PAPER_K:
                out.append(Scenario(f"paper/b={pb:g}/k={pk:g}",
                                    start_values(fmu, pb, [pk], RTOL_CONSERVATION, theta1_start=0.1),
                                    outputs=("theta1", "E", "px", "py", "h")))
    return out


HARD_MARGIN = 10.0  #: seconds past the deadline before a process that does not return is killed


def run_one(fmu: SwimmerFMU, scenario: Scenario, timeout: float) -> Outcome:
    """Run ``scenario`` in a fresh interpreter: its stepping stops after ``timeout`` seconds,
    keeping what it recorded; a process stuck inside one FMI call is killed ``HARD_MARGIN`` later."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    root = str(Path(__file__).resolve().parent.parent)  # harness importable however it was installed
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    with tempfile.TemporaryDirectory(prefix="harness_") as tmp:
        spec_file, result_file = Path(tmp, "spec.json"), Path(tmp, "result.json")
        spec_file.write_text(json.dumps({**scenario.spec(fmu), "deadline": timeout}))
        try:
            run = subprocess.run([sys.executable, "-m", "harness.runner", str(spec_file), str(result_file)],
                                 cwd=tmp, env=env, capture_output=True, text=True, timeout=timeout + HARD_MARGIN)
        except subprocess.TimeoutExpired as err:
            stderr = err.stderr.decode(errors="replace") if isinstance(err.stderr, bytes) else (err.stderr or "")
            return Outcome(scenario, failure=f"scenario {scenario.name!r}: an FMI call did not return within "
                           f"{timeout + HARD_MARGIN:g} s (the FMU hangs); the process was killed", stderr=stderr)
        try:  # written once the scenario is over; a crash after that (at exit) leaves it whole
            result = json.loads(result_file.read_text())
        except (OSError, ValueError):
            tail = " | ".join(run.stderr.strip().splitlines()[-3:])
            return Outcome(scenario, failure=f"the process running scenario {scenario.name!r} died "
                           f"(exit code {run.returncode}): {tail}", stderr=run.stderr)
    if "setup_error" in result:
        return Outcome(scenario, failure=result["setup_error"], stderr=run.stderr)
    return Outcome(scenario, result, stderr=run.stderr, seconds=result["seconds"], exit_code=run.returncode)


def run_all(fmu: SwimmerFMU, scenarios: list[Scenario], timeout: float, workers: int = 2,
            progress: bool = True) -> dict[str, Outcome]:
    """Run every scenario (``workers`` at a time); outcomes by name, in the scenarios' order."""
    from tqdm import tqdm

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {pool.submit(run_one, fmu, s, timeout): s.name for s in scenarios}
        with tqdm(total=len(scenarios), desc=fmu.model_name, unit="run", disable=not progress,
                  file=sys.stderr) as bar:
            done = {}
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update(1)
    return {s.name: done[s.name] for s in scenarios}
