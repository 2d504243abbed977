"""The FMUs Swimmer1/2/3: model description, agreement with the core, variable steps, state,
reset, errors, other importers (libcosimpy, fmpy's command line, a C host) and the Python they start.

Every FMU run happens in a fresh process (``run_scenario``, ``run_python``): in a Python host all
FMUs share the interpreter's modules, and this test process has the core imported already.
"""

import json
import math
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import compile_c_host, run_python, run_scenario
from swimmer.motion import kernel_build
from swimmer.motion.equations import Swimmer
from swimmer.motion.integrator import Stepper, simulate
from swimmer_fmu import interface

CORE_COLUMNS = ["x", "y", "beta", "u", "v", "Omega", "E", "T_body", "T_fluid", "V", "px", "py", "h"]
#: the FMU's energies and momenta against the core's: the same expressions evaluated one state at a
#: time instead of in batches, so equal to rounding (docs/fmus.md, Stepping). Measured over the runs below:
#: at most 5.0e-16 for E, T_body, T_fluid, V, px, py (sizes up to 0.7); 1.07e-14 for h, which adds
#: x py - y px with |x| up to 38
CONSERVED_BOUND = {"E": 2e-15, "T_body": 2e-15, "T_fluid": 2e-15, "V": 2e-15, "px": 2e-15, "py": 2e-15, "h": 4e-14}


def model_description(path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def core_columns(n_links: int) -> list[str]:
    n = n_links - 1
    columns = [c for c in CORE_COLUMNS if n or c != "V"]  # one link: no spring, no torque
    return (columns + [f"theta{i}" for i in range(1, n + 1)] + [f"dtheta{i}" for i in range(1, n + 1)]
            + (["W"] if n else []))


def max_difference(result: dict, columns: dict, names) -> float:
    return max(float(np.max(np.abs(np.array(result["values"][c]) - columns[c]))) for c in names)


def assert_agrees_with_the_core(result: dict, columns: dict, names) -> None:
    """The pose, velocities and shape equal the core's to the last bit (README); the energies and
    momenta are within ``CONSERVED_BOUND``."""
    for c in names:
        fmu = np.array(result["values"][c])
        if c in CONSERVED_BOUND:
            assert np.max(np.abs(fmu - columns[c])) <= CONSERVED_BOUND[c], (c, np.max(np.abs(fmu - columns[c])))
        else:
            assert np.array_equal(fmu, columns[c]), (c, np.max(np.abs(fmu - columns[c])))


# -- the model description ---------------------------------------------------------------------


@pytest.mark.parametrize("n_links", [1, 2, 3])
def test_fmu_validates_and_declares_the_interface(fmus, n_links):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[n_links])) == []
    root = model_description(fmus[n_links])
    assert root.get("modelName") == f"Swimmer{n_links}"
    cs = root.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUstate"] == cs["canSerializeFMUstate"] == "true"
    assert cs["canHandleVariableCommunicationStepSize"] == "true"
    experiment = root.find("DefaultExperiment").attrib
    assert float(experiment["stopTime"]) == 80 and float(experiment["stepSize"]) == 0.01
    variables = root.find("ModelVariables").findall("ScalarVariable")
    names = [v.get("name") for v in variables]
    assert names == [v.name for v in interface.parameters(n_links) + interface.inputs(n_links)
                     + interface.outputs(n_links)]
    assert cs["canInterpolateInputs"] == "false"  # the torques are held over each step
    n = n_links - 1
    expected = {"b", "rtol", "x_start", "y_start", "beta_start", "u_start", "v_start", "Omega_start",
                "x", "y", "beta", "u", "v", "Omega", "E", "T_body", "T_fluid", "px", "py", "h"}
    expected |= {f"{p}{i}{s}" for i in range(1, n + 1) for p, s in (("k", ""), ("theta", ""), ("dtheta", ""),
                                                                    ("theta", "_start"), ("dtheta", "_start"))}
    expected |= {f"link{j}_{q}" for j in range(n_links) for q in ("x", "y", "angle")}
    expected |= {"l", "V", "W"} | {f"tau{i}" for i in range(1, n + 1)} if n else set()  # one link: no hinge
    assert set(names) == expected | {"added_mass"}
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    assert units == {name: ({"rad": str(rad)} if rad else {}) for name, rad in interface.UNITS.items()}
    declared = {v.name: v for v in interface.parameters(n_links) + interface.inputs(n_links)
                + interface.outputs(n_links)}
    for var in variables:
        name, real = var.get("name"), var.find("Real")
        assert len(var.get("description", "")) > 10, name
        if var.get("causality") == "parameter":
            assert var.get("variability") == "fixed" and var.get("initial") == "exact", name
        elif var.get("causality") == "input":  # FMI: a start value, no initial attribute
            assert var.get("initial") is None and float(var.find("Real").get("start")) == 0.0, name
        else:
            assert var.get("initial") == "calculated" and var.find("Real").get("start") is None, name
        if real is not None:
            assert real.get("unit") in units, name
            for bound in ("min", "max"):
                value = getattr(declared[name], bound)
                assert (real.get(bound) is None) if value is None else float(real.get(bound)) == value, name
        if n == 0:
            assert "hinge" not in var.get("description"), name
    u_start = next(v for v in variables if v.get("name") == "u_start")
    assert float(u_start.find("Real").get("start")) == 1.0
    outputs = [i for i, v in enumerate(variables, start=1) if v.get("causality") == "output"]
    structure = root.find("ModelStructure")
    for section in ("Outputs", "InitialUnknowns"):
        assert [int(u.get("index")) for u in structure.find(section)] == outputs


