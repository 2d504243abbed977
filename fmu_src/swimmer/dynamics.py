"""The swimmer's reduced equations of motion, its pose and its conserved quantities (``MODEL.md`` section 4).

The integrated state is ``y = (u0, v0, Omega0, theta_1..n, thetadot_1..n, x0, y0, beta0)``, of
length ``2n + 6``: the reduced state ``eta`` (``2n + 3``) followed by the pose of link 0.
Nondimensional: lengths in ``a``, times in ``a / U``, masses in ``rho pi a^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dposv as _solve_spd

from .added_mass import DEFAULT_TOL
from .geometry import ContactMonitor
from .inertia_model import InertiaModel, inertia_model
from .mass_matrix import GeneralisedMass
from .params import check_chain, check_stiffness, check_vector, warn_unvalidated_b


@dataclass(frozen=True)
class Conserved:
    """Energy and momenta of one state (or arrays of them, one entry per sample).

    ``E = T_body + T_fluid + V``; ``(px, py)`` the inertial linear momentum;
    ``h = Pi + x0 py - y0 px`` the angular momentum about the origin.
    """

    E: np.ndarray
    T_body: np.ndarray
    T_fluid: np.ndarray
    V: np.ndarray
    px: np.ndarray
    py: np.ndarray
    h: np.ndarray


@dataclass
class Swimmer:
    """A chain of ``n_links`` ellipses with torsional springs, and its equations of motion.

    Parameters
    ----------
    b : float
        Aspect ratio of every link, ``> 0``.
    k : array_like, shape (n,)
        Spring stiffness of each hinge, ``>= 0`` (nondimensional, ``k_dim / (rho pi a^2 U^2)``).
    l : float
        Centre-to-hinge distance, ``> 1``.
    method : str
        Added-mass method (``"bie"``, ``"bie:Q"``, ``"panels:P"``), see ``swimmer.added_mass``.
    tol : float
        Accuracy of the added mass (scaled, see ``swimmer.added_mass``).
    half_width : float or None
        Half-width (rad) of the surrogate's box of shapes; ``None`` for the default.
    surrogate : bool or None
        Force the Chebyshev surrogate on or off; ``None`` chooses (see ``inertia_model.inertia_model``).
    """

    b: float
    k: np.ndarray
    l: float = 1.1
    method: str = "bie"
    tol: float = DEFAULT_TOL
    half_width: float | None = None
    surrogate: bool | None = None
    model: InertiaModel = field(init=False, repr=False)
    contact: ContactMonitor = field(init=False, repr=False)
    _zeta_index: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        k = check_vector("k", self.k)
        self.b, self.l, _ = check_chain(self.b, self.l, k.size + 1)
        self.k = check_stiffness(k, k.size)
        warn_unvalidated_b(self.b)
        self.model = inertia_model(self.b, self.l, self.n + 1, str(self.method), self.tol, self.half_width,
                                   self.surrogate)
        self.contact = ContactMonitor(self.b, self.l, self.n + 1)
        self._zeta_index = np.r_[0:3, 3 + self.n : 3 + 2 * self.n]  # zeta = (u, v, Omega, thetadot) within y

    @property
    def n(self) -> int:
        """Number of hinges (links minus one)."""
        return self.k.size

    def inertia(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` with its body/fluid split and ``dM/dTheta`` (see ``mass_matrix``)."""
        return self.model.evaluate(theta)

    def split(self, y: np.ndarray):
        """``(zeta, theta, pose)`` views of a full state ``y`` of length ``2n + 6``."""
        n = self.n
        zeta = np.concatenate((y[:3], y[3 + n : 3 + 2 * n]))
        return zeta, y[3 : 3 + n], y[3 + 2 * n :]

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """``dy/dt`` of the full state (reduced equations plus pose), shape ``(2n + 6,)``."""
        n = self.n
        zeta, theta, pose = self.split(y)
        inertia = self.model.evaluate(theta)
        M, dM = inertia.body + inertia.fluid, inertia.d_matrix
        u, v, omega = zeta[0], zeta[1], zeta[2]
        g = M @ zeta
        dM_zeta = dM @ zeta  # (n, n+3): dM_m zeta
        force = -(zeta[3:] @ dM_zeta)
        force[0] += omega * g[1]
        force[1] -= omega * g[0]
        force[2] += v * g[0] - u * g[1]
        force[3:] += 0.5 * (dM_zeta @ zeta) - self.k * theta
        _, dzeta, info = _solve_spd(M, force)
        if info:
            raise np.linalg.LinAlgError(f"mass matrix not positive definite at theta={theta.tolist()}")
        c, s = math.cos(pose[2]), math.sin(pose[2])
        out = np.empty_like(y)
        out[:3] = dzeta[:3]
        out[3 : 3 + n] = zeta[3:]
        out[3 + n : 3 + 2 * n] = dzeta[3:]
        out[3 + 2 * n :] = (u * c - v * s, u * s + v * c, omega)
        return out

    def conserved(self, y: np.ndarray) -> Conserved:
        """Energy and momenta of a state ``y`` (2n+6,) or of each row of ``y`` (samples, 2n+6).

        This is the one place they are computed; every caller (CSV, checks, FMU) uses it. Rows are
        evaluated together (one batched mass-matrix evaluation) and give arrays; one state takes a
        scalar path (the FMU's per-step outputs, where numpy's per-call overhead dominates) and
        gives floats. Both evaluate the same expressions (they agree to rounding, ~1e-16 relative).
        """
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            return self._conserved_one(y)
        n = self.n
        zeta = np.concatenate((y[:, :3], y[:, 3 + n : 3 + 2 * n]), axis=1)
        theta = y[:, 3 : 3 + n]
        x0, y0, beta = y[:, 3 + 2 * n], y[:, 4 + 2 * n], y[:, 5 + 2 * n]
        inertia = self.model.evaluate_many(theta)
        t_body = 0.5 * np.einsum("si,sij,sj->s", zeta, inertia.body, zeta)
        t_fluid = 0.5 * np.einsum("si,sij,sj->s", zeta, inertia.fluid, zeta)
        pot = 0.5 * (theta**2) @ self.k
        g = np.einsum("sij,sj->si", inertia.body + inertia.fluid, zeta)  # momenta in link 0's frame
        c, s = np.cos(beta), np.sin(beta)
        px, py = c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]
        return Conserved(t_body + t_fluid + pot, t_body, t_fluid, pot, px, py, g[:, 2] + x0 * py - y0 * px)

    def _conserved_one(self, y: np.ndarray) -> Conserved:
        n = self.n
        zeta, theta = y[self._zeta_index], y[3 : 3 + n]
        x0, y0, beta = y[3 + 2 * n :].tolist()
        inertia = self.model.evaluate(theta)
        body_zeta, fluid_zeta = inertia.body @ zeta, inertia.fluid @ zeta
        t_body, t_fluid = 0.5 * float(zeta @ body_zeta), 0.5 * float(zeta @ fluid_zeta)
        pot = 0.5 * float((theta * theta) @ self.k)
        gx, gy, gw = (body_zeta[:3] + fluid_zeta[:3]).tolist()  # momenta in link 0's frame
        c, s = math.cos(beta), math.sin(beta)
        px, py = c * gx - s * gy, s * gx + c * gy
        return Conserved(t_body + t_fluid + pot, t_body, t_fluid, pot, px, py, gw + x0 * py - y0 * px)

    def clearance(self, y: np.ndarray) -> tuple[float, tuple[int, int]]:
        """Signed contact margin of state ``y`` and the pair that sets it (see ``geometry.ContactMonitor``)."""
        return self.contact.margin(self.split(y)[1])

    def state(self, theta=None, dtheta=None, u: float = 1.0, v: float = 0.0, omega: float = 0.0,
              pose=(0.0, 0.0, 0.0)) -> np.ndarray:
        """A full state vector from its parts (defaults: straight, coasting at ``u = 1`` from the origin)."""
        n = self.n
        theta = np.zeros(n) if theta is None else check_vector("theta", theta, n)
        dtheta = np.zeros(n) if dtheta is None else check_vector("dtheta", dtheta, n)
        rest = check_vector("initial velocity (u, v, omega)", [u, v, omega], 3)
        pose = check_vector("initial pose (x, y, beta)", pose, 3)
        return np.concatenate((rest, theta, dtheta, pose))
