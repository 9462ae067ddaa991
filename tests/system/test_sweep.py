"""crane-sweep: design studies of the packaged FMU on Dask, checked against direct fmpy runs.

- a 2-worker cluster runs a 24-run study; every metric equals the one computed here from the
  run statistics (stats.*) at the end of a direct fmpy.simulate_fmu run of the same case
  (bit-identical: same FMU, same steps), and agrees with the same quantity computed from that
  run's outputs sampled every 10 ms; each worker extracted the FMU once;
- with report.group_by (ctrl.law), the report's summary table (CSV and markdown) holds per law
  the counts, extrema and ratios of the runs' metrics, and the laws' maps side by side;
- `report` writes the results sorted by run (in whatever order they were written) and one heat map
  per metric and value of the third swept variable;
- a study killed halfway (SIGKILL) resumes without redoing finished runs and without duplicates;
  a row cut off in the middle of its write is dropped and its run done again;
- results of another study are refused (other settings with the same columns, another FMU);
- a worker killed while it holds a batch is replaced, and the results equal direct runs (tension
  statuses ok, infeasible and method_failed among them);
- a batch whose task raises is retried twice; one that still fails is not written, the run exits
  with code 1, and the next run does only that batch;
- `random` sweeps are uniform on their interval, reproducible, one stream per variable, and run
  with exactly the drawn values;
- bad study files are refused before anything runs, naming the problem.
"""

import csv
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from crane_sweep import StudyError, load_study
from crane_sweep.runner import read_results, run_study
from crane_sweep.worker import extractions
from crane_sweep.worker import run_batch as worker_run_batch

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


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "crane_sweep.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def tension_codes(fmu_path):
    """cdpm.status's items, name -> code, from the FMU's modelDescription.xml."""
    v = next(v for v in read_model_description(fmu_path).modelVariables if v.name == "cdpm.status")
    return {i.name: int(i.value) for i in v.declaredType.items}


STATS = {
    "peak_delta": "stats.deltaPeak", "peak_xA": "stats.xAPeak", "peak_xC": "stats.xCPeak",
    "peak_FA": "stats.FAPeak", "peak_FC": "stats.FCPeak", "min_cable_tension": "stats.tensionMin",
    "min_tension_margin": "stats.tensionMarginMin", "tension_not_ok": "stats.tensionNotOk",
    "worst_tension_status": "stats.tensionStatusWorst", "peak_stroke_use": "stats.strokeUsePeak",
    "fallbacks": "ctrl.fallbacks", "saturations": "ctrl.saturations", "guardings": "ctrl.guardings",
}