@pytest.mark.parametrize("n_links", [1, 2])
def test_fmu_bundles_its_code_and_documentation(fmus, n_links):
    name = f"Swimmer{n_links}"
    with zipfile.ZipFile(fmus[n_links]) as z:
        files = set(z.namelist())
        doc = z.read("documentation/index.html").decode()
        config = z.read("resources/swimmer_fmu.cfg").decode()
    assert {f"resources/{name}.py", "resources/swimmer/motion/equations.py", "resources/swimmer_fmu/slave.py",
            "resources/swimmer/fluid/bie.py", f"binaries/linux64/{name}.so",
            "binaries/linux64/swimmer_fmu_bridge.so", "documentation/reference_result.csv",
            "documentation/reference_energy.png", "documentation/LICENSE.txt"} <= files
    kernel_sources = {f"resources/swimmer/motion/{kernel_build.SOURCE}"}  # (compiled when the FMU is staged)
    kernel_sources |= {f"resources/swimmer/fluid/{name}" for name in kernel_build.FLUID}  # (carried, not built)
    assert not any("__pycache__" in f or f.endswith(".c") for f in files - kernel_sources)
    kernel = [f for f in files if f.startswith("resources/swimmer/motion/_kernel_")]
    assert len(kernel) == 1 and "resources/swimmer/motion/kernel_tables.h" in files  # (its sources name it)
    assert f"model={name}\n" in config and f"python={sys.executable}\n" in config
    for needed in ("numpy", "scipy", "SWIMMER_FMU_PYTHON", sys.executable, "fmi2Error", "swimmer.contact",
                   "dPx/dt = Omega Py", "counter-clockwise", f"fmpy simulate {name}.fmu --output-interval 0.1"):
        assert needed in doc, needed
    assert ("hinge" in doc) == (n_links > 1) and "LD_PRELOAD" in doc  # (that it is not needed)


