"""The C twins of the fluid (``swimmer/fluid/bie.c``, ``mass_matrix.c``, ``surrogate.c``, ``geometry.c``, for
the FMUs that carry no Python) against ``bie.py``, ``added_mass.py``, ``mass_matrix.py``, ``surrogate.py`` and
``swimmer.model.geometry``: the same discretisation, so the same matrices to round-off, the same choice of
resolution and of degree, the same contact-free box."""

import ctypes

import numpy as np
import pytest

from swimmer.fluid.added_mass import added_mass, choose_nodes, scaled_difference
from swimmer.fluid.bie import added_mass_bie
from swimmer.fluid.mass_matrix import generalised_parts
from swimmer.fluid.surrogate import (
    ChebyshevInertia,
    DirectInertia,
    HybridInertia,
    _scaled_error,
    contact_free_half_width,
)
from swimmer.model.chain import Chain
from swimmer.model.defaults import ADDED_MASS_TOL
from swimmer.model.geometry import ContactError, body_length, contact_angle, min_clearance
from swimmer.motion import kernel_build
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import simulate
from swimmer.motion.kernel import _MASS_FN, _packed_series, library
from swimmer.tools import chebyshev

LIB = ctypes.CDLL(str(kernel_build.build_fluid()))
LIB.swf_bie_workspace.restype = ctypes.c_long
LIB.swf_bie_workspace.argtypes = [ctypes.c_int] * 3
LIB.swf_bie.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                        ctypes.c_void_p, ctypes.c_void_p]


def c_bie(b: float, l: float, theta, nodes: int, upsample: int = 4) -> tuple[int, np.ndarray]:
    """``(status, raw added mass)`` from ``swf_bie``."""
    theta = np.ascontiguousarray(theta, dtype=float)
    n_links = theta.size + 1
    work = np.full(LIB.swf_bie_workspace(n_links, nodes, upsample), np.nan)
    out = np.full((3 * n_links, 3 * n_links), np.nan)
    status = LIB.swf_bie(b, l, n_links, theta.ctypes.data, nodes, upsample, work.ctypes.data, out.ctypes.data)
    return status, out


#: (b, l, theta, nodes): the validated range of b, one to four links, straight, bent and near contact
CASES = [
    (0.5, 1.2, [], 24),
    (0.01, 1.01, [0.3], 48),
    (0.1, 1.1, [0.3], 48),
    (0.1, 1.1, [-1.2], 96),
    (2.0, 2.1, [0.2], 128),
    (2.0, 2.1, [0.0], 64),
    (0.01, 1.01, [0.1, -0.2], 64),
    (0.3, 1.3, [0.4, 0.3], 96),
    (1.0, 1.5, [0.3, -0.5, 0.2], 48),
]


@pytest.mark.parametrize("b, l, theta, nodes", CASES)
def test_the_c_solver_gives_bie_py_matrix_to_round_off(b, l, theta, nodes):
    status, c = c_bie(b, l, theta, nodes)
    assert status == 0
    python = added_mass_bie(b, l, np.array(theta, dtype=float), nodes)
    # the two sum in different orders, and the dense solve amplifies that by its conditioning, which grows as
    # the links thin: measured 7e-17 .. 1.2e-15 (scaled) for b >= 0.1, 1.1e-14 and 2.4e-14 for b = 0.01; the
    # bound is 40 times the largest, and 100 times below the added mass's own accuracy (1e-10)
    assert scaled_difference(b, c, python) <= 1e-12


def test_the_upsampling_factor_is_the_python_one():
    _, c = c_bie(0.2, 1.2, [0.5], 32, upsample=3)
    assert scaled_difference(0.2, c, added_mass_bie(0.2, 1.2, np.array([0.5]), 32, upsample=3)) <= 1e-12


@pytest.mark.parametrize("b, l, nodes, upsample", [(0.0, 1.1, 32, 4), (-1.0, 1.1, 32, 4), (np.nan, 1.1, 32, 4),
                                                   (0.1, 1.1, 31, 4), (0.1, 1.1, 6, 4), (0.1, 1.1, 32, 0)])
def test_bad_arguments_are_refused_not_solved(b, l, nodes, upsample):
    status, out = c_bie(b, l, [0.1], nodes, upsample) if nodes >= 8 and upsample >= 1 else (
        LIB.swf_bie(b, l, 2, np.zeros(1).ctypes.data, nodes, upsample, None, None), None)
    assert status == 2


LIB.swf_added_mass_workspace.restype = ctypes.c_long
LIB.swf_added_mass_workspace.argtypes = [ctypes.c_int]
LIB.swf_added_mass.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_int,
                               ctypes.c_void_p, ctypes.c_void_p]
