"""The three-link FMU driven by a different torque on each hinge: hinge by hinge the core's run, and a
state restored with the inputs it was saved with, whatever was set after the save.

One fresh process (``run_python``) drives Swimmer3 through fmpy's ``FMU2Slave`` and prints JSON; the
module-scoped fixture ``driven`` runs it once for the tests here.
"""

import json

import numpy as np
import pytest

from conftest import run_python
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import Stepper, simulate
from swimmer_fmu import interface
from test_fmu import CONSERVED_BOUND

STEPS, DT = 300, 0.01  #: communication steps of the runs, and their size (a/U)
TRIALS = 8  #: save points of the restore test
HINGES = ("theta1", "theta2", "dtheta1", "dtheta2", "W")  #: compared to the last bit (docs/fmus.md, Stepping)
POSE = ("x", "y", "beta", "u", "v", "Omega")

DRIVE = r"""
import sys, json, random
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path, seed, steps, dt, trials = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
rng = random.Random(seed)
md = read_model_description(path); folder = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
names = [v.name for v in md.modelVariables if v.causality == "output"]
taus = [vr[v.name] for v in md.modelVariables if v.causality == "input"]
outs = [vr[n] for n in names]
times = [k * dt for k in range(steps + 1)]  # doStep(t_k, t_k+1 - t_k) ends exactly at t_k+1 (Sterbenz)
def new(name, start=None):
    f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    if start is not None:
        f.setReal(taus, start)
    f.exitInitializationMode()
    return f
def torques():  # a different torque on each hinge
    return [rng.choice([-1, 1]) * rng.uniform(0.005, 0.02) * (i + 1) for i in range(len(taus))]
def step(f, k):
    f.doStep(times[k], times[k + 1] - times[k])
# piecewise-constant torques, set after initialisation from the first step on, changed every 10 to 60 steps
schedule = []
while len(schedule) < steps:
    schedule += [torques()] * rng.randrange(10, 60)
schedule = schedule[:steps]
f = new("driven"); rows = [f.getReal(outs)]
for k, tau in enumerate(schedule):
    f.setReal(taus, tau); step(f, k); rows.append(f.getReal(outs))
f.terminate(); f.freeInstance()
# torques set as start values (in Initialization Mode) and held: the core's simulate with those torques
held = torques()
f = new("held", start=held); held_rows = [f.getReal(outs)]
for k in range(steps):
    step(f, k); held_rows.append(f.getReal(outs))
f.terminate(); f.freeInstance()
# set A, save, set B (and step with it or not), restore, step on without setting the inputs again
report = []
for trial in range(trials):
    save = rng.randrange(0, steps - 10)
    end = next((k for k in range(save + 1, steps) if schedule[k] != schedule[save]), steps)  # A held until then
    f = new(f"trial{trial}")
    for k in range(save):
        f.setReal(taus, schedule[k]); step(f, k)
    f.setReal(taus, schedule[save])  # A
    state = f.getFMUstate(); serialised = f.serializeFMUstate(state)
    f.setReal(taus, torques())  # B
    wander = rng.randrange(0, 5)
    for k in range(save, save + wander):
        step(f, k)
    how = ["same", "same, serialised", "new", "new, serialised"][trial % 4]
    target = f if how.startswith("same") else new(f"restored{trial}")
    if how.endswith("serialised"):
        restored = target.deSerializeFMUstate(serialised); target.setFMUstate(restored); target.freeFMUstate(restored)
    else:
        target.setFMUstate(state)
    f.freeFMUstate(state)
    again = [target.getReal(outs)]
    for k in range(save, end):
        step(target, k); again.append(target.getReal(outs))
    report.append({"save": save, "end": end, "how": how, "wander": wander, "rows": again})
    for g in {id(f): f, id(target): target}.values():
        g.terminate(); g.freeInstance()
print(json.dumps({"names": names, "schedule": schedule, "rows": rows, "held": held, "held_rows": held_rows,
                  "trials": report}))
"""


@pytest.fixture(scope="module")
def driven(fmus, tmp_path_factory):
    """The JSON of ``DRIVE`` for Swimmer3 (seed 26): the driven run, the held run and the restore trials."""
    run = run_python(DRIVE, str(fmus[3]), "26", str(STEPS), str(DT), str(TRIALS),
                     cwd=tmp_path_factory.mktemp("driven"))
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)


