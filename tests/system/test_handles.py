"""Handles that cannot be misused (docs/reliability.md, Handles), from a real master's process:
through fmpy's FMU2Slave and FMU3Slave and the binary's own symbols (ctypes), a freed
component, a double free, a foreign component (random integers, a ctypes buffer filled with
the magic numbers the FMU used to check, the other standard's instance) and freed, foreign and
orphaned FMU states each answer Error; the process lives on and the live instance is exactly
where it was (its serialized state byte for byte)."""

import ctypes
import os
import random
import re

from ctypes import byref, c_double, c_int, c_size_t, c_uint, c_void_p
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

from helpers import Crane

ERROR = 3  # fmi2Error and fmi3Error


def fmi2(lib_path):
    """The FMU binary's fmi2 symbols with explicit argument types (a CDLL of its own, so that
    fmpy's prototypes of the same functions stay as fmpy set them)."""
    lib = ctypes.CDLL(lib_path)
    vp = c_void_p
    lib.fmi2GetReal.argtypes = [vp, vp, c_size_t, vp]
    lib.fmi2SetReal.argtypes = [vp, vp, c_size_t, vp]
    lib.fmi2DoStep.argtypes = [vp, c_double, c_double, c_int]
    lib.fmi2Reset.argtypes = [vp]
    lib.fmi2FreeInstance.argtypes = [vp]
    lib.fmi2FreeInstance.restype = None
    lib.fmi2GetFMUstate.argtypes = [vp, vp]
    lib.fmi2SetFMUstate.argtypes = [vp, vp]
    lib.fmi2FreeFMUstate.argtypes = [vp, vp]
    lib.fmi2SerializedFMUstateSize.argtypes = [vp, vp, vp]
    return lib


def refused_everywhere(lib, component, vr_x, vr_in):
    """Every call with a component that is no live instance answers fmi2Error."""
    out = (c_double * 1)()
    state = c_void_p()
    assert lib.fmi2GetReal(component, (c_uint * 1)(vr_x), 1, out) == ERROR
    assert lib.fmi2SetReal(component, (c_uint * 1)(vr_in), 1, (c_double * 1)(100.0)) == ERROR
    assert lib.fmi2DoStep(component, 0.0, 0.01, 1) == ERROR
    assert lib.fmi2Reset(component) == ERROR
    assert lib.fmi2GetFMUstate(component, byref(state)) == ERROR
    assert not state.value
    lib.fmi2FreeInstance(component)  # ignored, not a crash


def serialized(crane):
    state = crane.fmu.getFMUstate()
    data = crane.fmu.serializeFMUstate(state)
    crane.fmu.freeFMUstate(state)
    return data


def test_freed_double_freed_and_foreign_components_are_errors(fmu_path):
    unzipped = extract(fmu_path)
    a, b = Crane(fmu_path, "a", unzipdir=unzipped), Crane(fmu_path, "b", unzipdir=unzipped)
    a.start()
    b.start()
    b.run(0.01, 20)
    lib = fmi2(a.fmu.dll._name)
    vr_x, vr_in = b.vr("airship.x"), b.vr("in.FA")
    before, outputs = serialized(b), b.get()
    stale = c_void_p(a.fmu.component)
    a.free()
    refused_everywhere(lib, stale, vr_x, vr_in)   # use after free, and a double free
    lib.fmi2FreeInstance(stale)                   # a third
    # A new instance, likely in the freed one's slot: the old handle still names nothing.
    c = Crane(fmu_path, "c", unzipdir=unzipped)
    c.start()
    refused_everywhere(lib, stale, vr_x, vr_in)
    rng = random.Random(17)
    for value in [1, 0x1234, 0xDEADBEEF, 2**64 - 1, b.fmu.component ^ (1 << 40), b.fmu.component + (1 << 24)] \
            + [rng.randrange(1, 2**64) for _ in range(50)]:
        refused_everywhere(lib, c_void_p(value), vr_x, vr_in)
    # Memory that was never an instance, filled with the magic numbers the FMU used to trust.
    buffer = ctypes.create_string_buffer(b"FMI2INST" * 512)
    refused_everywhere(lib, c_void_p(ctypes.addressof(buffer)), vr_x, vr_in)
    # b was not touched by any of it, and goes on.
    assert serialized(b) == before
    assert (b.get() == outputs).all()
    b.run(0.01, 5)
    c.run(0.01, 5)
    b.free()
    c.free()