@pytest.mark.parametrize("n_links", [1, 2, 3])
def test_the_documented_command_reproduces_the_reference_result(fmus, tmp_path, n_links):
    """The FMU ships the result of its default experiment; the command its documentation gives
    (fmpy's command line) reproduces it character for character."""
    fmu = shutil.copy(fmus[n_links], tmp_path)
    command = ["fmpy", "simulate", Path(fmu).name, "--output-interval", "0.1", "--output-file", "mine.csv"]
    assert " ".join(command).replace("mine.csv", "reference_result.csv") in \
        zipfile.ZipFile(fmu).read("documentation/index.html").decode()
    run = subprocess.run([str(Path(sys.executable).parent / "fmpy"), *command[1:]], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    shipped = zipfile.ZipFile(fmu).read("documentation/reference_result.csv").decode()
    mine = (tmp_path / "mine.csv").read_text()
    assert mine == shipped
    rows = mine.splitlines()
    assert len(rows) == 802 and rows[-1].startswith("80.0,")


# -- agreement with the core -------------------------------------------------------------------


@pytest.mark.slow
def test_swimmer2_agrees_with_the_core_over_the_default_experiment(fmus, tmp_path):
    """T = 80, step 0.01, rtol 1e-10, the paper's perturbation (the FMU's defaults)."""
    result, _ = run_scenario({"fmu": fmus[2]}, tmp_path)
    assert result["error"] is None and result["time"][-1] == 80.0 and len(result["time"]) == 8001
    swimmer = Swimmer(0.1, [0.35], torque=[0.0])  # (the FMU: its torque input held at 0)
    run = simulate(swimmer, swimmer.state(theta=[0.1]), 80.0, 0.01, 1e-10)
    assert np.array_equal(result["time"], run.t)
    assert max_difference(result, run.columns(), core_columns(2)) <= 1e-9
    assert_agrees_with_the_core(result, run.columns(), core_columns(2))
    assert any("physics core swimmer" in message and "/resources/swimmer" in message
               for _, category, message in result["log"] if category == "swimmer.info")


@pytest.mark.slow
@pytest.mark.parametrize("n_links, start, b, k", [
    (1, {"v_start": 0.05, "Omega_start": 0.01, "beta_start": 0.3}, 0.3, []),
    (3, {"theta1_start": 0.1, "theta2_start": -0.05, "dtheta2_start": 0.02}, 0.2, [0.4, 0.6]),
])
def test_swimmer1_and_swimmer3_agree_with_the_core(fmus, tmp_path, n_links, start, b, k):
    parameters = {"b": b, **{f"k{i + 1}": v for i, v in enumerate(k)}}
    result, _ = run_scenario({"fmu": fmus[n_links], "stop_time": 10, "start_values": {**parameters, **start}},
                             tmp_path)
    assert result["error"] is None
    swimmer = Swimmer(b, k, torque=[0.0] * len(k) if k else None)  # (the FMU: torque inputs held at 0)
    n = n_links - 1
    y0 = swimmer.state(theta=[start.get(f"theta{i}_start", 0.0) for i in range(1, n + 1)],
                       dtheta=[start.get(f"dtheta{i}_start", 0.0) for i in range(1, n + 1)],
                       v=start.get("v_start", 0.0), omega=start.get("Omega_start", 0.0),
                       pose=(0.0, 0.0, start.get("beta_start", 0.0)))
    run = simulate(swimmer, y0, 10.0, 0.01, 1e-10)
    assert np.array_equal(result["time"], run.t)
    assert max_difference(result, run.columns(), core_columns(n_links)) <= 1e-9
    assert_agrees_with_the_core(result, run.columns(), core_columns(n_links))


@pytest.mark.slow
def test_link_outputs_draw_the_chain(fmus, tmp_path):
    """Neighbouring centres are 2 l apart through the hinge; the angles add up the hinge angles."""
    result, _ = run_scenario({"fmu": fmus[3], "stop_time": 2, "start_values": {"theta2_start": 0.2}}, tmp_path)
    v = {name: np.array(values) for name, values in result["values"].items()}
    assert np.array_equal(v["link0_x"], v["x"]) and np.array_equal(v["link0_y"], v["y"])
    assert np.array_equal(v["link0_angle"], v["beta"])
    # to rounding, absolute (measured: angles 5.6e-17, positions 4.4e-16 with |x| up to 6.2); no
    # relative tolerance, under which an error of 1e-6 in a position would pass
    for j in (1, 2):
        assert np.allclose(v[f"link{j}_angle"] - v[f"link{j - 1}_angle"], v[f"theta{j}"], rtol=0, atol=1e-15)
        hinge_x = v[f"link{j - 1}_x"] + 1.1 * np.cos(v[f"link{j - 1}_angle"])
        hinge_y = v[f"link{j - 1}_y"] + 1.1 * np.sin(v[f"link{j - 1}_angle"])
        assert np.allclose(v[f"link{j}_x"] - hinge_x, 1.1 * np.cos(v[f"link{j}_angle"]), rtol=0, atol=4e-15)
        assert np.allclose(v[f"link{j}_y"] - hinge_y, 1.1 * np.sin(v[f"link{j}_angle"]), rtol=0, atol=4e-15)
    # and the chain moves (a frozen one draws correctly too): link 2 turns by more than 0.1 rad, and so
    # does the hinge angle theta2 (measured 0.33 and 0.26)
    assert np.ptp(v["link2_angle"]) > 0.1 and np.ptp(v["theta2"]) > 0.1, (np.ptp(v["link2_angle"]), np.ptp(v["theta2"]))


@pytest.mark.slow
def test_variable_communication_steps_continue_one_trajectory(fmus, tmp_path):
    """Steps 0.01 and 0.037 in turn: the same trajectory as the core's stepper sampled there."""
    result, _ = run_scenario({"fmu": fmus[2], "stop_time": 20, "steps": [0.01, 0.037]}, tmp_path)
    swimmer = Swimmer(0.1, [0.35], torque=[0.0])  # (the FMU: its torque input held at 0)
    stepper = Stepper(swimmer, swimmer.state(theta=[0.1]), 1e-10)
    times = result["time"]
    core = swimmer.layout.columns(np.array([stepper.advance(t) for t in times]))  # by name, not position
    theta = np.array(result["values"]["theta1"])
    assert np.max(np.abs(theta - core["theta1"])) <= 1e-9
    assert np.max(np.abs(np.array(result["values"]["x"]) - core["x"])) <= 1e-9
    assert np.array_equal(theta, core["theta1"])  # to the last bit (README)
    assert np.array_equal(result["values"]["x"], core["x"])
    # (the differences of communication points near t = 20 carry its rounding, ulp(20) = 3.6e-15)
    assert np.diff(times).min() > 0.009 and np.isclose(np.diff(times).max(), 0.037, rtol=0, atol=1e-14)


# -- state, reset, re-instantiation ------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("n_links, steps", [(2, [0.01, 0.037]), (2, [0.01]), (3, [0.01, 0.037]), (3, [0.01])])
def test_restored_state_repeats_the_run_bit_for_bit(fmus, tmp_path, n_links, steps):
    """Save at t = 5 (serialised), go on to 12, restore into the same and into a new instance, repeat.
    Constant steps exercise the outputs computed ahead in batches (they are part of the state)."""
    result, _ = run_scenario({"fmu": fmus[n_links], "stop_time": 12, "steps": steps, "save_at": 5}, tmp_path)
    assert result["error"] is None
    start = result["time"].index(result["restored_same"]["time"][0])
    assert 5 <= result["time"][start] < 5.04
    for key in ("restored_same", "restored_new"):
        repeat = result[key]
        assert repeat["error"] is None and repeat["time"] == result["time"][start:]
        for name, values in result["values"].items():
            assert repeat["values"][name] == values[start:], (key, name)  # exact equality


LOOP = r"""
import sys, json
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path, how, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
md = read_model_description(path); folder = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
outputs = [vr[n] for n in ("x", "theta1", "E", "h")]
finals = []
fmu = None
for i in range(count):
    if fmu is None or how == "instantiate":
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="Swimmer2", instanceName=f"run{i}")
        fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["theta1_start"]], [0.1 + 0.001 * (i % 2)])
    fmu.exitInitializationMode()
    for k in range(50):
        fmu.doStep(0.01 * k, 0.01)
    finals.append(fmu.getReal(outputs))
    if how == "instantiate":
        fmu.terminate(); fmu.freeInstance()
    else:
        fmu.reset()
print(json.dumps(finals))
"""


@pytest.mark.slow
@pytest.mark.parametrize("how", ["reset", "instantiate"])
def test_reset_and_reinstantiation_many_times_in_one_process(fmus, tmp_path, how):
    run = run_python(LOOP, str(fmus[2]), how, "40", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    finals = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    assert len(finals) == 40
    assert all(f == finals[0] for f in finals[0::2]) and all(f == finals[1] for f in finals[1::2])
    assert finals[0] != finals[1]  # the parameters set after each reset took effect


# -- errors ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name, value, says", [
    ("b", 0.0, "b (aspect ratio b/a) must be >= 1e-06"),
    ("b", -1.0, "b (aspect ratio b/a) must be >= 1e-06"),
    ("b", math.nan, "b must be a finite real number"),
    ("k1", -0.1, "k1 (spring stiffness) must be >= 0"),
    ("l", 1.0, "l (centre-to-hinge distance, in units of a) must be > 1"),
    ("rtol", 1.0, "rtol must be in [2.22e-14, 0.01]"),
    ("theta1_start", math.nan, "theta1_start must be a finite real number"),
    ("theta1_start", 3.0, "initial shape has links 0 and 1 touching"),
    ("added_mass", "fem", "added-mass method 'fem' not understood"),
])
def test_bad_parameters_fail_initialisation_with_a_message(fmus, tmp_path, name, value, says):
    result, stderr = run_scenario({"fmu": fmus[2], "stop_time": 1, "start_values": {name: value}}, tmp_path)
    error = result["error"]
    assert error["call"] == "fmi2ExitInitializationMode" and "status 3 (error)" in error["message"]
    logged = [(status, message) for status, category, message in result["log"] if category == "swimmer.parameter"]
    assert len(logged) == 1 and logged[0][0] == "error" and says in logged[0][1]
    assert "error [swimmer.parameter]" in stderr and says in stderr


