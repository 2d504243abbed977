"""The swimmer's equations in numpy: the oracle that the compiled kernel (``swimmer.motion.kernel``)
is tested against. These are the right-hand side and conserved quantities that ran every run
before the kernel, kept word for word (``self`` is a ``swimmer.Swimmer``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dposv as _solve_spd

from swimmer.model.state import Conserved


def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
    """``dy/dt`` of ``Swimmer`` ``self`` at ``(t, y)``, shape ``(2n + 6,)``: the numpy definition."""
    layout = self.layout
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
    tau = self.torques(t, y)
    if tau is not None:
        force[3:] += tau
    _, dzeta, info = _solve_spd(M, force)
    if info:
        raise np.linalg.LinAlgError(f"mass matrix not positive definite at theta={theta.tolist()}")
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty_like(y)
    out[layout.velocity] = dzeta[:3]
    out[layout.theta] = zeta[3:]
    out[layout.dtheta] = dzeta[3:]
    out[layout.pose] = (u * c - v * s, u * s + v * c, omega)
    if tau is not None:
        out[layout.work_index] = tau @ zeta[3:]  # dW/dt = tau . dtheta/dt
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
        return _conserved_one(self, y)
    layout = self.layout
    zeta, theta = np.take(y, layout.zeta, axis=1), y[:, layout.theta]  # (``take``: C-ordered, as einsum sums)
    x0, y0, beta = y[:, layout.pose].T
    inertia = self.model.evaluate_many(theta)
    t_body = 0.5 * np.einsum("si,sij,sj->s", zeta, inertia.body, zeta)
    t_fluid = 0.5 * np.einsum("si,sij,sj->s", zeta, inertia.fluid, zeta)
    pot = 0.5 * (theta**2) @ self.k
    g = np.einsum("sij,sj->si", inertia.body + inertia.fluid, zeta)  # momenta in link 0's frame
    c, s = np.cos(beta), np.sin(beta)
    px, py = c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]
    return Conserved(E=t_body + t_fluid + pot, T_body=t_body, T_fluid=t_fluid, V=pot, px=px, py=py,
                     h=g[:, 2] + x0 * py - y0 * px)

def _conserved_one(self, y: np.ndarray) -> Conserved:
    layout = self.layout
    zeta, theta = y[layout.zeta], y[layout.theta]
    x0, y0, beta = y[layout.pose].tolist()
    inertia = self.model.evaluate(theta)
    body_zeta, fluid_zeta = inertia.body @ zeta, inertia.fluid @ zeta
    t_body, t_fluid = 0.5 * float(zeta @ body_zeta), 0.5 * float(zeta @ fluid_zeta)
    pot = 0.5 * float((theta * theta) @ self.k)
    gx, gy, gw = (body_zeta[:3] + fluid_zeta[:3]).tolist()  # momenta in link 0's frame
    c, s = math.cos(beta), math.sin(beta)
    px, py = c * gx - s * gy, s * gx + c * gy
    return Conserved(E=t_body + t_fluid + pot, T_body=t_body, T_fluid=t_fluid, V=pot, px=px, py=py,
                     h=gw + x0 * py - y0 * px)

