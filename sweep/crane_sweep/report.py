"""The study's report: the metrics table sorted by run (report/metrics.csv) and heat maps of
the peak swing over the first two swept variables, with its 2° contour, one per combination of
the other swept variables (and the minimum cable tension the same way, when computed)."""

import itertools
import pathlib

import numpy as np

from .runner import _fmt, check_fingerprint, read_results

SWING_LIMIT_DEG = 2.0


def _heatmap(path, x_name, xs, y_name, ys, grid, title, label, contour=None, contour_label=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    finite = np.isfinite(grid)
    if contour is not None and len(xs) > 1 and len(ys) > 1 and finite.any():
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        if lo < contour < hi:
            # Missing runs are masked, not filled: no contour is drawn around cells without data.
            cs = ax.contour(xs, ys, np.ma.masked_invalid(grid), levels=[contour], colors="white", linewidths=2)
            ax.clabel(cs, fmt={contour: contour_label})
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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
    names = list(study.sweep)
    if len(names) < 2 or not rows:
        return written
    x_name, y_name, rest = names[0], names[1], names[2:]
    xs, ys = np.array(sorted(study.sweep[x_name])), np.array(sorted(study.sweep[y_name]))
    plots = [("peak_theta_deg", "peak |θ| [deg]", SWING_LIMIT_DEG, f"{SWING_LIMIT_DEG:g}°"),
             ("min_cable_tension", "min cable tension [N]", None, None)]
    for combo in itertools.product(*(sorted(study.sweep[n]) for n in rest)):
        fixed = dict(zip(rest, combo))
        for metric, label, level, level_label in plots:
            if metric not in study.metrics:
                continue
            grid = np.full((len(ys), len(xs)), np.nan)
            col = {v: i for i, v in enumerate(xs)}
            row = {v: i for i, v in enumerate(ys)}
            for r in rows.values():
                if all(r[n] == v for n, v in fixed.items()) and r[x_name] in col and r[y_name] in row:
                    grid[row[r[y_name]], col[r[x_name]]] = r[metric]
            suffix = "".join(f"_{n}={v:g}" for n, v in fixed.items())
            path = report / f"{metric}{suffix}.png".replace("[", "").replace("]", "")
            where = ", ".join(f"{n} = {v:g}" for n, v in fixed.items())
            title = f"{label} over {x_name} × {y_name}" + (f"\n{where}" if where else "")
            def axis(n):
                return f"{n} [{study.units[n]}]" if study.units.get(n) else n
            _heatmap(path, axis(x_name), xs, axis(y_name), ys, grid, title, label, level, level_label)
            written.append(path)
    return written
