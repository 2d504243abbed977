"""The compiled motion kernel (``kernel.c``) seen from Python: a swimmer's equations, and a DOP853 solver of them.

``KernelModel`` hands a ``Swimmer``'s stiffnesses, its hinge torques and its model of ``M(Theta)``
to the kernel: the Chebyshev surrogate's series (``surrogate.ChebyshevInertia.series``, evaluated in
C inside its box), and a callback to the model itself for shapes outside the box, or for models
without a series (the direct fluid solves stay in Python). ``KernelSolver`` holds one trajectory's
solver state, owned by the kernel: saved and restored as the kernel's bytes (a format number, and
a CRC-32 that refuses a damaged state). ``swimmer.motion.integrator.Stepper`` drives them.

A callback's exception (an interrupt too) is kept and raised again once the kernel has returned;
the kernel's own refusals come back as codes, worded here (``KernelModel.error``).
"""

from __future__ import annotations

import ctypes
import math
import struct
import weakref
import zlib
from collections.abc import Callable
from functools import lru_cache

import numpy as np

from ..fluid.surrogate import ChebyshevInertia, HybridInertia, RigidInertia
from ..model.control import FeedbackLaw
from . import kernel_build

OK, MORE, CHECK, CALLBACK, NOT_SPD, TORQUE, TOO_SMALL, OUTSIDE, BAD_STATE, BAD_TIME = range(10)
STATE_MAGIC, STATE_FORMAT = 0x4B575753, 1  #: ``kernel.c``'s serialised state: its first two numbers

_double_p = ctypes.POINTER(ctypes.c_double)
_MASS_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, _double_p, _double_p, _double_p, _double_p)
_TORQUE_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, _double_p, _double_p)
_P, _I, _D, _L = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_int64
_SIGNATURES = {
    "swk_model_new": (_P, [_I, _P, _I]),
    "swk_model_free": (None, [_P]),
    "swk_model_set_series": (_I, [_P, _I, _D, _D, _P, _P]),
    "swk_model_set_mass_callback": (None, [_P, _MASS_FN, _P]),
    "swk_model_set_torque_none": (None, [_P]),
    "swk_model_set_torque_constant": (None, [_P, _P]),
    "swk_model_set_torque_feedback": (None, [_P, _P, _P]),
    "swk_model_set_torque_callback": (None, [_P, _TORQUE_FN]),
    "swk_model_error_time": (_D, [_P]),
    "swk_model_error_values": (_double_p, [_P]),
    "swk_rhs": (_I, [_P, _D, _P, _P]),
    "swk_conserved": (_I, [_P, _I, _P, _P]),
    "swk_solver_start": (_I, [_P, _P, _D, _D, _D, _P, _D]),
    "swk_sample": (_I, [_P, _P, _I, _P, _P, _D, _I, ctypes.POINTER(_I)]),
    "swk_solver_state": (_D, [_P, _P, _P]),
    "swk_solver_time": (_D, [_P]),
    "swk_solver_step_start": (_D, [_P]),
    "swk_solver_next_step": (_D, [_P]),
    "swk_solver_nfev": (_L, [_P]),
    "swk_solver_steps": (_L, [_P]),
    "swk_solver_bytes": (_I, []),
    "swk_state_length": (_I, [_I]),
    "swk_state_save": (_I, [_P, _P]),
    "swk_state_load": (_I, [_P, _P, _I, _I, _D]),
}


@lru_cache(maxsize=None)
def library() -> ctypes.CDLL:
    """The kernel's shared library (built first if it is missing, see ``kernel_build``)."""
    lib = ctypes.CDLL(str(kernel_build.library_path()))
    for name, (result, arguments) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = result, arguments
    return lib


def _address(array: np.ndarray) -> int:
    return array.ctypes.data