LIB.swf_choose_nodes.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_double,
                                 ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)]
LIB.swf_generalised_parts.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p,
                                      ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
LIB.swf_generalised_parts.restype = None


def c_workspace(n_links: int) -> np.ndarray:
    """A workspace for ``n_links`` links (bound to a name while the C code uses it: a temporary's address dangles)."""
    return np.full(LIB.swf_added_mass_workspace(n_links), np.nan)


@pytest.mark.parametrize("b, l, theta, nodes", CASES)
def test_the_c_added_mass_at_fixed_nodes_is_added_mass_s(b, l, theta, nodes):
    theta = np.array(theta, dtype=float)
    out, work = np.full((3 * theta.size + 3,) * 2, np.nan), c_workspace(theta.size + 1)
    assert LIB.swf_added_mass(b, l, theta.size + 1, theta.ctypes.data, nodes, work.ctypes.data, out.ctypes.data) == 0
    python = added_mass(b, l, theta, f"bie:{nodes}")
    assert np.array_equal(out, out.T)
    assert scaled_difference(b, out, python) <= 1e-12  # as the raw matrices (above)


@pytest.mark.parametrize("b, l, theta", [(0.5, 1.2, []), (0.1, 1.1, [0.3]), (0.01, 1.01, [0.2]), (2.0, 2.1, [0.3]),
                                         (0.1, 1.1, [1.5]), (0.3, 1.3, [0.4, 0.3]), (0.01, 1.01, [0.5, -0.5])])
def test_the_c_node_choice_is_choose_nodes_s(b, l, theta):
    theta = np.array(theta, dtype=float)
    nodes, estimate, work = ctypes.c_int(0), ctypes.c_double(np.nan), c_workspace(theta.size + 1)
    status = LIB.swf_choose_nodes(b, l, theta.size + 1, theta.ctypes.data, ADDED_MASS_TOL, work.ctypes.data,
                                  ctypes.byref(nodes), ctypes.byref(estimate))
    python_nodes, python_estimate = choose_nodes(b, l, theta)
    assert (status, nodes.value) == (0, python_nodes)
    assert abs(estimate.value - python_estimate) <= 1e-12  # a difference of two matrices, each to round-off (above)


def test_the_c_node_choice_says_when_no_count_resolves_the_shape():
    theta = np.array([1.49])  # b = 2, l = 2.1: the links nearly touch (contact at 1.4911 rad)
    with pytest.raises(ValueError, match="not resolved"):
        choose_nodes(2.0, 2.1, theta)
    nodes, estimate, work = ctypes.c_int(0), ctypes.c_double(np.nan), c_workspace(2)
    assert LIB.swf_choose_nodes(2.0, 2.1, 2, theta.ctypes.data, ADDED_MASS_TOL, work.ctypes.data, ctypes.byref(nodes),
                                ctypes.byref(estimate)) == 1
    assert nodes.value == 512 and estimate.value > ADDED_MASS_TOL


@pytest.mark.parametrize("b, l, theta", [(0.5, 1.2, []), (0.1, 1.1, [0.3]), (2.0, 2.1, [-0.4]),
                                         (0.3, 1.3, [0.4, 0.3]), (1.0, 1.5, [0.3, -0.5, 0.2, 0.1])])
def test_the_c_generalised_parts_are_generalised_parts(b, l, theta):
    theta = np.array(theta, dtype=float)
    added = np.ascontiguousarray(added_mass(b, l, theta, "bie:32"))
    size = theta.size + 3
    body, fluid = np.full((size, size), np.nan), np.full((size, size), np.nan)
    LIB.swf_generalised_parts(b, l, theta.size + 1, theta.ctypes.data, added.ctypes.data,
                              body.ctypes.data, fluid.ctypes.data)
    python_body, python_fluid = generalised_parts(b, l, theta, added)
    for c, p in ((body, python_body), (fluid, python_fluid)):
        # sums of a few products: measured at most 2.2e-16 of the largest entry; the bound is 45 times that
        assert np.max(np.abs(c - p)) <= 1e-14 * np.max(np.abs(p))


LIB.swf_surrogate.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                              ctypes.POINTER(ctypes.POINTER(ctypes.c_double)), ctypes.POINTER(ctypes.c_int),
                              ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double),
                              ctypes.POINTER(ctypes.c_int)]
LIBC = ctypes.CDLL(None)
LIBC.free.argtypes = [ctypes.c_void_p]


