"""The hinge feedback law: one definition for the controller FMU, the core's closed-loop runs and
the linear prediction (``docs/model.md``, section 15).

    tau_i = -Kp (theta_i - theta_ref_i) - Kd thetadot_i - Kbeta (beta - beta_ref) - KOmega Omega

Torques in ``rho pi a^2 U^2``; ``Kp`` and ``Kbeta`` in ``rho pi a^2 U^2`` per rad, ``Kd`` and
``KOmega`` in ``rho pi a^2 U^2`` per (rad U/a); angles in rad. The same gains act at every hinge;
the heading term (``Kbeta``, ``KOmega``: the same torque at every hinge, from link 0's angle
``beta`` and its rate ``Omega``) is off by default. With ``theta_ref = 0`` and the heading term
off, the coast stays an equilibrium and the law is ``k -> k + Kp`` plus a damping ``Kd``
(``linear.jacobian(data, k + Kp, damping=Kd)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import check_finite, check_vector
from .state import StateLayout


@dataclass(frozen=True)
class HingeFeedback:
    """The gains of the law (module docstring); ``theta_ref``: shape ``(n,)``, or empty for all 0."""

    Kp: float = 0.0
    Kd: float = 0.0
    Kbeta: float = 0.0
    KOmega: float = 0.0
    beta_ref: float = 0.0
    theta_ref: tuple = field(default=())

    def __post_init__(self):
        for name in ("Kp", "Kd", "Kbeta", "KOmega", "beta_ref"):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        object.__setattr__(self, "theta_ref", tuple(check_vector("theta_ref", self.theta_ref).tolist()))

    def torques(self, theta, dtheta, beta: float = 0.0, omega: float = 0.0) -> list[float]:
        """The torques, one per hinge, from the hinge angles and rates (``n`` each) and link 0's
        angle ``beta`` and angular velocity ``omega``. Plain Python: a controller evaluates it at
        every communication step."""
        heading = self.Kbeta * (beta - self.beta_ref) + self.KOmega * omega
        reference = self.theta_ref or (0.0,) * len(theta)
        return [-self.Kp * (th - ref) - self.Kd * dth - heading
                for th, dth, ref in zip(theta, dtheta, reference, strict=True)]

    def law(self, n: int) -> "FeedbackLaw":
        """The law as a ``Swimmer`` torque function ``f(t, y) -> (n,)`` of the full state ``y`` of a
        chain with ``n`` hinges (continuous feedback, no sampling); the compiled kernel evaluates it
        itself (``FeedbackLaw``)."""
        if self.theta_ref and len(self.theta_ref) != n:
            raise ValueError(f"theta_ref must have {n} entries (one per hinge), got {len(self.theta_ref)}")
        return FeedbackLaw(self, n)


@dataclass(frozen=True)
class FeedbackLaw:
    """``HingeFeedback`` ``feedback`` acting on a chain of ``n`` hinges: called as ``f(t, y)`` with the
    full state ``y`` (its pose in the inertial frame), it gives the ``n`` torques."""

    feedback: HingeFeedback
    n: int

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        layout = StateLayout(self.n)
        return np.array(self.feedback.torques(y[layout.theta].tolist(), y[layout.dtheta].tolist(),
                                              y[layout.pose.start + 2], y[layout.velocity.start + 2]))

    @property
    def theta_ref(self) -> tuple:
        """The reference shape, ``n`` entries (zeros when the law has none)."""
        return self.feedback.theta_ref or (0.0,) * self.n
