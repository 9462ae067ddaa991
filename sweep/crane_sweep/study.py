"""The study file (TOML) and its validation: everything is checked against the FMU's
modelDescription.xml before any run starts, and every problem is named.

    fmu = "../target/fmu/CraneAirship.fmu"   # relative to the study file
    horizon = 140.0                          # s
    output_step = 0.01                       # s: communication step (metrics: the FMU's statistics)
    batch_size = 8                           # runs per Dask task (one FMU instance per batch)
    metrics = ["peak_theta_deg", ...]        # default: all
    settling_band_deg = 0.5                  # |θ| band for the settling time

    [fixed]                                  # start values of every run
    model = 2
    "gust.t0" = 60.0

    [sweep]                                  # the cases are the product of these
    "gust.A" = { range = [50.0, 800.0], count = 6 }
    "gust.f" = { values = [0.02, 0.05, 0.1] }
    "ctrl.kvTheta" = { random = [5000.0, 20000.0], count = 4, seed = 1 }

    [[scenario]]                             # optional: each crossed with [sweep]
    name = "hoisting 15 -> 25 m"             # start values over [fixed]
    "hoist.target" = 25.0

    [report]                                 # optional
    group_by = "ctrl.law"                    # a summary table with one row per value
    baseline = 1                             # the value the worst peak swing is compared with
    heatmaps = ["gust.A", "gust.f"]          # the heat maps' axes (default: the first two swept)
"""

import dataclasses
import hashlib
import itertools
import json
import pathlib
import tomllib
import zlib

import numpy as np

# Metric name -> description. Every metric comes from the FMU's run statistics (stats.*), read
# once at the end of a run: extrema at the start and every accepted internal step of the FMU's
# stepper, the crane's tensions sampled every 0.05 s of simulated time (docs/performance.md).
METRICS = {
    "peak_theta_deg": "peak |θ|, degrees",
    "peak_swing_deg": "peak swing magnitude |s| (the cable chord's angle from the downward vertical), degrees: |θ| in the plane, both planes with motion = spatial",
    "peak_delta": "peak |δ|",
    "peak_xA": "peak |x_A|, m",
    "peak_xC": "peak |x_C|, m",
    "settling_theta": "settling time of the swing, from t = 0: the last instant |θ| (with motion = spatial the swing magnitude |s|) was outside the band (the exit interpolated between internal steps), s (0: never outside; NaN: outside at the horizon)",
    "peak_FA": "peak |F_A|, N",
    "peak_FC": "peak |F_C| applied, N",
    "min_cable_tension": "minimum tension of the eight crane cables, N, sampled every 0.05 s (NaN where no distribution is feasible)",
    "min_tension_margin": "minimum distance of a crane cable's tension to a limit (cdpm.minTensionMargin), N, sampled every 0.05 s",
    "tension_not_ok": "1 if the crane's tension status (cdpm.status), sampled every 0.05 s, was ever other than ok, else 0",
    "worst_tension_status": "the highest cdpm.status code sampled (the FMU's modelDescription.xml names the codes: the items of the TensionStatus type)",
    "peak_stroke_use": "peak of the predicted stroke use ctrl.strokeUse (1: the cuboid would reach ctrl.xcMax)",
    "fallbacks": "MPC updates that fell back to the scheduled LQR (ctrl.fallbacks at the end)",
    "saturations": "control updates the force limit clipped (ctrl.saturations at the end)",
    "guardings": "control updates the stroke guard changed (ctrl.guardings at the end)",
}

