"""The pythonfmu (0.7.x) co-simulation slave: a thin adapter from FMI calls to the physics core.

One class serves every chain length; ``build.py`` generates a two-line subclass per FMU
(``Swimmer1``, ``Swimmer2``, ..) that fixes ``N_LINKS``. The physics is all in ``swimmer``:
``exit_initialization_mode`` builds a ``swimmer.Swimmer`` and a ``swimmer.simulate.Stepper``,
``do_step`` advances that one trajectory to the end of the communication step (so the results do
not depend on the steps a host chooses), and the FMU state is the stepper's whole snapshot.
The outputs that cost most per step (energies, momenta, link poses) are computed for the host's
coming communication points inside the integrator's current step in one batch (``_look_ahead``).

Errors. pythonfmu 0.7.0 turns any exception in a slave method into ``fmi2Fatal`` and has no way
to return ``fmi2Error``; returning ``False`` from ``do_step`` gives ``fmi2Discard``, which fmpy's
``simulate_fmu`` takes as a request to stop and reports as a normal, shorter result. So every
failure here raises: the host sees a failed call, never a silent stop. Before raising, the
slave logs the reason (status error, a category of ``interface.LOG_CATEGORIES``) and, since
pythonfmu forwards log messages only when the host turned debug logging on, also prints it to
standard error. The instance stays usable: ``fmi2Reset``, ``fmi2SetFMUstate`` and
``fmi2FreeInstance`` work after an error (see ``_fail`` for what that takes).
"""

from __future__ import annotations

import logging
import math
import os
import sys
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, where the host has not loaded it yet

import numpy as np  # noqa: E402
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String  # noqa: E402
from pythonfmu.enums import Fmi2Status  # noqa: E402

import swimmer  # noqa: E402
from swimmer.dynamics import Swimmer  # noqa: E402
from swimmer.geometry import link_poses  # noqa: E402
from swimmer.inertia_model import tree_digest  # noqa: E402
from swimmer.simulate import SimulationError, Stepper  # noqa: E402

from . import interface  # noqa: E402
from .interface import LOG_CATEGORIES, STEP_SIZE, STOP_TIME  # noqa: E402

# pythonfmu 0.7.0's wrapper releases its references to the slave instance, its log queue and its
# class once when a call raises, and again when the instance is reset or freed. Without an extra
# reference per failure, a few failures followed by fmi2Reset crash the host (seen: segmentation
# fault after about 2 of them; 300 in a row are fine with this list).
_FAILED_INSTANCES: list = []

_MAX_AHEAD = 64  #: most communication points whose outputs one batch computes


class SwimmerFMUError(RuntimeError):
    """A failed FMI call; the message says what happened."""


# the code this process runs, fingerprinted when it was imported (its folder may since have been
# deleted: fmpy extracts an FMU to a temporary folder and removes it after each simulate_fmu)
_LOADED = {package.__name__: (Path(package.__file__).parent, tree_digest(Path(package.__file__).parent))
           for package in (swimmer, sys.modules[__package__])}


