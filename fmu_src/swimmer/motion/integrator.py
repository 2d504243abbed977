"""Time integration of the swimmer with scipy's DOP853 (8th order, dense output).

``Stepper`` advances one trajectory to any later time (the FMU calls it once per communication
step, so its results do not depend on the step); ``simulate`` samples a whole run. After every
accepted step the contact margin (``geometry.ContactMonitor``) is checked; a contact is located
on the dense output by Brent's method. A contact, or a failure inside a step (the mass matrix
cannot be evaluated: links about to touch, the added mass not resolvable to its tolerance, an
integrator failure), stops the run with a ``SimulationError`` that says when and why and
carries what was computed up to then.

``simulate`` hands its samples on in fixed chunks as it goes (``SampleSink``, e.g. ``CsvWriter``),
so that a run that is interrupted or stopped has written what it computed; a ``Watchdog`` stops
a run that would take far longer than allowed, naming why it is slow.
"""

from __future__ import annotations

import base64
import ctypes
import math
import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from ..fluid.surrogate import DirectInertia, HybridInertia
from ..model.checks import check_positive, check_rtol, check_vector
from ..model.defaults import ATOL_RATIO, DT_OUT, RTOL
from ..model.geometry import ContactError
from ..tools import interrupts
from . import kernel
from .equations import Swimmer
from .trajectory import SampleSink, Trajectory

CHUNK = 64  #: samples per chunk handed on by ``simulate`` (fixed, so that the results do not depend on timing)


class SimulationError(RuntimeError):
    """A run stopped early. ``time`` is when; ``kind`` is ``"contact"`` (links touched),
    ``"integrator"`` (the integrator or the mass matrix failed) or ``"stalled"`` (the ``Watchdog``
    stopped it); ``trajectory`` holds the samples up to then (or ``None``)."""

    def __init__(self, message: str, time: float, trajectory: "Trajectory | None" = None, kind: str = "integrator"):
        super().__init__(message)
        self.time = time
        self.trajectory = trajectory
        self.kind = kind


class Stalled(Exception):
    """Raised by ``Watchdog.check`` inside a step: the run would take too long."""


class Watchdog:
    """A wall-clock limit on a run from ``t0`` to ``t_end``.

    ``check(t)`` (at every right-hand side) raises ``Stalled`` once the run has used ``max_seconds``,
    or earlier, after ``GRACE`` seconds, when the rate so far says that reaching ``t_end`` would take
    longer than ``max_seconds`` in all. (It is called between evaluations, so a single evaluation
    that takes longer, minutes for 12 links, is not cut short.)
    """

    GRACE = 10.0  #: seconds before the rate is judged

    def __init__(self, max_seconds: float, t0: float, t_end: float):
        self.max_seconds = check_positive("max_seconds", max_seconds)
        self.t0, self.t_end = float(t0), float(t_end)
        self.started = time.perf_counter()

    def check(self, t: float) -> None:
        """Raise ``Stalled`` if the run is, or would be, over its limit (see the class docstring)."""
        elapsed = time.perf_counter() - self.started
        if elapsed < min(self.GRACE, self.max_seconds):
            return
        done = t - self.t0
        total = elapsed * (self.t_end - self.t0) / done if done > 0 else math.inf
        if elapsed >= self.max_seconds or total > self.max_seconds:
            estimate = "no step finished yet" if done <= 0 else f"at this rate t={self.t_end:g} needs {total:.3g} s"
            raise Stalled(f"after {elapsed:.0f} s of wall clock the run is at t={t:.6g}; {estimate}, over the "
                          f"limit of {self.max_seconds:g} s")


