"""The FMU passes the validators real masters use, and its binary is what it must be."""

import re
import subprocess
import sys
import zipfile
import pathlib

from fmpy import read_model_description
from fmpy.validation import validate_fmu

FMI2_FUNCTIONS = """fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset
fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean
fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize
fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives
fmi2GetRealOutputDerivatives fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus
fmi2GetIntegerStatus fmi2GetBooleanStatus fmi2GetStringStatus
fmi2EnterEventMode fmi2NewDiscreteStates fmi2EnterContinuousTimeMode fmi2CompletedIntegratorStep
fmi2SetTime fmi2SetContinuousStates fmi2GetDerivatives fmi2GetEventIndicators fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates""".split()

# The continuous states of Model Exchange, in state order, and their derivatives.
STATES = ["airship.x", "cuboid.x", "cable.theta", "cable.delta",
          "airship.v", "cuboid.v", "cable.omega", "cable.deltaDot"]
DERIVATIVES = ["airship.v", "cuboid.v", "cable.omega", "cable.deltaDot",
               "airship.a", "cuboid.a", "cable.alpha", "cable.deltaDdot"]
PLANAR_INPUTS = {"in.FA", "in.FC", "in.Fgust", "in.hoistRate"}
INPUTS = PLANAR_INPUTS | {"in.FAy", "in.FCy", "in.FgustY"}

ALLOWED_LIBS = {"libc.so.6", "libm.so.6", "libgcc_s.so.1", "libpthread.so.0", "libdl.so.2",
                "ld-linux-x86-64.so.2"}


def test_fmpy_validate_reports_no_problems(fmu_path):
    assert validate_fmu(fmu_path) == []
    fmpy = pathlib.Path(sys.executable).with_name("fmpy")
    cli = subprocess.run([str(fmpy), "validate", fmu_path], capture_output=True, text=True)
    assert cli.returncode == 0 and "No problems found" in cli.stdout, cli.stdout + cli.stderr


def test_fmutool_check_reports_no_semantic_error(fmu_path):
    fmutool = pathlib.Path(sys.executable).with_name("fmutool")
    out = subprocess.run([str(fmutool), "-input", fmu_path, "-check"], capture_output=True, text=True)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text
    assert "No semantic error against the FMI-2 standard" in text, text
    assert not re.search(r"^ERROR", text, re.M), text