@pytest.mark.slow
def test_without_debug_logging_errors_still_reach_the_log_and_stderr(fmus, tmp_path):
    result, stderr = run_scenario({"fmu": fmus[2], "stop_time": 1, "debug_logging": False,
                                   "start_values": {"k1": -1.0}}, tmp_path)
    assert result["error"] is not None
    assert [(s, c) for s, c, _ in result["log"]] == [("error", "swimmer.parameter")]  # no info messages
    assert "k1 (spring stiffness) must be >= 0" in result["log"][0][2]
    assert "Swimmer2 instance 'Swimmer2': error [swimmer.parameter]" in stderr
    assert "k1 (spring stiffness) must be >= 0" in stderr


CONTACT_START = {"added_mass": "panels:8", "k1": 0.0, "theta1_start": 2.6, "dtheta1_start": 5.0, "rtol": 1e-8}


@pytest.mark.slow
def test_links_that_touch_end_the_run_with_discard(fmus, tmp_path):
    """The cheap panel model reaches contact quickly (see test_dynamics_conservation)."""
    result, stderr = run_scenario({"fmu": fmus[2], "stop_time": 5, "start_values": CONTACT_START}, tmp_path)
    error = result["error"]
    assert error["call"] == "fmi2DoStep" and 0 < error["time"] < 5 and "discard" in error["message"]
    logged = [m for s, c, m in result["log"] if c == "swimmer.contact" and s == "warning"]
    assert len(logged) == 1 and "links 0 and 1 touch" in logged[0]  # at an accepted step or within one
    assert "warning [swimmer.contact]" in stderr


