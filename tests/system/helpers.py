"""Driving the FMU with fmpy's low-level API (a real master), shared by the tests."""

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

OUTPUTS = ["airship.x", "cuboid.x", "cable.theta", "cable.delta", "force.FA", "force.FC",
           "airship.v", "cuboid.v", "cable.omega", "cable.deltaDot", "force.gust", "load.x", "load.z",
           "cable.tip"]


class Crane:
    """One instance of the FMU, addressed by variable name."""

    def __init__(self, fmu_path, name="crane", unzipdir=None, log=None):
        """log: a list that receives (status, category, message) of every message the FMU logs."""
        self.md = read_model_description(fmu_path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = unzipdir or extract(fmu_path)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier="CraneAirship", instanceName=name)
        callbacks = None
        if log is not None:
            def logger(component, instance, status, category, message):
                log.append((status, category.decode(), message.decode()))
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = callbacks       # kept alive as long as the instance
        self.fmu.instantiate(callbacks=callbacks, loggingOn=False)
        self.t = 0.0

    def vr(self, name):
        return self.vars[name].valueReference

    def set(self, **values):
        for name, value in values.items():
            name = name.replace("__", ".")
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                self.fmu.setInteger([v.valueReference], [int(value)])

    def start(self, **values):
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def get(self, names=OUTPUTS):
        return np.array(self.fmu.getReal([self.vr(n) for n in names]))

    def step(self, h, t=None):
        self.fmu.doStep(currentCommunicationPoint=self.t if t is None else t, communicationStepSize=h)
        self.t += h

    def run(self, h, n, names=OUTPUTS):
        """n steps of h from the current time; the outputs after each."""
        rows = []
        for _ in range(n):
            self.step(h)
            rows.append(self.get(names))
        return np.array(rows)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