def c_surrogate(b: float, l: float, n_links: int, half_width: float, tol: float = ADDED_MASS_TOL):
    """``(status, coefficients, degree, nodes, error, solves)`` from ``swf_surrogate`` (its array copied, freed)."""
    coef, degree, nodes = ctypes.POINTER(ctypes.c_double)(), ctypes.c_int(), ctypes.c_int()
    error, solves = ctypes.c_double(), ctypes.c_int()
    status = LIB.swf_surrogate(b, l, n_links, half_width, tol, ctypes.byref(coef), ctypes.byref(degree),
                               ctypes.byref(nodes), ctypes.byref(error), ctypes.byref(solves))
    values = None
    if status == 0:
        size = n_links + 2
        values = np.ctypeslib.as_array(coef, shape=(degree.value + 1,) * (n_links - 1) + (2, size, size)).copy()
        LIBC.free(coef)
    return status, values, degree.value, nodes.value, error.value, solves.value


@pytest.mark.parametrize("b, n_links", [(0.1, 2), (0.01, 2), (1.0, 2), (0.01, 3)])
def test_the_c_surrogate_is_the_python_one(b, n_links, monkeypatch):
    """The same nodes, degree and solves; the same grid values, so the same series to round-off (the
    validation shapes differ, so the error estimates do too)."""
    monkeypatch.setenv("SWIMMER_CACHE", "off")
    python = ChebyshevInertia(Chain(b=b, l=1.1, n_links=n_links))
    status, coef, degree, nodes, error, solves = c_surrogate(b, 1.1, n_links, python.half_width)
    assert status == 0
    assert (degree, nodes, solves) == (python.degree, python.nodes, python.solves)
    assert error <= ADDED_MASS_TOL
    n = n_links - 1
    x = np.cos(np.pi * np.random.default_rng(3).uniform(0.0, 1.0, (30, n)))
    ours, theirs = chebyshev.evaluate(coef, x, n), chebyshev.evaluate(python._coef, x, n)
    # measured 5e-15 .. 4.4e-14 (scaled; the grid values differ by the solver's round-off, above)
    assert max(_scaled_error(c, p) for c, p in zip(ours, theirs, strict=True)) <= 1e-12


def test_the_c_surrogate_refuses_what_it_cannot_build():
    assert c_surrogate(0.1, 1.1, 1, 0.5)[0] == 5  # one link has no shape
    assert c_surrogate(0.1, 1.0, 2, 0.5)[0] == 5  # l > 1
    assert c_surrogate(2.0, 2.1, 2, 1.49)[0] == 1  # a corner nearly touching: not resolved


LIB.swf_contact_free_half_width.restype = ctypes.c_double
LIB.swf_contact_free_half_width.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double]
LIB.swf_min_clearance.restype = ctypes.c_double
LIB.swf_min_clearance.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
                                  ctypes.c_void_p]


@pytest.mark.parametrize("b, l, n_hinges", [(0.1, 1.1, 1), (0.01, 1.1, 1), (2.0, 1.1, 1), (2.0, 2.1, 1), (0.5, 3.0, 1),
                                            (0.1, 1.1, 2), (1.0, 1.1, 2), (0.3, 1.5, 3)])
def test_the_c_contact_free_box_is_the_python_one_exactly(b, l, n_hinges):
    """The same bisection on the sign of the same clearance: the same bits (the surrogate's box depends on them)."""
    assert LIB.swf_contact_free_half_width(b, l, n_hinges, 1e-6) == contact_free_half_width(b, l, n_hinges)


def test_the_c_clearance_is_min_clearance_s():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(1, 4))
        theta, b, l = rng.uniform(-1.5, 1.5, n), rng.uniform(0.01, 2.0), rng.uniform(1.01, 2.5)
        i, j = ctypes.c_int(-1), ctypes.c_int(-1)
        ours = LIB.swf_min_clearance(b, l, n + 1, theta.ctypes.data, ctypes.byref(i), ctypes.byref(j))
        theirs, pair = min_clearance(b, l, theta)
        assert (i.value, j.value) == pair
        # measured at most 1.3e-14 (relative, or absolute below 1): sums of a few products
        assert abs(ours - theirs) <= 1e-13 * max(1.0, abs(theirs))
    assert LIB.swf_min_clearance(0.1, 1.1, 1, None, None, None) == np.inf


LIB.swf_kernel_series_sizes.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(ctypes.c_long),
                                        ctypes.POINTER(ctypes.c_long)]
LIB.swf_kernel_series_sizes.restype = None
LIB.swf_kernel_series.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                                  ctypes.c_void_p]


