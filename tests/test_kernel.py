"""The compiled motion kernel against its oracles: numpy's right-hand side and conserved quantities
(``oracle.py``, the code every run used before the kernel) and scipy's DOP853; its tables against
scipy's; its saved state (exact at random save points, refused when damaged or foreign)."""

import base64
import json
import math

import numpy as np
import pytest
from scipy.integrate import DOP853, solve_ivp

import oracle
from swimmer.model.control import HingeFeedback
from swimmer.model.defaults import PAPER_B, PAPER_K, PAPER_THETA1
from swimmer.motion import kernel, kernel_build
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import Stepper, simulate


def _states(swimmer: Swimmer, count: int, rng, spread: float = 0.5) -> list[np.ndarray]:
    """Random states with shapes inside the surrogate's box (when there is one) and any pose."""
    n, box = swimmer.n, getattr(swimmer.model, "half_width", 0.3)
    return [swimmer.state(theta=rng.uniform(-0.9, 0.9, n) * box, dtheta=rng.normal(0, spread, n),
                          u=1.0 + rng.normal(0, 0.1), v=rng.normal(0, 0.1), omega=rng.normal(0, 0.1),
                          pose=rng.normal(0, 2.0, 3)) for _ in range(count)]


SWIMMERS = {
    "1 link": lambda: Swimmer(0.3, []),
    "2 links": lambda: Swimmer(0.1, [0.35]),
    "3 links": lambda: Swimmer(0.2, [0.3, 0.5]),
    "2 links, constant torque": lambda: Swimmer(0.1, [0.35], torque=[0.02]),
    "3 links, feedback": lambda: Swimmer(0.2, [0.3, 0.3], torque=HingeFeedback(Kp=0.1, Kd=0.05, Kbeta=0.02,
                                                                                KOmega=0.01).law(2)),
    "2 links, torque function": lambda: Swimmer(0.1, [0.35], torque=lambda t, y: [0.01 * math.sin(t) - 0.1 * y[4]]),
    "4 links, direct solves": lambda: Swimmer(0.2, [0.3, 0.3, 0.3], method="bie:64"),
}