@pytest.mark.slow
def test_fmpy_simulate_ends_its_result_at_contact(fmus, tmp_path):
    """fmpy's command line stops at fmi2Discard with fmi2Terminated true and keeps the result up to
    fmi2LastSuccessfulTime: the contact, or the last accepted step before it (a step whose stages
    overlap the links stops at its start)."""
    csv_path = tmp_path / "contact.csv"
    start = [f"{name}={value}" for name, value in CONTACT_START.items()]
    run = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmus[2]), "--stop-time", "5",
                          "--output-interval", "0.01", "--output-file", str(csv_path), "--start-values",
                          *[part for item in start for part in item.split("=", 1)]],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr and "warning [swimmer.contact]" in run.stderr
    data = np.genfromtxt(csv_path, delimiter=",", names=True)
    touched = float(re.search(r"the outputs are at t=([0-9.e+-]+)\)", run.stderr).group(1))
    assert 0 < touched < 5 and data["time"][-1] == pytest.approx(touched, rel=0, abs=1e-9)
    assert np.all(np.diff(data["time"]) > 0)


@pytest.mark.slow
def test_an_integrator_failure_ends_the_step_with_an_error(fmus, tmp_path):
    """A start so fast that DOP853's step underflows (the state is finite; its motion is not resolvable)."""
    result, stderr = run_scenario({"fmu": fmus[2], "stop_time": 1, "start_values": {"u_start": 1e150}}, tmp_path)
    logged = [m for s, c, m in result["log"] if c == "swimmer.integrator" and s == "error"]
    assert result["error"]["call"] == "fmi2DoStep"
    assert len(logged) == 1 and "integrator failed at t=0" in logged[0]
    assert "error [swimmer.integrator]" in stderr


RECOVER = r"""
import sys, json
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException
path = sys.argv[1]
md = read_model_description(path); folder = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="Swimmer2", instanceName="a")
fmu.instantiate()
statuses = []
for i in range(20):  # fail, reset, fail again ...
    fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode()
    fmu.setReal([vr["b"]], [-1.0])
    try:
        fmu.exitInitializationMode()
    except FMICallException as err:
        statuses.append(err.status)
    fmu.reset()
fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode(); fmu.exitInitializationMode()
state = fmu.getFMUstate()
try:
    fmu.doStep(1.0, 0.01)  # not the current time
except FMICallException as err:
    statuses.append(err.status)
fmu.setFMUstate(state)  # an error leaves the instance restorable
for k in range(100):
    fmu.doStep(0.01 * k, 0.01)
print(json.dumps({"statuses": statuses, "theta1": fmu.getReal([vr["theta1"]])[0]}))
fmu.terminate(); fmu.freeInstance()
"""