def test_archive_layout_and_description(fmu_path):
    names = set(zipfile.ZipFile(fmu_path).namelist())
    assert {"modelDescription.xml", "binaries/linux64/CraneAirship.so", "documentation/index.html"} <= names
    md = read_model_description(fmu_path)
    assert md.modelName == "CraneAirship" and md.coSimulation.modelIdentifier == "CraneAirship"
    # Both interfaces, one binary (docs/fmu.md, Model Exchange).
    me = md.modelExchange
    assert me is not None and me.modelIdentifier == "CraneAirship"
    assert me.canGetAndSetFMUstate and me.canSerializeFMUstate and me.needsCompletedIntegratorStep
    assert me.providesDirectionalDerivative and md.coSimulation.providesDirectionalDerivative
    assert md.numberOfEventIndicators == 0
    assert [d.variable.name for d in md.derivatives] == DERIVATIVES
    assert [d.variable.derivative.name for d in md.derivatives] == STATES
    derivative_deps = {d.variable.name: {k.name for k in d.dependencies} for d in md.derivatives}
    assert derivative_deps["airship.v"] == {"airship.v"}
    # Model Exchange is planar (motion = spatial refuses it): the y inputs are not among the knowns.
    assert derivative_deps["cable.alpha"] == set(STATES) | PLANAR_INPUTS
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canNotUseMemoryManagementFunctions and not cs.canBeInstantiatedOnlyOncePerProcess
    assert not cs.needsExecutionTool
    exp = md.defaultExperiment
    assert (float(exp.startTime), float(exp.stopTime), float(exp.stepSize)) == (0.0, 100.0, 0.01)
    variables = {v.name: v for v in md.modelVariables}
    contract = """airship.m cuboid.m load.m load.r cable.length cable.rho cable.E cable.I cable.ke g model
    cuboidEnergy ctrl.sign solver.maxStep init.xA init.xC init.theta init.delta init.vA init.vC init.omega
    init.deltaDot load.I ctrl.kpA ctrl.kvA ctrl.kpTheta ctrl.kvTheta ctrl.kpDelta ctrl.kvDelta ctrl.kpC
    ctrl.kvC ctrl.xAd ctrl.xCd ctrl.airshipInternal ctrl.craneInternal gust.A gust.f gust.t0 in.FA in.FC
    in.Fgust airship.x airship.v airship.a cuboid.x cuboid.v cuboid.a cable.theta cable.omega cable.delta
    cable.deltaDot cable.tip load.x load.z force.FA force.FC force.gust energy.T energy.V momentum.pA
    momentum.pC cable.stored hoist.lMin hoist.vMax hoist.aMax hoist.internal hoist.target hoist.speed
    in.hoistRate cable.l cable.lDot cable.lDdot cuboid.mass hoist.force hoist.power ctrl.law ctrl.period
    ctrl.xcMax ctrl.fcMax ctrl.qXA ctrl.qXC ctrl.qTheta ctrl.qDelta ctrl.qVA ctrl.qVC ctrl.qOmega
    ctrl.qDeltaDot ctrl.r ctrl.mpcHorizon ctrl.mpcStep ctrl.active ctrl.demand ctrl.saturated
    ctrl.guarded ctrl.strokeUse ctrl.updates ctrl.saturations ctrl.guardings ctrl.fallbacks
    ctrl.mpcIterations""".split()
    missing = [n for n in contract if n not in variables]
    assert not missing, missing
    for name in ["cable.length", "model", "init.theta", "ctrl.sign", "solver.maxStep"]:
        assert (variables[name].causality, variables[name].variability) == ("parameter", "fixed"), name
    for name in ["ctrl.period", "ctrl.mpcHorizon", "ctrl.mpcStep"]:
        assert (variables[name].causality, variables[name].variability) == ("parameter", "fixed"), name
    assert variables["ctrl.law"].declaredType.name == "ControlLaw"
    for name in ["ctrl.kpA", "gust.A", "ctrl.craneInternal", "ctrl.law", "ctrl.xcMax", "ctrl.qTheta"]:
        assert (variables[name].causality, variables[name].variability) == ("parameter", "tunable"), name
    assert variables["load.I"].causality == "calculatedParameter"
    assert variables["cable.theta"].unit == "rad" and variables["cable.theta"].displayUnit == "deg"
    no_unit = [v.name for v in md.modelVariables if v.type == "Real" and not v.unit]
    assert not no_unit, f"every Real has a unit: {no_unit}"
    # FMI's dimensionless unit is "1"; the sign is an Integer in [-1, 1] (0 is refused when set).
    assert variables["solver.tolerance"].unit == "1" and variables["cdpm.residual"].unit == "1"
    sign = variables["ctrl.sign"]
    assert (sign.type, sign.min, sign.max, sign.start) == ("Integer", "-1", "1", "1")
    empty = [v.name for v in md.modelVariables if not v.description]
    assert not empty, f"every variable has a description: {empty}"
    # The crane's outputs, FMI array-style names.
    for i in range(1, 9):
        for q, unit in [("l", "m"), ("qDot", "rad/s"), ("qDdot", "rad/s2"), ("tension", "N")]:
            v = variables[f"winch[{i}].{q}"]
            assert (v.causality, v.unit) == ("output", unit), v.name
    status = variables["cdpm.status"]
    assert status.type == "Enumeration" and status.causality == "output"
    items = [(i.name, int(i.value)) for i in status.declaredType.items]
    assert items == [("ok", 0), ("infeasible", 1), ("method_failed", 2), ("singular", 3), ("invalid_input", 4)]
    assert variables["cdpm.minTensionMargin"].unit == "N" and variables["cable.tension"].unit == "N"
    assert variables["cdpm.method"].type == "Enumeration"
    for name in ["cdpm.tMin", "cdpm.tMax", "cdpm.drumRadius"]:
        assert variables[name].causality == "parameter", name
    # Direct feedthrough: the accelerations and forces depend on the inputs. The knowns are the
    # inputs and (Model Exchange) the continuous states: a state output depends on itself only,
    # every other output on its feedthrough and every state (a superset, docs/fmu.md).
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    # A new hoisting rate makes l̈ jump at once, and H carries n l̈ (docs/hoisting.md §4).
    assert outputs["airship.a"] == INPUTS | set(STATES)
    # motion = spatial: the y acceleration holds the forces of both axes, not the hoisting rate
    # (no hoist in 3-D); one description serves both motions (docs/spatial.md §8).
    assert outputs["airship.ay"] == (INPUTS - {"in.hoistRate"}) | set(STATES)
    assert outputs["force.FAy"] == {"in.FAy"} | set(STATES)
    assert outputs["force.FA"] == {"in.FA"} | set(STATES)
    assert outputs["force.gust"] == {"in.Fgust"} | set(STATES)
    assert outputs["airship.x"] == {"airship.x"} and outputs["cable.omega"] == {"cable.omega"}
    # InitialUnknowns: the same feedthrough and every exact parameter (a superset, docs/fmu.md),
    # so no false loop through an output that does not feed through (force.gust and in.FA).
    initial = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    exact = {v.name for v in md.modelVariables if v.causality == "parameter" and v.initial == "exact"}
    assert initial["force.gust"] == exact | {"in.Fgust"} and initial["airship.x"] == exact
    assert initial["airship.a"] == exact | INPUTS
    assert initial["load.I"] == {"load.m", "load.r"}
    assert set(initial) == set(outputs) | {"load.I"}