def c_kernel_series(n_links: int, degree: int, half_width: float, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``swf_kernel_series``: the kernel's ``(rhs, parts)`` series from surrogate coefficients."""
    rhs_length, parts_length = ctypes.c_long(), ctypes.c_long()
    LIB.swf_kernel_series_sizes(n_links, degree, ctypes.byref(rhs_length), ctypes.byref(parts_length))
    rhs, parts = np.full(rhs_length.value, np.nan), np.full(parts_length.value, np.nan)
    coef = np.ascontiguousarray(coef)
    assert LIB.swf_kernel_series(n_links, degree, half_width, coef.ctypes.data, rhs.ctypes.data, parts.ctypes.data) == 0
    return rhs, parts


@pytest.mark.parametrize("b, n_links", [(0.1, 2), (0.01, 3)])
def test_the_c_kernel_series_is_the_python_packing_bit_for_bit(b, n_links, monkeypatch):
    """From the same coefficients: the derivative series (numpy's chebder, in its order of operations) and the
    packed upper triangles that ``kernel._packed_series`` makes."""
    monkeypatch.setenv("SWIMMER_CACHE", "off")
    python = ChebyshevInertia(Chain(b=b, l=1.1, n_links=n_links))
    rhs, parts = c_kernel_series(n_links, python.degree, python.half_width, python._coef)
    python_rhs, python_parts = _packed_series(python.series(), n_links - 1)
    assert np.array_equal(rhs, python_rhs.ravel()) and np.array_equal(parts, python_parts.ravel())


@pytest.mark.parametrize("b, k", [(0.1, [0.35]), (1.0, [0.35]),
                                  pytest.param(0.1, [0.35, 0.35], marks=pytest.mark.slow)])
def test_the_kernel_on_the_c_fluid_runs_the_python_fluid_s_paper_run(b, k, monkeypatch):
    """The paper's run (theta1 = 0.1, T = 80) stepped by the kernel with the surrogate built in C, against the
    same run with the Python-built one: the native FMUs' target (1e-9 relative to the Python FMUs). Measured
    6.3e-13 (two links, b = 0.1), 4.9e-12 (b = 1), 3.4e-11 (three links) of each state column's largest value,
    with the same right-hand-side count and energy drift."""
    monkeypatch.setenv("SWIMMER_CACHE", "off")
    n_links = len(k) + 1
    theta = [0.1] + [0.0] * (n_links - 2)
    python = Swimmer(b=b, k=k)
    reference = simulate(python, python.state(theta=theta), t_end=80.0)
    ours = Swimmer(b=b, k=k)
    box = ours.model.surrogate if isinstance(ours.model, HybridInertia) else ours.model
    status, coef, degree, *_ = c_surrogate(b, 1.1, n_links, box.half_width)
    assert status == 0
    rhs, parts = c_kernel_series(n_links, degree, box.half_width, coef)
    kernel = ours.kernel  # (swk_model_set_series copies the series)
    assert library().swk_model_set_series(kernel._ptr, degree, box.half_width, box.half_width, rhs.ctypes.data,
                                          parts.ctypes.data) == 0
    run = simulate(ours, ours.state(theta=theta), t_end=80.0)
    assert run.nfev == reference.nfev
    scale = np.max(np.abs(reference.y), axis=0)
    assert np.max(np.abs(run.y - reference.y) / scale) <= 1e-9
    length = body_length(n_links, 1.1)
    assert run.drift(length)["E"] <= 2.0 * reference.drift(length)["E"]


LIB.swf_direct_mass.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_double,
                                ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]


def c_direct(b: float, l: float, theta, h: float = 1e-3):
    """``(status, body, fluid, d_matrix)`` from ``swf_direct_mass`` at the default tolerance."""
    theta = np.ascontiguousarray(theta, dtype=float)
    n, size = theta.size, theta.size + 3
    work = c_workspace(n + 1)
    body, fluid, d = np.full((size, size), np.nan), np.full((size, size), np.nan), np.full((n, size, size), np.nan)
    status = LIB.swf_direct_mass(b, l, n + 1, theta.ctypes.data, ADDED_MASS_TOL, h, work.ctypes.data, body.ctypes.data,
                                 fluid.ctypes.data, d.ctypes.data)
    return status, body, fluid, d


@pytest.mark.parametrize("b, l, theta", [(0.1, 1.1, [0.3]), (2.0, 2.1, [1.2]), (0.3, 1.3, [0.4, 0.3]),
                                         (0.01, 1.01, [0.5, -0.5]), (1.0, 1.5, [0.3, -0.5, 0.2])])