def direct_metrics(fmu_path, start, horizon, band_deg):
    """The metrics of one case from fmpy.simulate_fmu, computed here independently: from the
    run statistics at its end, checked against the same quantities from its outputs sampled
    every 10 ms (the metrics of the tool before the statistics). Returns them and the number of
    samples."""
    ok = tension_codes(fmu_path)["ok"]
    band = np.radians(band_deg)
    tensions = [f"winch[{i}].tension" for i in range(1, 9)]
    sampled = ["cable.theta", "cable.delta", "airship.x", "cuboid.x", "force.FA", "force.FC",
               "cdpm.status", "cdpm.minTensionMargin", "ctrl.strokeUse", *tensions]
    out = [*sampled, "stats.thetaPeak", "stats.swingPeak", "stats.settlingTime", *STATS.values()]
    r = simulate_fmu(fmu_path, start_values={**start, "stats.band": band}, stop_time=horizon,
                     output_interval=0.01, output=out)
    end = {n: r[n][-1] for n in out}
    theta = r["cable.theta"]
    settle = 0.0 if end["stats.settlingTime"] == 0 else float(end["stats.settlingTime"])
    if abs(theta[-1]) > band:
        settle = float("nan")
    want = {"peak_theta_deg": float(np.degrees(end["stats.thetaPeak"])), "settling_theta": settle,
            "peak_swing_deg": float(np.degrees(end["stats.swingPeak"])),
            **{m: float(end[o]) for m, o in STATS.items()}}
    # In the plane the swing magnitude (the chord's angle from the vertical) is |θ| exactly.
    assert want["peak_swing_deg"] == want["peak_theta_deg"], want
    # The statistics against the 10 ms samples: extrema at the internal steps are never below
    # the samples' and within 1e-3 of them; the tensions, sampled every 50 ms, within 10 % (a 1 m
    # set-point step at k_pC = 1000 N/m dips 30 N, 9 %, between the 50 ms instants).
    for m, name in (("peak_theta_deg", None), ("peak_delta", "cable.delta"), ("peak_xA", "airship.x"),
                    ("peak_xC", "cuboid.x"), ("peak_FA", "force.FA"), ("peak_FC", "force.FC"),
                    ("peak_stroke_use", "ctrl.strokeUse")):
        s = np.max(np.abs(theta)) if name is None else np.max(np.abs(r[name]))
        s = np.degrees(s) if name is None else s
        assert s * (1 - 1e-12) <= want[m] <= s * (1 + 1e-3) + 1e-12, (m, want[m], s)
    outside = np.flatnonzero(np.abs(theta) > band)
    if outside.size and outside[-1] < len(theta) - 1:
        # The first sample from which |θ| stays in the band, against the interpolated exit.
        first_in = (outside[-1] + 1) * 0.01
        assert first_in - 0.01 - 1e-9 <= want["settling_theta"] <= first_in + 1e-9, (want, first_in)
    else:
        assert (outside.size == 0) == (want["settling_theta"] == 0.0), want
    t = np.vstack([r[n] for n in tensions])
    if np.isfinite(t).any() and np.isfinite(want["min_cable_tension"]):
        lo = float(np.nanmin(t))
        assert lo - 1e-9 <= want["min_cable_tension"] <= lo + 0.1 * abs(lo) + 1.0, (want, lo)
    # Statuses every 50 ms are among those every 10 ms.
    assert want["worst_tension_status"] <= np.max(r["cdpm.status"])
    assert want["tension_not_ok"] <= float(np.any(r["cdpm.status"] != ok))
    return want, len(theta)


def assert_rows_equal_direct_runs(fmu_path, study, rows):
    """Every case's row holds its values and the metrics of a direct run; returns the direct
    metrics, by run id."""
    assert sorted(rows) == list(range(study.count()))
    want_all = {}
    for run_id, case in study.cases():
        want, samples = direct_metrics(fmu_path, study.start_values(case), study.horizon,
                                       study.settling_band_deg)
        assert samples == study.steps + 1
        assert set(want) == set(study.metrics), "a metric of the study is not computed here"
        got = rows[run_id]
        assert got["error"] == ""
        for name, value in case.items():
            assert got[name] == value
        for m, v in want.items():
            same = got[m] == v or (np.isnan(got[m]) and np.isnan(v))
            assert same, f"run {run_id} {case}: {m} = {got[m]!r}, direct fmpy run {v!r}"
        want_all[run_id] = want
    return want_all


@pytest.fixture(scope="module")
def small_study(fmu_path, tmp_path_factory):
    """The 24-run study, run once on a 2-worker cluster: (study, results folder, FMU extractions
    per worker, outcome). Tests that change the folder work on a copy."""
    from dask.distributed import Client, LocalCluster

    tmp = tmp_path_factory.mktemp("small")
    study = load_study(write_study(tmp, fmu_path))
    out = tmp / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        o = run_study(study, out, scheduler=cluster.scheduler_address, progress=False)
        with Client(cluster) as client:
            per_worker = client.run(extractions)
    return study, out, per_worker, o


def same_rows(a, b):
    """Rows equal value for value, NaN equal to NaN (a run that did not settle)."""
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y))
    return a.keys() == b.keys() and all(
        r.keys() == b[k].keys() and all(same(v, b[k][c]) for c, v in r.items()) for k, r in a.items())


def copy_of(out, tmp_path):
    dest = tmp_path / "out"
    shutil.copytree(out, dest)
    return dest


def test_two_worker_cluster_metrics_equal_direct_fmpy_runs(fmu_path, small_study):
    study, out, per_worker, o = small_study
    assert study.count() == 24
    assert (o.submitted, o.written, o.failed_runs, o.errors) == (24, 24, 0, 0)
    # Each worker process extracted the FMU once, whatever the number of batches it ran.
    assert len(per_worker) == 2 and all(n == 1 for n, _ in per_worker.values()), per_worker
    want = assert_rows_equal_direct_runs(fmu_path, study, read_results(out, study))
    # The cases really differ (the comparison is not of one number with itself).
    swings = [w["peak_theta_deg"] for w in want.values()]
    assert max(swings) > 2 * min(swings)


