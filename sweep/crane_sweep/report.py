"""The study's report: the metrics table sorted by run (report/metrics.csv); heat maps of the
peak swing (with its 2° contour) and of the cables' minimum tension and tension margin over two
swept variables (report.heatmaps, default the first two), one per combination of the other swept
variables; and with report.group_by (default ctrl.law when it is swept) a summary table with one
row per value of it and combination of the other swept variables besides the heat maps' axes
(report/summary.csv and summary.md), and one figure per such combination with the peak-swing
maps of every value side by side (peak_theta_deg_by_<group>….png). When `gust.direction` is one
of the heat maps' axes (motion = spatial), the peak swing magnitude |s| over direction × the
other axis as a polar map seen from above, the bow up and port to the left
(peak_swing_deg_polar….png), one per combination of the other swept variables: a study that
sweeps ctrl.craneInternal gets it with and without the stabiliser."""

import itertools
import math
import pathlib
import re

import numpy as np

from .runner import _fmt, check_fingerprint, read_results

SWING_LIMIT_DEG = 2.0

# The swept variable a polar map turns with: the gust's direction, rad from the airship's axis
# (+X, the bow) towards port (+Y).
DIRECTION = "gust.direction"


def _heatmap(path, x_name, xs, y_name, ys, grid, title, label, contour=None, contour_label=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    _contour(ax, xs, ys, grid, contour, contour_label)
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _polar(path, directions, r_name, rs, grid, title, label):
    """grid[i, j]: the value at radius rs[i] and direction directions[j] (rad). Seen from above:
    the bow (direction 0) up, port (+π/2) to the left; a sweep over the whole circle is closed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    th, g = np.asarray(directions, float), np.asarray(grid, float)
    if th.size > 1:
        step = (th[-1] - th[0]) / (th.size - 1)
        if abs(th[-1] + step - th[0] - 2 * math.pi) < 1e-6 * max(step, 1e-12):
            th, g = np.append(th, th[0] + 2 * math.pi), np.hstack([g, g[:, :1]])
    fig = plt.figure(figsize=(7.5, 6.5), dpi=110)
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(1)
    mesh = ax.pcolormesh(th, np.asarray(rs, float), g, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label, pad=0.1)
    _contour(ax, th, np.asarray(rs, float), g, SWING_LIMIT_DEG, f"{SWING_LIMIT_DEG:g}°")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(f"gust direction (bow up, port left); radius: {r_name}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _contour(ax, xs, ys, grid, contour, contour_label):
    finite = np.isfinite(grid)
    if contour is not None and len(xs) > 1 and len(ys) > 1 and finite.any():
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        if lo < contour < hi:
            # Missing runs are masked, not filled: no contour is drawn around cells without data.
            cs = ax.contour(xs, ys, np.ma.masked_invalid(grid), levels=[contour], colors="white", linewidths=2)
            ax.clabel(cs, fmt={contour: contour_label})


def _panels(path, study, group, values, x_name, xs, y_name, ys, grids, title):
    """The peak-swing maps of every value of `group`, side by side on one colour scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    finite = [g[np.isfinite(g) & (g > 0)] for g in grids]
    both = np.concatenate(finite) if any(f.size for f in finite) else np.array([1.0])
    norm = LogNorm(vmin=max(both.min(), 1e-3), vmax=max(both.max(), 1e-3 * 1.01))
    fig, axes = plt.subplots(1, len(values), figsize=(3.0 * len(values) + 1.5, 3.6), dpi=80,
                             sharey=True, squeeze=False, layout="constrained")
    for ax, v, grid in zip(axes[0], values, grids):
        mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis", norm=norm)
        _contour(ax, xs, ys, grid, SWING_LIMIT_DEG, f"{SWING_LIMIT_DEG:g}°")
        ax.set_title(f"{group} = {study.label(group, v)}", fontsize=10)
        ax.set_xlabel(x_name, fontsize=9)
    axes[0][0].set_ylabel(y_name, fontsize=9)
    fig.colorbar(mesh, ax=list(axes[0]), label="peak |θ| [deg]")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path)
    plt.close(fig)


def _name(metric, study, fixed):
    suffix = "".join(f"_{n}={study.label(n, v)}" for n, v in fixed.items())
    name = f"{metric}{suffix}".replace("[", "").replace("]", "")
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", name) + ".png"


def _grid(rows, fixed, x_name, xs, y_name, ys, metric):
    grid = np.full((len(ys), len(xs)), np.nan)
    col = {v: i for i, v in enumerate(xs)}
    row = {v: i for i, v in enumerate(ys)}
    for r in rows.values():
        if all(r[n] == v for n, v in fixed.items()) and r[x_name] in col and r[y_name] in row:
            grid[row[r[y_name]], col[r[x_name]]] = r[metric]
    return grid


