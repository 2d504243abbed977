"""The swimmer's reduced equations of motion, its pose and its conserved quantities (``docs/model.md`` 6, 7).

The integrated state is ``y = (u0, v0, Omega0, theta_1..n, thetadot_1..n, x0, y0, beta0)``, of
length ``2n + 6``: the reduced state ``eta`` (``2n + 3``) followed by the pose of link 0, laid out
as ``swimmer.model.state.StateLayout`` says.
Nondimensional: lengths in ``a``, times in ``a / U``, masses in ``rho pi a^2``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..fluid.mass_matrix import GeneralisedMass
from ..fluid.surrogate import InertiaModel, inertia_model
from ..model.chain import Chain
from ..model.checks import (
    check_stiffness,
    check_vector,
    warn_unvalidated_b,
)
from ..model.defaults import ADDED_MASS_TOL, L
from ..model.geometry import ContactMonitor
from ..model.state import Conserved, StateLayout
from .kernel import KernelModel


@dataclass
class Swimmer:
    """A chain of ``n_links`` ellipses with torsional springs, and its equations of motion.

    Parameters
    ----------
    b : float
        Aspect ratio of every link, ``>= B_MIN`` (1e-6, see ``swimmer.model.chain.Chain``).
    k : array_like, shape (n,)
        Spring stiffness of each hinge, ``>= 0`` (nondimensional, ``k_dim / (rho pi a^2 U^2)``).
    l : float
        Centre-to-hinge distance, ``> 1``.
    method : str
        Added-mass method (``"bie"``, ``"bie:Q"``, ``"panels:P"``), see ``swimmer.fluid.added_mass``.
    tol : float
        Accuracy of the added mass (scaled, see ``swimmer.fluid.added_mass``).
    half_width : float or None
        Half-width (rad) of the surrogate's box of shapes; ``None`` for the default.
    surrogate : bool or None
        Force the Chebyshev surrogate on or off; ``None`` chooses (see ``swimmer.fluid.surrogate.inertia_model``).
    model : InertiaModel or None
        The model of ``M(Theta)`` to use, any object that follows the ``InertiaModel`` contract
        (``swimmer.fluid.surrogate``) for this chain; ``None`` (the default) builds the one
        ``inertia_model`` picks from ``method``, ``tol``, ``half_width`` and ``surrogate``.
    torque : None, array_like of shape (n,), or callable
        Hinge torques ``tau_i`` (units ``rho pi a^2 U^2``): the torque at hinge ``i`` on link ``i``,
        and its reaction on link ``i - 1``; positive ``tau_i`` drives ``theta_i`` up. They add to the
        generalised force of ``theta_i`` (``docs/model.md`` section 6). Constant values, or a function
        ``torque(t, y) -> (n,)`` of the time and the full state (a feedback law). With torques, the
        state carries their work ``W`` as one more entry (``StateLayout(n, work=True)``), so that
        ``E - W`` is conserved; ``None`` (no torques) leaves the state as it is.
    """

    b: float
    k: np.ndarray
    l: float = L
    method: str = "bie"
    tol: float = ADDED_MASS_TOL
    half_width: float | None = None
    surrogate: bool | None = None
    torque: "np.ndarray | Callable[[float, np.ndarray], np.ndarray] | None" = None
    model: InertiaModel | None = field(default=None, repr=False)
    chain: Chain = field(init=False, repr=False)
    contact: ContactMonitor = field(init=False, repr=False)
    layout: StateLayout = field(init=False, repr=False)

    def __post_init__(self):
        k = check_vector("k", self.k)
        self.chain = Chain(self.b, self.l, k.size + 1)
        self.b, self.l = self.chain.b, self.chain.l
        self.k = check_stiffness(k, k.size)
        warn_unvalidated_b(self.b)
        if self.model is None:
            self.model = inertia_model(self.chain, str(self.method), self.tol, self.half_width, self.surrogate)
        elif getattr(self.model, "chain", None) != self.chain:
            raise ValueError(f"model: it models the chain {getattr(self.model, 'chain', None)}, not this swimmer's "
                             f"{self.chain}")
        elif self.model.n != self.n:
            raise ValueError(f"model: its n = {self.model.n} hinges, but its chain {self.chain} has {self.n}")
        self.contact = ContactMonitor(self.chain)
        if self.torque is not None and not callable(self.torque):
            self.torque = check_vector("torque", self.torque, self.n)
        self.layout = StateLayout(self.n, work=self.torque is not None)

    @property
    def n(self) -> int:
        """Number of hinges (links minus one)."""
        return self.k.size

    def inertia(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` with its body/fluid split and ``dM/dTheta`` (see ``mass_matrix``)."""
        return self.model.evaluate(theta)

    def split(self, y: np.ndarray):
        """``(zeta, theta, pose)`` of a full state ``y`` of length ``2n + 6`` (``zeta`` a copy, the others views)."""
        layout = self.layout
        return y[layout.zeta], y[layout.theta], y[layout.pose]

    @cached_property
    def kernel(self) -> KernelModel:
        """This swimmer's equations in the compiled kernel (``swimmer.motion.kernel``), made once."""
        return KernelModel(self)

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """``dy/dt`` of the full state (reduced equations plus pose), shape ``(2n + 6,)`` (the kernel's)."""
        self.kernel.set_torque(self.torque)
        return self.kernel.rhs(t, y)

    def torques(self, t: float, y: np.ndarray) -> np.ndarray | None:
        """The hinge torques at ``(t, y)``, shape ``(n,)``, or ``None`` without torques.

        Raises ``ValueError`` if a torque function returns the wrong number of values or one that
        is not finite.
        """
        if self.torque is None or not callable(self.torque):
            return self.torque
        tau = np.asarray(self.torque(t, y), dtype=float)
        if tau.shape != (self.n,) or not np.isfinite(tau).all():
            raise ValueError(f"the torque function gave {tau.tolist()} at t={t:.10g}: it must give {self.n} "
                             "finite values, one per hinge")
        return tau

    def conserved(self, y: np.ndarray) -> Conserved:
        """Energy and momenta of a state ``y`` (2n+6,) or of each row of ``y`` (samples, 2n+6): floats
        for one state, arrays for rows.

        This is the one place they are computed (in the kernel); every caller (CSV, checks, FMU) uses it.
        """
        y = np.asarray(y, dtype=float)
        values = self.kernel.conserved(y.reshape(-1, self.layout.size))
        if y.ndim == 1:
            return Conserved(*values[0].tolist())
        return Conserved(*(values[:, i].copy() for i in range(values.shape[1])))

    def clearance(self, y: np.ndarray) -> tuple[float, tuple[int, int]]:
        """Signed contact margin of state ``y`` and the pair that sets it (see ``geometry.ContactMonitor``)."""
        return self.contact.margin(self.split(y)[1])

    def state(self, theta=None, dtheta=None, u: float = 1.0, v: float = 0.0, omega: float = 0.0,
              pose=(0.0, 0.0, 0.0)) -> np.ndarray:
        """A full state vector from its parts (defaults: straight, coasting at ``u = 1`` from the
        origin; with torques, ``W = 0``)."""
        n = self.n
        theta = np.zeros(n) if theta is None else check_vector("theta", theta, n)
        dtheta = np.zeros(n) if dtheta is None else check_vector("dtheta", dtheta, n)
        rest = check_vector("initial velocity (u, v, omega)", [u, v, omega], 3)
        pose = check_vector("initial pose (x, y, beta)", pose, 3)
        return np.concatenate((rest, theta, dtheta, pose, np.zeros(int(self.layout.work))))
