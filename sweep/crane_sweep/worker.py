"""What runs on a Dask worker: a batch of cases on one FMU instance, each reduced to its
metrics, which the FMU's run statistics (stats.*) give at the end of the run: the worker steps
and reads once. The FMU reaches every worker — restarted ones too — through a worker plugin, which
writes and extracts it once per worker process; each batch instantiates it once and resets it
between runs. A run the FMU refuses or fails is recorded with its error, not raised: one bad
case must not stop a study."""

import hashlib
import os
import pathlib
import tempfile
import threading
import atexit
import shutil

from distributed.diagnostics.plugin import WorkerPlugin

import numpy as np

from .study import BAND, OUTPUTS, SCENARIO

# Per worker process: sha256 of the FMU -> (unzip folder, model description, variables by name).
_EXTRACTED = {}
_LOCK = threading.Lock()


def fmu_key(fmu_bytes):
    return hashlib.sha256(fmu_bytes).hexdigest()


def _extract(fmu_bytes):
    from fmpy import extract, read_model_description
    key = fmu_key(fmu_bytes)
    with _LOCK:
        if key in _EXTRACTED:
            return
        folder = pathlib.Path(tempfile.mkdtemp(prefix=f"crane-sweep-{key[:12]}-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        archive = folder / "model.fmu"
        archive.write_bytes(fmu_bytes)
        md = read_model_description(str(archive), validate=False)
        unzipdir = extract(str(archive), unzipdir=str(folder / "unzipped"))
        _EXTRACTED[key] = (unzipdir, md, {v.name: v for v in md.modelVariables})


class FmuPlugin(WorkerPlugin):
    """A Dask worker plugin that puts the FMU on each worker, and on workers that join later or
    are restarted after a loss (a scattered FMU would be lost with the workers holding it)."""

    def __init__(self, fmu_bytes):
        self.data = fmu_bytes
        self.name = f"crane-sweep-fmu-{fmu_key(fmu_bytes)[:12]}"

    def setup(self, worker):
        _extract(self.data)


def extractions():
    """How many FMUs this worker process has extracted (for the tests and the benchmark)."""
    return len(_EXTRACTED), os.getpid()


def _set(slave, var, value):
    if var.type == "Real":
        slave.setReal([var.valueReference], [float(value)])
    elif var.type in ("Integer", "Enumeration"):
        if float(value) != int(value):
            raise ValueError(f"{var.name} = {value}: must be a whole number")
        slave.setInteger([var.valueReference], [int(value)])
    elif var.type == "Boolean":
        slave.setBoolean([var.valueReference], [bool(value)])
    else:
        raise ValueError(f"{var.name}: {var.type} variables cannot be swept")


def metrics(study_spec, end):
    """The metrics of one run from the outputs read at its end (name -> value): the FMU's run
    statistics (stats.*) and counters."""
    out = {}
    for m in study_spec["metrics"]:
        if m == "peak_theta_deg":
            out[m] = float(np.degrees(end["stats.thetaPeak"]))
        elif m == "peak_swing_deg":
            out[m] = float(np.degrees(end["stats.swingPeak"]))
        elif m == "settling_theta":
            # The last instant the swing was outside the band; NaN if it is outside at the
            # horizon (not settled), 0 if it never left. cable.swing is |θ| in the plane, the
            # swing magnitude α with motion = spatial (the FMU's statistics settle on it).
            outside = end["cable.swing"] > np.radians(study_spec["band_deg"])
            out[m] = float("nan") if outside else float(end["stats.settlingTime"])
        else:
            (name,) = OUTPUTS[m]
            out[m] = float(end[name])
    return out


def _slave(unzipdir, md):
    from fmpy.fmi2 import FMU2Slave
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="sweep")
    slave.instantiate()
    return slave


def run_batch(key, study_spec, cases):
    """Runs each case (run id, {name: value}) on the FMU with this sha256 and returns
    [(run id, {metric: value}, error text or "")]."""
    if key not in _EXTRACTED:
        raise RuntimeError("the FMU is not on this worker (was the plugin registered?)")
    unzipdir, md, variables = _EXTRACTED[key]
    names = []
    for m in study_spec["metrics"]:
        names += [o for o in OUTPUTS[m] if o not in names]
    reals = [n for n in names if variables[n].type == "Real"]
    ints = [n for n in names if variables[n].type in ("Integer", "Enumeration")]
    real_vrs = [variables[n].valueReference for n in reals]
    int_vrs = [variables[n].valueReference for n in ints]
    h, steps = study_spec["output_step"], study_spec["steps"]
    # The settling band goes to the FMU, which keeps the settling time as it steps.
    band = {BAND: float(np.radians(study_spec["band_deg"]))} if "settling_theta" in study_spec["metrics"] else {}
    slave = _slave(unzipdir, md)
    results = []
    try:
        for run_id, values in cases:
            try:
                values = dict(values)
                scenario = values.pop(SCENARIO, None)
                over = study_spec.get("scenarios", [])[int(scenario)] if scenario is not None else {}
                for name, v in {**study_spec["fixed"], **over, **values, **band}.items():
                    _set(slave, variables[name], v)
                slave.setupExperiment(startTime=0.0)
                slave.enterInitializationMode()
                slave.exitInitializationMode()
                do_step = slave.doStep
                for k in range(1, steps + 1):
                    # Communication points k·h, steps their differences: no drift over long
                    # runs, and the same steps fmpy.simulate_fmu takes (so results match it).
                    # Nothing is read in between: the FMU keeps the statistics as it steps.
                    t = (k - 1) * h
                    do_step(t, k * h - t)
                end = dict(zip(reals, slave.getReal(real_vrs)))
                if ints:
                    end.update(zip(ints, slave.getInteger(int_vrs)))
                results.append((run_id, metrics(study_spec, end), ""))
                slave.reset()
            except Exception as e:  # the FMU refused or failed this case: record it, go on
                results.append((run_id, {m: float("nan") for m in study_spec["metrics"]},
                                f"{type(e).__name__}: {e}"))
                try:
                    slave.freeInstance()
                finally:
                    slave = _slave(unzipdir, md)
    finally:
        slave.freeInstance()
    return results
