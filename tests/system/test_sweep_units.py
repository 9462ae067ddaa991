"""The sweep's metrics and results file, function by function (sweep/crane_sweep/worker.py
`metrics`, runner.py `read_results`, `_fmt`, `_columns`, `check_fingerprint`, `spec`; study.py
`Study`'s cases, count, steps and fingerprint), without a cluster or an FMU run: each against a
value written out here. test_sweep.py runs the same code end to end on Dask; these are what the
Python mutation pass (tests/mutmut.sh, docs/testing.md) runs for each mutant, in seconds."""

import json
import math
import pathlib

import numpy as np
import pytest

from crane_sweep.runner import RESULTS, META, _columns, _fmt, check_fingerprint, read_results, spec
from crane_sweep.study import OUTPUTS, Study, StudyError
from crane_sweep.worker import metrics


def study(tmp_path, **over):
    fmu = tmp_path / "x.fmu"
    if not fmu.exists():
        fmu.write_bytes(b"not an fmu, only its bytes are hashed")
    fields = dict(path=tmp_path / "s.toml", fmu=fmu, horizon=100.0, output_step=0.01, batch_size=4,
                  metrics=("peak_theta_deg", "settling_theta"), settling_band_deg=0.5,
                  fixed={"model": 2}, sweep={"gust.amplitude": (100.0, 200.0), "ctrl.law": (1, 2, 3)})
    fields.update(over)
    return Study(**fields)


def test_each_metric_reads_its_statistic_in_its_unit():
    end = {o: 0.0 for outs in OUTPUTS.values() for o in outs}
    end.update({"stats.thetaPeak": 0.05, "stats.swingPeak": 0.07, "stats.deltaPeak": 3e-4,
                "stats.xAPeak": 1.5, "stats.xCPeak": 0.3, "stats.settlingTime": 42.25,
                "cable.swing": math.radians(0.4), "stats.FAPeak": 900.0, "stats.FCPeak": 28.6,
                "stats.tensionMin": 465.8, "stats.tensionMarginMin": 12.5, "stats.tensionNotOk": 1,
                "stats.tensionStatusWorst": 3, "stats.strokeUsePeak": 0.8, "ctrl.fallbacks": 2,
                "ctrl.saturations": 5, "ctrl.guardings": 7})
    got = metrics({"metrics": list(OUTPUTS), "band_deg": 0.5}, end)
    want = {"peak_theta_deg": 0.05 * 180 / math.pi, "peak_swing_deg": 0.07 * 180 / math.pi,
            "peak_delta": 3e-4, "peak_xA": 1.5, "peak_xC": 0.3, "settling_theta": 42.25,
            "peak_FA": 900.0, "peak_FC": 28.6, "min_cable_tension": 465.8,
            "min_tension_margin": 12.5, "tension_not_ok": 1.0, "worst_tension_status": 3.0,
            "peak_stroke_use": 0.8, "fallbacks": 2.0, "saturations": 5.0, "guardings": 7.0}
    assert list(got) == list(OUTPUTS)
    for name, value in want.items():
        assert got[name] == pytest.approx(value, rel=1e-15), name
        assert type(got[name]) is float, name


def test_the_settling_time_is_nan_outside_the_band_at_the_horizon_and_the_band_is_the_studys():
    spec_ = {"metrics": ["settling_theta"], "band_deg": 0.5}
    inside = {"stats.settlingTime": 40.0, "cable.swing": math.radians(0.5)}  # on the band: inside
    assert metrics(spec_, inside) == {"settling_theta": 40.0}
    outside = {"stats.settlingTime": 40.0, "cable.swing": math.radians(0.5) * (1 + 1e-12)}
    assert math.isnan(metrics(spec_, outside)["settling_theta"])
    # A wider band takes the same swing in; a negative swing (never: it is a magnitude) aside.
    assert metrics({**spec_, "band_deg": 1.0}, outside) == {"settling_theta": 40.0}
    never = {"stats.settlingTime": 0.0, "cable.swing": 0.0}
    assert metrics(spec_, never) == {"settling_theta": 0.0}