@pytest.mark.parametrize("name", SWIMMERS)
def test_the_right_hand_side_and_the_conserved_quantities_are_numpy_s(name):
    """At random states, to round-off (the kernel sums in another order than numpy's BLAS)."""
    swimmer = SWIMMERS[name]()
    states = _states(swimmer, 3 if "direct" in name else 20, np.random.default_rng(7))
    for y in states:
        expected = oracle.rhs(swimmer, 0.7, y)
        np.testing.assert_allclose(swimmer.rhs(0.7, y), expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    got, expected = swimmer.conserved(np.array(states)), oracle.conserved(swimmer, np.array(states))
    for field in ("E", "T_body", "T_fluid", "V", "px", "py", "h"):
        scale = np.abs(getattr(expected, field)).max() + np.abs(expected.E).max()
        np.testing.assert_allclose(getattr(got, field), getattr(expected, field), rtol=0, atol=1e-14 * scale)
    one = swimmer.conserved(states[0])
    assert isinstance(one.E, float) and one.E == got.E[0]


def test_the_tables_are_scipy_s():
    """``kernel_tables.h`` is what ``kernel_build`` writes from the installed scipy, and its hexadecimal
    floats are scipy's coefficients exactly."""
    from scipy.integrate._ivp import dop853_coefficients as coefficients

    text = (kernel_build.HERE / kernel_build.TABLES).read_text()
    assert text == kernel_build.tables_text()
    row = text.split("static const double SWK_B[12] = {")[1].split("}")[0]
    assert [float.fromhex(v) for v in row.split(",")] == coefficients.B.tolist()


def _scipy_path(swimmer: Swimmer, y0: np.ndarray, times: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """The run the way every run went before the kernel: scipy's DOP853 on numpy's right-hand side,
    relative to the initial pose (which is 0 here), sampled on its dense output."""
    solution = solve_ivp(lambda t, y: oracle.rhs(swimmer, t, y), (0.0, times[-1]), y0, method=DOP853, rtol=rtol,
                         atol=1e-2 * rtol, t_eval=times)
    return solution.y.T


RUNS = [(b, [k], [PAPER_THETA1]) for b in PAPER_B for k in PAPER_K] + [
    (0.1, [0.3, 0.3], [PAPER_THETA1, 0.0]), (0.2, [0.3, 0.3], [PAPER_THETA1, 0.0]),
    (0.2, [0.2, 0.5], [0.05, -0.08])]


@pytest.mark.parametrize("b, k, theta", RUNS)
def test_trajectories_agree_with_scipy_s_to_1e_9_over_t_80(b, k, theta):
    """The six paper runs and three three-link runs: every state entry within 1e-9 of its range over
    the run, and the energy and momenta conserved as well as scipy's path conserves them (the drift
    of each at most 10 % over scipy's, plus 1e-13 of E)."""
    swimmer = Swimmer(b, k)
    y0 = swimmer.state(theta=theta)
    run = simulate(swimmer, y0, 80.0, dt_out=0.05)
    expected = _scipy_path(swimmer, y0, run.t)
    scale = np.abs(expected).max(axis=0)
    assert (np.abs(run.y - expected).max(axis=0) <= 1e-9 * np.maximum(scale, 1e-300)).all()
    reference, E0 = oracle.conserved(swimmer, expected), run.conserved.E[0]
    for field in ("E", "px", "py", "h"):
        drift, allowed = (np.abs(getattr(c, field) - getattr(c, field)[0]).max() for c in (run.conserved, reference))
        assert drift <= 1.1 * allowed + 1e-13 * E0, field


def test_a_feedback_law_in_the_kernel_sees_the_inertial_heading():
    """The heading term of ``HingeFeedback`` acts on link 0's angle ``beta`` in the inertial frame: a
    start rotated by ``beta_ref`` with that reference is the unrotated start's motion, rotated."""
    law = dict(Kp=0.2, Kd=0.05, Kbeta=0.3, KOmega=0.1)
    plain = Swimmer(0.1, [0.35], torque=HingeFeedback(**law).law(1))
    turned = Swimmer(0.1, [0.35], torque=HingeFeedback(**law, beta_ref=0.6).law(1))
    a = simulate(plain, plain.state(theta=[0.1]), 10.0)
    b = simulate(turned, turned.state(theta=[0.1], pose=(0.0, 0.0, 0.6)), 10.0)
    np.testing.assert_allclose(b.y[:, :5], a.y[:, :5], rtol=0, atol=1e-10)  # (beta + 0.6 - 0.6: round-off)
    np.testing.assert_allclose(b.y[:, 7] - 0.6, a.y[:, 7], rtol=0, atol=1e-10)


def _saved(stepper: Stepper) -> bytes:
    return base64.b64decode(stepper.snapshot()["kernel"])


@pytest.mark.parametrize("name", ["2 links", "3 links, feedback", "2 links, torque function"])
def test_a_state_saved_at_random_points_continues_bit_for_bit(name):
    """Saved after random advances (inside a step, at its end, with and without its interpolant) and
    restored through JSON into a stepper that moved elsewhere, the run goes on with the same bits."""
    swimmer, rng = SWIMMERS[name](), np.random.default_rng(11)
    y0 = swimmer.state(theta=[0.1] + [0.0] * (swimmer.n - 1), pose=(1.0, -2.0, 0.7))
    for _ in range(4):
        stepper = Stepper(swimmer, y0, 1e-10)
        stepper.advance(rng.uniform(0.0, 6.0), land=bool(rng.integers(2)))
        if rng.integers(2):
            stepper.interpolate([stepper.t])
        snapshot = json.loads(json.dumps(stepper.snapshot()))
        times = stepper.t + np.cumsum(rng.uniform(0.001, 0.3, 40))
        first = stepper.sample(times)
        other = Stepper(swimmer, swimmer.state(theta=[0.05] + [0.0] * (swimmer.n - 1)), 1e-10)
        other.advance(rng.uniform(0.1, 3.0))
        other.restore(snapshot)
        assert np.array_equal(other.sample(times), first)
        assert other.nfev == stepper.nfev


def test_a_damaged_or_foreign_state_is_refused_and_changes_nothing():
    swimmer = Swimmer(0.1, [0.35])
    stepper = Stepper(swimmer, swimmer.state(theta=[0.1]), 1e-10)
    stepper.advance(1.0)
    good = stepper.snapshot()
    data = _saved(stepper)
    damaged = bytearray(data)
    damaged[100] ^= 1
    other_format = bytearray(data)
    other_format[8] = 7
    three = Swimmer(0.2, [0.3, 0.3])
    cases = {
        "it is damaged: its checksum does not match": bytes(damaged),
        "it is a state of format 7 of the motion kernel": bytes(other_format),
        "it is not a state of the motion kernel": b"junk" * 20,
        "it is of a state of length 10, and this solver's has 8": _saved(Stepper(three, three.state(), 1e-10)),
    }
    later = stepper.advance(2.0).copy()
    for message, blob in cases.items():
        snapshot = dict(good, kernel=base64.b64encode(blob).decode())
        with pytest.raises(kernel.SnapshotMismatch, match=message):
            stepper.restore(snapshot)
        assert np.array_equal(stepper.y, later) and stepper.t == 2.0
    with pytest.raises(kernel.SnapshotMismatch, match="saved with rtol=1e-10, and this solver has rtol=1e-08"):
        Stepper(swimmer, swimmer.state(theta=[0.1]), 1e-8).restore(good)
    stepper.restore(good)
    assert stepper.t == 1.0


def test_a_non_finite_torque_of_the_feedback_law_is_refused_with_the_message_of_python():
    swimmer = Swimmer(0.1, [0.35], torque=HingeFeedback(Kd=1.0).law(1))
    y = swimmer.state(theta=[0.1])
    y[swimmer.layout.dtheta] = math.inf
    with pytest.raises(ValueError, match=r"the torque function gave \[-inf\] at t=0.5: it must give 1 finite "
                                         r"values, one per hinge"):
        swimmer.rhs(0.5, y)


def test_a_restart_with_new_torques_costs_one_right_hand_side_and_lands():
    """The FMU's change of inputs: ``restart`` evaluates the right-hand side once; ``advance(land=True)``
    ends its last step on the communication point, so the state there is the step's own."""
    swimmer = Swimmer(0.1, [0.35], torque=[0.0])
    stepper = Stepper(swimmer, swimmer.state(theta=[0.1]), 1e-10)
    stepper.advance(1.0)
    before = stepper.nfev
    stepper.restart([0.01])
    assert stepper.nfev == before + 1
    stepper.advance(1.0125, land=True)
    assert stepper.step_end == 1.0125
