"""crane-sweep: design studies of the packaged FMU on Dask, checked against direct fmpy runs.

- a 2-worker cluster runs a 24-run study; every metric equals the one computed here from a direct
  fmpy.simulate_fmu run of the same case (bit-identical: same FMU, same steps), and each worker
  extracted the FMU once;
- a study killed halfway resumes without redoing finished runs and without duplicates;
- bad study files are refused before anything runs, naming the problem.
"""

import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fmpy import simulate_fmu

from crane_sweep import StudyError, load_study
from crane_sweep.runner import read_results, run_study
from crane_sweep.worker import extractions

SMALL = """
fmu = "{fmu}"
horizon = {horizon}
output_step = 0.01
batch_size = {batch}
settling_band_deg = 0.5
[fixed]
model = 2
"gust.t0" = 12.0
[sweep]
"gust.A" = {{ range = [100.0, 400.0], count = {a_count} }}
"gust.f" = {{ values = [0.1, 0.15, 0.2] }}
"ctrl.kvTheta" = {{ values = [150.0, 300.0] }}
"""


def write_study(tmp_path, fmu_path, name="study.toml", horizon=30.0, batch=5, a_count=4):
    p = tmp_path / name
    p.write_text(SMALL.format(fmu=fmu_path, horizon=horizon, batch=batch, a_count=a_count))
    return p


def direct_metrics(fmu_path, case, horizon, band_deg):
    """The metrics of one case from fmpy.simulate_fmu, computed here independently."""
    tensions = [f"winch[{i}].tension" for i in range(1, 9)]
    out = ["cable.theta", "cable.delta", "airship.x", "cuboid.x", "force.FA", "force.FC",
           "cdpm.status", *tensions]
    r = simulate_fmu(fmu_path, start_values={"model": 2, "gust.t0": 12.0, **case}, stop_time=horizon,
                     output_interval=0.01, output=out)
    theta = r["cable.theta"]
    outside = np.flatnonzero(np.abs(theta) > np.radians(band_deg))
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == len(theta) - 1:
        settle = float("nan")
    else:
        settle = float((outside[-1] + 1) * 0.01)  # the time of sample k is k · 0.01
    t = np.vstack([r[n] for n in tensions])
    return {
        "peak_theta_deg": float(np.degrees(np.max(np.abs(theta)))),
        "peak_delta": float(np.max(np.abs(r["cable.delta"]))),
        "peak_xA": float(np.max(np.abs(r["airship.x"]))),
        "peak_xC": float(np.max(np.abs(r["cuboid.x"]))),
        "settling_theta": settle,
        "peak_FA": float(np.max(np.abs(r["force.FA"]))),
        "peak_FC": float(np.max(np.abs(r["force.FC"]))),
        "min_cable_tension": float(np.nanmin(t)),
        "tension_not_ok": float(np.any(r["cdpm.status"] != 0)),
    }, len(theta)


def test_two_worker_cluster_metrics_equal_direct_fmpy_runs(fmu_path, tmp_path):
    from dask.distributed import Client, LocalCluster

    study = load_study(write_study(tmp_path, fmu_path))
    assert study.count() == 24
    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        o = run_study(study, out, scheduler=cluster.scheduler_address, progress=False)
        assert (o.submitted, o.written, o.failed_runs, o.errors) == (24, 24, 0, 0)
        with Client(cluster) as client:
            per_worker = client.run(extractions)
    # Each worker process extracted the FMU once, whatever the number of batches it ran.
    assert len(per_worker) == 2 and all(n == 1 for n, _ in per_worker.values()), per_worker
    rows = read_results(out, study)
    assert sorted(rows) == list(range(24))
    swings = []
    for run_id, case in study.cases():
        want, samples = direct_metrics(fmu_path, case, study.horizon, study.settling_band_deg)
        assert samples == study.steps + 1
        got = rows[run_id]
        assert got["error"] == ""
        for name, value in case.items():
            assert got[name] == value
        for m, v in want.items():
            same = got[m] == v or (np.isnan(got[m]) and np.isnan(v))
            assert same, f"run {run_id} {case}: {m} = {got[m]!r}, direct fmpy run {v!r}"
        swings.append(want["peak_theta_deg"])
    # The cases really differ (the comparison is not of one number with itself).
    assert max(swings) > 2 * min(swings)


def _data_lines(path):
    if not path.exists():
        return 0
    return max(0, path.read_bytes().count(b"\n") - 1)


