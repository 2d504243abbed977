"""The pythonfmu (0.7.x) co-simulation slave: a thin adapter from FMI calls to the physics core.

One class serves every chain length; ``build.py`` generates a two-line subclass per FMU
(``Swimmer1``, ``Swimmer2``, ..) that fixes ``N_LINKS``. The physics is all in ``swimmer``:
``exit_initialization_mode`` builds a ``swimmer.Swimmer`` and a ``swimmer.motion.integrator.Stepper``,
``do_step`` advances that one trajectory to the end of the communication step (so the results do
not depend on the steps a host chooses), and the FMU state is the stepper's whole snapshot.
The outputs that cost most per step (energies, momenta, link poses) are computed for the host's
coming communication points inside the integrator's current step in one batch (``_look_ahead``).

Errors. Every failure raises ``SwimmerFMUError``, whose ``category`` (one of
``interface.LOG_CATEGORIES``) and ``refused`` attributes the FMU's bridge (``native/bridge.c``)
reads: it returns fmi2Error, logs the message in that category (errors always reach the host's
logger) and prints it to standard error. A refused call (a wrong value reference, a write to an
output, a foreign state, a step from the wrong time) leaves the instance as it was; any other
failure (bad parameters, links that touch, an integrator failure) leaves it in FMI's error state,
from which ``fmi2Reset``, ``fmi2SetFMUstate`` and ``fmi2FreeInstance`` lead out.
"""

from __future__ import annotations

import json
import logging
import math
import os
from contextlib import contextmanager

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, where the host has not loaded it yet

import numpy as np  # noqa: E402
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String  # noqa: E402
from pythonfmu.enums import Fmi2Status  # noqa: E402

import swimmer  # noqa: E402
from swimmer.model import defaults
from swimmer.model.geometry import link_poses  # noqa: E402
from swimmer.model.state import StateLayout  # noqa: E402
from swimmer.motion.equations import Swimmer  # noqa: E402
from swimmer.motion.integrator import SimulationError, Stepper, snapshot_mismatch  # noqa: E402

from . import interface  # noqa: E402
from .base import _LOADED, CheckedSlave  # noqa: E402
from .interface import LOG_CATEGORIES, STEP_SIZE, STOP_TIME  # noqa: E402

_MAX_AHEAD = 64  #: most communication points whose outputs one batch computes


_STATE_FORMAT = 3  #: version of the FMU state's layout (a state of another layout is refused)
#: default wall-clock limit (s) of one fmi2DoStep (``$SWIMMER_FMU_STEP_SECONDS`` overrides): a step that
#: uses it, or whose rate after 10 s says it would, ends with fmi2Error naming why it is slow
#: (``swimmer.motion.integrator.Watchdog``)
STEP_SECONDS = 600.0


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