# The summary's columns: (key, markdown heading, how it is made from the group's rows).
def _settling(values):
    """Median and worst settling time, a run not settled (NaN) counting as infinitely late."""
    v = np.where(np.isnan(values), np.inf, values)
    return (float(np.median(v)), float(np.max(v))) if v.size else (math.nan, math.nan)


def summary(study, rows):
    """The summary table: one dict per combination of the scenario variables (the swept ones
    other than report.group_by and the heat maps' axes) and value of report.group_by."""
    group = study.report.get("group_by")
    if group is None:
        return []
    axes = study.report["heatmaps"]
    scen = [n for n in study.sweep if n != group and n not in axes]
    base = study.report["baseline"]
    m = set(study.metrics)
    out = []
    for combo in itertools.product(*(study.sweep[n] for n in scen)):
        fixed = dict(zip(scen, combo))
        mine = [r for r in rows.values() if all(r[n] == v for n, v in fixed.items())]
        by = {v: [r for r in mine if r[group] == v] for v in study.sweep[group]}
        ok = {v: [r for r in rs if not r["error"]] for v, rs in by.items()}

        def worst(v):
            th = [r["peak_theta_deg"] for r in ok[v]]
            return max(th) if th else math.nan
        for v in study.sweep[group]:
            rs = ok[v]
            row = {**{n: study.label(n, x) for n, x in fixed.items()}, group: study.label(group, v),
                   "cases": len(by[v]), "errors": len(by[v]) - len(rs)}
            col = lambda k: np.array([r[k] for r in rs], dtype=float)  # noqa: E731
            if "peak_theta_deg" in m:
                th = col("peak_theta_deg")
                row["theta_le_2deg"] = int(np.sum(th <= SWING_LIMIT_DEG))
                row["worst_theta_deg"] = worst(v)
                row["worst_theta_ratio"] = worst(v) / worst(base) if worst(base) > 0 else math.nan
            if "peak_FC" in m:
                row["peak_FC"] = float(np.nanmax(col("peak_FC"))) if rs else math.nan
            if "peak_xC" in m:
                row["peak_xC"] = float(np.nanmax(col("peak_xC"))) if rs else math.nan
            if "peak_stroke_use" in m:
                row["peak_stroke_use"] = float(np.nanmax(col("peak_stroke_use"))) if rs else math.nan
            if "min_tension_margin" in m:
                t = col("min_tension_margin")
                row["min_tension_margin"] = float(np.nanmin(t)) if np.isfinite(t).any() else math.nan
            if "tension_not_ok" in m:
                row["tension_not_ok"] = int(np.nansum(col("tension_not_ok")))
            if "settling_theta" in m:
                s = col("settling_theta")
                row["settling_median"], row["settling_worst"] = _settling(s)
                row["not_settled"] = int(np.sum(np.isnan(s)))
            for k in ("fallbacks", "saturations", "guardings"):
                if k in m:
                    row[k] = int(np.nansum(col(k)))
            out.append(row)
    return out


HEADINGS = {
    "cases": "cases", "errors": "errors", "theta_le_2deg": "peak θ ≤ 2°",
    "worst_theta_deg": "worst peak θ [°]", "worst_theta_ratio": "ratio to {base}",
    "peak_FC": "peak \\|F_C\\| [N]", "peak_xC": "peak \\|x_C\\| [m]", "peak_stroke_use": "peak stroke use",
    "min_tension_margin": "min tension margin [N]", "tension_not_ok": "runs tension not ok",
    "settling_median": "median settling [s]", "settling_worst": "worst settling [s]",
    "not_settled": "not settled", "fallbacks": "fallbacks", "saturations": "saturations",
    "guardings": "guardings",
}


def _cell(k, v):
    if isinstance(v, str):
        return v
    if isinstance(v, int):
        return str(v)
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "not settled"
    if k == "worst_theta_ratio":
        return f"{v:.2f}"
    if k in ("peak_xC", "peak_stroke_use"):
        return f"{v:.3f}"
    if k in ("worst_theta_deg",):
        return f"{v:.2f}"
    return f"{v:.1f}"