def test_a_killed_study_resumes_without_redoing_runs_or_duplicates(fmu_path, tmp_path):
    study_file = write_study(tmp_path, fmu_path, horizon=60.0, batch=2, a_count=7)  # 42 runs
    study = load_study(study_file)
    out = tmp_path / "out"
    results = out / "results.csv"
    cmd = [sys.executable, "-m", "crane_sweep.cli", "run", str(study_file), "--out", str(out),
           "--no-progress", "--no-report"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while _data_lines(results) < 6 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the study finished before it could be stopped"
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its Dask workers, mid-study
    proc.wait()
    before = read_results(out, study)  # also drops a line cut off by the kill
    kept = results.read_bytes()
    assert 6 <= len(before) < 42, len(before)

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    # Only the missing runs were sent to the cluster again.
    assert f"{42 - len(before)} runs submitted, {42 - len(before)} written now" in done.stdout, done.stdout
    after = read_results(out, study)
    assert sorted(after) == list(range(42))
    assert _data_lines(results) == 42, "duplicate rows"
    assert results.read_bytes().startswith(kept), "finished rows were rewritten"
    for run_id, row in before.items():
        assert after[run_id] == row


@pytest.mark.parametrize("edit, problem", [
    (lambda s: s.replace('"ctrl.kvTheta"', '"ctrl.kvTheeta"'), "no variable 'ctrl.kvTheeta'"),
    (lambda s: s.replace("count = 4", "count = 0"), "sweep.\"gust.A\": count must be"),
    (lambda s: s.replace("range = [100.0, 400.0]", "range = [400.0, 100.0]"), "is empty"),
    (lambda s: s.replace("CraneAirship.fmu", "Missing.fmu"), "no such file"),
    (lambda s: s.replace("[fixed]", "[fixed]\n\"airship.x\" = 1.0"), "'airship.x' is an output"),
    (lambda s: 'metrics = ["peak_swing"]\n' + s, "unknown metric 'peak_swing'"),
    (lambda s: s.replace("model = 2", "model = 4"), "4 is not an item of ModelVariant"),
    (lambda s: s.replace("model = 2", "model = 2.5"), "not a whole number"),
    (lambda s: s.replace("[fixed]", "[fixed]\n\"solver.tolerance\" = 0.1"), "above the FMU's maximum"),
    (lambda s: s.replace("horizon = 30.0", "horizon = 30.005"), "not a whole number of output steps"),
])
def test_bad_study_files_are_refused_before_any_run_naming_the_problem(fmu_path, tmp_path, edit, problem):
    good = write_study(tmp_path, fmu_path).read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(good))
    with pytest.raises(StudyError, match=None) as e:
        load_study(bad)
    assert problem in str(e.value), str(e.value)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "crane_sweep.cli", "run", str(bad), "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and problem in r.stderr, r.stderr
    assert not out.exists(), "nothing may start for a bad study"


def test_the_example_study_is_valid():
    root = pathlib.Path(__file__).resolve().parents[2]
    study = load_study(root / "sweep" / "examples" / "gust_gain.toml")
    assert study.fixed["model"] == 2
    assert study.count() == 90
    f_min = min(study.sweep["gust.f"])
    assert study.fixed["gust.t0"] >= 1.2 / f_min - 1e-9
    assert study.horizon >= study.fixed["gust.t0"] + 80


def test_a_case_the_fmu_refuses_is_recorded_with_its_error_and_the_study_goes_on(fmu_path, tmp_path):
    study_file = tmp_path / "refused.toml"
    study_file.write_text(f"""
fmu = "{fmu_path}"
horizon = 5.0
batch_size = 3
[sweep]
"cable.length" = {{ values = [5.0, -1.0, 6.0] }}
""")
    study = load_study(study_file)
    out = tmp_path / "out"
    o = run_study(study, out, workers=1, progress=False)
    assert (o.written, o.errors, o.failed_runs) == (3, 1, 0)
    rows = read_results(out, study)
    assert "fmi2" in rows[1]["error"] and np.isnan(rows[1]["peak_theta_deg"])
    # The runs around it are whole and differ (the instance was rebuilt after the failure).
    assert rows[0]["error"] == rows[2]["error"] == ""
    assert np.isfinite(rows[0]["peak_xA"]) and rows[0]["peak_theta_deg"] != rows[2]["peak_theta_deg"]


def test_a_worker_lost_mid_study_is_replaced_and_the_study_completes(fmu_path, tmp_path):
    import threading
    from dask.distributed import Client, LocalCluster

    study = load_study(write_study(tmp_path, fmu_path, horizon=40.0, batch=2, a_count=6))  # 36 runs
    out = tmp_path / "out"
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        def kill_one_worker():
            with Client(cluster) as c:
                while _data_lines(out / "results.csv") < 4:
                    time.sleep(0.02)
                pid = next(iter(c.run(os.getpid).values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        t = threading.Thread(target=kill_one_worker, daemon=True)
        t.start()
        o = run_study(study, out, scheduler=cluster.scheduler_address, progress=False)
        t.join(timeout=30)
    assert killed, "no worker was killed"
    assert (o.written, o.failed_runs) == (36, 0), o
    assert sorted(read_results(out, study)) == list(range(36))
    assert _data_lines(out / "results.csv") == 36