class SwimmerSlave(CheckedSlave):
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
        self._interface = interface.parameters(n_links) + interface.inputs(n_links) + interface.outputs(n_links)
        self._parameters = {v.name: v.start for v in interface.parameters(n_links)}
        self._inputs = {v.name: v.start for v in interface.inputs(n_links)}  #: the hinge torques set by the host
        self._applied: list[float] = []  #: the torques the integrator runs with (the inputs at the last step)
        self._output_names = [v.name for v in interface.outputs(n_links)]
        self._layout = StateLayout(n_links - 1, work=n_links > 1)
        self._values = [0.0] * len(self._output_names)
        self._ahead: dict[float, tuple[list, list]] = {}  # time -> (state, outputs) for coming steps
        self._start_time = 0.0
        self.stopped_at: float | None = None  #: when links touched, ending the run (read by the bridge)
        self._step_seconds = self._read_step_seconds()
        self._initialised = False
        self._swimmer: Swimmer | None = None
        self._stepper: Stepper | None = None
        for var in interface.parameters(n_links):
            kind = String if isinstance(var.start, str) else Real
            self.register_variable(kind(
                var.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, description=var.description,
                getter=lambda name=var.name: self._parameters[name],
                setter=lambda value, name=var.name: self._set_parameter(name, value)))
        for var in interface.inputs(n_links):
            self.register_variable(Real(
                var.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=var.description, getter=lambda name=var.name: self._inputs[name],
                setter=lambda value, name=var.name: self._set_input(name, value)))
        for i, var in enumerate(interface.outputs(n_links)):
            self.register_variable(Real(
                var.name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=var.description, getter=lambda i=i: self._output(i)))
        self._first_output = len(self._parameters) + len(self._inputs)  # value reference of the first output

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

    def _read_step_seconds(self) -> float:
        """The watchdog's limit per step: ``$SWIMMER_FMU_STEP_SECONDS`` if set, else ``STEP_SECONDS``."""
        setting = os.environ.get("SWIMMER_FMU_STEP_SECONDS")
        if setting is None:
            return STEP_SECONDS
        try:
            value = float(setting)
        except ValueError:
            value = math.nan
        if not (value > 0 and math.isfinite(value)):
            self._fail("swimmer.parameter", f"SWIMMER_FMU_STEP_SECONDS (wall-clock limit of one fmi2DoStep) must be "
                       f"a number of seconds > 0, got {setting!r}")
        return value

    def do_step(self, current_time: float, step_size: float) -> bool:
        stepper = self._stepper
        if not self._initialised or stepper is None:
            self._fail("swimmer.usage", "fmi2DoStep before fmi2ExitInitializationMode", refused=True)
        if not step_size > 0.0 or not math.isfinite(step_size):
            self._fail("swimmer.usage", f"communication step size must be finite and > 0, got {step_size!r}",
                       refused=True)
        if abs(current_time - stepper.t) > 1e-9 * max(1.0, abs(stepper.t)):
            self._fail("swimmer.usage", f"fmi2DoStep from t={current_time!r}, but the FMU is at t={stepper.t!r}; "
                       "go back with fmi2SetFMUstate or fmi2Reset", refused=True)
        restarted = list(self._inputs.values()) != self._applied
        if restarted:
            self._hold_inputs()
        _FORWARD.running.append(self)  # (what _core_logs does, inlined: this runs at every step)
        stepper.advance_seconds = self._step_seconds
        try:
            y = stepper.advance(current_time + step_size, land=restarted)
        except SimulationError as err:
            self._show(stepper.y)
            if err.kind == "contact":  # the run is over, not broken: fmi2Discard, and fmi2Terminated is true
                self.log(f"{err}: the run ends there (fmi2Discard; fmi2Terminated is true; fmi2LastSuccessfulTime "
                         f"and the outputs are at t={stepper.t:.10g})", Fmi2Status.warning, "swimmer.contact")
                self.stopped_at = stepper.t
                return False
            category = "swimmer.integrator" if err.kind == "stalled" else f"swimmer.{err.kind}"
            self._fail(category, f"{err} (the outputs hold the state at t={stepper.t:.10g})")
        except Exception as err:  # anything else is a bug: still an error status, with its reason
            self._fail("swimmer.integrator", f"unexpected {type(err).__name__} in the step from "
                       f"t={current_time!r}: {err}")
        finally:
            _FORWARD.running.pop()
            stepper.advance_seconds = None
        ahead = self._ahead.get(current_time + step_size)
        if ahead is not None and ahead[0] == y.tolist():
            self._values = ahead[1]
        elif restarted:  # inputs that change tend to change again: outputs computed ahead would be dropped
            self._show(y)
        else:
            self._look_ahead(current_time + step_size, step_size)
        return True

    def get_real(self, vrs: list[int]) -> list[float]:
        """The values of ``vrs``. Outputs come from the list that ``do_step`` filled, without a getter
        call each (a host reads all of them at every step); the getters give the same values."""
        first, values = self._first_output, self._values
        if self._stepper is not None and min(vrs) >= first and max(vrs) < first + len(values):
            return [values[vr - first] for vr in vrs]
        return [float(self._variable(vr, Real).getter()) for vr in vrs]

    def _get_fmu_state(self) -> dict:
        return {"format": _STATE_FORMAT, "model": type(self).__name__, "core": _LOADED["swimmer"][1],
                "parameters": dict(self._parameters), "start_time": self._start_time,
                "initialised": self._initialised,
                "stepper": None if self._stepper is None else self._stepper.snapshot(),
                "inputs": dict(self._inputs), "applied": list(self._applied),
                "outputs": [float(v) for v in self._values],
                "ahead": [[t, state, values] for t, (state, values) in self._ahead.items()]}

    def _set_fmu_state(self, state: dict) -> None:
        self._check_state(state)
        state = json.loads(json.dumps(state))  # a copy: the host may set the same state again
        self._parameters = state["parameters"]
        self._inputs = state["inputs"]
        self._start_time = state["start_time"]
        self._stepper = None
        if state["stepper"] is not None:
            self._start(state["applied"])
            self._stepper.restore(state["stepper"])
        self._values = state["outputs"]  # as they were (computed one by one or in a batch)
        self._ahead = {t: (row, values) for t, row, values in state["ahead"]}
        self._initialised = state["initialised"]

    def _check_state(self, state) -> None:
        """Refuse a state that is not one of this FMU's (another model, layout or build of the core)."""
        name = type(self).__name__
        if not isinstance(state, dict) or state.get("format") != _STATE_FORMAT or "model" not in state:
            self._fail("swimmer.usage", f"this is not an FMU state of {name} (not one of the swimmer FMUs' states, "
                       f"or of another version of them)", refused=True)
        if state["model"] != name:
            self._fail("swimmer.usage", f"this FMU state is of {state['model']}, not of {name}", refused=True)
        if state.get("core") != _LOADED["swimmer"][1]:
            self._fail("swimmer.usage", f"this FMU state was saved by {name} built from another version of the "
                       "physics core: it would not continue the same trajectory", refused=True)
        missing = {"parameters", "inputs", "applied", "start_time", "initialised", "stepper", "outputs",
                   "ahead"} - set(state)
        if missing or set(state["parameters"]) != set(self._parameters) or set(state["inputs"]) != set(self._inputs):
            self._fail("swimmer.usage", f"this FMU state of {name} is incomplete "
                       f"(lacks {sorted(missing) or 'parameters'})", refused=True)
        if state["stepper"] is not None:
            reason = snapshot_mismatch(state["stepper"], self._layout.size, float(state["parameters"]["rtol"]))
            if reason:
                self._fail("swimmer.usage", f"this FMU state of {name} cannot be restored: {reason}", refused=True)

    # -- the model ------------------------------------------------------------------------------

    def _set_parameter(self, name: str, value: float) -> None:
        if self._initialised:
            self._fail("swimmer.usage", f"parameter {name} is fixed: set it before fmi2ExitInitializationMode "
                       "(or after fmi2Reset)", refused=True)
        self._parameters[name] = value if isinstance(self._parameters[name], str) else float(value)
        self._stepper = None  # outputs follow the parameters until initialisation ends

    def _set_input(self, name: str, value: float) -> None:
        value = float(value)
        if not math.isfinite(value):
            self._fail("swimmer.parameter", f"input {name} (hinge torque) must be a finite real number, got {value!r}",
                       refused=True)
        self._inputs[name] = value  # takes effect at the next fmi2DoStep (zero-order hold)

    def _hold_inputs(self) -> None:
        """Go on with the torques set since the last step: the integrator starts again where it is, so
        a change of the inputs takes effect exactly at the step's start (and the step then lands on its
        end, where they may change again); outputs computed ahead are dropped."""
        self._applied = list(self._inputs.values())
        try:
            with self._core_logs():
                self._stepper.restart(self._applied)
        except SimulationError as err:
            self._fail("swimmer.integrator", str(err))
        self._ahead = {}

    def _start(self, torque: list[float] | None = None) -> None:
        """Build the swimmer and its integrator from the parameters (checks every one of them), with
        the hinge torques ``torque`` (default: the inputs)."""
        p, n = self._parameters, self.N_LINKS - 1
        for name, value in p.items():
            if not isinstance(value, str) and not math.isfinite(value):
                self._fail("swimmer.parameter",
                           f"invalid parameters: {name} must be a finite real number, got {value!r}")
        try:
            with self._core_logs(logging.INFO):
                torque = list(self._inputs.values()) if torque is None else torque
                model = Swimmer(p["b"], [p[f"k{i}"] for i in range(1, n + 1)], p.get("l", defaults.L),
                                method=p["added_mass"], torque=torque if n else None)
                y0 = model.state(theta=[p[f"theta{i}_start"] for i in range(1, n + 1)],
                                 dtheta=[p[f"dtheta{i}_start"] for i in range(1, n + 1)],
                                 u=p["u_start"], v=p["v_start"], omega=p["Omega_start"],
                                 pose=(p["x_start"], p["y_start"], p["beta_start"]))
                stepper = Stepper(model, y0, p["rtol"], self._start_time)
        except ValueError as err:
            self._fail("swimmer.parameter", f"invalid parameters: {err}")
        except SimulationError as err:
            self._fail("swimmer.integrator", str(err))
        self._swimmer, self._stepper, self._applied = model, stepper, list(torque)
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
        conserved = np.column_stack(self._conserved(states))
        rows = [self._row(y, c) for y, c in zip(states, conserved.tolist(), strict=True)]
        self._ahead = {t: (state, row) for t, state, row in zip(times[1:], states[1:].tolist(), rows[1:], strict=True)}
        self._values = rows[0]

    def _show(self, y: np.ndarray) -> None:
        """Fill the outputs from the full state ``y`` (see ``swimmer.motion.equations``)."""
        self._values = self._row(y, self._conserved(y))

    def _conserved(self, y: np.ndarray) -> list:
        """The conserved quantities of a state (or of rows of states) that are outputs, in
        ``StateLayout.conserved_names`` order."""
        conserved = self._swimmer.conserved(y)
        return [getattr(conserved, name) for name in self._layout.conserved_names]

    def _row(self, y: np.ndarray, conserved: list[float]) -> list[float]:
        """The outputs in ``interface.outputs`` order from a full state and its conserved quantities
        that are outputs (``_conserved``)."""
        layout = self._layout
        links = link_poses(y[layout.theta], self._swimmer.l, y[layout.pose])
        return [*y[layout.interface_order].tolist(), *conserved, *(value for link in links for value in link)]

    def _dependencies(self) -> dict[str, tuple[dict[str, str], set[str]]]:
        """What each output depends on, for ``ModelStructure`` (``CheckedSlave.to_xml``).

        At a communication point no output depends on an input: a torque set with ``fmi2SetReal``
        acts from the next ``fmi2DoStep`` on (zero-order hold), so the outputs before that step are
        the same whatever it is. In Initialization Mode the outputs come from the parameters alone
        (``_start``, ``_row``; the torques only enter the model): the state from its start values,
        ``W = 0``, the energies and momenta from the motion and the links' inertia (``b``, ``l``, and
        the added-mass model for a chain; one ellipse's is exact, and diagonal: its linear momentum has
        no part from ``Omega``), ``V`` from the springs, the links' poses from link 0's pose, ``l`` and
        the hinge angles up to the link. ``tests/test_model_structure.py`` checks each of them.
        """
        n = self.N_LINKS - 1
        hinges = range(1, n + 1)
        initial = {name: {f"{name}_start"} for name in ("x", "y", "beta", "u", "v", "Omega")}
        initial |= {f"{q}{i}": {f"{q}{i}_start"} for q in ("theta", "dtheta") for i in hinges}
        motion = {"u_start", "v_start", "Omega_start"} | {f"{q}{i}_start" for q in ("theta", "dtheta") for i in hinges}
        body = motion | {"b"} | ({"l"} if n else set())
        fluid = body | ({"added_mass"} if n else set())
        springs = {f"k{i}" for i in hinges} | {f"theta{i}_start" for i in hinges}
        momentum = (fluid if n else fluid - {"Omega_start"}) | {"beta_start"}
        initial |= {"W": set(), "T_body": body, "T_fluid": fluid, "V": springs, "E": fluid | springs,
                    "px": momentum, "py": momentum, "h": fluid | {"x_start", "y_start", "beta_start"}}
        for j in range(n + 1):
            bent = {f"theta{i}_start" for i in range(1, j + 1)}
            arm = bent | ({"l", "beta_start"} if j else set())
            initial |= {f"link{j}_x": {"x_start"} | arm, f"link{j}_y": {"y_start"} | arm,
                        f"link{j}_angle": {"beta_start"} | bent}
        return {name: ({}, initial[name]) for name in self._output_names}

    # -- errors and logs ------------------------------------------------------------------------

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