def _packed_series(series: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's two series from ``ChebyshevInertia.series()``: ``(M, dM/dtheta_1..n)`` and ``(body,
    fluid)``, each matrix as its upper triangle row by row (``M`` symmetric)."""
    size = n + 3
    rows, cols = np.triu_indices(size)
    total = series[..., 0, :, :] + series[..., 1, :, :]
    rhs = np.concatenate([total[..., None, :, :], series[..., 2:, :, :]], axis=-3)[..., rows, cols]
    return np.ascontiguousarray(rhs), np.ascontiguousarray(series[..., :2, rows, cols])


class KernelModel:
    """A swimmer's equations in the kernel: its chain, springs and ``M(Theta)`` (see the module docstring).

    ``hook`` (default ``None``), if set, is called before every callback to the Python model: the
    ``Stepper`` checks its watchdog there, since such a call (a direct fluid solve) can take long.
    """

    def __init__(self, swimmer):
        lib = library()
        self.n, self.size, self.model = swimmer.n, swimmer.layout.size, swimmer.model
        self._torques = swimmer.torques  # (checks what a torque function gives: the messages are Swimmer's)
        k = np.ascontiguousarray(swimmer.k, dtype=float)
        self._ptr = lib.swk_model_new(self.n, _address(k), int(swimmer.layout.work))
        if not self._ptr:
            raise MemoryError("the motion kernel could not allocate a model")
        weakref.finalize(self, lib.swk_model_free, self._ptr)
        self.pending: BaseException | None = None
        self.hook: Callable[[], None] | None = None
        self._set_series(lib)
        self._mass = _MASS_FN(self._mass_callback)  # (kept: the kernel holds only its address)
        lib.swk_model_set_mass_callback(self._ptr, self._mass, None)
        self._torque_fn = None
        self.torque = None

    def _set_series(self, lib) -> None:
        model = self.model
        surrogate = model.surrogate if isinstance(model, HybridInertia) else model
        if isinstance(surrogate, ChebyshevInertia):
            # the surrogate's box is contact-free (ChebyshevInertia checks it when built): no contact check inside
            rhs, parts = _packed_series(surrogate.series(), self.n)
            degree, half_width, free = surrogate.degree, surrogate.half_width, surrogate.half_width
        elif isinstance(model, RigidInertia):
            value = model.evaluate(np.zeros(0))
            rhs, parts = _packed_series(np.stack([value.body, value.fluid]), 0)
            degree, half_width, free = 0, 0.0, math.inf
        else:
            return  # every evaluation calls back; every step is checked for contact
        self._series = (rhs, parts)
        if lib.swk_model_set_series(self._ptr, degree, half_width, free, _address(rhs), _address(parts)):
            raise MemoryError("the motion kernel could not hold the surrogate's series")

    def set_torque(self, torque) -> None:
        """The hinge torques: ``None``, ``n`` constant values, a ``FeedbackLaw`` (evaluated in C) or any
        other function ``f(t, y)`` (called back, with the full state ``y``)."""
        lib = library()
        self.torque = torque
        if torque is None or self.n == 0:
            lib.swk_model_set_torque_none(self._ptr)
        elif isinstance(torque, FeedbackLaw):
            law = torque.feedback
            self._gains = np.array([law.Kp, law.Kd, law.Kbeta, law.KOmega, law.beta_ref])
            self._reference = np.array(torque.theta_ref, dtype=float)
            lib.swk_model_set_torque_feedback(self._ptr, _address(self._gains), _address(self._reference))
        elif callable(torque):
            self._torque_fn = _TORQUE_FN(self._torque_callback)
            lib.swk_model_set_torque_callback(self._ptr, self._torque_fn)
        else:
            self._constant = np.ascontiguousarray(torque, dtype=float)
            lib.swk_model_set_torque_constant(self._ptr, _address(self._constant))

    # -- callbacks (run inside the kernel: they must not raise) --------------------------------------

    def _mass_callback(self, _context, theta_p, body_p, fluid_p, d_matrix_p) -> int:
        try:
            if self.hook is not None:
                self.hook()
            n, size = self.n, self.n + 3
            theta = np.ctypeslib.as_array(theta_p, (n,)).copy() if n else np.zeros(0)
            value = self.model.evaluate(theta)
            np.ctypeslib.as_array(body_p, (size * size,))[:] = np.ravel(value.body)
            np.ctypeslib.as_array(fluid_p, (size * size,))[:] = np.ravel(value.fluid)
            if n:
                np.ctypeslib.as_array(d_matrix_p, (n * size * size,))[:] = np.ravel(value.d_matrix)
            return 0
        except BaseException as err:  # noqa: BLE001 (kept, and raised again when the kernel returns)
            self.pending = err
            return 1

    def _torque_callback(self, t, y_p, tau_p) -> int:
        try:
            y = np.ctypeslib.as_array(y_p, (self.size,)).copy()
            np.ctypeslib.as_array(tau_p, (self.n,))[:] = self._torques(t, y)
            return 0
        except BaseException as err:  # noqa: BLE001 (as above)
            self.pending = err
            return 1

    # -- evaluations --------------------------------------------------------------------------------

    def error(self, code: int) -> BaseException:
        """The exception for a kernel's error ``code`` (a callback's own, or the kernel's worded)."""
        lib = library()
        values = lib.swk_model_error_values(self._ptr)
        if code == CALLBACK:
            err, self.pending = self.pending, None
            return err if err is not None else RuntimeError("a callback of the motion kernel failed")
        if code == NOT_SPD:
            theta = [values[i] for i in range(self.n)]
            return np.linalg.LinAlgError(f"mass matrix not positive definite at theta={theta}")
        if code == TORQUE:
            tau, t = [values[i] for i in range(self.n)], lib.swk_model_error_time(self._ptr)
            return ValueError(f"the torque function gave {tau} at t={t:.10g}: it must give {self.n} finite values, "
                              "one per hinge")
        if code == OUTSIDE:
            return ValueError("the shape left the added-mass surrogate's box, and the model has no evaluation there")
        return RuntimeError(f"the motion kernel failed (code {code})")

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """``dy/dt`` at ``(t, y)`` (shape ``(size,)``; the pose of ``y`` in the inertial frame)."""
        y = np.ascontiguousarray(y, dtype=float)
        out = np.empty(self.size)
        code = library().swk_rhs(self._ptr, float(t), _address(y), _address(out))
        if code:
            raise self.error(code)
        return out

    def conserved(self, states: np.ndarray) -> np.ndarray:
        """``E, T_body, T_fluid, V, px, py, h`` of each row of ``states`` ``(samples, size)``: ``(samples, 7)``."""
        states = np.ascontiguousarray(states, dtype=float)
        out = np.empty((len(states), 7))
        code = library().swk_conserved(self._ptr, len(states), _address(states), _address(out))
        if code:
            raise self.error(code)
        return out