# FMU outputs each metric is computed from, read once at the end of a run.
OUTPUTS = {
    "peak_theta_deg": ["stats.thetaPeak"],
    "peak_swing_deg": ["stats.swingPeak"],
    "peak_delta": ["stats.deltaPeak"],
    "peak_xA": ["stats.xAPeak"],
    "peak_xC": ["stats.xCPeak"],
    # The band's end: the run has settled if |θ| is within the band at the horizon.
    "settling_theta": ["stats.settlingTime", "cable.swing"],
    "peak_FA": ["stats.FAPeak"],
    "peak_FC": ["stats.FCPeak"],
    "min_cable_tension": ["stats.tensionMin"],
    "min_tension_margin": ["stats.tensionMarginMin"],
    "tension_not_ok": ["stats.tensionNotOk"],
    "worst_tension_status": ["stats.tensionStatusWorst"],
    "peak_stroke_use": ["stats.strokeUsePeak"],
    "fallbacks": ["ctrl.fallbacks"],
    "saturations": ["ctrl.saturations"],
    "guardings": ["ctrl.guardings"],
}

# The parameter the settling band is given to (settling_band_deg, in rad); a study does not set
# it itself.
BAND = "stats.band"

# The Enumeration output with the crane's worst tension status, and the name of its item for a
# valid distribution.
TENSION_STATUS = "stats.tensionStatusWorst"
TENSION_OK = "ok"

TOP_KEYS = {"fmu", "horizon", "output_step", "batch_size", "metrics", "settling_band_deg", "fixed",
            "sweep", "scenario", "report"}

# The swept pseudo-variable of a study with [[scenario]] tables: the scenario's index.
SCENARIO = "scenario"


class StudyError(ValueError):
    """A study that cannot run, with the reason."""


