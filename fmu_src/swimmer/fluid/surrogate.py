"""How the dynamics gets ``M(Theta)`` and ``dM/dTheta``: a Chebyshev surrogate or direct solves.

A time integration needs the generalised mass matrix and its shape derivatives tens of
thousands of times, so by default it is interpolated once per ``(b, l, N)``:

- ``ChebyshevInertia``: tensor-product Chebyshev interpolation of every entry of the body and
  fluid parts of ``M(Theta)`` (``mass_matrix.generalised_parts``) on the box
  ``|theta_i| <= half_width``. Each candidate interpolant is checked against fresh spectral
  solves at fixed pseudo-random shapes (arcsine-distributed per angle, so denser near the box
  edges where the links come closest); the degree grows (predicted from
  the observed geometric convergence rate) until the largest scaled error there, ``max |dM_ij| /
  sqrt(M_ii M_jj)``, is at most ``tol``. The derivatives used by the dynamics are the
  interpolant's own, so the integrated system is exactly Lagrangian and conserves its energy to
  integrator precision. Built surrogates are kept on disk (see ``cache.cache_dir``), each file checked
  against its key and checksum when read and rebuilt when damaged (``cache``).
- ``DirectInertia``: a spectral solve per call, fourth-order central differences of ``M_added``
  for its derivatives (scaled error below ``1e-10``; measured ``8e-11`` for bluff links near
  contact, ``b = 2, theta = 0.2``) and the exact derivatives of ``R(Theta)``.
  Slow, for checks and for longer chains.
- ``HybridInertia``: the surrogate inside its box, direct solves outside it, so that a run that
  bends further than the box (towards contact) goes on instead of stopping. Where it switches,
  the two differ by at most about ``tol`` (scaled), and so does the energy.
- ``RigidInertia``: one link, constant.

All follow the ``InertiaModel`` contract (below); ``inertia_model`` picks one for a ``Chain``, and
``swimmer.Swimmer(..., model=model)`` takes any object that follows it.
"""

from __future__ import annotations

import logging
import math
from functools import lru_cache
from pathlib import Path
from typing import Protocol

import numpy as np

from ..model.chain import Chain
from ..model.checks import check_positive
from ..model.defaults import ADDED_MASS_TOL
from ..model.geometry import min_clearance
from ..tools import cache, chebyshev
from .added_mass import Method, added_mass, choose_nodes
from .mass_matrix import GeneralisedMass, generalised_mass, generalised_parts

LOG = logging.getLogger(__name__)

FIRST_DEGREES = (8, 16)  #: the first two degrees tried; later ones are predicted
MAX_DEGREE = 160  #: per hinge angle
MAX_SOLVES = 20_000  #: refuse surrogates that would need more fluid solves than this
CHECKS_PER_HINGE = 24  #: pseudo-random validation shapes per hinge angle
CONTACT_MARGIN = 0.8  #: default half-width, as a fraction of the contact-free box
CACHE_FORMAT = 2  #: bump when the surrogate's construction changes, to invalidate caches
#: the layers that compute a surrogate (its cache key names their sources)
SOURCE_LAYERS = ("tools", "model", "fluid")