@pytest.mark.slow
def test_after_errors_the_instance_can_be_reset_or_restored(fmus, tmp_path):
    run = run_python(RECOVER, str(fmus[2]), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    assert out["statuses"] == [3] * 21  # fmi2Error
    assert "error [swimmer.usage]: fmi2DoStep from t=1.0, but the FMU is at t=0.0" in run.stderr
    swimmer = Swimmer(0.1, [0.35], torque=[0.0])  # (the FMU: its torque input held at 0)
    expected = Stepper(swimmer, swimmer.state(theta=[0.1]), 1e-10).advance(1.0)[3]
    assert abs(out["theta1"] - expected) <= 1e-12
    assert out["theta1"] == expected  # to the last bit (README)


# -- other importers (several FMUs in one process: tests/test_fmu_hosts.py) ------------------------

COSIM = r"""
import sys, json
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimSlave import CosimLocalSlave
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.WARNING)
path, names = sys.argv[1], sys.argv[2].split(",")
execution = CosimExecution.from_step_size(step_size=10_000_000)  # 0.01 in nanoseconds
index = execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="fish"))
observer = CosimObserver.create_last_value()
execution.add_observer(observer=observer)
refs = {v.name.decode(): v.reference for v in execution.slave_variables(slave_index=index)}
execution.real_initial_value(slave_index=index, variable_reference=refs["b"], value=0.2)
execution.real_initial_value(slave_index=index, variable_reference=refs["theta1_start"], value=0.05)
ok = execution.simulate_until(target_time=2_000_000_000)
values = observer.last_real_values(slave_index=index, variable_references=[refs[n] for n in names])
print(json.dumps({"ok": ok, "values": dict(zip(names, values)), "status": execution.status().current_time}))
"""


@pytest.mark.slow
def test_libcosimpy_runs_the_same_fmu_with_the_same_results(fmus, tmp_path):
    names = ["x", "y", "beta", "theta1", "dtheta1", "E", "px", "h"]
    run = run_python(COSIM, str(fmus[2]), ",".join(names), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])  # (fmpy prints logged errors before)
    assert out["ok"] and out["status"] == 2_000_000_000
    result, _ = run_scenario({"fmu": fmus[2], "stop_time": 2, "start_values": {"b": 0.2, "theta1_start": 0.05},
                              "outputs": names}, tmp_path)
    for name in names:
        assert abs(out["values"][name] - result["values"][name][-1]) <= 1e-12, name
        assert out["values"][name] == result["values"][name][-1], name  # bit for bit: the same FMU and steps