@dataclasses.dataclass(frozen=True)
class Study:
    path: pathlib.Path
    fmu: pathlib.Path
    horizon: float
    output_step: float
    batch_size: int
    metrics: tuple
    settling_band_deg: float
    fixed: dict
    sweep: dict  # name -> tuple of values, in file order
    units: dict = dataclasses.field(default_factory=dict)  # swept variable -> unit (for plots)
    # swept Enumeration variable -> {code: item name} (for tables and plots)
    labels: dict = dataclasses.field(default_factory=dict)
    report: dict = dataclasses.field(default_factory=dict)  # the [report] table, checked
    # [[scenario]] tables: (name, {variable: value}); swept as SCENARIO = 0, 1, …
    scenarios: tuple = ()

    def label(self, name, value):
        """A swept value as text: an enumeration's item name, a scenario's name, else the number."""
        if name == SCENARIO and self.scenarios:
            return self.scenarios[int(value)][0]
        names = self.labels.get(name)
        return names.get(int(value), f"{value:g}") if names else f"{value:g}"

    def start_values(self, case):
        """The start values of a case: [fixed], its scenario's, its swept values."""
        case = dict(case)
        index = case.pop(SCENARIO, None)
        over = self.scenarios[int(index)][1] if index is not None else {}
        return {**self.fixed, **over, **case}

    @property
    def steps(self):
        return int(round(self.horizon / self.output_step))

    def cases(self):
        """Every case: (run id, {name: value}), the product of the swept values in file order."""
        names = list(self.sweep)
        for i, combo in enumerate(itertools.product(*(self.sweep[n] for n in names))):
            yield i, dict(zip(names, combo))

    def count(self):
        n = 1
        for v in self.sweep.values():
            n *= len(v)
        return n

    def outputs(self):
        """The FMU outputs the metrics need, without duplicates, in a fixed order."""
        seen = []
        for m in self.metrics:
            for o in OUTPUTS[m]:
                if o not in seen:
                    seen.append(o)
        return seen

    def fingerprint(self):
        """What the results depend on: a resumed study must be the same study."""
        text = json.dumps({
            "fmu": hashlib.sha256(self.fmu.read_bytes()).hexdigest(),
            "horizon": self.horizon, "output_step": self.output_step, "metrics": self.metrics,
            "band": self.settling_band_deg, "fixed": self.fixed,
            "sweep": {k: list(v) for k, v in self.sweep.items()},
            **({"scenarios": [list(s) for s in self.scenarios]} if self.scenarios else {}),
        }, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(where, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise StudyError(f"{where}: {v!r} is not a finite number")
    return float(v)


def _values(name, spec, var):
    where = f"sweep.\"{name}\""
    if not isinstance(spec, dict):
        raise StudyError(f"{where}: expected a table such as {{ values = [...] }}, {{ range = [a, b], count = n }} "
                         "or {{ random = [a, b], count = n, seed = s }}")
    kinds = [k for k in ("values", "range", "random") if k in spec]
    if len(kinds) != 1:
        raise StudyError(f"{where}: give exactly one of values, range, random")
    kind = kinds[0]
    allowed = {"values"} if kind == "values" else {kind, "count", "seed"} if kind == "random" else {kind, "count"}
    extra = set(spec) - allowed
    if extra:
        raise StudyError(f"{where}: unknown key(s) {sorted(extra)} for a {kind} sweep")
    if kind == "values":
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise StudyError(f"{where}: values must be a non-empty list")
        return tuple(_number(where, v) for v in vals)
    bounds = spec[kind]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise StudyError(f"{where}: {kind} must be [low, high]")
    lo, hi = (_number(where, b) for b in bounds)
    count = spec.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise StudyError(f"{where}: count must be a whole number ≥ 1 (an empty range has no runs)")
    if kind == "range":
        if count > 1 and lo == hi:
            raise StudyError(f"{where}: the range [{lo}, {hi}] is empty but count = {count}")
        if lo > hi:
            raise StudyError(f"{where}: the range [{lo}, {hi}] is empty (low > high)")
        return tuple(float(v) for v in np.linspace(lo, hi, count))
    if not lo < hi:
        raise StudyError(f"{where}: the random interval [{lo}, {hi}] is empty")
    if var.type != "Real":
        raise StudyError(f"{where}: random samples of a {var.type} variable would not be whole numbers; use values")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise StudyError(f"{where}: seed must be a whole number ≥ 0")
    # Each variable its own stream: two random sweeps with the same seed do not move together.
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return tuple(float(v) for v in rng.uniform(lo, hi, count))


def _variables(fmu):
    """The FMU's variables by name (fmpy's ScalarVariable: type, causality, min, max, items)."""
    from fmpy import read_model_description
    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as e:  # a broken archive is a study error, not a crash
        raise StudyError(f"fmu = {str(fmu)!r}: not a readable FMU ({e})") from e
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise StudyError(f"fmu = {str(fmu)!r}: not an FMI 2.0 Co-Simulation FMU")
    return {v.name: v for v in md.modelVariables}


def items(var):
    """An Enumeration variable's items, name -> code (fmpy reads them into the declared type)."""
    if var.type != "Enumeration" or var.declaredType is None:
        raise StudyError(f"{var.name} is a {var.type}, not an Enumeration with items")
    return {i.name: int(i.value) for i in var.declaredType.items}


def ok_code(var):
    """The code of the tension status's `ok` item."""
    codes = items(var)
    if TENSION_OK not in codes:
        raise StudyError(f"{var.name}'s type {var.declaredType.name} has no item {TENSION_OK!r} "
                         f"(its items: {', '.join(codes)})")
    return codes[TENSION_OK]


def check_value(where, var, value):
    """A start value the variable can take: its type, whole numbers, enumeration items, min/max."""
    if var.type == "String":
        raise StudyError(f"{where}: String variables cannot be set by a study")
    if var.type == "Boolean":
        if value not in (0.0, 1.0, True, False):
            raise StudyError(f"{where}: {value!r} is not a Boolean (true/false or 0/1)")
        return
    if var.type in ("Integer", "Enumeration") and float(value) != int(value):
        raise StudyError(f"{where}: {value!r} is not a whole number ({var.type})")
    if var.type == "Enumeration" and var.declaredType is not None:
        items = {int(i.value): i.name for i in var.declaredType.items}
        if int(value) not in items:
            raise StudyError(f"{where}: {int(value)} is not an item of {var.declaredType.name} "
                             f"({', '.join(f'{k} {n}' for k, n in sorted(items.items()))})")
    lo = var.min if var.min is not None else (var.declaredType.min if var.declaredType is not None else None)
    hi = var.max if var.max is not None else (var.declaredType.max if var.declaredType is not None else None)
    if lo is not None and float(value) < float(lo):
        raise StudyError(f"{where}: {value!r} is below the FMU's minimum {lo}")
    if hi is not None and float(value) > float(hi):
        raise StudyError(f"{where}: {value!r} is above the FMU's maximum {hi}")


def load_study(path):
    """Reads and validates a study file; raises StudyError naming the first problem."""
    path = pathlib.Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file") from None
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"{path}: {e}") from None
    unknown = set(raw) - TOP_KEYS
    if unknown:
        raise StudyError(f"{path}: unknown key(s) {sorted(unknown)}; known: {sorted(TOP_KEYS)}")
    if "fmu" not in raw:
        raise StudyError(f"{path}: no fmu = \"...\"")
    fmu = (path.parent / raw["fmu"]).resolve()
    if not fmu.is_file():
        raise StudyError(f"fmu = {raw['fmu']!r}: no such file ({fmu})")
    horizon = _number("horizon", raw.get("horizon", 100.0))
    step = _number("output_step", raw.get("output_step", 0.01))
    if horizon <= 0 or step <= 0 or horizon / step > 1e8 or horizon / step < 1:
        raise StudyError(f"horizon = {horizon}, output_step = {step}: need 0 < output_step ≤ horizon")
    if abs(horizon / step - round(horizon / step)) > 1e-9 * (horizon / step):
        raise StudyError(f"horizon = {horizon} is not a whole number of output steps ({step})")
    batch = raw.get("batch_size", 8)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise StudyError(f"batch_size = {batch!r}: must be a whole number ≥ 1")
    metrics = raw.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or not metrics:
        raise StudyError("metrics: a non-empty list of " + ", ".join(METRICS))
    for m in metrics:
        if m not in METRICS:
            raise StudyError(f"metrics: unknown metric {m!r}; known: {', '.join(METRICS)}")
    band = _number("settling_band_deg", raw.get("settling_band_deg", 0.5))
    if band <= 0:
        raise StudyError("settling_band_deg must be > 0")

    variables = _variables(fmu)

    def settable(where, name):
        if name not in variables:
            close = [v for v in variables if v.lower() == name.lower()]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise StudyError(f"{where}: the FMU has no variable {name!r}{hint}")
        causality = variables[name].causality
        if causality not in ("parameter", "input"):
            raise StudyError(f"{where}: {name!r} is an {causality}, not a parameter or input")

    fixed = raw.get("fixed", {})
    if not isinstance(fixed, dict):
        raise StudyError("fixed: must be a table of start values")
    fixed_values = {}
    for name, v in fixed.items():
        where = f"fixed.\"{name}\""
        settable(where, name)
        fixed_values[name] = v if isinstance(v, bool) else _number(where, v)
        check_value(where, variables[name], fixed_values[name])
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict) or not sweep:
        raise StudyError("sweep: at least one swept variable")
    scenarios = _scenarios(raw.get("scenario", []), sweep, settable, variables)
    swept = {SCENARIO: tuple(float(i) for i in range(len(scenarios)))} if scenarios else {}
    for name, spec in sweep.items():
        settable(f"sweep.\"{name}\"", name)
        if name in fixed_values:
            raise StudyError(f"sweep.\"{name}\": also in [fixed]")
        swept[name] = _values(name, spec, variables[name])
        for v in swept[name]:
            check_value(f"sweep.\"{name}\"", variables[name], v)
    for m in metrics:
        for o in OUTPUTS[m]:
            if o not in variables:
                raise StudyError(f"metrics: {m} needs the output {o!r}, which this FMU does not have "
                                 "(an FMU without the run statistics stats.* is older than this tool)")
    if "settling_theta" in metrics:
        if BAND not in variables:
            raise StudyError(f"metrics: settling_theta needs the parameter {BAND!r}, which this FMU does not have")
        if BAND in fixed_values or BAND in swept:
            raise StudyError(f"{BAND} is set from settling_band_deg; do not set it in [fixed] or [sweep]")
        check_value("settling_band_deg", variables[BAND], float(np.radians(band)))
    def unit(v):
        return v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
    labels = {n: {c: k for k, c in items(variables[n]).items()}
              for n in swept
              if n in variables and variables[n].type == "Enumeration" and variables[n].declaredType is not None}
    report = _report(raw.get("report", {}), swept, labels)
    if BAND in {k for _, over in scenarios for k in over} and "settling_theta" in metrics:
        raise StudyError(f"{BAND} is set from settling_band_deg; do not set it in a scenario")
    return Study(path=path, fmu=fmu, horizon=horizon, output_step=step, batch_size=batch,
                 metrics=tuple(metrics), settling_band_deg=band, fixed=fixed_values, sweep=swept,
                 units={n: unit(variables[n]) if n in variables else "" for n in swept},
                 labels=labels, report=report, scenarios=tuple(scenarios))


