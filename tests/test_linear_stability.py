"""Linearisation about the coast: Jacobian, closed form, spectrum structure, verdicts, linear reference.
(The ``swimmer stability`` command is tested in ``test_cli.py``.)"""

import numpy as np
import pytest

from swimmer.dynamics import Swimmer
from swimmer.linear import analyse, coast_data, jacobian, jacobian_parts, linear_reference
from swimmer.simulate import simulate


def fd_jacobian(swimmer: Swimmer, h: float = 1e-5) -> np.ndarray:
    """Central differences of the nonlinear right-hand side at the coast (reduced part)."""
    y = swimmer.state()
    m = 2 * swimmer.n + 3
    jac = np.empty((m, m))
    for i in range(m):
        e = np.zeros_like(y)
        e[i] = h
        jac[:, i] = (swimmer.rhs(0.0, y + e)[:m] - swimmer.rhs(0.0, y - e)[:m]) / (2 * h)
    return jac


@pytest.mark.parametrize("b, k", [(0.1, [0.35]), (0.5, [1.0]), (2.0, [0.3]), (0.2, [0.3, 0.6]), (0.3, [])])
def test_jacobian_matches_differences_of_the_nonlinear_equations(b, k):
    A = jacobian(coast_data(b, 1.1, len(k) + 1), k)
    assert np.max(np.abs(A - fd_jacobian(Swimmer(b, k)))) < 1e-8  # the differences' own error is ~1e-9


@pytest.mark.parametrize("b", [0.05, 0.3, 2.0, 4.0])
def test_rigid_ellipse_spectrum_matches_closed_form(b):
    m, J = b, b * (1 + b * b) / 4
    lam2 = (m + b * b) * (1 - b * b) / ((m + 1) * (J + (1 - b * b) ** 2 / 8))
    eig = analyse(jacobian(coast_data(b, 1.1, 1), [])).eigenvalues
    nonzero = eig[np.abs(eig) > 1e-12]
    assert np.allclose(nonzero**2, lam2, rtol=1e-12, atol=0)  # measured 2.9e-15 relative; |lam2| >= 0.36
    assert analyse(jacobian(coast_data(b, 1.1, 1), [])).stable == (b > 1)


def test_jacobian_is_affine_in_the_stiffnesses():
    data = coast_data(0.2, 1.1, 3)
    A0, Ak = jacobian_parts(data)
    k = np.array([0.4, 1.3])
    assert np.array_equal(jacobian(data, k), A0 + k[0] * Ak[0] + k[1] * Ak[1])
    assert np.max(np.abs(jacobian(data, k) - fd_jacobian(Swimmer(0.2, k)))) < 1e-8


@pytest.mark.parametrize("b, k", [(0.1, [0.35]), (0.1, [1.0]), (0.2, [0.3, 0.6])])
def test_spectrum_is_that_of_a_conservative_system(b, k):
    """One zero eigenvalue (the family of coast speeds), the rest in pairs lambda, -lambda."""
    eig = analyse(jacobian(coast_data(b, 1.1, len(k) + 1), k)).eigenvalues
    assert np.sum(np.abs(eig) < 1e-9) == 1
    for z in eig:
        assert np.min(np.abs(eig + z)) < 1e-9


@pytest.mark.parametrize("b, k, stable", [(0.1, [0.35], True), (0.1, [0.2], True), (0.1, [0.1], False),
                                          (0.1, [1.0], False), (0.2, [0.35], True), (0.2, [0.2], False)])
def test_verdicts(b, k, stable):
    result = analyse(jacobian(coast_data(b, 1.1, len(k) + 1), k))
    assert result.stable == stable
    margin = abs(result.max_real) if not stable else result.tolerance
    assert margin > 10 * result.tolerance or stable  # unstable points are far from the tolerance
    # and stable ones far inside it: the verdict does not hinge on the tolerance either way (measured:
    # stable |Re lambda| <= 8.2e-15 against tolerances >= 5.9e-7; unstable >= 1.9e5 tolerances)
    largest_real = float(np.max(np.abs(result.eigenvalues.real)))
    if stable:
        assert largest_real < result.tolerance / 10, (largest_real, result.tolerance)
    else:
        assert largest_real > 10 * result.tolerance, (largest_real, result.tolerance)


def test_dominant_mode_is_normalised_and_is_an_eigenvector():
    A = jacobian(coast_data(0.1, 1.1, 2), [0.35])
    result = analyse(A)
    assert result.frequency == pytest.approx(0.135307716, rel=1e-8, abs=0)  # measured 5.7e-10 relative
    largest = result.mode[np.argmax(np.abs(result.mode))]
    assert largest.real == pytest.approx(1.0, rel=0, abs=1e-15) and abs(largest.imag) < 1e-15  # measured 1 - 1.1e-16
    assert np.max(np.abs(A @ result.mode - 1j * result.frequency * result.mode)) < 1e-12


def test_nonlinear_runs_approach_the_linear_reference_quadratically():
    """At a stable point, a run from eta_e + eps d stays within C eps^2 of expm(A t) eps d over T = 80."""
    b, k = 0.1, [0.35]
    swimmer = Swimmer(b, k)
    A = jacobian(coast_data(b, 1.1, 2), k)
    mode = analyse(A).mode.real
    times = np.linspace(0.0, 80.0, 161)
    errors = []
    for eps in (2e-3, 1e-3, 5e-4):
        delta0 = eps * mode
        y0 = swimmer.state(theta=delta0[3:4], dtheta=delta0[4:5], u=1 + delta0[0], v=delta0[1], omega=delta0[2])
        run = simulate(swimmer, y0, 80.0, dt_out=0.5, rtol=1e-12)
        deviation = run.y.copy()
        deviation[:, 0] -= 1.0
        deviation[:, -3] -= times  # coast pose x = t
        linear = linear_reference(A, delta0, times)
        errors.append(np.max(np.abs(deviation - linear)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(np.abs(ratios - 4.0) < 0.4), (errors, ratios)
    assert errors[-1] < 60 * (5e-4) ** 2  # measured C = 48.5: the slow mode responds strongly
