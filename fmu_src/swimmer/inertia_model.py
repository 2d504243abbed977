"""How the dynamics gets ``M(Theta)`` and ``dM/dTheta``: a Chebyshev surrogate or direct solves.

A time integration needs the generalised mass matrix and its shape derivatives tens of
thousands of times, so by default it is interpolated once per ``(b, l, N)``:

- ``ChebyshevInertia``: tensor-product Chebyshev interpolation of every entry of the body and
  fluid parts of ``M(Theta)`` (``mass_matrix.generalised_parts``) on the box
  ``|theta_i| <= half_width``. The degree doubles until the interpolant of the previous degree
  matches fresh solves at all the new points to ``tol`` (scaled by ``sqrt(M_ii M_jj)``); the
  interpolant kept is then far more accurate than ``tol``. The derivative used by the dynamics
  is the interpolant's own, so the integrated system is exactly Lagrangian and conserves its
  energy to integrator precision.
- ``DirectInertia``: a spectral solve per call, fourth-order central differences of ``M_added``
  for its derivatives (about ``1e-11`` accurate) and the exact derivatives of ``R(Theta)``.
  Slow, for checks and for longer chains.
- ``RigidInertia``: one link, constant.

All expose ``evaluate(theta) -> GeneralisedMass``.
"""

from __future__ import annotations

import logging
import math
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev
from scipy.fft import dct

from .added_mass import DEFAULT_TOL, Method, added_mass, choose_nodes
from .geometry import check_configuration, min_clearance
from .mass_matrix import GeneralisedMass, generalised_mass, generalised_parts
from .params import check_chain, check_positive

LOG = logging.getLogger(__name__)

DEGREES = (8, 16, 32, 64, 128)  #: Chebyshev degrees tried per dimension
MAX_SOLVES = 20_000  #: refuse surrogates that would need more fluid solves than this
CONTACT_MARGIN = 0.8  #: default half-width, as a fraction of the contact-free box


class OutsideDomainError(ValueError):
    """The shape left the surrogate's box."""


def contact_free_half_width(b: float, l: float, n_hinges: int, xtol: float = 1e-6) -> float:
    """The largest ``s`` (rad) such that no configuration on the boundary of ``[-s, s]^n`` has touching links.

    The boundary is sampled at 9 points per edge (all corners included); found by bisection.
    """
    if n_hinges == 0:
        return math.pi
    edge = np.linspace(-1.0, 1.0, 9)
    grids = np.meshgrid(*([edge] * n_hinges), indexing="ij")
    pts = np.stack([g.ravel() for g in grids], axis=1)
    pts = pts[np.any(np.abs(pts) == 1.0, axis=1)]

    def free(s: float) -> bool:
        return all(min_clearance(b, l, s * p)[0] > 0.0 for p in pts)

    if free(math.pi):
        return math.pi
    lo, hi = 0.0, math.pi
    while hi - lo > xtol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if free(mid) else (lo, mid)
    return lo


def _scaled_difference(first: np.ndarray, second: np.ndarray) -> float:
    """``max |first - second| / sqrt(M_ii M_jj)`` for stacked ``(body, fluid)`` parts, ``M = body + fluid``."""
    d = np.diag(second[0] + second[1])
    return float(np.max(np.abs(first - second) / np.sqrt(np.outer(d, d))))


def _chebyshev_points(degree: int) -> np.ndarray:
    """Chebyshev points of the second kind ``cos(pi k / degree)``, ``k = 0..degree``."""
    return np.cos(np.pi * np.arange(degree + 1) / degree)


def _coefficients(values: np.ndarray, n_dims: int) -> np.ndarray:
    """Chebyshev coefficients of the interpolant of ``values`` given on the tensor grid (DCT-I per axis)."""
    coef = values
    for axis in range(n_dims):
        degree = values.shape[axis] - 1
        coef = dct(coef, type=1, axis=axis) / degree
        index = [slice(None)] * coef.ndim
        for end in (0, degree):
            index[axis] = end
            coef[tuple(index)] *= 0.5
    return coef