def _scenarios(raw, sweep, settable, variables):
    """The [[scenario]] tables: [(name, {variable: value})], each checked like [fixed]."""
    if not isinstance(raw, list) or not all(isinstance(s, dict) for s in raw):
        raise StudyError("scenario: use [[scenario]] tables (name = \"...\" and start values)")
    out, names = [], set()
    for k, s in enumerate(raw):
        where = f"scenario {k + 1}"
        name = s.get("name")
        if not isinstance(name, str) or not name:
            raise StudyError(f"{where}: needs name = \"...\"")
        if name in names:
            raise StudyError(f"{where}: the name {name!r} is taken")
        names.add(name)
        values = {}
        for var, v in s.items():
            if var == "name":
                continue
            w = f"{where} ({name}): \"{var}\""
            settable(w, var)
            if var in sweep:
                raise StudyError(f"{w}: also in [sweep]")
            values[var] = v if isinstance(v, bool) else _number(w, v)
            check_value(w, variables[var], values[var])
        out.append((name, values))
    return out


REPORT_KEYS = {"group_by", "baseline", "heatmaps"}


def _report(raw, swept, labels):
    """The [report] table, checked: group_by (default ctrl.law when swept), baseline (a value of
    it, a number or an enumeration item's name; default its first value), heatmaps (two swept
    variables; default the first two)."""
    if not isinstance(raw, dict):
        raise StudyError("report: must be a table")
    extra = set(raw) - REPORT_KEYS
    if extra:
        raise StudyError(f"report: unknown key(s) {sorted(extra)}; known: {sorted(REPORT_KEYS)}")
    group = raw.get("group_by", "ctrl.law" if "ctrl.law" in swept else None)
    out = {"group_by": None, "baseline": None, "heatmaps": [n for n in swept if n != SCENARIO][:2]}
    if group is not None:
        if group not in swept:
            raise StudyError(f"report.group_by: {group!r} is not a swept variable")
        base = raw.get("baseline", swept[group][0])
        if isinstance(base, str):
            codes = {v: k for k, v in labels.get(group, {}).items()}
            if base not in codes:
                raise StudyError(f"report.baseline: {base!r} is not an item of {group}")
            base = float(codes[base])
        else:
            base = _number("report.baseline", base)
        if base not in swept[group]:
            raise StudyError(f"report.baseline: {base:g} is not a swept value of {group}")
        out["group_by"], out["baseline"] = group, base
    if "heatmaps" in raw:
        axes = raw["heatmaps"]
        if not (isinstance(axes, list) and len(axes) == 2 and axes[0] != axes[1]
                and all(isinstance(a, str) and a in swept for a in axes)):
            raise StudyError(f"report.heatmaps: two different swept variables, not {axes!r}")
        out["heatmaps"] = axes
    return out
