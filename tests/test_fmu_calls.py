"""FMI calls the way a demanding master makes them: states restored at random save points and
step patterns, and calls that are refused (each says why, and the instance stays usable).

Each scenario runs in a fresh process (``run_python``) that drives the FMU through fmpy's
``FMU2Slave`` and prints JSON; every process must exit with status 0.
"""

import json

import pytest

from conftest import run_python

RESTORE = r"""
import sys, json, random
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path, trials, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = random.Random(seed)
md = read_model_description(path); folder = extract(path)
outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
def new(name):
    f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    return f
steps = [rng.choice([0.01, 0.01, 0.01, 0.037, 0.005, 0.1, 0.25]) for _ in range(600)]
times = [0.0]
for h in steps:
    times.append(times[-1] + h)
fmu = new("reference")  # the uninterrupted run
ref = [fmu.getReal(outs)]
for k, h in enumerate(steps):
    fmu.doStep(times[k], h); ref.append(fmu.getReal(outs))
fmu.terminate(); fmu.freeInstance()
report = []
for trial in range(trials):
    fmu = new(f"trial{trial}")
    save = rng.randrange(0, 550)
    for k in range(save):
        fmu.doStep(times[k], steps[k])
    state = fmu.getFMUstate()
    serialised = fmu.serializeFMUstate(state)
    wander = rng.randrange(0, 50)  # go on, then come back
    for k in range(save, save + wander):
        fmu.doStep(times[k], steps[k])
    how = rng.choice(["same", "same, serialised", "new", "new, serialised"])
    target = fmu if how.startswith("same") else new(f"restored{trial}")
    if how.endswith("serialised"):
        restored = target.deSerializeFMUstate(serialised)
        target.setFMUstate(restored); target.freeFMUstate(restored)
    else:
        target.setFMUstate(state)
    fmu.freeFMUstate(state)
    length = rng.randrange(1, 50)
    same = all(target.getReal(outs) == ref[save] for _ in [0])
    for k in range(save, save + length):
        target.doStep(times[k], steps[k])
        same &= target.getReal(outs) == ref[k + 1]
    report.append({"save": save, "how": how, "steps": length, "exact": same})
    for f in {id(fmu): fmu, id(target): target}.values():
        f.terminate(); f.freeInstance()
print(json.dumps(report))
"""


