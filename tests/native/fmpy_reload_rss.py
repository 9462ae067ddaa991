"""The resident memory of a process that loads and unloads the FMU many times through fmpy
(docs/reliability.md, Memory): each cycle is an FMU2Slave of one extracted archive -- load the
binary, instantiate, initialise, one step, terminate, freeInstance, which unloads the binary.
Prints VmRSS after 100 cycles and after the last. A measurement, not a test (no assertion):

    python tests/native/fmpy_reload_rss.py [FMU] [CYCLES]     (defaults: target/fmu/CraneAirship.fmu, 2000)
"""

import pathlib
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def rss_mb():
    for line in pathlib.Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def main():
    root = pathlib.Path(__file__).resolve().parents[2]
    fmu = sys.argv[1] if len(sys.argv) > 1 else str(root / "target/fmu/CraneAirship.fmu")
    cycles = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
    md = read_model_description(fmu)
    unzipped = extract(fmu)
    at_100 = None
    for i in range(1, cycles + 1):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="rss")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
        slave.terminate()
        slave.freeInstance()  # fmpy unloads the binary here
        if i == 100:
            at_100 = rss_mb()
    end = rss_mb()
    print(f"cycles {cycles}: VmRSS {at_100:.1f} MB after 100, {end:.1f} MB after {cycles}, "
          f"{(end - at_100) * 1024 / (cycles - 100):.1f} KB per cycle after the 100th")


if __name__ == "__main__":
    main()