class SnapshotMismatch(ValueError):
    """A saved solver state that this solver cannot continue from; the message says why."""


def state_mismatch(data: bytes, size: int, rtol: float) -> str | None:
    """Why a solver of ``size`` state entries and tolerance ``rtol`` cannot continue from the saved
    state ``data``, or ``None`` if it can (``kernel.c``'s ``swk_state_load`` says the same)."""
    if not isinstance(data, bytes) or len(data) < 48 or struct.unpack_from("<Q", data, 0)[0] != STATE_MAGIC:
        return "it is not a state of the motion kernel"
    if struct.unpack_from("<Q", data, 8)[0] != STATE_FORMAT:
        return (f"it is a state of format {struct.unpack_from('<Q', data, 8)[0]} of the motion kernel, and this "
                f"kernel reads format {STATE_FORMAT}")
    if len(data) != library().swk_state_length(size) or struct.unpack_from("<Q", data, len(data) - 8)[0] != \
            zlib.crc32(data[:-8]):
        saved = struct.unpack_from("<Q", data, 16)[0]
        if saved != size and len(data) == library().swk_state_length(saved):
            return f"it is of a state of length {saved}, and this solver's has {size}"
        return "it is damaged: its checksum does not match its contents"
    saved_rtol = struct.unpack_from("<d", data, 32)[0]
    if saved_rtol != rtol:
        return f"it was saved with rtol={saved_rtol!r}, and this solver has rtol={rtol!r}"
    return None


class KernelSolver:
    """The kernel's DOP853 state of one trajectory of ``model`` (a ``KernelModel``)."""

    def __init__(self, model: KernelModel):
        lib = library()
        self.model = model
        self._buffer = ctypes.create_string_buffer(lib.swk_solver_bytes())
        self.ptr = ctypes.addressof(self._buffer)

    def save(self) -> bytes:
        """The solver's state as the kernel's bytes (exact; the same on every platform)."""
        lib = library()
        out = ctypes.create_string_buffer(lib.swk_state_length(self.model.size))
        length = lib.swk_state_save(self.ptr, out)
        return out.raw[:length]

    def load(self, data: bytes, rtol: float) -> None:
        """Return to a state ``save`` gave. Raises ``SnapshotMismatch`` (changing nothing) when
        ``state_mismatch`` gives a reason."""
        reason = state_mismatch(data, self.model.size, rtol)
        if reason or library().swk_state_load(self.ptr, data, len(data), self.model.size, rtol):
            raise SnapshotMismatch(f"cannot restore the integrator's state: {reason or 'the kernel refused it'}")