@pytest.mark.slow
@pytest.mark.parametrize("n_links, seed", [(2, 1), (2, 2), (3, 3), (1, 4)])
def test_restored_state_repeats_every_output_at_random_save_points(fmus, tmp_path, n_links, seed):
    """30 random save points along a run of random communication steps (0.005 to 0.25), each
    restored into the same or a new instance, from the state or its serialisation: every output at
    every later point equals the uninterrupted run's bit for bit."""
    run = run_python(RESTORE, str(fmus[n_links]), "30", str(seed), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    assert len(report) == 30 and {r["how"] for r in report} == {"same", "same, serialised", "new",
                                                                 "new, serialised"}
    assert [r for r in report if not r["exact"]] == []


REFUSALS = r"""
import sys, json, ctypes, base64
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate
two, three, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
def open_fmu(path, name):
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    return f, {v.name: v.valueReference for v in md.modelVariables}
fmu, vr = open_fmu(two, "two")
other, _ = open_fmu(three, "three")
s3 = other.getFMUstate(); foreign = other.serializeFMUstate(s3)
state = fmu.getFMUstate(); good = fmu.serializeFMUstate(state)
header, _, body = bytes(good).partition(b"\n")
saved = json.loads(body)
solver = bytearray(base64.b64decode(saved["stepper"]["kernel"]))
solver[60] ^= 4  # one bit of the integrator's state changed: as if damaged in transit
saved["stepper"]["kernel"] = base64.b64encode(bytes(solver)).decode()
damaged = header + b"\n" + json.dumps(saved).encode()
done, _ = open_fmu(two, "done")
done.doStep(0.0, 0.01); done.terminate()
refusals = {
    "unknown value reference": lambda: fmu.getReal([99999]),
    "write to an output": lambda: fmu.setReal([vr["x"]], [1.0]),
    "write to a fixed parameter": lambda: fmu.setReal([vr["b"]], [0.5]),
    "a Real read as a String": lambda: fmu.getString([vr["x"]]),
    "an Integer that does not exist": lambda: fmu.getInteger([vr["x"]]),
    "truncated state": lambda: fmu.deSerializeFMUstate(good[: len(good) // 2]),
    "bytes that are no state": lambda: fmu.deSerializeFMUstate(b"not a state at all"),
    "a Swimmer3 state": lambda: fmu.setFMUstate(fmu.deSerializeFMUstate(foreign)),
    "a damaged integrator state": lambda: fmu.setFMUstate(fmu.deSerializeFMUstate(damaged)),
    "a pointer that is no state": lambda: fmu.setFMUstate(fmi2FMUstate(12345)),
    "step from the wrong time": lambda: fmu.doStep(7.0, 0.01),
    "unknown log category": lambda: fmu.setDebugLogging(True, ["no.such.category"]),
    "step after fmi2Terminate": lambda: done.doStep(0.01, 0.01),
    "set after fmi2Terminate": lambda: done.setReal([vr["b"]], [0.5]),
}
statuses, t = {}, 0.0
for i in range(rounds):
    what = list(refusals)[i % len(refusals)]
    try:
        refusals[what]()
        statuses.setdefault(what, []).append(0)
    except FMICallException as err:
        statuses.setdefault(what, []).append(err.status)
    fmu.doStep(t, 0.01); t += 0.01  # a valid call after each
    done.getReal([vr["x"]])
x = fmu.getReal([vr["x"]])[0]
fmu.setFMUstate(state)  # the state saved before all that still restores
print(json.dumps({"statuses": statuses, "t": t, "x": x, "x0": fmu.getReal([vr["x"]])[0]}))
for f in (fmu, other):
    f.terminate(); f.freeInstance()
done.freeInstance()
"""

SAYS = {
    "unknown value reference": "value reference 99999 is not a variable of Swimmer2",
    "write to an output": "x is an output: it cannot be set",
    "write to a fixed parameter": "parameter b is fixed",
    "a Real read as a String": "is x, a Real variable, not a String",
    "an Integer that does not exist": "is x, a Real variable, not an Integer or Boolean",
    "truncated state": "the serialized FMU state is corrupt or truncated",
    "bytes that are no state": "these bytes are not a serialized state of a swimmer FMU",
    "a Swimmer3 state": "this FMU state is of Swimmer3, not of Swimmer2",
    "a damaged integrator state": "it is damaged: its checksum does not match its contents",
    "a pointer that is no state": "FMUstate is not a state of this FMU",
    "step from the wrong time": "fmi2DoStep from t=7.0, but the FMU is at t=",
    "unknown log category": "unknown log category 'no.such.category'",
    "step after fmi2Terminate": "fmi2DoStep is not allowed in the state 'terminated'",
    "set after fmi2Terminate": "fmi2SetReal is not allowed in the state 'terminated'",
}


def test_refused_calls_say_why_and_leave_the_instance_usable(fmus, tmp_path):
    """112 refused calls of 14 kinds, each followed by a valid step: every one returns fmi2Error
    with its reason on stderr, the instance steps on, and the process exits with status 0."""
    run = run_python(REFUSALS, str(fmus[2]), str(fmus[3]), "112", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    assert set(out["statuses"]) == set(SAYS)
    assert all(codes == [3] * 8 for codes in out["statuses"].values()), out["statuses"]  # fmi2Error
    for what, says in SAYS.items():
        assert says in run.stderr, what
    assert abs(out["t"] - 1.12) < 1e-9 and out["x"] != out["x0"]