def columns(out: dict, rows: list) -> dict[str, np.ndarray]:
    """The FMU's outputs by name, each of shape ``(len(rows),)``."""
    return dict(zip(out["names"], np.array(rows).T, strict=True))


def swimmer3() -> tuple[Swimmer, np.ndarray, float]:
    """The core's model of Swimmer3 at its default parameters, its initial state and ``rtol``."""
    p = {v.name: v.start for v in interface.parameters(3)}
    model = Swimmer(p["b"], [p["k1"], p["k2"]], p["l"], method=p["added_mass"], torque=[0.0, 0.0])
    y0 = model.state(theta=[p["theta1_start"], p["theta2_start"]], dtheta=[p["dtheta1_start"], p["dtheta2_start"]],
                     u=p["u_start"], v=p["v_start"], omega=p["Omega_start"])
    return model, y0, p["rtol"]


def assert_hinge_by_hinge(fmu: dict, core: dict) -> None:
    """The hinge angles, their rates, ``W``, the pose and the velocities equal the core's to the last bit;
    ``E`` within ``test_fmu.CONSERVED_BOUND`` (one state at a time in the FMU, in batches in the core)."""
    for name in HINGES + POSE:
        assert np.array_equal(fmu[name], core[name]), (name, np.max(np.abs(fmu[name] - core[name])))
    assert np.max(np.abs(fmu["E"] - core["E"])) <= CONSERVED_BOUND["E"], np.max(np.abs(fmu["E"] - core["E"]))


def test_piecewise_torques_on_each_hinge_equal_the_core_hinge_by_hinge(driven):
    """Torques that differ from hinge to hinge, changed every 10 to 60 steps from the first on: the
    core run by the FMU's rule (a new torque restarts the integrator where it is, its first step the
    one it would have taken next, and the communication step's last step lands on its end) gives
    every output of the FMU. Torques sent to the wrong hinges, or one step late, leave ``E - W``
    conserved but not this."""
    schedule = np.array(driven["schedule"])
    assert np.all(np.abs(schedule[:, 0]) != np.abs(schedule[:, 1])) and len(np.unique(schedule, axis=0)) >= 5
    model, y0, rtol = swimmer3()
    stepper, held, states = Stepper(model, y0, rtol), [0.0, 0.0], [y0]
    for k, tau in enumerate(schedule.tolist()):
        changed = tau != held
        if changed:
            stepper.restart(tau)
            held = tau
        states.append(stepper.advance((k + 1) * DT, land=changed).copy())
    states = np.array(states)
    core = {**model.layout.columns(states), "E": model.conserved(states).E}
    fmu = columns(driven, driven["rows"])
    assert np.max(np.abs(fmu["W"])) > 1e-3  # the torques do work
    assert_hinge_by_hinge(fmu, core)


def test_torques_set_as_start_values_equal_the_core_s_simulate_hinge_by_hinge(driven):
    """Different torques on the two hinges, set in Initialization Mode and held: ``swimmer.motion.integrator``
    with ``torque`` equal to them gives every output of the FMU."""
    model, y0, rtol = swimmer3()
    model.torque = np.array(driven["held"])
    run = simulate(model, y0, STEPS * DT, DT, rtol)
    core = {**model.layout.columns(run.y), "E": run.conserved.E}
    fmu = columns(driven, driven["held_rows"])
    assert len(run.t) == len(fmu["W"]) and np.max(np.abs(fmu["W"])) > 1e-4
    assert_hinge_by_hinge(fmu, core)


def test_a_restored_state_steps_on_with_the_inputs_it_was_saved_with(driven):
    """Torques A set, the state saved, torques B set (and stepped with, or not), the state restored
    (into the same or a new instance, from the state or its serialisation), then steps without
    setting the inputs again: every output equals the uninterrupted run's, held at A, bit for bit."""
    rows = np.array(driven["rows"])
    assert {t["how"] for t in driven["trials"]} == {"same", "same, serialised", "new", "new, serialised"}
    for trial in driven["trials"]:
        save, end = trial["save"], trial["end"]
        assert end - save >= 1
        assert np.array_equal(np.array(trial["rows"]), rows[save : end + 1]), {k: trial[k] for k in ("save", "how")}