def test_the_c_direct_model_is_direct_inertia_s(b, l, theta):
    """The model outside the surrogate's box. Measured (scaled by sqrt(M_ii M_jj)): body parts 9e-17, fluid
    parts 2e-14, dM/dtheta 1.4e-11 (b = 0.01; the differences divide the solves' round-off, 2.4e-14, by
    12 h / 18 = 6.7e-4: 3.6e-11 at most), the bound for dM 1e-10, DirectInertia's own accuracy."""
    status, body, fluid, d = c_direct(b, l, theta)
    assert status == 0
    python = DirectInertia(Chain(b=b, l=l, n_links=len(theta) + 1)).evaluate(np.array(theta, dtype=float))
    diagonal = np.diag(python.body + python.fluid)
    scale = np.sqrt(np.outer(diagonal, diagonal))
    assert np.max(np.abs(body - python.body) / scale) <= 1e-14
    assert np.max(np.abs(fluid - python.fluid) / scale) <= 1e-12  # as the added mass (above)
    assert np.max(np.abs(d - python.d_matrix) / scale) <= 1e-10


def test_the_c_direct_model_refuses_contact_and_unresolved_shapes():
    """As DirectInertia: ContactError (3) where the links touch, at the shape or at a differencing shape (the
    first tried is theta + 2 h), ValueError "not resolved" (1) where the gap is too narrow to resolve."""
    chain = Chain(b=2.0, l=2.1, n_links=2)  # the links touch at 1.4911 rad
    for theta, h, status, error in [([1.5], 1e-3, 3, ContactError), ([1.47], 0.02, 3, ContactError),
                                    ([1.4905], 1e-3, 1, ValueError)]:
        assert c_direct(2.0, 2.1, theta, h)[0] == status
        with pytest.raises(error):
            DirectInertia(chain, h=h).evaluate(np.array(theta))
    assert c_direct(2.0, 2.1, [1.47], 1e-3)[0] == 0
    assert c_direct(0.1, 1.1, [np.nan])[0] == 2


LIB.swf_direct_model_new.restype = ctypes.c_void_p
LIB.swf_direct_model_new.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double, ctypes.c_double]
LIB.swf_direct_model_free.argtypes = [ctypes.c_void_p]
LIB.swf_direct_model_free.restype = None
LIB.swf_direct_model_status.argtypes = [ctypes.c_void_p]


@pytest.mark.slow
def test_the_kernel_steps_on_the_c_direct_model_as_on_the_python_one():
    """A bent start (theta1 = 0.6, T = 0.5) with direct solves everywhere: the kernel's mass callback is
    ``swf_direct_model_mass`` (its context the C model) instead of ``DirectInertia`` through Python. Measured:
    6.1e-11 of each state column's largest value (the step sequences differ: 101 right-hand sides against 86,
    the error estimates seeing dM's 1e-11 differences), 1.6 times faster."""
    b, k, theta = 0.1, [0.35], [0.6]
    python = Swimmer(b=b, k=k, surrogate=False)
    assert isinstance(python.model, DirectInertia)
    reference = simulate(python, python.state(theta=theta), t_end=0.5, dt_out=0.1)
    ours = Swimmer(b=b, k=k, surrogate=False)
    model = LIB.swf_direct_model_new(b, 1.1, 2, ADDED_MASS_TOL, 1e-3)
    assert model
    try:
        mass = _MASS_FN(ctypes.cast(LIB.swf_direct_model_mass, ctypes.c_void_p).value)
        library().swk_model_set_mass_callback(ours.kernel._ptr, mass, model)
        run = simulate(ours, ours.state(theta=theta), t_end=0.5, dt_out=0.1)
        assert LIB.swf_direct_model_status(model) == 0
    finally:
        library().swk_model_set_mass_callback(ours.kernel._ptr, ours.kernel._mass, None)
        LIB.swf_direct_model_free(model)
    assert np.max(np.abs(run.y - reference.y) / np.max(np.abs(reference.y), axis=0)) <= 1e-9


LIB.swf_contact_angle.restype = ctypes.c_double
LIB.swf_contact_angle.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_double]


@pytest.mark.parametrize("b, l", [(0.1, 1.1), (2.0, 2.1), (2.0, 1.1), (1.0, 1.5), (0.01, 1.01), (0.1, 3.0)])
def test_the_c_contact_angle_is_contact_angle_s_exactly(b, l):
    """The same bisection on the sign of the same clearance: the same bits."""
    assert LIB.swf_contact_angle(b, l, 1e-13) == contact_angle(b, l)