class ChebyshevInertia:
    """Chebyshev surrogate of ``M(Theta)`` on ``[-half_width, half_width]^n`` (see module docstring).

    Attributes
    ----------
    half_width : float
        Half-width of the box of shapes (rad).
    degree : int
        Polynomial degree per hinge angle.
    nodes : int
        Nodes per link of the spectral solves it interpolates.
    error_estimate : float
        Scaled difference between the degree ``degree/2`` interpolant and fresh solves (an upper estimate).
    solves : int
        Number of fluid solves it took to build.
    """

    def __init__(self, b: float, l: float, n_links: int, half_width: float | None = None, tol: float = DEFAULT_TOL):
        b, l, n_links = check_chain(b, l, n_links)
        tol = check_positive("tol", tol)
        self.b, self.l, self.n = b, l, n_links - 1
        if self.n == 0:
            raise ValueError("a surrogate needs at least two links (one link has a constant mass matrix)")
        limit = contact_free_half_width(b, l, self.n)
        if half_width is None:
            half_width = CONTACT_MARGIN * limit
        half_width = check_positive("theta half-width", half_width)
        if half_width >= limit:
            raise ValueError(
                f"theta half-width {half_width:.6g} rad is too large: links touch inside the box from {limit:.6g} rad"
            )
        self.half_width = half_width
        corners = np.array(np.meshgrid(*([[-1.0, 1.0]] * self.n), indexing="ij")).reshape(self.n, -1).T
        self.nodes = max(choose_nodes(b, l, half_width * c, tol)[0] for c in corners)
        self._build(tol)
        LOG.info(
            "surrogate b=%g l=%g N=%d: |theta| <= %.4g, degree %d, %d nodes/link, %d solves, error estimate %.2e",
            b, l, n_links, half_width, self.degree, self.nodes, self.solves, self.error_estimate,
        )

    def _parts(self, x: np.ndarray) -> np.ndarray:
        theta = self.half_width * x
        added = added_mass(self.b, self.l, theta, Method("bie", self.nodes))
        return np.stack(generalised_parts(self.b, self.l, theta, added))

    def _build(self, tol: float) -> None:
        n, size = self.n, self.n + 3
        values = None
        self.solves, self.error_estimate = 0, np.inf
        for degree in DEGREES:
            if (degree + 1) ** n > MAX_SOLVES:
                raise ValueError(
                    f"surrogate for N={n + 1} links would need more than {MAX_SOLVES} fluid solves to reach "
                    f"tol={tol:g} (estimate {self.error_estimate:.2e} at degree {degree // 2}); use the direct model"
                )
            x = _chebyshev_points(degree)
            new = np.empty((degree + 1,) * n + (2, size, size))
            known = np.zeros((degree + 1,) * n, dtype=bool)
            if values is not None:
                new[(slice(None, None, 2),) * n] = values
                known[(slice(None, None, 2),) * n] = True
            for index in np.ndindex(*known.shape):
                if not known[index]:
                    new[index] = self._parts(x[list(index)])
                    self.solves += 1
            if values is not None:
                basis = np.cos(np.outer(np.arccos(x), np.arange(degree // 2 + 1)))  # (degree+1, degree/2+1)
                predicted = _coefficients(values, n)
                for axis in range(n):
                    predicted = np.moveaxis(np.tensordot(basis, predicted, axes=(1, axis)), 0, axis)
                self.error_estimate = max(
                    _scaled_difference(predicted[i], new[i]) for i in np.ndindex(*known.shape) if not known[i]
                )
            values = new
            if self.error_estimate <= tol:
                break
        else:
            raise ValueError(
                f"surrogate did not reach tol={tol:g} by degree {DEGREES[-1]} (estimate {self.error_estimate:.2e}); "
                "use a smaller theta half-width"
            )
        self.degree = degree
        coef = _coefficients(values, n)
        total = coef[..., 0, :, :] + coef[..., 1, :, :]
        series = [coef.reshape((degree + 1,) * n + (-1,))]
        for m in range(n):  # derivative series, padded back to the full degree so one basis serves all
            d = chebyshev.chebder(total, axis=m) / self.half_width
            pad = [(0, 0)] * d.ndim
            pad[m] = (0, 1)
            series.append(np.pad(d, pad).reshape((degree + 1,) * n + (-1,)))
        # one coefficient array: (body, fluid, dM/dtheta_1, .., dM/dtheta_n), each (n+3)^2 entries
        self._series = np.concatenate(series, axis=-1)
        self._orders = np.arange(degree + 1)

    def _check_range(self, theta: np.ndarray) -> np.ndarray:
        x = np.asarray(theta, dtype=float) / self.half_width
        if np.any(np.abs(x) > 1.0):
            i = int(np.argmax(np.abs(x).reshape(-1, self.n).max(axis=0)))
            value = float(np.asarray(theta).reshape(-1, self.n)[:, i][np.argmax(np.abs(x).reshape(-1, self.n)[:, i])])
            raise OutsideDomainError(
                f"theta{i + 1} = {value:.6g} rad left the added-mass surrogate's range "
                f"|theta| <= {self.half_width:.6g} rad; widen it (theta half-width) or use the direct model"
            )
        return x

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` parts and ``dM/dTheta`` (see ``mass_matrix.GeneralisedMass``).

        Raises
        ------
        OutsideDomainError
            If some ``|theta_i|`` exceeds the half-width.
        """
        x = self._check_range(theta)
        out = self._series
        for xi in x:
            out = np.cos(self._orders * math.acos(xi)) @ out.reshape(self._orders.size, -1)
        size = self.n + 3
        out = out.reshape(-1, size, size)
        return GeneralisedMass(out[0], out[1], out[2:])

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """Batched ``evaluate`` for shapes ``thetas`` of shape ``(samples, n)``; each field gains a leading axis."""
        x = self._check_range(np.asarray(thetas, dtype=float).reshape(-1, self.n))
        bases = np.cos(np.arccos(x)[..., None] * self._orders)  # (samples, n, degree+1)
        out = np.einsum("sa,a...->s...", bases[:, 0], self._series)
        for m in range(1, self.n):
            out = np.einsum("sa,sa...->s...", bases[:, m], out)
        size = self.n + 3
        out = out.reshape(len(x), -1, size, size)
        return GeneralisedMass(out[:, 0], out[:, 1], out[:, 2:])


class DirectInertia:
    """A spectral solve per call; ``dM_added`` by fourth-order central differences with step ``h`` (rad)."""

    def __init__(self, b: float, l: float, n_links: int, method: "str | Method" = "bie", tol: float = DEFAULT_TOL,
                 h: float = 2e-3):
        self.b, self.l, n_links = check_chain(b, l, n_links)
        self.n = n_links - 1
        self.method, self.tol, self.h = Method.parse(method), check_positive("tol", tol), h

    def _added(self, theta: np.ndarray) -> np.ndarray:
        return added_mass(self.b, self.l, theta, self.method, self.tol)

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` parts and ``dM/dTheta`` (see ``mass_matrix.GeneralisedMass``)."""
        theta = check_configuration(self.b, self.l, theta)
        value = self._added(theta)
        d_added = np.empty((self.n,) + value.shape)
        for m in range(self.n):
            step = np.zeros(self.n)
            step[m] = self.h
            f = [self._added(theta + s * step) for s in (2, 1, -1, -2)]
            d_added[m] = (-f[0] + 8 * f[1] - 8 * f[2] + f[3]) / (12 * self.h)
        return generalised_mass(self.b, self.l, theta, value, d_added)

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """``evaluate`` for each row of ``thetas`` (samples, n); each field gains a leading axis."""
        results = [self.evaluate(theta) for theta in np.asarray(thetas, dtype=float).reshape(-1, self.n)]
        return GeneralisedMass(*(np.stack([getattr(r, f) for r in results]) for f in ("body", "fluid", "d_matrix")))


class RigidInertia:
    """One link: ``M = diag(m + b^2, m + 1, J + (1 - b^2)^2 / 8)`` (no shape)."""

    def __init__(self, b: float):
        self.b, self.n = b, 0
        body, fluid = generalised_parts(b, 2.0, np.zeros(0), added_mass(b, 2.0, np.zeros(0)))
        self._value = GeneralisedMass(body, fluid, np.zeros((0, 3, 3)))

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """The constant mass matrix (its derivative array is empty, shape ``(0, 3, 3)``)."""
        return self._value

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """The constant mass matrix repeated for each of ``len(thetas)`` samples."""
        count = len(thetas)
        v = self._value
        return GeneralisedMass(*(np.broadcast_to(a, (count,) + a.shape) for a in (v.body, v.fluid, v.d_matrix)))


@lru_cache(maxsize=16)
def inertia_model(b: float, l: float, n_links: int, method: str = "bie", tol: float = DEFAULT_TOL,
                  half_width: float | None = None, surrogate: bool | None = None):
    """The mass-matrix model a simulation should use (cached per arguments).

    ``surrogate=None`` picks the Chebyshev surrogate for 2 and 3 links with the spectral method,
    the direct model otherwise (panels, or longer chains).
    """
    b, l, n_links = check_chain(b, l, n_links)
    if n_links == 1:
        return RigidInertia(b)
    parsed = Method.parse(method)
    if surrogate is None:
        surrogate = parsed.kind == "bie" and n_links <= 3
    if surrogate:
        if parsed.kind != "bie" or parsed.size is not None:
            raise ValueError(f"the surrogate interpolates the automatic spectral solver ('bie'); got {method!r}")
        return ChebyshevInertia(b, l, n_links, half_width, tol)
    return DirectInertia(b, l, n_links, parsed, tol)
