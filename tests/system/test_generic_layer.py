"""The generic FMI layer (fmu/fmi2) carries a second model: the damped oscillator of fmu/oscillator,
packaged here from its cdylib and the modelDescription.xml its table generates, and simulated by fmpy
against the analytic solution. This is what shows that the layer is generic, not only that it compiles
without the crane."""

import math
import os
import pathlib
import shutil
import subprocess
import zipfile

import fmpy
from fmpy.validation import validate_fmu
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

ROOT = pathlib.Path(__file__).resolve().parents[2]
CARGO = os.environ.get("CARGO", "cargo")

# The oscillator's defaults (fmu/oscillator/src/lib.rs): m x'' + c x' + k x = F, x(0) = x0, v(0) = 0.
M, C, K, X0 = 1.0, 0.4, 4.0, 1.0


def analytic(t, m=M, c=C, k=K, x0=X0, force=0.0):
    """The underdamped solution from rest at x0 under a constant force."""
    w0 = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = w0 * math.sqrt(1 - zeta**2)
    xs = force / k
    a = x0 - xs
    return xs + a * np.exp(-zeta * w0 * t) * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))


def logging_callbacks():
    """fmi2 callbacks whose logger appends (status, message) to the returned list."""
    messages = []

    def logger(component, instance, status, category, message):
        messages.append((status, message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return messages, callbacks


@pytest.fixture(scope="module")
def oscillator_fmu(tmp_path_factory):
    if shutil.which(CARGO) is None:
        pytest.skip("cargo is not on PATH: the oscillator FMU is built by this test")
    # The whole workspace, as tests/run.sh builds it (then nothing is left to build): `-p oscillator`
    # would resolve the dependencies' features for the oscillator alone and rebuild them.
    subprocess.run([CARGO, "build", "-q", "--locked", "--workspace"], cwd=ROOT, check=True)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    xml = subprocess.run([str(target / "debug" / "oscillator-description")],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    lib = target / "debug" / "liboscillator.so"
    path = tmp_path_factory.mktemp("oscillator") / "Oscillator.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", xml)
        z.write(lib, "binaries/linux64/Oscillator.so")
    return str(path)


def test_fmpy_validates_the_second_fmu(oscillator_fmu):
    assert validate_fmu(oscillator_fmu) == []
    md = fmpy.read_model_description(oscillator_fmu)
    assert md.modelName == "Oscillator"
    assert [v.name for v in md.modelVariables] == ["m", "c", "k", "x0", "F", "x", "v", "panicOnStep", "a"]
    # Model Exchange too: the states x and v, their derivatives v and a.
    assert md.modelExchange.modelIdentifier == "Oscillator"
    assert [(d.variable.name, d.variable.derivative.name) for d in md.derivatives] == [("v", "x"), ("a", "v")]


@pytest.mark.parametrize("solver", ["CVode", "Euler"])
def test_model_exchange_matches_the_analytic_solution(oscillator_fmu, solver):
    """The layer's Model Exchange on the second model: fmpy integrates it (CVode at rtol 1e-10,
    Euler at 1e-4 s) to the analytic free response within 1e-8 and 1e-3 (measured 4.1e-9, 3.7e-4)."""
    h = 1e-4 if solver == "Euler" else 0.01
    r = fmpy.simulate_fmu(oscillator_fmu, fmi_type="ModelExchange", solver=solver, relative_tolerance=1e-10,
                          step_size=h, output_interval=h, stop_time=10.0, output=["x"])
    err = np.max(np.abs(r["x"] - analytic(r["time"])))
    print(solver, err)
    assert err < (1e-3 if solver == "Euler" else 1e-8), err


def test_free_response_matches_the_analytic_solution(oscillator_fmu):
    # RK4 in sub-steps of 1 ms: the global error is O((w h)^4) ~ 1e-12 here; 1e-8 leaves room and
    # is still 1e-7 of the amplitude, far below any wrong term (a 1 % error in c shifts x by 1e-3).
    r = fmpy.simulate_fmu(oscillator_fmu, stop_time=10.0, output_interval=0.01, output=["x", "v"])
    assert r["time"][-1] == pytest.approx(10.0)
    err = np.max(np.abs(r["x"] - analytic(r["time"])))
    assert err < 1e-8, err
    # v is the derivative of x: compare with the analytic one by central differences of the formula.
    t = r["time"][1:-1]
    dv = (analytic(t + 1e-6) - analytic(t - 1e-6)) / 2e-6
    assert np.max(np.abs(r["v"][1:-1] - dv)) < 1e-6


def test_parameters_and_input_reach_the_equations(oscillator_fmu):
    r = fmpy.simulate_fmu(oscillator_fmu, stop_time=10.0, output_interval=0.01, output=["x"],
                          start_values={"k": 9.0, "x0": 0.5, "c": 1.2},
                          input=np.array([(0.0, 3.0)], dtype=[("time", float), ("F", float)]))
    assert np.max(np.abs(r["x"] - analytic(r["time"], k=9.0, x0=0.5, c=1.2, force=3.0))) < 1e-8


def test_bad_values_and_other_models_states_are_refused_by_the_layer(oscillator_fmu, fmu_path, tmp_path):
    """The layer's checks apply to any model: a setter's refusal is fmi2Error with its message, and a
    serialized state of another model (the crane) is refused by that model's name."""
    messages, callbacks = logging_callbacks()

    def slave(path, name):
        md = fmpy.read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path, str(tmp_path / name)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate(loggingOn=False, callbacks=callbacks)
        s.setupExperiment(startTime=0.0)
        return s, {v.name: v.valueReference for v in md.modelVariables}

    osc, vr = slave(oscillator_fmu, "osc")
    with pytest.raises(FMICallException) as e:
        osc.setReal([vr["k"]], [-1.0])
    assert e.value.status == 3  # fmi2Error, not fmi2Fatal: the instance lives on
    assert any(st == 3 and "k must be finite and positive, not -1" in m for st, m in messages), messages

    crane, _ = slave(fmu_path, "crane")
    crane.enterInitializationMode()
    crane.exitInitializationMode()
    foreign = crane.serializeFMUstate(crane.getFMUstate())
    messages.clear()
    with pytest.raises(FMICallException) as e:
        osc.deSerializeFMUstate(foreign)
    assert e.value.status == 3
    assert any("not a serialized Oscillator state (bad magic)" in m for _, m in messages), messages

    # And the instance still works: half a second of the free response.
    osc.enterInitializationMode()
    osc.exitInitializationMode()
    osc.doStep(0.0, 0.5)
    assert osc.getReal([vr["x"]])[0] == pytest.approx(float(analytic(np.array([0.5]))[0]), abs=1e-9)
    for s in (osc, crane):
        s.terminate()
        s.freeInstance()


def test_a_panic_in_the_model_is_fmi2fatal_and_never_crosses_the_c_abi(oscillator_fmu, tmp_path):
    """The oscillator's test hook makes doStep panic. The layer catches it: fmi2DoStep returns
    fmi2Fatal with the panic's text in the log, this process (the master) lives on, the instance
    then refuses every call but fmi2FreeInstance with fmi2Error, and a fresh instance works."""
    messages, callbacks = logging_callbacks()
    md = fmpy.read_model_description(oscillator_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(oscillator_fmu, str(tmp_path / "osc"))

    def started(name):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="Oscillator", instanceName=name)
        s.instantiate(loggingOn=False, callbacks=callbacks)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s

    s = started("panics")
    s.doStep(0.0, 0.1)
    s.setBoolean([vr["panicOnStep"]], [True])
    with pytest.raises(FMICallException) as e:
        s.doStep(0.1, 0.1)
    assert e.value.status == 4  # fmi2Fatal
    assert any(st == 4 and "deliberate panic in doStep" in m for st, m in messages), messages
    for call in (lambda: s.getReal([vr["x"]]), lambda: s.doStep(0.1, 0.1), s.terminate):
        with pytest.raises(FMICallException) as e:
            call()
        assert e.value.status == 3, "a fatal instance refuses calls with fmi2Error"
    s.freeInstance()
    t = started("after")
    t.doStep(0.0, 0.5)
    assert t.getReal([vr["x"]])[0] == pytest.approx(float(analytic(np.array([0.5]))[0]), abs=1e-9)
    t.terminate()
    t.freeInstance()