def test_numbers_are_written_to_round_trip_and_nan_as_nan():
    for v in [0.1, 1 / 3, 1e-300, -2.5, 1e22, 5e-324]:
        assert float(_fmt(v)) == v
    assert _fmt(2) == "2.0" and _fmt(True) == "1.0"
    assert _fmt(float("nan")) == "nan"
    assert _fmt(float("inf")) == "inf"


def test_the_columns_are_run_the_swept_variables_the_metrics_and_error(tmp_path):
    s = study(tmp_path)
    assert _columns(s) == ["run", "gust.amplitude", "ctrl.law", "peak_theta_deg", "settling_theta",
                           "error"]


def test_the_results_file_is_read_back_and_a_cut_off_last_line_is_dropped(tmp_path):
    s = study(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    assert read_results(out, s) == {}
    path = out / RESULTS
    path.write_text("")
    assert read_results(out, s) == {}
    header = ",".join(_columns(s)) + "\n"
    rows = ('0,100.0,1.0,2.5,nan,\n'
            '3,200.0,1.0,0.125,41.5,"ValueError: refused"\n'
            '4,200.0,2.0,1.0\n'                  # a complete line with too few fields: skipped
            '7,100.0,3.0,3.0,40.0,\n')
    cut = '5,200.0,3.0,1.'                       # the write a kill cut off
    path.write_text(header + rows + cut)
    got = read_results(out, s)
    assert sorted(got) == [0, 3, 7]
    assert got[3] == {"gust.amplitude": 200.0, "ctrl.law": 1.0, "peak_theta_deg": 0.125,
                      "settling_theta": 41.5, "error": "ValueError: refused"}
    assert math.isnan(got[0]["settling_theta"]) and got[0]["error"] == ""
    assert path.read_text().endswith(cut), "read without repair: the file is left as it is"
    assert repr(read_results(out, s, repair=True)) == repr(got)   # repr: NaN equals NaN
    assert path.read_text() == header + rows, "repaired: only the cut-off line went"
    # A header of another study's columns is refused, naming both.
    other = study(tmp_path, metrics=("peak_xC",))
    with pytest.raises(StudyError) as refused:
        read_results(out, other)
    assert str(refused.value) == (f"{path}: its columns {_columns(s)} are not this study's "
                                  f"{_columns(other)}")
    # A file whose only line is cut off holds no row.
    path.write_text("run,gust")
    assert read_results(out, s, repair=True) == {}
    assert path.read_text() == ""


def test_results_of_another_study_are_refused_and_the_same_studys_accepted(tmp_path):
    s = study(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    check_fingerprint(s, out)                                  # no study.json yet
    (out / META).write_text(json.dumps({"fingerprint": s.fingerprint()}))
    check_fingerprint(s, out)
    for other in [study(tmp_path, horizon=50.0), study(tmp_path, fixed={"model": 1}),
                  study(tmp_path, sweep={"gust.amplitude": (100.0,), "ctrl.law": (1, 2, 3)}),
                  study(tmp_path, settling_band_deg=1.0), study(tmp_path, output_step=0.02),
                  study(tmp_path, metrics=("peak_theta_deg",))]:
        assert other.fingerprint() != s.fingerprint()
        with pytest.raises(StudyError) as refused:
            check_fingerprint(other, out)
        assert str(refused.value) == (f"{out} holds results of another study (or another FMU): "
                                      "use another --out folder or remove it")
    # Another FMU: the fingerprint hashes its bytes.
    fmu = tmp_path / "y.fmu"
    fmu.write_bytes(b"another binary")
    with pytest.raises(StudyError, match="another FMU"):
        check_fingerprint(study(tmp_path, fmu=fmu), out)
    # What the results do not depend on (the batch size, the file's own path) does not count.
    assert study(tmp_path, batch_size=9, path=tmp_path / "t.toml").fingerprint() == s.fingerprint()


def test_cases_are_the_product_of_the_swept_values_in_file_order(tmp_path):
    s = study(tmp_path)
    cases = list(s.cases())
    assert s.count() == len(cases) == 6
    assert [i for i, _ in cases] == list(range(6))
    assert cases[0][1] == {"gust.amplitude": 100.0, "ctrl.law": 1}
    assert cases[1][1] == {"gust.amplitude": 100.0, "ctrl.law": 2}
    assert cases[5][1] == {"gust.amplitude": 200.0, "ctrl.law": 3}
    assert s.steps == 10000
    assert study(tmp_path, horizon=0.3, output_step=0.1).steps == 3   # 0.3 / 0.1 = 2.9999999999999996
    w = spec(s)
    assert w == {"fixed": {"model": 2}, "metrics": ["peak_theta_deg", "settling_theta"],
                 "output_step": 0.01, "steps": 10000, "band_deg": 0.5, "scenarios": []}
    scen = study(tmp_path, scenarios=(("calm", {"gust.amplitude": 0.0}),))
    assert spec(scen)["scenarios"] == [{"gust.amplitude": 0.0}]
    assert scen.start_values({"scenario": 0, "ctrl.law": 2}) == {"model": 2, "gust.amplitude": 0.0,
                                                                  "ctrl.law": 2}
    assert scen.label("scenario", 0) == "calm"
    assert s.label("gust.amplitude", 150.0) == "150"
    assert study(tmp_path, labels={"ctrl.law": {2: "lqr"}}).label("ctrl.law", 2.0) == "lqr"


def test_the_files_and_the_logger_have_their_documented_names():
    import crane_sweep.runner as runner
    assert (RESULTS, META) == ("results.csv", "study.json")     # sweep/README.md
    assert runner.log.name == "crane_sweep"   # the package's logger: how a caller configures it


def test_a_new_results_folder_gets_the_studys_fingerprint_and_an_old_one_keeps_it(tmp_path):
    from crane_sweep.runner import _prepare
    s = study(tmp_path)
    out = _prepare(s, tmp_path / "a" / "b")                      # made, parents too
    assert out == tmp_path / "a" / "b" and out.is_dir()
    meta = json.loads((out / META).read_text())
    assert meta == {"fingerprint": s.fingerprint(), "study": str(s.path), "runs": 6}
    (out / META).write_text(json.dumps({**meta, "runs": 99}))
    assert _prepare(s, str(out)) == out                           # the folder exists already
    assert json.loads((out / META).read_text())["runs"] == 99, "an existing study.json is kept"
    with pytest.raises(StudyError):
        _prepare(study(tmp_path, horizon=1.0), out)


def test_the_outcome_counts_start_at_zero():
    from crane_sweep.runner import Outcome
    assert Outcome() == Outcome(submitted=0, written=0, failed_runs=0, errors=0)
    assert [f for f in vars(Outcome())] == ["submitted", "written", "failed_runs", "errors"]


class Slave:
    """What _set calls on an fmpy FMU2Slave, recorded."""

    def __init__(self):
        self.calls = []

    def setReal(self, vrs, values):
        self.calls.append(("Real", vrs, values))

    def setInteger(self, vrs, values):
        self.calls.append(("Integer", vrs, values))

    def setBoolean(self, vrs, values):
        self.calls.append(("Boolean", vrs, values))


def test_a_start_value_is_set_through_its_variables_type():
    from types import SimpleNamespace as Var
    from crane_sweep.worker import _set
    slave = Slave()
    _set(slave, Var(name="gust.amplitude", type="Real", valueReference=7), 200)
    _set(slave, Var(name="ctrl.law", type="Enumeration", valueReference=8), 2.0)
    _set(slave, Var(name="solver.maxSteps", type="Integer", valueReference=9), 5)
    _set(slave, Var(name="ctrl.craneInternal", type="Boolean", valueReference=10), 0)
    assert slave.calls == [("Real", [7], [200.0]), ("Integer", [8], [2]), ("Integer", [9], [5]),
                           ("Boolean", [10], [False])]
    assert type(slave.calls[0][2][0]) is float and type(slave.calls[1][2][0]) is int
    with pytest.raises(ValueError, match=r"^ctrl.law = 2.5: must be a whole number$"):
        _set(slave, Var(name="ctrl.law", type="Enumeration", valueReference=8), 2.5)
    with pytest.raises(ValueError, match=r"^x: String variables cannot be swept$"):
        _set(slave, Var(name="x", type="String", valueReference=1), "a")
    assert len(slave.calls) == 4, "a refused value sets nothing"