def test_freed_foreign_and_orphaned_fmu_states_are_errors_with_a_message(fmu_path):
    unzipped = extract(fmu_path)
    log = []
    a, b = Crane(fmu_path, "a", unzipdir=unzipped), Crane(fmu_path, "b", unzipdir=unzipped, log=log)
    a.start()
    b.start()
    b.run(0.01, 10)
    lib = fmi2(b.fmu.dll._name)
    comp = c_void_p(b.fmu.component)
    before = serialized(b)
    size = c_size_t()

    def refused(state, why):
        n = len(log)
        assert lib.fmi2SetFMUstate(comp, state) == ERROR
        assert lib.fmi2SerializedFMUstateSize(comp, state, byref(size)) == ERROR
        assert len(log) == n + 2 and all(why in m for _, _, m in log[n:]), log[n:]

    # A freed state, and a double free of it.
    freed = b.fmu.getFMUstate()
    kept = c_void_p(freed.value)
    b.fmu.freeFMUstate(freed)
    refused(kept, "was freed")
    assert lib.fmi2FreeFMUstate(comp, byref(c_void_p(kept.value))) == ERROR
    # Another instance's state, then the same state once its instance is freed.
    theirs = a.fmu.getFMUstate()
    refused(c_void_p(theirs.value), "another instance's")
    orphan = c_void_p(theirs.value)
    a.free()
    refused(orphan, "was freed")
    # Random values and a buffer's address.
    buffer = ctypes.create_string_buffer(256)
    for value in [0x1234, 0xDEADBEEF, 2**64 - 1, ctypes.addressof(buffer), b.fmu.component]:
        refused(c_void_p(value), "not created by this instance")
    assert serialized(b) == before
    b.run(0.01, 5)
    b.free()


def fmi3_slave(fmu3, unzipped, library, name):
    """An initialised FMU3Slave of `library`: every instance of these tests lives in one copy of
    the binary (an extracted archive's copy is another library, with tables of its own)."""
    md = read_model_description(fmu3)
    f = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipped,
                  modelIdentifier="CraneAirship", instanceName=name, libraryPath=library)
    f.instantiate()
    f.enterInitializationMode()
    f.exitInitializationMode()
    return f, {v.name: v.valueReference for v in md.modelVariables}


def test_fmi3_instances_and_states_are_handles_too(fmu_path):
    fmu3 = os.environ.get("CRANE_FMU3", re.sub(r"\.fmu$", "-fmi3.fmu", fmu_path))
    # The FMI 2 archive's binary (byte for byte the FMI 3 archive's) serves both standards here.
    unzipped2, unzipped3 = extract(fmu_path), extract(fmu3)
    library = f"{unzipped2}/binaries/linux64/CraneAirship.so"
    f, vrs = fmi3_slave(fmu3, unzipped3, library, "three")
    g, _ = fmi3_slave(fmu3, unzipped3, library, "gone")
    lib = ctypes.CDLL(f.dll._name)
    vp = c_void_p
    lib.fmi3GetFloat64.argtypes = [vp, vp, c_size_t, vp, c_size_t]
    lib.fmi3DoStep.argtypes = [vp, c_double, c_double, ctypes.c_bool, vp, vp, vp, vp]
    lib.fmi3FreeInstance.argtypes = [vp]
    lib.fmi3FreeInstance.restype = None
    lib.fmi3SetFMUState.argtypes = [vp, vp]
    lib.fmi3FreeFMUState.argtypes = [vp, vp]
    vr = (c_uint * 1)(vrs["airship.x"])
    out = (c_double * 1)()
    flags = [ctypes.c_bool() for _ in range(3)]
    last = c_double()

    def refused(component):
        assert lib.fmi3GetFloat64(component, vr, 1, out, 1) == ERROR
        assert lib.fmi3DoStep(component, 0.0, 0.01, True, *map(byref, flags), byref(last)) == ERROR
        lib.fmi3FreeInstance(component)

    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    state = f.getFMUState()
    before = f.serializeFMUState(state)
    f.freeFMUState(state)
    orphan = g.getFMUState()
    stale = vp(g.component)
    g.freeInstance()
    refused(stale)                                 # use after free and a double free
    rng = random.Random(3)
    buffer = ctypes.create_string_buffer(b"FMI3INST" * 64)
    for value in [0x1234, 2**64 - 1, ctypes.addressof(buffer)] + [rng.randrange(1, 2**64) for _ in range(20)]:
        refused(vp(value))
    # An FMI 2 instance of the same binary is foreign to the fmi3 functions, and vice versa.
    two = Crane(fmu_path, "two", unzipdir=unzipped2)
    two.start()
    refused(vp(two.fmu.component))
    lib2 = fmi2(two.fmu.dll._name)
    refused_everywhere(lib2, vp(f.component), two.vr("airship.x"), two.vr("in.FA"))
    two.run(0.01, 3)
    two.free()
    # The state of the freed instance; a freed state and its double free.
    comp = vp(f.component)
    assert lib.fmi3SetFMUState(comp, vp(orphan.value)) == ERROR
    mine = f.getFMUState()
    kept = mine.value
    f.freeFMUState(mine)
    assert lib.fmi3SetFMUState(comp, vp(kept)) == ERROR
    assert lib.fmi3FreeFMUState(comp, byref(vp(kept))) == ERROR
    state = f.getFMUState()
    assert f.serializeFMUState(state) == before
    f.freeFMUState(state)
    f.doStep(currentCommunicationPoint=0.01, communicationStepSize=0.01)
    f.terminate()
    f.freeInstance()