class Stepper:
    """One trajectory of ``swimmer`` from ``y0`` at ``t0``, advanced on demand by the compiled kernel.

    The kernel (``swimmer.motion.kernel``) integrates with DOP853 as scipy defines it, relative to
    the initial pose ``(x0, y0, beta0)`` and mapped back on output, so a translated or rotated start
    gives bit-for-bit the same shape and velocity history, and the pose moved by exactly that rigid
    motion (the model's symmetry). A step's interpolant is computed only when a time inside the step
    is asked for.

    Parameters
    ----------
    swimmer : Swimmer
    y0 : array_like, shape (2n+6,)
        Initial state.
    rtol : float
        Relative tolerance of DOP853 (absolute tolerance ``ATOL_RATIO * rtol``).
    t0 : float
        Initial time.
    first_step : float, optional
        The integrator's first step size (default: scipy's estimate, one more right-hand side
        evaluation).

    ``watchdog`` (a ``Watchdog``) and ``progress`` (a callable of the time) may be set at any time
    (default ``None``): both are called after every ``BATCH`` steps, and before every direct fluid
    solve (which may take seconds), so that a run that would take too long stops, and a progress bar
    moves even within one long step. ``advance_seconds`` (default ``None``), if set, is a wall-clock
    limit of each ``advance`` or ``sample`` that has to step: each gets a ``Watchdog`` of its own (the
    FMU's limit of one ``fmi2DoStep``).
    """

    BATCH = 32  #: steps the kernel takes between the watchdog's checks

    def __init__(self, swimmer: Swimmer, y0, rtol: float = RTOL, t0: float = 0.0, first_step: float | None = None):
        self.swimmer = swimmer
        self.watchdog: Watchdog | None = None
        self.progress: Callable[[float], None] | None = None
        self.advance_seconds: float | None = None
        self.rtol = check_rtol(rtol)
        self._size = swimmer.layout.size
        y0 = check_vector("initial state", y0, self._size)
        value, pair = swimmer.clearance(y0)
        if value <= 0.0:
            raise ValueError(f"initial shape has links {pair[0]} and {pair[1]} touching or overlapping")
        self.t, self.y = float(t0), y0
        self._model = swimmer.kernel
        self._model.set_torque(swimmer.torque)
        self._solver = kernel.KernelSolver(self._model)
        self._swk_sample = kernel.library().swk_sample
        self._interpolated: tuple = (-1, {})  # (nfev, {time: state}) of the last interpolate
        self._start(first_step)

    def _start(self, first_step: float | None) -> None:
        """Start the kernel's solver at ``(t, y)``."""
        y = np.ascontiguousarray(self.y, dtype=float)
        code = kernel.library().swk_solver_start(self._solver.ptr, self._model._ptr, self.rtol, ATOL_RATIO * self.rtol,
                                                 self.t, y.ctypes.data, first_step or 0.0)
        if code:
            err = self._model.error(code)
            if not isinstance(err, Exception):
                raise err
            raise SimulationError(f"the integrator could not start at t={self.t:.10g}: {err}", self.t) from err

    def restart(self, torque) -> None:
        """Go on from ``(t, y)`` with new hinge torques (``n`` constant values): the integrator starts
        again there (one right-hand side evaluation), with the step size it would have taken next."""
        self.swimmer.torque = check_vector("torque", torque, self.swimmer.n)
        self._model.set_torque(self.swimmer.torque)
        self._start(self.next_step)

    def _tick(self) -> None:
        t = kernel.library().swk_solver_time(self._solver.ptr)
        if self.watchdog is not None:
            self.watchdog.check(t)
        if self.progress is not None:
            self.progress(t)

    def _stall_cause(self) -> str:
        """Why the run is slow, for the watchdog's message."""
        model, n = self.swimmer.model, self.swimmer.n
        if isinstance(model, HybridInertia) and model.direct_calls:
            return (f"the shape left the added-mass surrogate's box |theta| <= {model.half_width:.4g} rad, and every "
                    f"right-hand side there needs direct fluid solves ({model.direct_calls} so far); a wider box "
                    "(theta range) avoids them")
        if isinstance(model, DirectInertia):
            return (f"every right-hand side needs {1 + 4 * n} direct fluid solves ({model.method}, {n + 1} links; "
                    "the surrogate serves 2 and 3 links with the automatic 'bie')")
        return (f"the integrator's step size is {self.next_step:.3g} (a/U): the motion has a time scale that "
                "short (stiff springs, a large velocity, or links about to touch)")

    @property
    def next_step(self) -> float:
        """The step size the integrator would try next."""
        return kernel.library().swk_solver_next_step(self._solver.ptr)

    @property
    def step_end(self) -> float:
        """End of the integrator's last accepted step: ``interpolate`` serves times up to it."""
        return kernel.library().swk_solver_time(self._solver.ptr)

    @property
    def nfev(self) -> int:
        """Right-hand side evaluations so far."""
        return kernel.library().swk_solver_nfev(self._solver.ptr)

    def _solver_state(self) -> tuple[float, np.ndarray]:
        """The kernel's time and (absolute) state: the end of its last step."""
        out = np.empty(self._size)
        t = kernel.library().swk_solver_state(self._solver.ptr, self._model._ptr, out.ctypes.data)
        return t, out

    def interpolate(self, times) -> np.ndarray:
        """States at ``times`` (non-decreasing, within the last accepted step, ``t <= times <= step_end``)
        from its interpolant, shape ``(len(times), 2n+6)``; nothing is integrated and nothing moves.

        Row ``i`` is bit-identical to the state ``advance(times[i])`` would compute (the same kernel
        function gives both), so a caller may compute outputs for coming samples in one batch.
        """
        times = np.ascontiguousarray(times, dtype=float)
        if times.size == 0 or times.min() < self.t or times.max() > self.step_end or (np.diff(times) < 0).any():
            raise ValueError(f"interpolate serves non-decreasing times within the last step [{self.t}, "
                             f"{self.step_end}]")
        out = self._sample(times, math.inf, steps=0)
        self._interpolated = (self.nfev, dict(zip(times.tolist(), out, strict=True)))  # advance reuses them
        return out

    def snapshot(self) -> dict:
        """The whole integrator state (JSON-serialisable, exact on a round trip): the stepper's time
        and state, and the kernel's solver state (base64 of its bytes: a format number and a CRC-32).
        ``restore`` of it continues the trajectory bit for bit, whatever was done in between."""
        return {"t": self.t, "y": self.y.tolist(), "kernel": base64.b64encode(self._solver.save()).decode("ascii")}

    def restore(self, snapshot: dict) -> None:
        """Return to a state taken by ``snapshot`` (of a stepper of the same swimmer and tolerance).

        Raises ``ValueError`` (``kernel.SnapshotMismatch``), changing nothing, for a snapshot of another
        state length, format or tolerance, or a damaged one.
        """
        reason = snapshot_mismatch(snapshot, self._size, self.rtol)
        if reason:
            raise kernel.SnapshotMismatch(f"cannot restore the integrator's state: {reason}")
        self._solver.load(base64.b64decode(snapshot["kernel"]), self.rtol)
        self.t, self.y = float(snapshot["t"]), np.array(snapshot["y"], dtype=float)
        self._interpolated = (-1, {})

    def advance(self, t_end: float, land: bool = False) -> np.ndarray:
        """Integrate to ``t_end >= t`` and return the state there (shape ``(2n+6,)``).

        ``land``: no step goes beyond ``t_end`` (the last one ends on it), as where the torques change
        there (the FMU's inputs); by default the steps go on past it, and ``t_end`` is interpolated.

        Raises
        ------
        SimulationError
            On contact between links, if the mass matrix or the integrator fails, or when the
            ``watchdog`` stops the run. (A shape outside the surrogate's box goes on with direct
            solves: ``surrogate.HybridInertia``.)
        """
        t_end = float(t_end)
        if t_end < self.t:
            raise ValueError(f"cannot advance backwards from t={self.t} to t={t_end}")
        if t_end == self.t:
            return self.y
        nfev, known = self._interpolated
        if not land and t_end in known and nfev == self.nfev:  # (no step or restart since interpolate)
            self.t, self.y = t_end, known[t_end].copy()
            return self.y
        self._sample_checked(np.array([t_end]), land)
        return self.y

    def sample(self, times, land: bool = False) -> np.ndarray:
        """The states at ``times`` (increasing, after ``t``), shape ``(len(times), 2n+6)``; the stepper
        is then at the last of them. ``land``: no step goes beyond the last time.

        Raises ``SimulationError`` as ``advance`` does; its ``samples`` are the rows computed before
        the stop (``(times, states)``), and the stepper is at the stop.
        """
        times = np.ascontiguousarray(times, dtype=float)
        if times.size == 0 or times[0] < self.t or (times[1:] <= times[:-1]).any():
            raise ValueError(f"sample needs increasing times from t={self.t} on")
        return self._sample_checked(times, land)

    def _sample_checked(self, times: np.ndarray, land: bool) -> np.ndarray:
        """``sample`` of times already checked."""
        saved = self.watchdog
        if self.advance_seconds is not None:
            self.watchdog = Watchdog(self.advance_seconds, self.t, times[-1])
        try:
            out = self._sample(times, times[-1] if land else math.inf, self.BATCH)
        finally:
            self.watchdog = saved
        self.t, self.y = float(times[-1]), out[-1].copy()
        return out

    def _sample(self, times: np.ndarray, t_bound: float, steps: int) -> np.ndarray:
        model = self._model
        out = np.empty((len(times), self._size))
        filled = ctypes.c_int(0)
        # only while this stepper steps (not in the conserved quantities, say); restored, not cleared, since
        # the contact search samples the interpolant from inside a stepping call
        saved, model.hook = model.hook, self._tick
        try:
            return self._step_through(model, times, out, filled, t_bound, steps)
        finally:
            model.hook = saved

    def _step_through(self, model, times, out, filled, t_bound: float, steps: int) -> np.ndarray:
        arguments = (self._solver.ptr, model._ptr, len(times), times.ctypes.data, out.ctypes.data, t_bound, steps,
                     ctypes.byref(filled))
        while True:
            code = self._swk_sample(*arguments)
            if code == kernel.OK:
                return out
            try:
                if code == kernel.MORE:
                    self._tick()
                elif code == kernel.CHECK:
                    self._check_events()
                elif steps == 0 and code == kernel.BAD_TIME:
                    raise ValueError("interpolate serves times within the last step only")
                else:
                    self._fail(code)
            except Stalled as err:
                stop = self._stopped(f"stopped by the watchdog: {err}: {self._stall_cause()}", "stalled")
                stop.samples = (times[: filled.value], out[: filled.value])
                raise stop from None
            except BaseException as err:  # (SimulationError, or an interrupt: the caller keeps what was computed)
                err.samples = (times[: filled.value], out[: filled.value])
                raise

    def _stopped(self, message: str, kind: str) -> SimulationError:
        """The stepper put at the kernel's time (the start of the step that failed), and the error."""
        self.t, self.y = self._solver_state()
        return SimulationError(message.format(t=self.t), self.t, kind=kind)

    def _fail(self, code: int) -> None:
        if code == kernel.TOO_SMALL:
            raise self._stopped("integrator failed at t={t:.10g}: Required step size is less than spacing between "
                                "numbers.", "integrator")
        err = self._model.error(code)
        if isinstance(err, Stalled):
            raise err
        if not isinstance(err, Exception):  # an interrupt, from a callback
            raise err
        kind = "contact" if isinstance(err, ContactError) else "integrator"
        what = "links touch" if kind == "contact" else "the right-hand side (mass matrix or torques) failed"
        raise self._stopped(f"{what} in the step after t={{t:.10g}}: {err}", kind) from err

    def _clearance(self, y: np.ndarray) -> float:
        return self.swimmer.clearance(y)[0]

    def _check_events(self) -> None:
        t_new, y_new = self._solver_state()
        if self._clearance(y_new) > 0.0:
            return
        t_old = kernel.library().swk_solver_step_start(self._solver.ptr)

        def at(t: float) -> np.ndarray:
            return self._sample(np.array([t]), math.inf, steps=0)[0]

        t_hit = brentq(lambda t: self._clearance(at(t)), t_old, t_new, xtol=1e-12)
        y_hit = at(t_hit)
        self.t, self.y = t_hit, y_hit
        _, pair = self.swimmer.clearance(y_hit)
        theta = self.swimmer.split(y_hit)[1]
        angles = ", ".join(f"theta{i + 1}={v:.6g}" for i, v in enumerate(theta))
        raise SimulationError(f"links {pair[0]} and {pair[1]} touch at t={t_hit:.10g} ({angles} rad)", t_hit,
                              kind="contact")