class _ForwardToFMU(logging.Handler):
    """Passes the core's log records to the FMU logger (category ``swimmer.info``) of the slave
    that is running the core at the time; attached once to the ``swimmer`` logger."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.running: list[SwimmerSlave] = []

    def emit(self, record: logging.LogRecord) -> None:
        if self.running:
            status = Fmi2Status.warning if record.levelno >= logging.WARNING else Fmi2Status.ok
            self.running[-1].log(record.getMessage(), status, "swimmer.info")


_FORWARD = _ForwardToFMU()
logging.getLogger("swimmer").addHandler(_FORWARD)


class SwimmerSlave(Fmi2Slave):
    """The swimmer as an FMI 2.0 co-simulation slave; subclasses set ``N_LINKS``.

    Variables are those of ``interface.parameters`` and ``interface.outputs``: all parameters are
    ``fixed`` (set them before ``fmi2ExitInitializationMode``), all outputs ``continuous``.
    """

    N_LINKS: int = 0
    author = "swimmer-fmu developers"
    license = "MIT"
    version = swimmer.__version__
    log_categories = {**Fmi2Slave.log_categories, **LOG_CATEGORIES}
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=STOP_TIME, step_size=STEP_SIZE)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        n_links = self.N_LINKS
        self.description = (f"Elastic articulated swimmer of {n_links} rigid elliptic link(s) coasting in an "
                            "unbounded ideal fluid (Jing & Kanso 2012); nondimensional units (a, U, rho)")
        self._check_bundle()
        self._parameters = {v.name: v.start for v in interface.parameters(n_links)}
        self._output_names = [v.name for v in interface.outputs(n_links)]
        self._values = [0.0] * len(self._output_names)
        self._ahead: dict[float, tuple[list, list]] = {}  # time -> (state, outputs) for coming steps
        self._start_time = 0.0
        self._initialised = False
        self._swimmer: Swimmer | None = None
        self._stepper: Stepper | None = None
        for var in interface.parameters(n_links):
            kind = String if isinstance(var.start, str) else Real
            self.register_variable(kind(
                var.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=var.description,
                getter=lambda name=var.name: self._parameters[name],
                setter=lambda value, name=var.name: self._set_parameter(name, value)))
        for i, var in enumerate(interface.outputs(n_links)):
            self.register_variable(Real(
                var.name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                description=var.description, getter=lambda i=i: self._output(i)))
        self._first_output = len(self._parameters)  # value reference of the first output

    # -- FMI calls ------------------------------------------------------------------------------

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None):
        self._start_time = float(start_time)
        if tolerance is not None and tolerance != self._parameters["rtol"]:
            self.log(f"the experiment's tolerance {tolerance:g} is not used: the integrator's tolerance is the "
                     f"parameter rtol ({self._parameters['rtol']:g})", Fmi2Status.ok, "swimmer.info")

    def exit_initialization_mode(self):
        if self._stepper is None:
            self._start()
        self._initialised = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        stepper = self._stepper
        if not self._initialised or stepper is None:
            self._fail("swimmer.usage", "fmi2DoStep before fmi2ExitInitializationMode")
        if not step_size > 0.0 or not math.isfinite(step_size):
            self._fail("swimmer.usage", f"communication step size must be finite and > 0, got {step_size!r}")
        if abs(current_time - stepper.t) > 1e-9 * max(1.0, abs(stepper.t)):
            self._fail("swimmer.usage", f"fmi2DoStep from t={current_time!r}, but the FMU is at t={stepper.t!r}; "
                       "go back with fmi2SetFMUstate or fmi2Reset")
        _FORWARD.running.append(self)  # (what _core_logs does, inlined: this runs at every step)
        try:
            y = stepper.advance(current_time + step_size)
        except SimulationError as err:
            self._show(stepper.y)
            self._fail(f"swimmer.{err.kind}", f"{err} (the outputs hold the state at t={stepper.t:.10g})")
        except Exception as err:  # anything else is a bug: still an error status, with its reason
            self._fail("swimmer.integrator", f"unexpected {type(err).__name__} in the step from "
                       f"t={current_time!r}: {err}")
        finally:
            _FORWARD.running.pop()
        ahead = self._ahead.get(current_time + step_size)
        if ahead is not None and ahead[0] == y.tolist():
            self._values = ahead[1]
        else:
            self._look_ahead(current_time + step_size, step_size)
        return True

    def get_real(self, vrs: list[int]) -> list[float]:
        """pythonfmu's ``get_real`` without a getter call per output (a host reads all of them at
        every step); the registered getters give the same values."""
        first = self._first_output
        if self._stepper is None or min(vrs) < first:
            return super().get_real(vrs)
        values = self._values
        return [values[vr - first] for vr in vrs]

    def _get_fmu_state(self) -> dict:
        return {"parameters": dict(self._parameters), "start_time": self._start_time,
                "initialised": self._initialised,
                "stepper": None if self._stepper is None else self._stepper.snapshot(),
                "outputs": [float(v) for v in self._values],
                "ahead": [[t, state, values] for t, (state, values) in self._ahead.items()]}

    def _set_fmu_state(self, state: dict) -> None:
        self._parameters = dict(state["parameters"])
        self._start_time = state["start_time"]
        self._stepper = None
        if state["stepper"] is not None:
            self._start()
            self._stepper.restore(state["stepper"])
        self._values = list(state["outputs"])  # as they were (computed one by one or in a batch)
        self._ahead = {t: (row, values) for t, row, values in state["ahead"]}
        self._initialised = state["initialised"]

    def to_xml(self, model_options=None):
        """pythonfmu's model description with ``ModelStructure/InitialUnknowns`` added (FMI 2.0
        requires it: every output is calculated from the parameters during initialisation)."""
        root = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        unknowns = structure.makeelement("InitialUnknowns", {})
        for index, var in enumerate(self.vars.values(), start=1):
            if var.causality == Fmi2Causality.output:
                unknowns.append(unknowns.makeelement("Unknown", {"index": str(index)}))
        structure.append(unknowns)
        return root

    # -- the model ------------------------------------------------------------------------------

    def _set_parameter(self, name: str, value: float) -> None:
        if self._initialised:
            self._fail("swimmer.usage", f"parameter {name} is fixed: set it before fmi2ExitInitializationMode "
                       "(or after fmi2Reset)")
        self._parameters[name] = value if isinstance(self._parameters[name], str) else float(value)
        self._stepper = None  # outputs follow the parameters until initialisation ends

    def _start(self) -> None:
        """Build the swimmer and its integrator from the parameters (checks every one of them)."""
        p, n = self._parameters, self.N_LINKS - 1
        for name, value in p.items():
            if not isinstance(value, str) and not math.isfinite(value):
                self._fail("swimmer.parameter",
                           f"invalid parameters: {name} must be a finite real number, got {value!r}")
        try:
            with self._core_logs(logging.INFO):
                model = Swimmer(p["b"], [p[f"k{i}"] for i in range(1, n + 1)], p["l"], method=p["added_mass"])
                y0 = model.state(theta=[p[f"theta{i}_start"] for i in range(1, n + 1)],
                                 dtheta=[p[f"dtheta{i}_start"] for i in range(1, n + 1)],
                                 u=p["u_start"], v=p["v_start"], omega=p["Omega_start"],
                                 pose=(p["x_start"], p["y_start"], p["beta_start"]))
                stepper = Stepper(model, y0, p["rtol"], self._start_time)
        except ValueError as err:
            self._fail("swimmer.parameter", f"invalid parameters: {err}")
        except SimulationError as err:
            self._fail("swimmer.integrator", str(err))
        self._swimmer, self._stepper = model, stepper
        self.log(f"physics core swimmer {swimmer.__version__} from {_LOADED['swimmer'][0]}; {model.n + 1} link(s), "
                 f"b={model.b:g}, l={model.l:g}, k={model.k.tolist()}, added mass {p['added_mass']}, "
                 f"rtol={p['rtol']:g}", Fmi2Status.ok, "swimmer.info")
        self._show(stepper.y)

    def _output(self, i: int) -> float:
        if self._stepper is None:  # an output read during initialisation, before the model exists
            self._start()
        return self._values[i]

    def _look_ahead(self, target: float, step: float) -> None:
        """Show the outputs at ``target`` and compute those of the host's next communication points
        that fall within the integrator's current step, in one batch (the per-step cost of the
        energy and link outputs is otherwise most of the FMU's overhead).

        The host's next points are guessed only when ``target`` lies on the grid ``start + m h``
        with ``h`` the step read as a short decimal (fmpy and the harness step so); a guess is used
        only if the host then asks for exactly that time and the state there is exactly the one
        the guess was computed from, so a wrong guess costs time, never accuracy.
        """
        start, stepper = self._start_time, self._stepper
        times = [target]
        grid = float(f"{step:.12g}")
        m = round((target - start) / grid)
        if start + m * grid == target:
            while len(times) < _MAX_AHEAD and (t := start + (m + len(times)) * grid) <= stepper.step_end:
                times.append(t)
        if len(times) == 1:
            self._ahead = {}
            self._show(stepper.y)
            return
        states = stepper.interpolate(times)
        conserved = np.column_stack(list(vars(self._swimmer.conserved(states)).values())).tolist()
        rows = [self._row(y, c) for y, c in zip(states, conserved, strict=True)]
        self._ahead = {t: (state, row) for t, state, row in zip(times[1:], states[1:].tolist(), rows[1:], strict=True)}
        self._values = rows[0]

    def _show(self, y: np.ndarray) -> None:
        """Fill the outputs from the full state ``y`` (see ``swimmer.dynamics``)."""
        self._values = self._row(y, list(vars(self._swimmer.conserved(y)).values()))

    def _row(self, y: np.ndarray, conserved: list[float]) -> list[float]:
        """The outputs in ``interface.outputs`` order from a full state and its ``E, T_body,
        T_fluid, V, px, py, h`` (the fields of ``swimmer.dynamics.Conserved``, in that order)."""
        n = self.N_LINKS - 1
        links = link_poses(y[3 : 3 + n], self._swimmer.l, y[2 * n + 3 :])
        return [*y[2 * n + 3 :].tolist(), *y[: 2 * n + 3].tolist(), *conserved,
                *(value for link in links for value in link)]

    # -- errors and logs ------------------------------------------------------------------------

    def _fail(self, category: str, message: str):
        """Log ``message`` as an error in ``category``, print it to stderr, and raise (see the module's notes)."""
        self.log(message, Fmi2Status.error, category)
        print(f"{type(self).__name__} instance {self.instance_name!r}: error [{category}]: {message}",
              file=sys.stderr, flush=True)
        _FAILED_INSTANCES.append((self, self.log_queue, type(self)))
        raise SwimmerFMUError(message)

    @contextmanager
    def _core_logs(self, level: int | None = None):
        """Forward the core's log records to this slave's FMU log while the core runs; ``level``
        lowers the ``swimmer`` logger's threshold meanwhile (``logging.INFO`` for its progress notes)."""
        core = logging.getLogger("swimmer")
        saved = core.level
        _FORWARD.running.append(self)
        if level is not None:
            core.setLevel(level)
        try:
            yield
        finally:
            _FORWARD.running.pop()
            if level is not None:
                core.setLevel(saved)

    def _check_bundle(self) -> None:
        """Refuse to run with another FMU's copy of the packages.

        Inside one Python host all FMUs share ``sys.modules``: the first FMU to load ``swimmer`` and
        ``swimmer_fmu`` decides the code for all. Equal code is harmless; different code (another
        version, a deliberately broken variant) would run silently under this FMU's name.
        """
        problem = self._foreign_code() if self.resources else None
        if problem is not None:
            print(f"{type(self).__name__}: error: {problem}", file=sys.stderr, flush=True)
            raise SwimmerFMUError(problem)

    def _foreign_code(self) -> str | None:
        """What in this process is not this FMU's code (``None`` if all is)."""
        for name, module in list(sys.modules.items()):  # every submodule from the same copy
            top, file = name.partition(".")[0], getattr(module, "__file__", None)
            if top in _LOADED and file and not Path(file).resolve().is_relative_to(_LOADED[top][0].resolve()):
                return (f"module {name} was loaded from {file}, outside this FMU's copy of {top} "
                        f"({_LOADED[top][0]}): the FMU is incomplete, or another installation filled a gap")
        for name, (loaded, digest) in _LOADED.items():
            bundled = Path(self.resources) / name
            if bundled.is_dir() and loaded != bundled and digest != tree_digest(bundled):
                return (f"this process already runs a different version of package {name!r} "
                        f"(from {loaded}), and Python cannot load this FMU's own copy ({bundled}) beside it; "
                        "run each FMU in its own process")
        return None