def summary_markdown(study, table):
    """The summary as a markdown table (cases with peak θ ≤ 2° as "n / cases")."""
    if not table:
        return ""
    base = study.label(study.report["group_by"], study.report["baseline"])
    keys = [k for k in table[0] if k != "errors" or any(r["errors"] for r in table)]
    head = [HEADINGS.get(k, k).format(base=base) for k in keys]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(keys)]
    for r in table:
        cells = []
        for k in keys:
            if k == "theta_le_2deg":
                cells.append(f"{r[k]} / {r['cases'] - r['errors']}")
            else:
                cells.append(_cell(k, r[k]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_summary(study, rows, report):
    """Writes report/summary.csv and summary.md; returns their paths (none without group_by)."""
    table = summary(study, rows)
    if not table:
        return []
    csv_path, md_path = report / "summary.csv", report / "summary.md"
    keys = list(table[0])
    with open(csv_path, "w") as f:
        f.write(",".join(keys) + "\n")
        for r in table:
            f.write(",".join(f'"{r[k]}"' if isinstance(r[k], str) else
                             (str(r[k]) if isinstance(r[k], int) else _fmt(r[k])) for k in keys) + "\n")
    md_path.write_text(summary_markdown(study, table))
    return [csv_path, md_path]


def write_report(study, out_dir):
    """Writes out_dir/report/; returns the paths written."""
    out_dir = pathlib.Path(out_dir)
    check_fingerprint(study, out_dir)
    rows = read_results(out_dir, study)
    report = out_dir / "report"
    report.mkdir(parents=True, exist_ok=True)
    written = []
    table = report / "metrics.csv"
    cols = [*study.sweep, *study.metrics]
    with open(table, "w") as f:
        f.write(",".join(["run", *cols, "error"]) + "\n")
        for run_id in sorted(rows):
            error = rows[run_id]["error"]
            f.write(",".join([str(run_id), *(_fmt(rows[run_id][c]) for c in cols),
                              f'"{error}"' if error else ""]) + "\n")
    written.append(table)
    if rows:
        written += write_summary(study, rows, report)
    names = list(study.sweep)
    if len(names) < 2 or not rows:
        return written
    x_name, y_name = study.report.get("heatmaps") or names[:2]
    rest = [n for n in names if n not in (x_name, y_name)]
    xs, ys = np.array(sorted(study.sweep[x_name])), np.array(sorted(study.sweep[y_name]))

    def axis(n):
        return f"{n} [{study.units[n]}]" if study.units.get(n) else n
    plots = [("peak_theta_deg", "peak |θ| [deg]", SWING_LIMIT_DEG, f"{SWING_LIMIT_DEG:g}°"),
             ("min_cable_tension", "min cable tension [N]", None, None),
             ("min_tension_margin", "min tension margin [N]", None, None)]
    for combo in itertools.product(*(sorted(study.sweep[n]) for n in rest)):
        fixed = dict(zip(rest, combo))
        for metric, label, level, level_label in plots:
            if metric not in study.metrics:
                continue
            grid = _grid(rows, fixed, x_name, xs, y_name, ys, metric)
            path = report / _name(metric, study, fixed)
            where = ", ".join(f"{n} = {study.label(n, v)}" for n, v in fixed.items())
            title = f"{label} over {x_name} × {y_name}" + (f"\n{where}" if where else "")
            _heatmap(path, axis(x_name), xs, axis(y_name), ys, grid, title, label, level, level_label)
            written.append(path)
    if DIRECTION in (x_name, y_name) and "peak_swing_deg" in study.metrics:
        r_name = y_name if x_name == DIRECTION else x_name
        ds, rs = np.array(sorted(study.sweep[DIRECTION])), np.array(sorted(study.sweep[r_name]))
        for combo in itertools.product(*(sorted(study.sweep[n]) for n in rest)):
            fixed = dict(zip(rest, combo))
            grid = _grid(rows, fixed, DIRECTION, ds, r_name, rs, "peak_swing_deg")
            path = report / _name("peak_swing_deg_polar", study, fixed)
            where = ", ".join(f"{n} = {study.label(n, v)}" for n, v in fixed.items())
            _polar(path, ds, axis(r_name), rs, grid,
                   "peak swing |s| [deg]" + (f"\n{where}" if where else ""), "peak |s| [deg]")
            written.append(path)
    group = study.report.get("group_by")
    if group is not None and group in rest and "peak_theta_deg" in study.metrics:
        others = [n for n in rest if n != group]
        for combo in itertools.product(*(sorted(study.sweep[n]) for n in others)):
            fixed = dict(zip(others, combo))
            values = list(study.sweep[group])
            grids = [_grid(rows, {**fixed, group: v}, x_name, xs, y_name, ys, "peak_theta_deg") for v in values]
            path = report / _name(f"peak_theta_deg_by_{group}", study, fixed)
            where = ", ".join(f"{n} = {study.label(n, v)}" for n, v in fixed.items())
            _panels(path, study, group, values, axis(x_name), xs, axis(y_name), ys, grids,
                    "peak |θ| [deg]" + (f", {where}" if where else ""))
            written.append(path)
    return written