def test_the_report_sorts_the_results_and_draws_a_map_per_metric_and_third_variable(small_study, tmp_path):
    study, out0, _, _ = small_study
    out = copy_of(out0, tmp_path)
    rows = read_results(out, study)
    # results.csv is in the order batches finished; reversed here, so sorting is the report's.
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text(lines[0] + "".join(reversed(lines[1:])))
    r = cli("report", study.path, "--out", out)
    assert r.returncode == 0, r.stderr
    report = out / "report"
    with open(report / "metrics.csv", newline="") as f:
        table = list(csv.reader(f))
    assert table[0] == ["run", *study.sweep, *study.metrics, "error"]
    assert [int(row[0]) for row in table[1:]] == list(range(24))
    for row in table[1:]:
        want = rows[int(row[0])]
        for name, text in zip(table[0][1:-1], row[1:-1]):
            assert float(text) == want[name] or (np.isnan(want[name]) and text == "nan"), (row[0], name)
        assert row[-1] == want["error"] == ""
    # One map per metric drawn and value of the third swept variable, over the first two.
    maps = {f"{m}_ctrl.kvTheta={v:g}.png" for m in ("peak_theta_deg", "min_cable_tension", "min_tension_margin")
            for v in (150, 300)}
    assert {p.name for p in report.glob("*.png")} == maps
    assert set(r.stdout.split()) == {str(report / n) for n in maps} | {str(report / "metrics.csv")}
    from PIL import Image
    pixels = {}
    for name in maps:
        with Image.open(report / name) as im:
            assert im.format == "PNG" and im.size == (880, 660)  # 8 x 6 in at 110 dpi
            pixels[name] = np.asarray(im.convert("RGB"))
    # The two gains' maps are drawn from different data.
    assert not np.array_equal(pixels["peak_theta_deg_ctrl.kvTheta=150.png"],
                              pixels["peak_theta_deg_ctrl.kvTheta=300.png"])


def rezipped(fmu_path, dest):
    """The same model in another archive (an extra documentation file): another SHA-256."""
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for item in src.infolist():
            z.writestr(item, src.read(item))
        z.writestr("documentation/rezipped.txt", "a copy\n")
    return dest


def test_results_of_another_study_or_another_fmu_are_refused(fmu_path, small_study, tmp_path):
    study, out0, _, _ = small_study
    out = copy_of(out0, tmp_path)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    text = study.path.read_text()
    # Another start value: the same columns, so only the fingerprint tells the results apart.
    other_setting = tmp_path / "other_setting.toml"
    other_setting.write_text(text.replace('"gust.t0" = 12.0', '"gust.t0" = 13.0'))
    other_fmu = tmp_path / "other_fmu.toml"
    other_fmu.write_text(text.replace(fmu_path, str(rezipped(fmu_path, tmp_path / "Copy.fmu"))))
    for f in (other_setting, other_fmu):
        assert load_study(f).count() == 24
        for command in (["run", f, "--out", out, "--no-progress"], ["report", f, "--out", out]):
            r = cli(*command)
            assert r.returncode == 2, (command, r.stdout, r.stderr)
            assert f"{out} holds results of another study (or another FMU)" in r.stderr, r.stderr
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # The same study from another file (a copy, same FMU bytes): its own results, nothing to do.
    same = tmp_path / "same.toml"
    same.write_text(text)
    r = cli("run", same, "--out", out, "--no-progress", "--no-report")
    assert r.returncode == 0 and "0 runs submitted, 0 written now" in r.stdout, r.stdout + r.stderr