def snapshot_mismatch(snapshot, size: int, rtol: float) -> str | None:
    """Why a ``Stepper`` of a state of ``size`` entries and tolerance ``rtol`` cannot restore ``snapshot``
    (``Stepper.snapshot``), or ``None`` if it can."""
    if not isinstance(snapshot, dict) or set(snapshot) != {"t", "y", "kernel"}:
        return "it is not a snapshot of the integrator"
    if not isinstance(snapshot["y"], list):
        return "it is not a snapshot of the integrator"
    if len(snapshot["y"]) != size:
        return f"it is of a state of length {len(snapshot['y'])}, this stepper's is {size}"
    try:
        data = base64.b64decode(snapshot["kernel"], validate=True)
    except (TypeError, ValueError):
        return "its solver state is not base64"
    return kernel.state_mismatch(data, size, rtol)


def output_times(t_end: float, dt_out: float) -> np.ndarray:
    """``0, dt_out, 2 dt_out, ..`` up to and including ``t_end`` (which is always the last sample)."""
    t_end = check_positive("t_end", t_end)
    dt_out = check_positive("dt_out", dt_out)
    count = int(math.floor(t_end / dt_out + 1e-9))
    if count > 10_000_000:
        raise ValueError(f"t_end / dt_out = {t_end / dt_out:.3g} samples is too many (at most 1e7)")
    times = dt_out * np.arange(count + 1)
    return times if math.isclose(times[-1], t_end, rel_tol=1e-12) else np.append(times, t_end)


