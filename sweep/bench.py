"""Benchmark of crane-sweep (prints figures; not a test): runs per second of a study with 1 and
2 LocalCluster workers (the scaling ratio), and the per-run overhead beyond the FMU's own
simulation time (the same runs in one process, in a plain fmpy loop, no Dask). The FMU's time
without fmpy (Simulation::advance in Rust) is `cargo run --release -p crane-model --example
run_time`.

    tests/.venv/bin/python sweep/bench.py [--runs 24] [--horizon 60] [--batch 4]
"""

import argparse
import pathlib
import tempfile
import time

from crane_sweep import load_study
from crane_sweep.runner import run_study, spec
from crane_sweep.worker import _EXTRACTED, _extract, _set, _slave, fmu_key, run_batch

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=24)
    p.add_argument("--horizon", type=float, default=60.0)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--fmu", default=str(ROOT / "target" / "fmu" / "CraneAirship.fmu"))
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        study_file = tmp / "bench.toml"
        study_file.write_text(f"""
fmu = "{a.fmu}"
horizon = {a.horizon}
batch_size = {a.batch}
[fixed]
model = 2
"gust.t0" = 20.0
[sweep]
"gust.A" = {{ range = [50.0, 800.0], count = {a.runs} }}
""")
        study = load_study(study_file)
        cases = list(study.cases())
        fmu = study.fmu.read_bytes()
        key = fmu_key(fmu)
        _extract(fmu)
        # The FMU's own simulation time: only the doStep calls of each run, through fmpy.
        unzipdir, md, variables = _EXTRACTED[key]
        slave = _slave(unzipdir, md)
        own = 0.0
        h = study.output_step
        for _, case in cases:
            for name, v in study.start_values(case).items():
                _set(slave, variables[name], v)
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            start = time.perf_counter()
            for k in range(1, study.steps + 1):
                t = (k - 1) * h
                slave.doStep(currentCommunicationPoint=t, communicationStepSize=k * h - t)
            own += time.perf_counter() - start
            slave.reset()
        slave.freeInstance()
        own /= len(cases)
        start = time.perf_counter()
        run_batch(key, spec(study), cases)
        plain = (time.perf_counter() - start) / len(cases)
        print(f"{len(cases)} runs of {a.horizon:g} s at 10 ms ({study.steps} steps; {len(study.outputs())} outputs read once at the end)")
        print(f"the FMU's own simulation time (doStep only, through fmpy): {own * 1e3:.1f} ms per run")
        print(f"a batch in one process, no Dask (set-up + doStep + end reads + metrics): {plain * 1e3:.1f} ms per run "
              f"= {plain / own:.2f} × the FMU's own time")
        from dask.distributed import LocalCluster
        rates = {}
        for workers in (1, 2):
            start = time.perf_counter()
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                up = time.perf_counter() - start
                start = time.perf_counter()
                run_study(study, tmp / f"out{workers}", scheduler=cluster.scheduler_address, progress=False)
                wall = time.perf_counter() - start
            rates[workers] = len(cases) / wall
            # Worker time per run: each of the `workers` processes is busy wall · workers / runs.
            per_run = wall * workers / len(cases)
            print(f"{workers} worker(s): {rates[workers]:.2f} runs/s (cluster start-up {up:.2f} s, not counted); "
                  f"worker time per run {per_run * 1e3:.1f} ms = FMU's own {own * 1e3:.1f} ms "
                  f"+ overhead {(per_run - own) * 1e3:.1f} ms (of which set-up, reads and metrics {(plain - own) * 1e3:.1f} ms, "
                  f"Dask {(per_run - plain) * 1e3:.1f} ms) = {per_run / own:.2f} × the FMU's own time")
        print(f"scaling 2 workers / 1 worker: {rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main()