def test_a_row_cut_off_mid_write_is_dropped_and_its_run_done_again(small_study, tmp_path):
    study, out0, _, _ = small_study
    out = copy_of(out0, tmp_path)
    results = out / "results.csv"
    lines = results.read_bytes().splitlines(keepends=True)
    kept = b"".join(lines[:-5])
    # The last five rows lost, the first of them half written (what a kill inside a write leaves).
    results.write_bytes(kept + lines[-5][: len(lines[-5]) // 2])
    lost = {int(line.split(b",")[0]) for line in lines[-5:]}
    partial = read_results(out, study)
    assert set(partial) == set(range(24)) - lost
    assert results.read_bytes().startswith(kept) and len(results.read_bytes()) > len(kept), "a read repaired"
    o = run_study(study, out, workers=1, progress=False)
    assert (o.submitted, o.written, o.failed_runs) == (5, 5, 0)
    data = results.read_bytes()
    assert data.startswith(kept), "finished rows were rewritten"
    assert data.count(b"\n") == 25 and data.endswith(b"\n"), "the cut-off row was not dropped"
    assert same_rows(read_results(out, study), read_results(out0, study))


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
    before = read_results(out, study)
    # The complete rows: one batch is one write, so a kill leaves no partial row in practice
    # (the test above makes one).
    data = results.read_bytes()
    kept = data[: data.rfind(b"\n") + 1]
    assert 6 <= len(before) < 42, len(before)

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    # Only the missing runs were sent to the cluster again.
    assert f"{42 - len(before)} runs submitted, {42 - len(before)} written now" in done.stdout, done.stdout
    after = read_results(out, study)
    assert sorted(after) == list(range(42))
    assert _data_lines(results) == 42, "duplicate rows"
    assert results.read_bytes().startswith(kept), "finished rows were rewritten"
    assert same_rows({k: after[k] for k in before}, before)


RANDOM = """
fmu = "{fmu}"
horizon = 5.0
batch_size = 4
[fixed]
model = 2
"gust.t0" = 2.0
[sweep]
"gust.A" = {{ random = [100.0, 400.0], count = {count}, seed = {seed} }}
"ctrl.kvTheta" = {{ random = [100.0, 400.0], count = 3, seed = {seed} }}
"""


def random_study(tmp_path, fmu_path, seed=7, count=3):
    p = tmp_path / f"random_{seed}_{count}.toml"
    p.write_text(RANDOM.format(fmu=fmu_path, seed=seed, count=count))
    return load_study(p)


def test_random_sweeps_are_uniform_reproducible_one_stream_per_variable_and_run_as_drawn(fmu_path, tmp_path):
    study = random_study(tmp_path, fmu_path)
    a, k = study.sweep["gust.A"], study.sweep["ctrl.kvTheta"]
    assert len(a) == len(k) == 3 and study.count() == 9
    assert all(100.0 <= v <= 400.0 for v in a + k)
    assert len(set(a)) == 3 and set(a).isdisjoint(k), "same seed and interval: still two streams"
    assert random_study(tmp_path, fmu_path).sweep == study.sweep, "the seed repeats the draw"
    assert random_study(tmp_path, fmu_path, seed=8).sweep["gust.A"] != a
    # Uniform on the interval: 2000 draws' empirical distribution within the Kolmogorov-Smirnov
    # bound of U(100, 400) at the 1 % level, 1.63 / sqrt(n) (fixed seed: not a chance failure).
    x = np.sort(random_study(tmp_path, fmu_path, count=2000).sweep["gust.A"])
    n, cdf = len(x), (x - 100.0) / 300.0
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.63 / np.sqrt(n), ks
    # The cases are the product in file order, and each run gets exactly the drawn values.
    assert [c for _, c in study.cases()] == [{"gust.A": u, "ctrl.kvTheta": v} for u in a for v in k]
    out = tmp_path / "out"
    o = run_study(study, out, workers=1, progress=False)
    assert (o.written, o.failed_runs, o.errors) == (9, 0, 0)
    assert_rows_equal_direct_runs(fmu_path, study, read_results(out, study))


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
    (lambda s: s.replace('"ctrl.kvTheta" = { values = [150.0, 300.0] }',
                         '"cdpm.method" = { random = [1.0, 4.0], count = 2 }'),
     "random samples of a Enumeration variable would not be whole numbers"),
    (lambda s: s.replace("values = [150.0, 300.0]", "random = [150.0, 150.0], count = 2"),
     "the random interval [150.0, 150.0] is empty"),
    (lambda s: s.replace("values = [150.0, 300.0]", "random = [150.0, 300.0], count = 2, seed = -1"),
     "seed must be a whole number ≥ 0"),
])
def test_bad_study_files_are_refused_before_any_run_naming_the_problem(fmu_path, tmp_path, edit, problem):
    good = write_study(tmp_path, fmu_path).read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(good))
    assert bad.read_text() != good, "the edit did not apply"
    with pytest.raises(StudyError) as e:
        load_study(bad)
    assert problem in str(e.value), str(e.value)
    out = tmp_path / "out"
    r = cli("run", bad, "--out", out, timeout=60)
    assert r.returncode == 2 and problem in r.stderr, r.stderr
    assert not out.exists(), "nothing may start for a bad study"


