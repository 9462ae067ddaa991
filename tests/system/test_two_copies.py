"""Two copies of the FMU binary loaded in one process (the archive extracted to two directories
and both loaded, as a master does with two FMUs of the same model): every handle of one copy
given to the other answers Error and changes nothing, FMI 2 and FMI 3, both ways; instances and
FMU states alike. Each copy's handle tables draw their own random salt, which is part of every
handle (docs/reliability.md, Handles). Before the salt, the first instance of each copy had the
same handle (slot 0, generation 0), and the other copy acted on its own instance with it."""

import ctypes
import os
import re

from ctypes import byref, c_double, c_size_t, c_uint, c_void_p
from fmpy import extract

from helpers import Crane
from test_handles import ERROR, fmi2, fmi3_slave, refused_everywhere, serialized

# Two salts are equal in 1 load in 65,536 (16 bits): then another copy is loaded, up to this
# many times. Without a salt every copy's first handle is the same and the test fails.
COPIES = 3


def second_copy(make, first):
    """A second copy whose first instance's handle differs from `first`'s (see COPIES)."""
    for _ in range(COPIES):
        other = make()
        if other[1] != first[1]:
            return other
        other[2]()
    raise AssertionError("every copy gives the same handle to its first instance: no per-load salt")


def test_fmi2_handles_of_one_copy_are_refused_by_the_other(fmu_path):
    def make():
        c = Crane(fmu_path, "copy", unzipdir=extract(fmu_path))
        c.start()
        return c, c.fmu.component, c.free
    first = make()
    a, b = first[0], second_copy(make, first)[0]
    lib_a, lib_b = fmi2(a.fmu.dll._name), fmi2(b.fmu.dll._name)
    assert a.fmu.dll._name != b.fmu.dll._name and lib_a._handle != lib_b._handle, "one library"
    a.run(0.01, 10)
    b.run(0.01, 30)
    before_a, before_b = serialized(a), serialized(b)
    vr_x, vr_in = a.vr("airship.x"), a.vr("in.FA")
    # Each copy's instance, given to the other copy: every call is an Error, and fmi2FreeInstance
    # frees nothing.
    refused_everywhere(lib_b, c_void_p(a.fmu.component), vr_x, vr_in)
    refused_everywhere(lib_a, c_void_p(b.fmu.component), vr_x, vr_in)
    # An FMU state of one copy, given to the other copy's instance.
    state_a, state_b = a.fmu.getFMUstate(), b.fmu.getFMUstate()
    size = c_size_t()
    for lib, component, foreign in ((lib_b, b.fmu.component, state_a),
                                    (lib_a, a.fmu.component, state_b)):
        assert lib.fmi2SetFMUstate(c_void_p(component), c_void_p(foreign.value)) == ERROR
        assert lib.fmi2SerializedFMUstateSize(c_void_p(component), c_void_p(foreign.value),
                                              byref(size)) == ERROR
        assert lib.fmi2FreeFMUstate(c_void_p(component), byref(c_void_p(foreign.value))) == ERROR
    a.fmu.freeFMUstate(state_a)
    b.fmu.freeFMUstate(state_b)
    # Both instances exactly where they were, and both copies still serve their own.
    assert serialized(a) == before_a
    assert serialized(b) == before_b
    a.run(0.01, 1)
    b.run(0.01, 1)
    a.free()
    b.free()


def test_fmi3_handles_of_one_copy_are_refused_by_the_other(fmu_path):
    fmu3 = os.environ.get("CRANE_FMU3", re.sub(r"\.fmu$", "-fmi3.fmu", fmu_path))

    def make():
        unzipped = extract(fmu3)
        f, vrs = fmi3_slave(fmu3, unzipped, f"{unzipped}/binaries/linux64/CraneAirship.so", "copy")
        return (f, vrs), f.component, f.freeInstance
    first = make()
    (f, vrs), (g, _) = first[0], second_copy(make, first)[0]
    vp = c_void_p
    libs = []
    for s in (f, g):
        lib = ctypes.CDLL(s.dll._name)
        lib.fmi3GetFloat64.argtypes = [vp, vp, c_size_t, vp, c_size_t]
        lib.fmi3DoStep.argtypes = [vp, c_double, c_double, ctypes.c_bool, vp, vp, vp, vp]
        lib.fmi3FreeInstance.argtypes = [vp]
        lib.fmi3FreeInstance.restype = None
        lib.fmi3SetFMUState.argtypes = [vp, vp]
        lib.fmi3FreeFMUState.argtypes = [vp, vp]
        libs.append(lib)
    lib_f, lib_g = libs
    assert lib_f._handle != lib_g._handle, "one library"
    vr = (c_uint * 1)(vrs["airship.x"])
    out = (c_double * 1)()
    flags = [ctypes.c_bool() for _ in range(3)]
    last = c_double()
    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    for t in range(3):
        g.doStep(currentCommunicationPoint=t * 0.01, communicationStepSize=0.01)

    def snapshot(s):
        state = s.getFMUState()
        data = s.serializeFMUState(state)
        s.freeFMUState(state)
        return data
    before_f, before_g = snapshot(f), snapshot(g)
    state_f, state_g = f.getFMUState(), g.getFMUState()
    for lib, own, foreign, foreign_state in ((lib_g, g, f, state_f), (lib_f, f, g, state_g)):
        component = vp(foreign.component)
        assert lib.fmi3GetFloat64(component, vr, 1, out, 1) == ERROR
        assert lib.fmi3DoStep(component, 0.0, 0.01, True, *map(byref, flags), byref(last)) == ERROR
        lib.fmi3FreeInstance(component)  # frees nothing
        assert lib.fmi3SetFMUState(vp(own.component), vp(foreign_state.value)) == ERROR
        assert lib.fmi3FreeFMUState(vp(own.component), byref(vp(foreign_state.value))) == ERROR
    f.freeFMUState(state_f)
    g.freeFMUState(state_g)
    assert snapshot(f) == before_f
    assert snapshot(g) == before_g
    f.doStep(currentCommunicationPoint=0.01, communicationStepSize=0.01)
    g.doStep(currentCommunicationPoint=0.03, communicationStepSize=0.01)
    f.terminate()
    g.terminate()
    f.freeInstance()
    g.freeInstance()