def test_fmpy_command_line_simulates_the_fmu(fmus, tmp_path):
    import subprocess
    import sys

    csv = tmp_path / "out.csv"
    fmpy = Path(sys.executable).parent / "fmpy"  # the command users run
    run = subprocess.run([str(fmpy), "simulate", str(fmus[2]), "--stop-time", "2",
                          "--output-interval", "0.01", "--start-values", "b", "0.2", "--output-file", str(csv)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    header = csv.read_text().splitlines()[0].replace('"', "").split(",")
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert header[0] == "time" and {"x", "theta1", "E", "link1_angle"} <= set(header)
    assert rows[-1, 0] == 2.0 and rows.shape[0] == 201


def host_arguments(host: Path, folder: Path, fmu: Path, t_end: float) -> list[str]:
    """The C host's command line: run the FMU extracted in ``folder`` to ``t_end``, print E and x."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    return [str(host), str(folder), md.coSimulation.modelIdentifier, md.guid, str(t_end), str(refs["E"]),
            str(refs["x"])]


@pytest.fixture(scope="module")
def c_host(fmus, tmp_path_factory):
    """``{n_links: command line}`` of the C host for each FMU, extracted to a folder of its own."""
    folder = tmp_path_factory.mktemp("c_host")
    host = compile_c_host(folder / "host")
    out = {}
    for n, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder / fmu.stem)
        out[n] = host_arguments(host, folder / fmu.stem, fmu, 1.0)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("n_links", [1, 2, 3])
def test_a_c_host_runs_the_fmu_with_a_clean_environment(fmus, c_host, tmp_path, n_links):
    """No LD_PRELOAD, PYTHONHOME or PYTHONPATH: the FMU starts the Python it was built with, and the
    host exits with status 0 and the numbers of a Python host (fmpy). Only ``SWIMMER_CACHE`` is passed:
    both hosts must read the session's surrogates (under ``env -i`` the FMU would read ``~/.cache``,
    whose files may come from a process with other BLAS threads, other in the last bits)."""
    clean = ["env", "-i", f"SWIMMER_CACHE={os.environ['SWIMMER_CACHE']}"]
    run = subprocess.run([*clean, *c_host[n_links]], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    assert "exit init status 0" in lines and lines[-1] == "done", run.stdout + run.stderr
    assert any("physics core swimmer" in line and "resources/swimmer" in line for line in lines)
    energy, x = (float(v) for v in next(line for line in lines if line.startswith("outputs")).split()[1:])
    result, _ = run_scenario({"fmu": fmus[n_links], "stop_time": 1, "outputs": ["E", "x"]}, tmp_path)
    assert (energy, x) == (result["values"]["E"][-1], result["values"]["x"][-1])


def test_swimmer_fmu_python_chooses_the_python_and_a_missing_one_is_named(c_host, tmp_path):
    """SWIMMER_FMU_PYTHON overrides the recorded Python; one that does not exist is one message."""
    env = ["env", "-i", f"SWIMMER_FMU_PYTHON={sys.executable}"]
    good = subprocess.run([*env, *c_host[2]], capture_output=True, text=True, timeout=300)
    assert good.returncode == 0 and good.stdout.splitlines()[-1] == "done", good.stdout + good.stderr
    missing = str(tmp_path / "no" / "python")
    bad = subprocess.run(["env", "-i", f"SWIMMER_FMU_PYTHON={missing}", *c_host[2]], capture_output=True, text=True,
                         timeout=300)
    says = f"{missing} (from SWIMMER_FMU_PYTHON) does not exist or cannot be run (No such file or directory)"
    assert bad.returncode == 1 and "instantiate failed" in bad.stdout  # the host's own exit, not a crash
    assert f"[log 3 swimmer.python] {says}" in bad.stdout  # in the host's log ...
    assert f"Swimmer2 instance 'c-host': error [swimmer.python]: {says}" in bad.stderr  # ... and on stderr


def _recording(fmu: Path, folder: Path, python: str) -> Path:
    """``fmu`` extracted to ``folder``, its recorded Python (``resources/swimmer_fmu.cfg``) made ``python``."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    cfg = folder / "resources" / "swimmer_fmu.cfg"
    cfg.write_text(re.sub(r"(?m)^python=.*$", lambda _: f"python={python}", cfg.read_text()))
    return folder


def test_a_vanished_recorded_python_is_named_and_no_other_is_started(fmus, tmp_path):
    """The recorded Python (a virtual environment's, moved away) does not exist: the loader says so and
    names SWIMMER_FMU_PYTHON, instead of starting the base interpreter of that environment (issue 21, item 2)."""
    host = compile_c_host(tmp_path / "host")
    gone = str(tmp_path / "moved-away" / ".venv" / "bin" / "python")
    folder = _recording(fmus[2], tmp_path / "fmu", gone)
    run = subprocess.run(["env", "-i", *host_arguments(host, folder, fmus[2], 1.0)], capture_output=True, text=True,
                         timeout=300)
    says = (f"{gone} (from the Python this FMU was built with (resources/swimmer_fmu.cfg)) does not exist or cannot "
            "be run (No such file or directory): set SWIMMER_FMU_PYTHON=/path/to/python")
    assert run.returncode == 1 and "instantiate failed" in run.stdout, run.stdout + run.stderr
    assert f"[log 3 swimmer.python] {says}" in run.stdout and says in run.stderr
    assert "pip install" not in run.stdout + run.stderr  # no advice for a Python that is not there


def _run_with_a_python_that_reports(fmus, tmp_path: Path, lib, prefix) -> tuple[Path, subprocess.CompletedProcess]:
    """Swimmer2 in the C host, its recorded Python a script that answers the loader's question with this
    Python's version, the libpython ``lib`` and the prefix ``prefix``; the script's path and the run."""
    import sysconfig

    fake = tmp_path / "bin" / "python"
    fake.parent.mkdir()
    fake.write_text(f"#!/bin/sh\nprintf '%s\\n%s\\n%s\\n' {sysconfig.get_python_version()} {lib} {prefix}\n")
    fake.chmod(0o755)
    host = compile_c_host(tmp_path / "host")
    folder = _recording(fmus[2], tmp_path / "fmu", str(fake))
    run = subprocess.run(["env", "-i", *host_arguments(host, folder, fmus[2], 1.0)], capture_output=True, text=True,
                         timeout=300)
    return fake, run


def test_a_python_that_starts_with_another_prefix_is_refused(fmus, tmp_path):
    """The interpreter started must be the environment the chosen Python reports: a 'python' that
    reports a prefix the started interpreter does not get is refused, naming both."""
    from swimmer_fmu.runtime import libpython

    fake, run = _run_with_a_python_that_reports(fmus, tmp_path, libpython(), tmp_path / "chosen-prefix")
    assert run.returncode == 1 and "instantiate failed" in run.stdout, run.stdout + run.stderr
    assert f"not {tmp_path / 'chosen-prefix'} (what {fake} reports)" in run.stderr


def test_an_unreadable_libpython_names_the_fix(fmus, tmp_path):
    """A libpython that cannot be loaded (a folder the user cannot read: here a path with nothing
    there, since root reads everything) names SWIMMER_FMU_PYTHON as the way out."""
    lib = tmp_path / "unreadable" / "libpython3.so"
    fake, run = _run_with_a_python_that_reports(fmus, tmp_path, lib, tmp_path)
    assert run.returncode == 1 and "instantiate failed" in run.stdout, run.stdout + run.stderr
    assert f"cannot load {lib}, the libpython of {fake}" in run.stderr
    assert "set SWIMMER_FMU_PYTHON=/path/to/python to a Python 3.11 whose shared libpython this process can read" \
        in run.stderr


FREE_NULL = r"""
import sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier=md.coSimulation.modelIdentifier)
fmu.instantiate()  # the bridge is loaded from here on
fmu.fmi2FreeInstance(None)  # what OMSimulator calls after a failed instantiation
fmu.freeInstance()
print("done")
"""


def test_freeing_a_null_instance_is_ignored_silently(fmus, tmp_path):
    """fmi2FreeInstance(NULL) has no effect (FMI 2.0, section 2.1.5): no error message, the process exits 0."""
    run = run_python(FREE_NULL, str(fmus[2]), cwd=tmp_path)
    assert run.returncode == 0 and run.stdout.split() == ["done"], run.stderr
    assert "NULL" not in run.stderr and "error" not in run.stderr


def test_a_host_of_another_python_version_is_told_its_whole_version(fmus, tmp_path):
    """A Python host of another version than the FMU's gets its version number whole (the message cut
    Python's version string at 20 characters: "3.12.1 (main, May  9,"). Here the FMU's recorded version
    is made 3.1, which this 3.11 host is not."""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(fmus[2]) as z:
        z.extractall(folder)
    cfg = folder / "resources" / "swimmer_fmu.cfg"
    cfg.write_text(re.sub(r"(?m)^python_version=.*$", "python_version=3.1", cfg.read_text()))
    run = run_python("import sys; from fmpy import simulate_fmu; simulate_fmu(sys.argv[1], stop_time=1)", str(folder),
                     cwd=tmp_path)
    assert run.returncode == 1 and "Failed to instantiate" in run.stderr
    running = sys.version.split()[0]
    assert (f"this process runs Python {running}, but this FMU was built for Python 3.1 (its bridge is compiled "
            "against that C API)") in run.stderr


def python_without(tmp_path: Path, missing: str) -> Path:
    """A virtual environment that has this one's packages except ``missing`` (a .pth file points at
    a folder of links to the others); returns its python."""
    import site

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    packages = tmp_path / "packages"
    packages.mkdir()
    for folder in site.getsitepackages():
        for entry in Path(folder).iterdir():
            if not entry.name.startswith((missing, "_")) and entry.name != "__pycache__":
                (packages / entry.name).symlink_to(entry)
    purelib = subprocess.run([str(venv / "bin" / "python"), "-c",
                              "import sysconfig; print(sysconfig.get_path('purelib'))"],
                             capture_output=True, text=True, check=True).stdout.strip()
    (Path(purelib) / "others.pth").write_text(str(packages) + "\n")
    return venv / "bin" / "python"


def test_a_missing_package_is_one_clear_message_in_any_host(fmus, c_host, tmp_path):
    """A Python without scipy: the C host (SWIMMER_FMU_PYTHON) and fmpy (running in that Python) both
    get one message naming the package, the Python and the fix, without debug logging."""
    python = python_without(tmp_path, "scipy")
    says = "Swimmer2 needs the Python package(s) scipy, missing from the Python that runs it: " + str(python)
    run = subprocess.run(["env", "-i", f"SWIMMER_FMU_PYTHON={python}", *c_host[2]], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 1 and "instantiate failed" in run.stdout, run.stdout + run.stderr
    assert says in run.stdout and says in run.stderr and f"{python} -m pip install scipy" in run.stderr
    fmpy = subprocess.run([str(python), "-c", "import sys; from fmpy import simulate_fmu; simulate_fmu(sys.argv[1])",
                           str(fmus[2])], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert fmpy.returncode == 1 and "Failed to instantiate" in fmpy.stderr
    assert says in fmpy.stderr and fmpy.stderr.count("needs the Python package") >= 1
