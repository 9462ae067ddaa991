"""Benchmark of crane-sweep (prints figures; not a test): runs per second of a study with 1 and
2 LocalCluster workers (the scaling ratio), and the per-run overhead beyond the FMU's own
simulation time (the same runs in one process, in a plain fmpy loop, no Dask).

    tests/.venv/bin/python sweep/bench.py [--runs 24] [--horizon 60]
"""

import argparse
import pathlib
import tempfile
import time

from crane_sweep import load_study
from crane_sweep.runner import run_study, spec
from crane_sweep.worker import run_batch

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=24)
    p.add_argument("--horizon", type=float, default=60.0)
    p.add_argument("--fmu", default=str(ROOT / "target" / "fmu" / "CraneAirship.fmu"))
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        study_file = tmp / "bench.toml"
        study_file.write_text(f"""
fmu = "{a.fmu}"
horizon = {a.horizon}
batch_size = 4
[fixed]
model = 2
"gust.t0" = 20.0
[sweep]
"gust.A" = {{ range = [50.0, 800.0], count = {a.runs} }}
""")
        study = load_study(study_file)
        cases = list(study.cases())
        fmu = study.fmu.read_bytes()
        run_batch(fmu, spec(study), cases[:1])  # extract once, warm up
        start = time.perf_counter()
        run_batch(fmu, spec(study), cases)
        plain = (time.perf_counter() - start) / len(cases)
        print(f"{len(cases)} runs of {a.horizon:g} s at 10 ms ({study.steps} steps, {len(study.outputs())} outputs read per step)")
        print(f"plain fmpy loop in one process: {plain * 1e3:.1f} ms per run ({1 / plain:.2f} runs/s)")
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
                  f"worker time per run {per_run * 1e3:.1f} ms = FMU's own {plain * 1e3:.1f} ms "
                  f"+ overhead {(per_run - plain) * 1e3:.1f} ms")
        print(f"scaling 2 workers / 1 worker: {rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main()