def _so(fmu_path, tmp_path):
    with zipfile.ZipFile(fmu_path) as z:
        z.extract("binaries/linux64/CraneAirship.so", tmp_path)
    return str(tmp_path / "binaries" / "linux64" / "CraneAirship.so")


def test_binary_exports_only_fmi_symbols_and_needs_only_system_libraries(fmu_path, tmp_path):
    so = _so(fmu_path, tmp_path)
    nm = subprocess.run(["nm", "-D", "--defined-only", so], capture_output=True, text=True, check=True)
    exported = sorted(line.split()[-1] for line in nm.stdout.splitlines() if line.strip())
    # The one binary serves the FMI 2.0 and the FMI 3.0 archive (docs/fmi3.md): exactly the 44
    # fmi2 functions, and beside them fmi3 functions only (test_fmi3.py counts those).
    fmi2 = [s for s in exported if not s.startswith("fmi3")]
    assert fmi2 == sorted(FMI2_FUNCTIONS), set(fmi2) ^ set(FMI2_FUNCTIONS)
    elf = subprocess.run(["readelf", "-d", so], capture_output=True, text=True, check=True)
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", elf.stdout))
    assert needed and needed <= ALLOWED_LIBS, needed - ALLOWED_LIBS


def test_documented_minimum_glibc_is_the_binary_requirement(fmu_path, tmp_path):
    so = _so(fmu_path, tmp_path)
    versions = subprocess.run(["readelf", "-V", so], capture_output=True, text=True, check=True).stdout
    needed = max((tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+\.\d+(?:\.\d+)?)", versions)))
    text = ".".join(map(str, needed))
    doc = zipfile.ZipFile(fmu_path).read("documentation/index.html").decode()
    assert f"the newest symbol version it references is <code>GLIBC_{text}</code>" in doc, text
    # The stated requirement: that version, or for a portable build the glibc it was built for
    # (2.17, above the 2.14 its symbols need): never below what the binary references.
    stated = re.search(r"needs glibc (\d+(?:\.\d+)+) or newer", doc).group(1)
    assert tuple(int(x) for x in stated.split(".")) >= needed, (stated, text)
