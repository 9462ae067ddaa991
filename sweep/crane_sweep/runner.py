"""Runs a study on a Dask cluster: the scheduler at an address, or a LocalCluster started here.
One task per batch of runs, retried if its worker is lost; each finished batch is appended to
`results.csv` at once (flushed and synced), so a study stopped halfway loses at most the batches
in flight and resumes where it stopped, without duplicates."""

import csv
import dataclasses
import json
import logging
import math
import os
import pathlib

from .study import StudyError
from .worker import FmuPlugin, fmu_key, run_batch

log = logging.getLogger("crane_sweep")

RESULTS = "results.csv"
META = "study.json"


def _columns(study):
    return ["run", *study.sweep, *study.metrics, "error"]


def _fmt(v):
    # repr round-trips a float exactly; NaN as "nan".
    return repr(float(v)) if not (isinstance(v, float) and math.isnan(v)) else "nan"


def read_results(out_dir, study, repair=False):
    """The complete rows written so far: {run id: row dict} (metrics as floats, `error` as
    text). A trailing partial line (a write cut off by a kill) is ignored, and with `repair`
    cut from the file (in place: the rows before it are never rewritten)."""
    path = pathlib.Path(out_dir) / RESULTS
    if not path.exists():
        return {}
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
        if repair:
            os.truncate(path, len(data))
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
        rows[int(row["run"])] = {k: (v if k == "error" else float(v)) for k, v in row.items() if k != "run"}
    return rows


def check_fingerprint(study, out_dir):
    """Refuses results folders of another study (or another FMU)."""
    meta = pathlib.Path(out_dir) / META
    if meta.exists() and json.loads(meta.read_text()).get("fingerprint") != study.fingerprint():
        raise StudyError(f"{out_dir} holds results of another study (or another FMU): "
                         "use another --out folder or remove it")


def spec(study):
    """What the workers need, as plain data."""
    return {"fixed": study.fixed, "metrics": list(study.metrics), "output_step": study.output_step,
            "steps": study.steps, "band_deg": study.settling_band_deg,
            "scenarios": [over for _, over in study.scenarios]}


def _prepare(study, out_dir):
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = out_dir / META
    check_fingerprint(study, out_dir)
    if not meta.exists():
        meta.write_text(json.dumps({"fingerprint": study.fingerprint(), "study": str(study.path),
                                    "runs": study.count()}, indent=1))
    return out_dir


@dataclasses.dataclass
class Outcome:
    submitted: int = 0   # runs sent to the cluster (those not yet in results.csv)
    written: int = 0     # rows written now
    failed_runs: int = 0  # runs whose batch failed as a whole (not written: a resume retries them)
    errors: int = 0      # runs written with an FMU error


def run_study(study, out_dir, scheduler=None, workers=2, progress=True):
    """Runs every case not yet in out_dir/results.csv."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    out_dir = _prepare(study, out_dir)
    done = read_results(out_dir, study, repair=True)
    todo = [(i, v) for i, v in study.cases() if i not in done]
    outcome = Outcome(submitted=len(todo))
    if not todo:
        return outcome
    case_of = dict(todo)
    batches = [todo[k:k + study.batch_size] for k in range(0, len(todo), study.batch_size)]
    path = out_dir / RESULTS
    new_file = not path.exists() or path.stat().st_size == 0
    cluster = None
    if scheduler:
        client = Client(scheduler)
        client.wait_for_workers(1, timeout=120)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    written = set(done)
    try:
        # The FMU travels once to every worker (restarted ones too); each extracts it once.
        data = study.fmu.read_bytes()
        client.register_plugin(FmuPlugin(data))
        s = spec(study)
        # `retries` re-runs a batch whose task raised; a batch whose worker died is rescheduled
        # by Dask itself (distributed.scheduler.allowed-failures).
        futures = {client.submit(run_batch, fmu_key(data), s, b, retries=2, pure=False): len(b) for b in batches}
        bar = tqdm(total=len(todo), unit="run", disable=not progress, desc=study.path.name)
        with open(path, "a", newline="") as f:
            if new_file:
                f.write(",".join(_columns(study)) + "\n")
            for fut in as_completed(futures):
                if fut.status != "finished":
                    outcome.failed_runs += futures[fut]
                    log.error("a batch of %d runs failed: %s", futures[fut], fut.exception())
                    bar.update(futures[fut])
                    continue
                lines = []
                for run_id, m, error in fut.result():
                    if run_id in written:
                        continue
                    written.add(run_id)
                    outcome.errors += bool(error)
                    case = case_of[run_id]
                    text = '"' + error.replace('"', "'").replace("\n", " ") + '"' if error else ""
                    lines.append(",".join([str(run_id), *(_fmt(case[n]) for n in study.sweep),
                                           *(_fmt(m[k]) for k in study.metrics), text]) + "\n")
                # One write per batch, on disk before the next.
                f.write("".join(lines))
                f.flush()
                os.fsync(f.fileno())
                outcome.written += len(lines)
                bar.update(len(lines))
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return outcome