def relabelled(fmu_path, tmp_path, renames):
    """A copy of the FMU whose modelDescription.xml names TensionStatus's items otherwise (the
    binary and its codes are the same)."""
    out = tmp_path / "relabelled.fmu"
    with zipfile.ZipFile(fmu_path) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                xml = data.decode()
                for old, new in renames:
                    assert xml.count(old) == 1, old
                    xml = xml.replace(old, new)
                data = xml.encode()
            zout.writestr(item, data)
    return out


def test_the_tension_metrics_are_the_models_whatever_the_items_are_called(fmu_path, tmp_path):
    """tension_not_ok and worst_tension_status come from the FMU's run statistics
    (stats.tensionNotOk, stats.tensionStatusWorst), which compare the model's own status codes:
    an FMU whose modelDescription names TensionStatus's items otherwise gives the same numbers
    (before the statistics the tool compared cdpm.status with the XML's `ok` item itself)."""
    from crane_sweep.runner import spec
    from crane_sweep.worker import _extract, fmu_key

    codes = tension_codes(fmu_path)
    swap = [(f'<Item name="ok" value="{codes["ok"]}"', f'<Item name="fine" value="{codes["ok"]}"'),
            (f'<Item name="infeasible" value="{codes["infeasible"]}"',
             f'<Item name="ok" value="{codes["infeasible"]}"')]
    results = {}
    for name, fmu in (("as built", pathlib.Path(fmu_path)), ("swapped", relabelled(fmu_path, tmp_path, swap))):
        study_file = tmp_path / f"{name}.toml"
        study_file.write_text(SMALL.format(fmu=fmu, horizon=5.0, batch=6, a_count=1))
        study = load_study(study_file)
        data = fmu.read_bytes()
        _extract(data)
        results[name] = worker_run_batch(fmu_key(data), spec(study), list(study.cases()))
    for (run, m, err), (run2, swapped, err2) in zip(results["as built"], results["swapped"]):
        assert run == run2 and err == err2 == "", (err, err2)
        # The status stays at the ok code in these short calm runs, however the XML names it.
        assert (m["tension_not_ok"], m["worst_tension_status"]) == (0.0, codes["ok"]), m
        assert swapped == m


def test_the_example_study_is_valid():
    root = pathlib.Path(__file__).resolve().parents[2]
    study = load_study(root / "sweep" / "examples" / "gust_gain.toml")
    assert study.fixed["model"] == 2
    assert study.count() == 90
    f_min = min(study.sweep["gust.f"])
    assert study.fixed["gust.t0"] >= 1.2 / f_min - 1e-9
    assert study.horizon >= study.fixed["gust.t0"] + 80


def test_the_stabilisers_study_is_valid():
    """sweep/examples/stabilisers.toml: the four laws × 9 amplitudes × 5 frequencies in four
    scenarios (15, 8 and 25 m, hoisting 15 → 25 m), every hanging length within the hoist's."""
    root = pathlib.Path(__file__).resolve().parents[2]
    study = load_study(root / "sweep" / "examples" / "stabilisers.toml")
    assert study.fixed["model"] == 2 and study.fixed["gust.t0"] == 60.0 and study.horizon == 140.0
    assert study.sweep["ctrl.law"] == (1.0, 2.0, 3.0, 4.0)
    assert [study.label("ctrl.law", v) for v in study.sweep["ctrl.law"]] == ["pd", "lqr", "lqr_scheduled", "mpc"]
    assert study.sweep["gust.A"] == tuple(np.linspace(50, 800, 9))
    assert study.sweep["gust.f"] == tuple(np.linspace(0.02, 0.1, 5))
    assert [n for n, _ in study.scenarios] == ["l = 15 m", "l = 8 m", "l = 25 m", "hoisting 15 -> 25 m"]
    assert study.count() == 4 * 4 * 45
    assert study.report == {"group_by": "ctrl.law", "baseline": 1.0, "heatmaps": ["gust.A", "gust.f"]}
    for _, over in study.scenarios:
        assert over.get("cable.length", 15.0) >= 2.0  # hoist.lMin's default