class InertiaModel(Protocol):
    """The contract of a model of the generalised mass matrix ``M(Theta)``: what ``Swimmer`` (the
    equations of motion), ``Stepper`` and the harness's reference need of one. The four models of
    this module follow it; so may any other (a compiled kernel, a tabulated one, a test double),
    passed as ``Swimmer(..., model=model)``.

    Attributes
    ----------
    chain : Chain
        The chain it models (``b``, ``l``, ``n_links``). ``Swimmer`` refuses a model whose chain
        differs from its own.
    n : int
        Number of hinges, ``chain.n_links - 1``: the length of a shape ``theta``.

    Methods
    -------
    evaluate(theta) -> GeneralisedMass
        At one shape ``theta`` (rad, float array of shape ``(n,)``, finite): the body part
        ``body`` and fluid part ``fluid`` of ``M`` (each ``(n+3, n+3)``, symmetric, nondimensional:
        masses in ``rho pi a^2``, ordered ``u, v, Omega, dtheta_1..n``) and the derivatives
        ``d_matrix[m] = dM/dtheta_m`` of their sum (``(n, n+3, n+3)``). ``body + fluid`` must be
        positive definite. The dynamics conserves energy only as well as ``d_matrix`` is the
        derivative of the ``M`` it returns (the surrogate's are exact for its interpolant).
    evaluate_many(thetas) -> GeneralisedMass
        ``evaluate`` at each row of ``thetas`` (``(samples, n)``); every field gains a leading
        axis of length ``samples``. Must equal ``evaluate`` row by row to round-off.

    Raises
    ------
    ContactError
        (``swimmer.model.geometry``) from either method, when two links touch or overlap at
        ``theta``: the integrator turns it into a contact event.
    ValueError
        When ``theta`` is not finite or the model cannot evaluate there to its accuracy (say, the
        added mass cannot be resolved); the run stops with a ``SimulationError``.

    Notes
    -----
    A model is called from one thread at a time, tens of thousands of times per run: it should
    cost microseconds per call. It must be deterministic (the same bits for the same ``theta``),
    since the FMUs promise results independent of the host. ``n = 0`` (one link) is allowed:
    ``theta`` then has shape ``(0,)`` and ``d_matrix`` shape ``(0, 3, 3)``.
    """

    chain: Chain
    n: int

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` parts and ``dM/dTheta`` at the shape ``theta`` (rad, shape ``(n,)``)."""

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """``evaluate`` for each row of ``thetas`` (samples, n); each field gains a leading axis."""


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


def smallest_free_l(b: float) -> float:
    """The smallest ``l`` (units of ``a``, to 1 % of ``l - 1``) whose ``contact_free_half_width`` is not 0
    (a hinge that bends by 1e-6 rad without contact): found by bisection on ``log(l - 1)`` in ``[1e-16, 0.1]``."""
    lo, hi = -16.0, -1.0
    while hi - lo > 0.004:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if contact_free_half_width(b, 1.0 + 10.0**mid, 1) > 0.0 else (mid, hi)
    return 1.0 + 10.0**hi


def _scaled_error(predicted: np.ndarray, exact: np.ndarray) -> float:
    """``max |predicted - exact| / sqrt(M_ii M_jj)`` over stacked ``(body, fluid)`` parts, ``M = body + fluid``."""
    d = np.diag(exact[0] + exact[1])
    return float(np.max(np.abs(predicted - exact) / np.sqrt(np.outer(d, d))))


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
        Largest scaled error found at the validation shapes (``<= tol``).
    solves : int
        Fluid solves it took to build (0 when loaded from the cache).
    """

    def __init__(self, chain: Chain, half_width: float | None = None, tol: float = ADDED_MASS_TOL):
        b, l, n_links = chain.b, chain.l, chain.n_links
        self.tol = check_positive("tol", tol)
        self.chain, self.b, self.l, self.n = chain, b, l, n_links - 1
        if self.n == 0:
            raise ValueError("a surrogate needs at least two links (one link has a constant mass matrix)")
        limit = contact_free_half_width(b, l, self.n)
        if limit == 0.0:
            raise ValueError(f"l={l!r} (centre-to-hinge distance, in units of a) leaves the links nearly touching "
                             "at the hinge: they touch as soon as it bends, the contact-free range of the hinge angles "
                             f"is empty (under 1e-06 rad at b={b:g}); the smallest l that bends that far is "
                             f"1 + {smallest_free_l(b) - 1.0:.2g}")
        if half_width is None:
            half_width = CONTACT_MARGIN * limit
        half_width = check_positive("theta half-width", half_width)
        if half_width >= limit:
            raise ValueError(
                f"theta half-width {half_width:.6g} rad is too large: links touch inside the box from {limit:.6g} rad"
            )
        self.half_width = half_width
        if not self._load():
            corners = np.array(np.meshgrid(*([[-1.0, 1.0]] * self.n), indexing="ij")).reshape(self.n, -1).T
            self.nodes = max(choose_nodes(b, l, half_width * c, tol)[0] for c in corners)
            self._build()
            self._save()
        self._prepare()
        LOG.info(
            "surrogate b=%g l=%g N=%d: |theta| <= %.4g, degree %d, %d nodes/link, %d solves, error estimate %.2e",
            b, l, n_links, half_width, self.degree, self.nodes, self.solves, self.error_estimate,
        )

    # -- construction -------------------------------------------------------------------------

    def _parts(self, x: np.ndarray) -> np.ndarray:
        """Stacked ``(body, fluid)`` parts at the scaled shape ``x = theta / half_width``, shape ``(2, n+3, n+3)``."""
        theta = self.half_width * x
        added = added_mass(self.b, self.l, theta, Method("bie", self.nodes))
        return np.stack(generalised_parts(self.b, self.l, theta, added))

    def _grid_values(self, degree: int) -> np.ndarray:
        """``_parts`` on the tensor grid of second-kind Chebyshev points, using the mirror symmetry.

        Reflection about ``b1`` maps ``Theta -> -Theta`` and ``M -> S M S`` with
        ``S = diag(1, -1, .., -1)`` (``docs/model.md`` section 5); grid point ``k`` mirrors to ``degree - k``.
        """
        n, size = self.n, self.n + 3
        x = chebyshev.points(degree)
        sign = np.r_[1.0, -np.ones(size - 1)]
        mirror = np.outer(sign, sign)
        values = np.empty((degree + 1,) * n + (2, size, size))
        for index in np.ndindex(*(degree + 1,) * n):
            image = tuple(degree - i for i in index)
            if image < index:
                values[index] = mirror * values[image]
            else:
                values[index] = self._parts(x[list(index)])
                self.solves += 1
        return values

    def _build(self) -> None:
        n = self.n
        rng = np.random.default_rng(12_345)
        checks = np.cos(np.pi * rng.uniform(0.0, 1.0, (CHECKS_PER_HINGE * n, n)))
        exact = np.stack([self._parts(x) for x in checks])
        self.solves = len(checks)
        history: list[tuple[int, float]] = []
        degree = FIRST_DEGREES[0]
        while True:
            if self.solves + (degree + 1) ** n // 2 > MAX_SOLVES:
                raise ValueError(
                    f"surrogate for N={n + 1} links would need more than {MAX_SOLVES} fluid solves to reach "
                    f"tol={self.tol:g} (error {history[-1][1]:.2e} at degree {history[-1][0]}); "
                    "use a smaller theta half-width or the direct model"
                )
            coef = chebyshev.coefficients(self._grid_values(degree), n)
            predicted = chebyshev.evaluate(coef, checks, n)
            error = max(_scaled_error(p, e) for p, e in zip(predicted, exact, strict=True))
            history.append((degree, error))
            LOG.debug("surrogate degree %d: error %.2e", degree, error)
            if error <= self.tol:
                break
            degree = self._next_degree(history)
        self.degree, self.error_estimate, self._coef = degree, error, coef

    def _next_degree(self, history: list[tuple[int, float]]) -> int:
        """The next degree to try: the second of ``FIRST_DEGREES``, then predicted from the last two errors."""
        degree, error = history[-1]
        if len(history) < len(FIRST_DEGREES):
            return FIRST_DEGREES[len(history)]
        (d1, e1), (d2, e2) = history[-2], history[-1]
        rate = math.log(e2 / e1) / (d2 - d1) if e1 > 0 and e2 > 0 else 0.0  # log of the geometric rate
        guess = d2 + math.log(self.tol / e2) / rate if rate < 0 else 2 * d2
        nxt = int(math.ceil(1.15 * guess / 2.0)) * 2  # a margin, and even (the grid's centre is a node)
        nxt = min(max(nxt, degree + 4), 2 * degree)
        if degree >= MAX_DEGREE:
            raise ValueError(
                f"surrogate did not reach tol={self.tol:g} by degree {degree} (error {error:.2e}); "
                "use a smaller theta half-width"
            )
        return min(nxt, MAX_DEGREE)

    # -- cache --------------------------------------------------------------------------------

    def _cache_entry(self) -> tuple[Path, str] | None:
        """The cache file and key of this surrogate, or ``None`` when caching is off."""
        key = (f"surrogate format={CACHE_FORMAT} source={cache.layers_digest(*SOURCE_LAYERS)} "
               f"b={self.b!r} l={self.l!r} links={self.n + 1} half_width={self.half_width!r} tol={self.tol!r}")
        return cache.entry(f"surrogate_N{self.n + 1}", key)

    def _load(self) -> bool:
        """Take the coefficients from the cache; return whether there were usable ones."""
        entry = self._cache_entry()
        if entry is None:
            return False
        path, key = entry
        size = self.n + 3
        layout = {"coef": (float, (None,) * self.n + (2, size, size)), "degree": (int, ()), "nodes": (int, ()),
                  "error_estimate": (float, ())}
        data = cache.load(path, key, layout)
        if data is None:
            return False
        degree = int(data["degree"])
        if data["coef"].shape[: self.n] != (degree + 1,) * self.n:
            cache.discard(path, f"coefficients of shape {data['coef'].shape} do not match degree {degree}")
            return False
        self._coef, self.degree, self.nodes = data["coef"], degree, int(data["nodes"])
        self.error_estimate = float(data["error_estimate"])
        self.solves = 0
        return True

    def _save(self) -> None:
        """Put the built coefficients in the cache (skipped, with a warning, where it cannot be written)."""
        entry = self._cache_entry()
        if entry is not None:
            path, key = entry
            cache.store(path, key, {"coef": self._coef, "degree": self.degree, "nodes": self.nodes,
                                    "error_estimate": self.error_estimate})

    # -- evaluation ---------------------------------------------------------------------------

    def _prepare(self) -> None:
        """Stack value and derivative series into one array, so one contraction evaluates all."""
        n, degree = self.n, self.degree
        total = self._coef[..., 0, :, :] + self._coef[..., 1, :, :]
        series = [self._coef.reshape((degree + 1,) * n + (-1,))]
        for m in range(n):  # derivative series, padded back to the full degree so one basis serves all
            d = chebyshev.derivative(total, axis=m) / self.half_width
            pad = [(0, 0)] * d.ndim
            pad[m] = (0, 1)
            series.append(np.pad(d, pad).reshape((degree + 1,) * n + (-1,)))
        # (body, fluid, dM/dtheta_1, .., dM/dtheta_n), each (n+3)^2 entries
        self._series = np.concatenate(series, axis=-1)
        self._orders = np.arange(degree + 1)

    def series(self) -> np.ndarray:
        """The interpolant's Chebyshev series in the scaled shape ``theta / half_width``: shape
        ``(degree + 1,) * n + (2 + n, n + 3, n + 3)``, the body part, the fluid part, then
        ``dM/dtheta_1 .. dM/dtheta_n`` (what ``evaluate`` sums; the compiled kernel evaluates it too)."""
        size = self.n + 3
        return self._series.reshape(self._series.shape[:-1] + (2 + self.n, size, size))

    def _check_range(self, theta: np.ndarray) -> np.ndarray:
        x = np.asarray(theta, dtype=float) / self.half_width
        if (np.abs(x) > 1.0).any():  # the method, not np.any: this runs at every right-hand side
            flat = np.asarray(theta, dtype=float).reshape(-1, self.n)
            row, i = np.unravel_index(np.argmax(np.abs(flat)), flat.shape)
            raise OutsideDomainError(
                f"theta{i + 1} = {flat[row, i]:.6g} rad left the added-mass surrogate's range "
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
        self._check_range(theta)
        return self.evaluate_inside(theta)

    def evaluate_inside(self, theta) -> GeneralisedMass:
        """``evaluate`` for a shape known to be inside the box (no range check)."""
        out = self._series
        for t in theta:
            out = np.cos(self._orders * math.acos(t / self.half_width)) @ out.reshape(self._orders.size, -1)
        size = self.n + 3
        out = out.reshape(-1, size, size)
        return GeneralisedMass(out[0], out[1], out[2:])

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """Batched ``evaluate`` for shapes ``thetas`` of shape ``(samples, n)``; each field gains a leading axis."""
        x = self._check_range(np.asarray(thetas, dtype=float).reshape(-1, self.n))
        size = self.n + 3
        out = chebyshev.evaluate(self._series, x, self.n).reshape(len(x), -1, size, size)
        return GeneralisedMass(out[:, 0], out[:, 1], out[:, 2:])

    def hessian(self, theta: np.ndarray) -> np.ndarray:
        """Second shape derivatives ``d^2 M / dtheta_i dtheta_j`` of the interpolant, shape ``(n, n, n+3, n+3)``.

        Accurate to about 1e-8 (scaled) at the box's centre; ``linear.coast_data`` uses dedicated
        directional fits for the linearisation instead, which are more accurate.
        """
        x = self._check_range(theta)
        total = self._coef[..., 0, :, :] + self._coef[..., 1, :, :]
        size, n = self.n + 3, self.n
        out = np.empty((n, n, size, size))
        for i in range(n):
            for j in range(n):
                d = chebyshev.derivative(chebyshev.derivative(total, axis=i), axis=j) / self.half_width**2
                out[i, j] = chebyshev.evaluate(d, x[None, :], n)[0]
        return out


class DirectInertia:
    """A spectral solve per call; ``dM_added`` by fourth-order central differences with step ``h`` (rad)."""

    def __init__(self, chain: Chain, method: "str | Method" = "bie", tol: float = ADDED_MASS_TOL, h: float = 1e-3):
        self.chain, self.b, self.l, self.n = chain, chain.b, chain.l, chain.n_hinges
        self.method, self.tol, self.h = Method.parse(method), check_positive("tol", tol), h

    def _added(self, theta: np.ndarray) -> np.ndarray:
        return added_mass(self.b, self.l, theta, self.method, self.tol)

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` parts and ``dM/dTheta`` (see ``mass_matrix.GeneralisedMass``)."""
        theta = np.asarray(theta, dtype=float)
        value = self._added(theta)  # (added_mass checks theta: finite, no contact)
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
        return GeneralisedMass.stack(results)


class RigidInertia:
    """One link: ``M = diag(m + b^2, m + 1, J + (1 - b^2)^2 / 8)`` (no shape)."""

    def __init__(self, chain: Chain):
        if chain.n_links != 1:
            raise ValueError(f"RigidInertia models one link, got a chain of {chain.n_links}")
        self.chain, self.b, self.n = chain, chain.b, 0
        b = chain.b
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


class HybridInertia:
    """``ChebyshevInertia`` inside its box, ``DirectInertia`` (automatic resolution, same ``tol``) outside."""

    def __init__(self, surrogate: ChebyshevInertia):
        self.surrogate, self.chain = surrogate, surrogate.chain
        self.b, self.l, self.n, self.half_width = surrogate.b, surrogate.l, surrogate.n, surrogate.half_width
        self.direct = DirectInertia(surrogate.chain, "bie", surrogate.tol)
        self.direct_calls = 0

    def evaluate(self, theta: np.ndarray) -> GeneralisedMass:
        """``M(Theta)`` parts and ``dM/dTheta`` from whichever model covers ``theta``."""
        if np.abs(theta).max() <= self.half_width:
            return self.surrogate.evaluate_inside(theta)
        if not np.isfinite(theta).all():
            raise ValueError(f"the shape is not finite (theta = {np.asarray(theta).tolist()}): the state overflowed")
        if self.direct_calls == 0:
            LOG.warning("shape %s left the surrogate's box |theta| <= %.4g: using direct solves (slow)",
                        np.round(theta, 4).tolist(), self.half_width)
        self.direct_calls += 1
        return self.direct.evaluate(theta)

    def evaluate_many(self, thetas: np.ndarray) -> GeneralisedMass:
        """Batched ``evaluate`` (samples, n); each field gains a leading axis."""
        thetas = np.asarray(thetas, dtype=float).reshape(-1, self.n)
        inside = np.all(np.abs(thetas) <= self.half_width, axis=1)
        if inside.all():
            return self.surrogate.evaluate_many(thetas)
        parts = [self.evaluate(theta) for theta in thetas]
        return GeneralisedMass.stack(parts)


@lru_cache(maxsize=16)
def inertia_model(chain: Chain, method: str = "bie", tol: float = ADDED_MASS_TOL,
                  half_width: float | None = None, surrogate: bool | None = None) -> InertiaModel:
    """The mass-matrix model a simulation of ``chain`` should use (cached per arguments).

    ``surrogate=None`` picks the surrogate (``HybridInertia``) for 2 and 3 links with the automatic
    spectral method, the direct model otherwise (fixed resolutions, panels, or longer chains).
    """
    n_links = chain.n_links
    if n_links == 1:
        return RigidInertia(chain)
    parsed = Method.parse(method)
    if surrogate is None:
        surrogate = parsed.kind == "bie" and parsed.size is None and n_links <= 3
    if surrogate:
        if parsed.kind != "bie" or parsed.size is not None:
            raise ValueError(f"the surrogate interpolates the automatic spectral solver ('bie'); got {method!r}")
        return HybridInertia(ChebyshevInertia(chain, half_width, tol))
    return DirectInertia(chain, parsed, tol)
