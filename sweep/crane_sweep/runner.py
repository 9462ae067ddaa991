"""Runs a study on a Dask cluster: the scheduler at an address, or a LocalCluster started here.
One task per batch of runs, retried if its worker is lost; each finished batch is appended to
`results.csv` at once (flushed and synced), so a study stopped halfway loses at most the batches
in flight and resumes where it stopped, without duplicates."""

import csv
import json
import math
import os
import pathlib

from .study import StudyError
from .worker import run_batch

RESULTS = "results.csv"
META = "study.json"


def _columns(study):
    return ["run", *study.sweep, *study.metrics]


def _fmt(v):
    # repr round-trips a float exactly; NaN as "nan".
    return repr(float(v)) if not (isinstance(v, float) and math.isnan(v)) else "nan"


def read_results(out_dir, study):
    """The complete rows written so far: {run id: row dict}. A trailing partial line (a write
    cut off by a kill) is dropped from the file."""
    path = pathlib.Path(out_dir) / RESULTS
    if not path.exists():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
        path.write_bytes(data)
    lines = data.decode().splitlines()
    if not lines:
        return {}
    header = lines[0].split(",")
    if header != _columns(study):
        raise StudyError(f"{path}: its columns {header} are not this study's {_columns(study)}")
    rows = {}
    for line in csv.reader(lines[1:]):
        if len(line) != len(header):
            continue
        row = dict(zip(header, line))
        rows[int(row["run"])] = {k: float(v) for k, v in row.items() if k != "run"}
    return rows


def spec(study):
    """What the workers need, as plain data."""
    return {"fixed": study.fixed, "metrics": list(study.metrics), "output_step": study.output_step,
            "steps": study.steps, "band_deg": study.settling_band_deg}


def _prepare(study, out_dir):
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = out_dir / META
    fp = study.fingerprint()
    if meta.exists():
        old = json.loads(meta.read_text()).get("fingerprint")
        if old != fp:
            raise StudyError(f"{out_dir} holds results of another study (or another FMU): "
                             "use another --out folder or remove it")
    else:
        meta.write_text(json.dumps({"fingerprint": fp, "study": str(study.path), "runs": study.count()}, indent=1))
    return out_dir


def run_study(study, out_dir, scheduler=None, workers=2, progress=True, on_batch=None):
    """Runs every case not yet in out_dir/results.csv; returns the number of runs done now."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    out_dir = _prepare(study, out_dir)
    done = read_results(out_dir, study)
    todo = [(i, v) for i, v in study.cases() if i not in done]
    if not todo:
        return 0
    case_of = dict(todo)
    batches = [todo[k:k + study.batch_size] for k in range(0, len(todo), study.batch_size)]
    path = out_dir / RESULTS
    new_file = not path.exists() or path.stat().st_size == 0
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    written = set(done)
    count = 0
    try:
        # The FMU travels once to every worker; each extracts it once.
        fmu = client.scatter(study.fmu.read_bytes(), broadcast=True)
        s = spec(study)
        futures = [client.submit(run_batch, fmu, s, b, retries=3, pure=False) for b in batches]
        bar = tqdm(total=len(todo), unit="run", disable=not progress, desc=study.path.name)
        with open(path, "a", newline="") as f:
            if new_file:
                f.write(",".join(_columns(study)) + "\n")
            for fut in as_completed(futures):
                lines = []
                for run_id, m in fut.result():
                    if run_id in written:
                        continue
                    written.add(run_id)
                    case = case_of[run_id]
                    lines.append(",".join([str(run_id), *(_fmt(case[n]) for n in study.sweep),
                                           *(_fmt(m[k]) for k in study.metrics)]) + "\n")
                # One write per batch, on disk before the next.
                f.write("".join(lines))
                f.flush()
                os.fsync(f.fileno())
                count += len(lines)
                bar.update(len(lines))
                if on_batch:
                    on_batch(count)
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return count