LAWS = """
fmu = "{fmu}"
horizon = 30.0
batch_size = 2
settling_band_deg = 0.5
[fixed]
model = 2
"gust.t0" = 12.0
[[scenario]]
name = "short"
"cable.length" = 8.0
[sweep]
"ctrl.law" = {{ values = [1, 2] }}
"gust.A" = {{ values = [100.0, 400.0] }}
"gust.f" = {{ values = [0.15] }}
[report]
baseline = "pd"
heatmaps = ["gust.A", "gust.f"]
"""


def test_the_report_summarises_per_law(fmu_path, tmp_path):
    """A study of 2 laws × 2 gusts (one scenario): the summary has one row per law with the
    counts and extrema of its runs' metrics and the ratio of its worst swing to pd's; the
    markdown says the same; one figure shows both laws' maps."""
    study_file = tmp_path / "laws.toml"
    study_file.write_text(LAWS.format(fmu=fmu_path))
    study = load_study(study_file)
    assert list(study.sweep) == ["scenario", "ctrl.law", "gust.A", "gust.f"]
    assert study.count() == 4
    out = tmp_path / "out"
    o = run_study(study, out, workers=1, progress=False)
    assert (o.written, o.errors) == (4, 0)
    rows = read_results(out, study)
    assert_rows_equal_direct_runs(fmu_path, study, rows)
    r = cli("report", study_file, "--out", out)
    assert r.returncode == 0, r.stderr
    report = out / "report"
    with open(report / "summary.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [(t["scenario"], t["ctrl.law"]) for t in table] == [("short", "pd"), ("short", "lqr")]
    worst = {}
    for t, law in zip(table, (1.0, 2.0)):
        mine = [r for r in rows.values() if r["ctrl.law"] == law]
        th = [r["peak_theta_deg"] for r in mine]
        worst[law] = max(th)
        assert int(t["cases"]) == 2 and int(t["errors"]) == 0
        assert int(t["theta_le_2deg"]) == sum(x <= 2.0 for x in th)
        assert float(t["worst_theta_deg"]) == max(th)
        assert float(t["peak_FC"]) == max(r["peak_FC"] for r in mine)
        assert float(t["peak_xC"]) == max(r["peak_xC"] for r in mine)
        assert float(t["min_tension_margin"]) == min(r["min_tension_margin"] for r in mine)
        assert int(t["fallbacks"]) == sum(r["fallbacks"] for r in mine) == 0
        s = sorted(np.inf if np.isnan(r["settling_theta"]) else r["settling_theta"] for r in mine)
        assert float(t["settling_median"]) == (s[0] + s[1]) / 2 and float(t["settling_worst"]) == s[1]
    assert float(table[0]["worst_theta_ratio"]) == 1.0
    assert float(table[1]["worst_theta_ratio"]) == worst[2.0] / worst[1.0]
    assert worst[2.0] != worst[1.0], "the laws differ"
    md = (report / "summary.md").read_text().splitlines()
    assert md[0].startswith("| scenario | ctrl.law | cases | peak θ ≤ 2° | worst peak θ [°] | ratio to pd |")
    assert md[2].startswith(f"| short | pd | 2 | {table[0]['theta_le_2deg']} / 2 | {worst[1.0]:.2f} | 1.00 |")
    assert len(md) == 4
    assert (report / "peak_theta_deg_by_ctrl.law_scenario=short.png").is_file()
    assert (report / "peak_theta_deg_scenario=short_ctrl.law=lqr.png").is_file()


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


# The crane's tension status varies over these cases: a 1 m set-point step of the cuboid under
# k_pC = 1000 N/m asks for more than the cables can give for a moment (infeasible), and the
# plain closed form (method 1) falls back there too (method_failed).
STATUSES = """
fmu = "{fmu}"
horizon = 40.0
batch_size = 2
[fixed]
model = 2
"gust.t0" = 12.0
"ctrl.xCd" = 1.0
[sweep]
"gust.A" = {{ range = [100.0, 400.0], count = 3 }}
"cdpm.method" = {{ values = [1, 2, 3, 4] }}
"ctrl.kpC" = {{ values = [100.0, 1000.0] }}
"""


def test_a_worker_lost_while_it_holds_a_batch_is_replaced_and_the_results_equal_direct_runs(fmu_path, tmp_path):
    import threading
    from dask.distributed import Client, LocalCluster

    study_file = tmp_path / "statuses.toml"
    study_file.write_text(STATUSES.format(fmu=fmu_path))
    study = load_study(study_file)
    assert study.count() == 24
    out = tmp_path / "out"
    killed, errors = [], []

    def lost_batches(dask_scheduler):
        # Tasks in a worker's hands when it died, counted by the scheduler per task prefix.
        prefix = dask_scheduler.task_prefixes.get("run_batch")
        return prefix.suspicious if prefix is not None else 0

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        def kill_a_worker_holding_a_batch():
            try:
                with Client(cluster) as c:
                    deadline = time.monotonic() + 120
                    while _data_lines(out / "results.csv") < 4:
                        assert time.monotonic() < deadline, "the study did not start"
                        time.sleep(0.02)
                    for _ in range(50):
                        busy = [w for w, keys in c.processing().items() if keys]
                        if not busy:
                            time.sleep(0.02)
                            continue
                        pid = c.run(os.getpid, workers=busy[:1])[busy[0]]
                        os.kill(pid, signal.SIGKILL)
                        while busy[0] in c.scheduler_info()["workers"]:
                            assert time.monotonic() < deadline, "the killed worker was not removed"
                            time.sleep(0.02)
                        killed.append(pid)
                        # The batch may have finished between the look and the kill: try again.
                        if c.run_on_scheduler(lost_batches) > 0:
                            return
                    raise AssertionError(f"no kill hit a worker holding a batch ({killed})")
            except BaseException as e:  # re-raised in the test's thread below
                errors.append(e)

        t = threading.Thread(target=kill_a_worker_holding_a_batch, daemon=True)
        t.start()
        o = run_study(study, out, scheduler=cluster.scheduler_address, progress=False)
        t.join(timeout=60)
        assert not t.is_alive(), "the killing thread did not end"
        if errors:
            raise errors[0]
        with Client(cluster) as c:
            lost = c.run_on_scheduler(lost_batches)
    assert killed and lost >= 1, (killed, lost)
    assert (o.written, o.failed_runs, o.errors) == (24, 0, 0), o
    assert _data_lines(out / "results.csv") == 24, "duplicate rows"
    want = assert_rows_equal_direct_runs(fmu_path, study, read_results(out, study))
    codes = tension_codes(fmu_path)
    worst = {w["worst_tension_status"] for w in want.values()}
    # The 10 ms samples of these runs see ok, infeasible and method_failed; the run statistics'
    # tension samples every 50 ms miss those short episodes (measured: ok at every sample of
    # every run), a limit of the statistics that sweep/README.md states.
    assert worst <= {float(codes[n]) for n in ("ok", "infeasible", "method_failed")}, (worst, codes)


# Batches to fail on purpose, by their first run id: attempts that raise, and attempts made. The
# workers below are threads of this process, so they see these dicts.
FAIL, ATTEMPTS = {}, {}


def failing_run_batch(key, spec, cases):
    """crane_sweep's run_batch, except that the first FAIL[first run id] attempts raise."""
    first = cases[0][0]
    ATTEMPTS[first] = ATTEMPTS.get(first, 0) + 1
    if ATTEMPTS[first] <= FAIL.get(first, 0):
        raise RuntimeError(f"injected failure, batch from run {first}, attempt {ATTEMPTS[first]}")
    return worker_run_batch(key, spec, cases)


def test_a_batch_that_raises_is_retried_twice_and_one_that_still_fails_exits_1_unwritten(
        fmu_path, tmp_path, monkeypatch, capsys):
    import crane_sweep.runner
    from crane_sweep.cli import main
    from dask.distributed import LocalCluster

    study_file = write_study(tmp_path, fmu_path, horizon=5.0, batch=2, a_count=1)  # 6 runs
    study = load_study(study_file)
    out = tmp_path / "out"
    monkeypatch.setattr(crane_sweep.runner, "run_batch", failing_run_batch)
    FAIL.clear()
    ATTEMPTS.clear()
    # Batch [0, 1] fails twice and then works; batch [2, 3] fails every time (1 + 2 retries).
    FAIL.update({0: 2, 2: 3})
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        args = ["run", str(study_file), "--out", str(out), "--scheduler", cluster.scheduler_address,
                "--no-progress"]
        assert main(args) == 1
        printed = capsys.readouterr()
        assert ATTEMPTS == {0: 3, 2: 3, 4: 1}, ATTEMPTS
        assert "6 runs submitted, 4 written now" in printed.out, printed.out
        assert "2 runs failed with their batch; run again to retry them" in printed.err, printed.err
        assert sorted(read_results(out, study)) == [0, 1, 4, 5]
        assert not (out / "report").exists(), "a failed run writes no report"
        # The next run does the failed batch only.
        FAIL.clear()
        ATTEMPTS.clear()
        assert main(args) == 0
        printed = capsys.readouterr()
        assert ATTEMPTS == {2: 1}, ATTEMPTS
        assert "2 runs submitted, 2 written now" in printed.out, printed.out
    assert _data_lines(out / "results.csv") == 6
    assert (out / "report" / "metrics.csv").is_file()
    assert_rows_equal_direct_runs(fmu_path, study, read_results(out, study))


POLAR = """
fmu = "{fmu}"
horizon = 60.0
output_step = 0.01
batch_size = 4
metrics = ["peak_swing_deg"]
[fixed]
motion = 2
model = 2
[[scenario]]
name = "stabiliser"
[[scenario]]
name = "cuboid_held_only"
"ctrl.kpTheta" = 0.0
"ctrl.kvTheta" = 0.0
"ctrl.kpDelta" = 0.0
"ctrl.kvDelta" = 0.0
[sweep]
"gust.direction" = {{ values = [0.0, 1.5707963267948966, 3.141592653589793, 4.71238898038469] }}
"gust.A" = {{ values = [150.0, 300.0] }}
[report]
heatmaps = ["gust.direction", "gust.A"]
"""


def test_the_polar_study_of_gust_directions_is_rotation_invariant_and_matches_direct_runs(tmp_path, fmu_path):
    """motion = spatial through the whole sweep (docs/spatial.md §10): with the sway mass equal to
    the surge mass (the default) the peak swing magnitude |s| is the same from every direction
    to 1e-9 (rotation invariance, §7.3), it equals the chord angle's maximum over a direct fmpy
    run's 10 ms samples of cable.theta and cable.phi (computed here: α = atan2(|a_h|, −a_z)) to
    the statistics' 1e-3, and the report draws one polar map per scenario."""
    study = tmp_path / "polar.toml"
    study.write_text(POLAR.format(fmu=fmu_path))
    out = tmp_path / "out"
    r = cli("run", study, "--out", out)
    assert r.returncode == 0, r.stderr
    rows = read_results(out, load_study(study))
    assert len(rows) == 16 and all(not row["error"] for row in rows.values())
    by = {}
    for row in rows.values():
        by.setdefault((row["scenario"], row["gust.A"]), []).append(row["peak_swing_deg"])
    for key, peaks in by.items():
        assert len(peaks) == 4 and max(peaks) - min(peaks) <= 1e-9 * max(peaks), (key, peaks)
    # The stabiliser's scenario at 300 N from 90°, directly (scenario 0, the defaults).
    row = next(r for r in rows.values() if r["scenario"] == 0 and r["gust.A"] == 300.0
               and abs(r["gust.direction"] - math.pi / 2) < 1e-12)
    d = simulate_fmu(fmu_path, start_values={"motion": 2, "model": 2, "gust.A": 300.0,
                                             "gust.direction": math.pi / 2},
                     stop_time=60.0, output_interval=0.01, output=["cable.theta", "cable.phi"])
    th, ph = d["cable.theta"], d["cable.phi"]
    alpha = np.degrees(np.arctan2(np.hypot(np.sin(th) * np.cos(ph), np.sin(ph)), np.cos(th) * np.cos(ph)))
    assert np.max(np.abs(ph)) > 0.01 and np.max(np.abs(th)) < 1e-9   # from the side: φ alone
    s = float(np.max(alpha))
    assert s * (1 - 1e-12) <= row["peak_swing_deg"] <= s * (1 + 1e-3), (row["peak_swing_deg"], s)
    maps = sorted(p.name for p in (out / "report").glob("*.png"))
    assert maps == ["peak_swing_deg_polar_scenario=cuboid_held_only.png",
                    "peak_swing_deg_polar_scenario=stabiliser.png"], maps