def simulate(swimmer: Swimmer, y0, t_end: float, dt_out: float = DT_OUT, rtol: float = RTOL,
             sink: SampleSink | None = None, max_seconds: float | None = None,
             progress: Callable[[float], None] | None = None) -> Trajectory:
    """Integrate from ``y0`` at ``t = 0`` to ``t_end`` and sample every ``dt_out``.

    ``sink`` receives the samples in consecutive chunks of ``CHUNK`` (the last one shorter) as they
    are computed, and on any exit, an interrupt included, what is left; the trajectory returned is
    those chunks joined. ``max_seconds``: a ``Watchdog`` limit (default none). ``progress`` is
    called with the time reached, at every right-hand side evaluation (``Stepper.progress``).

    Raises
    ------
    SimulationError
        If the run stops early; its ``trajectory`` holds the samples up to the stop (the last
        sample being the stopping point).
    """
    times = output_times(t_end, dt_out)
    try:
        stepper = Stepper(swimmer, y0, rtol)
    except SimulationError as err:  # it could not start: the run is its initial state
        first = np.asarray(y0, dtype=float)[None, :]
        err.trajectory = Trajectory(times[:1], first, swimmer.conserved(first), swimmer.n, 0, swimmer.layout.work)
        if sink is not None:
            sink(err.trajectory)
        raise
    if max_seconds is not None:
        stepper.watchdog = Watchdog(max_seconds, 0.0, times[-1])
    stepper.progress = progress
    chunks: list[Trajectory] = []

    def hand_on(t: np.ndarray, y: np.ndarray) -> None:
        if len(t):
            chunk = Trajectory(t, y, swimmer.conserved(y), swimmer.n, stepper.nfev, swimmer.layout.work)
            with interrupts.held():  # handed on whole, or not at all
                chunks.append(chunk)
                if sink is not None:
                    sink(chunk)

    for first in range(0, len(times), CHUNK):
        chunk = times[first : first + CHUNK]
        try:
            states = stepper.sample(chunk)
        except SimulationError as err:
            done, rows = err.samples
            hand_on(np.append(done, err.time), np.vstack([rows, stepper.y]))
            err.trajectory = Trajectory.concatenate(chunks)
            raise
        except BaseException as err:  # an interrupt (KeyboardInterrupt, SystemExit) keeps what was computed
            samples = getattr(err, "samples", None)
            if samples is not None:
                hand_on(*samples)
            raise
        hand_on(chunk, states)
    return Trajectory.concatenate(chunks)
