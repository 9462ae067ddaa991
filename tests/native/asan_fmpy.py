"""The memory sequence of tests/native/host.c from fmpy, for the FMU built with AddressSanitizer
(tests/native/asan.sh runs it with the ASan runtime preloaded; docs/reliability.md).

    python asan_fmpy.py FMU REFERENCE_CSV [--cycles N]

FMU is an FMI 2.0 archive. N (default 1000) Co-Simulation cycles through fmpy's FMU2Slave (each
loads the binary, instantiates with fmpy's logger, sets up, initialises, steps, gets and sets
reals, takes, restores, serialises, deserialises and frees FMU states, resets, terminates and
frees, which unloads the binary), one Model Exchange cycle (FMU2Model: event iteration, explicit
Euler through the derivatives, a directional derivative) and the default experiment (100 s, 10 ms
steps) checked against the reference trajectory. Every value reference is read by name from the
archive's modelDescription.xml. Exit status 0 when every check passed.
"""

import argparse
import csv
import math
import shutil
import struct
import sys
from ctypes import c_double, create_string_buffer

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

OUTPUTS = ["airship.x", "cuboid.x", "cable.theta", "force.FC"]
COLUMNS = ["x_A", "x_C", "theta", "F_C"]
# The trajectory bounds of fmu/model/tests/reference.rs, relative to each column's peak.
BOUND = 1e-8


def bits(values):
    return struct.pack(f"<{len(values)}d", *values)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("reference")
    ap.add_argument("--cycles", type=int, default=1000)
    # A deliberate defect with which the check must fail: the FMU is told a serialisation buffer
    # is one byte longer than it is, and writes that byte.
    ap.add_argument("--overflow", action="store_true")
    a = ap.parse_args()

    md = read_model_description(a.fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out = [vr[n] for n in OUTPUTS]
    in_fa = vr["in.FA"]
    ex = md.defaultExperiment
    tol, stop, h = float(ex.tolerance), float(ex.stopTime), float(ex.stepSize)
    unzipdir = extract(a.fmu)
    kw = dict(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier)

    def initialise(f):
        f.setupExperiment(tolerance=tol, startTime=0.0, stopTime=stop)
        f.enterInitializationMode()
        f.setReal([in_fa], [0.0])
        f.exitInitializationMode()

    try:
        for _ in range(a.cycles):
            f = FMU2Slave(instanceName="cycle", **kw)
            f.instantiate(loggingOn=True)
            f.setDebugLogging(True, [])
            initialise(f)
            t = 0.0
            for _ in range(3):
                f.doStep(t, h)
                t += h
            y = f.getReal(out)
            f.setReal([in_fa], [1.0])
            s = f.getFMUstate()
            f.doStep(t, h)
            after = f.getReal(out)
            f.setFMUstate(s)
            f.doStep(t, h)
            assert bits(f.getReal(out)) == bits(after), "restored state"
            data = f.serializeFMUstate(s)
            if a.overflow:
                short = create_string_buffer(len(data) - 1)
                f.fmi2SerializeFMUstate(f.component, s, short, len(data))
            restored = f.deSerializeFMUstate(data)
            f.setFMUstate(restored)
            f.doStep(t, h)
            assert bits(f.getReal(out)) == bits(after), "deserialized state"
            f.freeFMUstate(s)
            f.freeFMUstate(restored)
            f.reset()
            initialise(f)
            t = 0.0
            for _ in range(3):
                f.doStep(t, h)
                t += h
            assert bits(f.getReal(out)) == bits(y), "after reset"
            f.terminate()
            f.freeInstance()
        print(f"asan_fmpy: {a.cycles} Co-Simulation cycles")

        m = FMU2Model(instanceName="me", **kw)
        m.instantiate(loggingOn=True)
        initialise(m)
        while m.newDiscreteStates()[0]:
            pass
        m.enterContinuousTimeMode()
        n = md.numberOfContinuousStates
        xs = (c_double * n)()
        dx = (c_double * n)()
        m.getContinuousStates(xs, n)
        t = 0.0
        for _ in range(20):
            m.getDerivatives(dx, n)
            for i in range(n):
                xs[i] += 1e-3 * dx[i]
            t += 1e-3
            m.setTime(t)
            m.setContinuousStates(xs, n)
            assert not m.completedIntegratorStep()[1], "terminate"
        d = m.getDirectionalDerivative([vr["airship.a"]], [vr["airship.x"]], [1.0])
        assert math.isfinite(d[0])
        s = m.getFMUstate()
        m.setFMUstate(s)
        m.freeFMUstate(s)
        m.terminate()
        m.freeInstance()
        print("asan_fmpy: Model Exchange cycle")

        with open(a.reference) as fh:
            rows = list(csv.DictReader(fh))
        peak = {c: max(abs(float(r[c])) for r in rows) for c in COLUMNS}
        at = {round(float(r["time"]), 6): r for r in rows}
        f = FMU2Slave(instanceName="scenario", **kw)
        f.instantiate()
        initialise(f)
        worst = 0.0
        steps, every = round(stop / h), round(10.0 / h)
        for k in range(steps):
            f.doStep(k * h, h)
            if (k + 1) % every:
                continue
            tk = (k + 1) * h
            y = f.getReal(out)
            print("scenario t=%g %s" % (tk, " ".join(f"{n}={v.hex()}" for n, v in zip(OUTPUTS, y))))
            ref = at[round(tk, 6)]
            for n, c, v in zip(OUTPUTS, COLUMNS, y):
                err = abs(v - float(ref[c])) / peak[c]
                worst = max(worst, err)
                assert err <= BOUND, f"{n} at {tk} s: {v!r}, reference {ref[c]} ({err:.2e} of its peak)"
        f.terminate()
        f.freeInstance()
        print(f"asan_fmpy: scenario within {worst:.1e} of the reference's peaks (bound {BOUND:.0e})")
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
