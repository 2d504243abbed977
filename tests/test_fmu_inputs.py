"""The FMUs' hinge-torque inputs: zero-order hold, the energy balance with the work output ``W``,
inputs changed between steps, states saved and restored with inputs, and bad inputs.

Each scenario runs in a fresh process (``run_python``) that drives the FMU through fmpy's
``FMU2Slave`` and prints JSON; every process must exit with status 0.
"""

import json
import math

import numpy as np
import pytest

from conftest import run_python
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import Stepper

DRIVE = r"""
import sys, json, random
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path, seed, steps, change_at = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
rng = random.Random(seed)
md = read_model_description(path); folder = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
names = [v.name for v in md.modelVariables if v.causality == "output"]
taus = [v.name for v in md.modelVariables if v.causality == "input"]
def new(name):
    f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    return f
# a schedule of piecewise-constant torques: a new value every few steps, from step change_at on
schedule, value = [], [0.0] * len(taus)
for k in range(steps):
    if k >= change_at and rng.random() < 0.2:
        value = [rng.uniform(-0.02, 0.02) for _ in taus]
    schedule.append(list(value))
def run(name, schedule, save_at=None):
    f = new(name); t, rows, saved = 0.0, [], None
    rows.append(f.getReal([vr[n] for n in names]))
    for k, tau in enumerate(schedule):
        if k == save_at:
            saved = f.serializeFMUstate(f.getFMUstate())
        f.setReal([vr[n] for n in taus], tau)
        f.doStep(t, 0.01); t = (k + 1) * 0.01
        rows.append(f.getReal([vr[n] for n in names]))
    return f, rows, saved
driven, rows, saved = run("driven", schedule, save_at=steps // 2)
# restore the state saved halfway (inputs held then included) into a new instance and replay the rest
other = new("restored")
other.setFMUstate(other.deSerializeFMUstate(saved))
t, again = (steps // 2) * 0.01, []
for k in range(steps // 2, steps):
    other.setReal([vr[n] for n in taus], schedule[k])
    other.doStep(t, 0.01); t = (k + 1) * 0.01
    again.append(other.getReal([vr[n] for n in names]))
free, free_rows, _ = run("free", [[0.0] * len(taus)] * steps)
for f in (driven, other, free):
    f.terminate(); f.freeInstance()
print(json.dumps({"names": names, "driven": rows, "again": again, "free": free_rows, "schedule": schedule}))
"""


def drive(fmu, tmp_path, seed=1, steps=1200, change_at=300):
    run = run_python(DRIVE, str(fmu), str(seed), str(steps), str(change_at), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    columns = lambda rows: dict(zip(out["names"], np.array(rows).T, strict=True))  # noqa: E731
    return columns(out["driven"]), columns(out["again"]), columns(out["free"]), np.array(out["schedule"])


@pytest.mark.parametrize("n_links", [2, 3])
def test_piecewise_constant_torques_keep_e_minus_w_and_the_momenta(fmus, tmp_path, n_links):
    driven, _, _, schedule = drive(fmus[n_links], tmp_path)
    W, E = driven["W"], driven["E"]
    assert len(np.unique(schedule, axis=0)) > 10 and np.max(np.abs(W)) > 1e-4  # the torques do work
    assert np.max(np.abs(E - W - (E[0] - W[0]))) <= 1e-8 * abs(E[0])
    p0 = math.hypot(driven["px"][0], driven["py"][0])
    assert np.max(np.hypot(driven["px"] - driven["px"][0], driven["py"] - driven["py"][0])) <= 1e-8 * p0
    assert np.max(np.abs(driven["h"] - driven["h"][0])) <= 1e-8 * p0 * (2 * (n_links - 1) * 1.1 + 2)


def test_an_input_changes_the_run_from_that_step_on_and_not_before(fmus, tmp_path):
    """The torques are zero for the first 300 steps (then set before step 300 is taken): the run
    equals the undriven one bit for bit up to t = 3 and differs from the next step on."""
    driven, _, free, schedule = drive(fmus[2], tmp_path)
    first = int(np.argmax(np.any(schedule != 0.0, axis=1)))  # the step taken with the first torque
    assert first >= 300
    for name in ("theta1", "x", "W"):
        assert np.array_equal(driven[name][: first + 1], free[name][: first + 1]), name
        assert driven[name][first + 1] != free[name][first + 1], name


def test_a_state_saved_with_inputs_continues_bit_for_bit(fmus, tmp_path):
    """Saved halfway through a driven run (serialised), restored into a new instance, the same
    inputs replayed: every output at every later step equals the uninterrupted run's."""
    driven, again, _, _ = drive(fmus[3], tmp_path, seed=2)
    half = len(driven["x"]) // 2
    for name, values in again.items():
        assert np.array_equal(values, driven[name][half + 1 :]), name


def test_constant_torques_equal_the_core_bit_for_bit(fmus, tmp_path):
    """One torque held from the start: the FMU's state outputs and ``W`` equal the core's run with
    that torque, restarted at the same step as the FMU (the held input takes effect at t = 3)."""
    driven, _, _, schedule = drive(fmus[2], tmp_path, seed=3, steps=600, change_at=300)
    swimmer = Swimmer(0.1, [0.35], torque=[0.0])
    stepper = Stepper(swimmer, swimmer.state(theta=[0.1]))
    states = [stepper.y]
    held = [0.0]
    for k, tau in enumerate(schedule):  # the FMU's rule: a new torque restarts the integrator there, its first
        # step the one the integrator would have taken next, and the communication step lands on its end
        changed = list(tau) != held
        if changed:
            stepper.restart(tau)
            held = list(tau)
        states.append(stepper.advance(k * 0.01 + 0.01, land=changed).copy())  # (the FMU's target: time + step)
    core = swimmer.layout.columns(np.array(states))
    for name in ("x", "y", "beta", "theta1", "dtheta1", "W"):
        assert np.array_equal(core[name], driven[name]), name


BAD = r"""
import sys, json
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="bad")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
statuses = []
for value in (float("nan"), float("inf")):
    try:
        f.setReal([vr["tau1"]], [value]); statuses.append(0)
    except FMICallException as err:
        statuses.append(err.status)
f.setReal([vr["tau1"]], [0.01]); f.doStep(0.0, 0.1)  # still usable
print(json.dumps({"statuses": statuses, "tau1": f.getReal([vr["tau1"]])[0], "W": f.getReal([vr["W"]])[0]}))
f.terminate(); f.freeInstance()
"""


def test_a_torque_that_is_not_finite_is_refused_and_the_instance_steps_on(fmus, tmp_path):
    run = run_python(BAD, str(fmus[2]), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])
    assert out["statuses"] == [3, 3]  # fmi2Error
    assert "input tau1 (hinge torque) must be a finite real number, got nan" in run.stderr
    assert out["tau1"] == 0.01 and out["W"] != 0.0
