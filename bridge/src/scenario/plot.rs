//! The paper's Figs 10–16 as PNG files, and the crane's cable tensions: Figs 10–14 one
//! quantity with every run on the same axes; Figs 15–16 and the tensions the eight winches of
//! the first run, rear (1–4) and front (5–8) in two colours as in the paper. When a run hoists,
//! the hoisting figures (l, the cable tension, the drive's power) too; and the energy balance
//! of free runs.

use crane_model::Enumerated;
use std::path::{Path, PathBuf};
use std::sync::Once;

use crane_model::Variant;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::{Balance, Run};

/// Width and height of every figure, pixels.
pub const PLOT_SIZE: (u32, u32) = (1200, 700);

/// What a figure draws.
pub enum Lines {
    /// One output (by name), one line per run.
    PerRun(&'static str),
    /// `winch[i].<suffix>` for i = 1..8, of the first run.
    Winches(&'static str),
}

/// One figure: file name, title, y-axis label and its lines.
pub struct Figure {
    pub file: &'static str,
    pub title: &'static str,
    pub y_label: &'static str,
    pub lines: Lines,
}

const fn per_run(
    file: &'static str,
    title: &'static str,
    y_label: &'static str,
    output: &'static str,
) -> Figure {
    Figure {
        file,
        title,
        y_label,
        lines: Lines::PerRun(output),
    }
}

const fn winches(
    file: &'static str,
    title: &'static str,
    y_label: &'static str,
    suffix: &'static str,
) -> Figure {
    Figure {
        file,
        title,
        y_label,
        lines: Lines::Winches(suffix),
    }
}

/// The paper's Figs 10–16 (Section 4) and the cable tensions.
pub const FIGURES: [Figure; 8] = [
    per_run(
        "fig10_gust.png",
        "Fig. 10 — Gust force on the airship (Ricker wavelet)",
        "F_gust [N]",
        "force.gust",
    ),
    per_run(
        "fig11_airship_position.png",
        "Fig. 11 — Position of the airship",
        "x_A [m]",
        "airship.x",
    ),
    per_run(
        "fig12_cuboid_position.png",
        "Fig. 12 — Position of the cuboid (relative to the airship)",
        "x_C [m]",
        "cuboid.x",
    ),
    per_run(
        "fig13_theta.png",
        "Fig. 13 — Oscillation angle θ",
        "θ [rad]",
        "cable.theta",
    ),
    per_run(
        "fig14_delta.png",
        "Fig. 14 — Deformation of the cable δ",
        "δ [1/m]",
        "cable.delta",
    ),
    winches(
        "fig15_winch_accelerations.png",
        "Fig. 15 — Angular accelerations of the winches",
        "q̈ [rad/s²]",
        "qDdot",
    ),
    winches(
        "fig16_winch_speeds.png",
        "Fig. 16 — Angular speeds of the winches",
        "q̇ [rad/s]",
        "qDot",
    ),
    winches(
        "crane_tensions.png",
        "Tensions of the eight crane cables (distribution of docs/crane-equations.md §5)",
        "tension [N]",
        "tension",
    ),
];

/// Drawn as well when a run hoists (its cable length changes); θ and δ are Figs 13–14.
pub const HOIST_FIGURES: [Figure; 3] = [
    per_run(
        "hoist_length.png",
        "Hanging cable length l(t)",
        "l [m]",
        "cable.l",
    ),
    per_run(
        "hoist_tension.png",
        "Axial tension at the top of the hanging cable",
        "cable.tension [N]",
        "cable.tension",
    ),
    per_run(
        "hoist_power.png",
        "Power the hoist drive delivers to the system (negative while lowering)",
        "hoist.power [W]",
        "hoist.power",
    ),
];

/// Drawn as well when a run leaves the X–Z plane (motion = spatial, docs/spatial.md §8): the
/// swing out of the plane over time beside Fig. 13's θ, and [`PATH_FIGURE`].
pub const SPATIAL_FIGURES: [Figure; 2] = [
    per_run(
        "spatial_phi.png",
        "Swing angle out of the X–Z plane φ (θ is Fig. 13)",
        "φ [rad]",
        "cable.phi",
    ),
    per_run(
        "spatial_airship_y.png",
        "Position of the airship across its axis (to port)",
        "y_A [m]",
        "airship.y",
    ),
];

/// The load's path seen from above, y against x, one line per run.
pub const PATH_FIGURE: &str = "spatial_load_path.png";

/// The energy balance of free runs ([`write_energy_plot`]).
pub const ENERGY_FIGURE: &str = "energy_balance.png";

/// One drawn line.
struct Line {
    label: Option<String>,
    colour: RGBColor,
    width: u32,
    points: Vec<(f64, f64)>,
}

fn lines(fig: &Figure, runs: &[Run]) -> Vec<Line> {
    match fig.lines {
        // Later runs are drawn thinner on top, so that coinciding curves stay visible.
        Lines::PerRun(output) => runs
            .iter()
            .enumerate()
            .map(|(k, run)| Line {
                label: Some(run_label(run)),
                colour: run_colour(run, k),
                width: 3u32.saturating_sub(k as u32).max(1),
                points: run.values("time").zip(run.values(output)).collect(),
            })
            .collect(),
        Lines::Winches(suffix) => {
            let Some(run) = runs.first() else {
                return Vec::new();
            };
            (1..=8)
                .map(|i| {
                    let rear = i <= 4;
                    let name = format!("winch[{i}].{suffix}");
                    Line {
                        label: (i == 1 || i == 5).then(|| {
                            let group = if rear {
                                "rear winches 1–4"
                            } else {
                                "front winches 5–8"
                            };
                            format!("{group} ({})", run.variant.name())
                        }),
                        colour: if rear {
                            RGBColor(0, 90, 181)
                        } else {
                            RGBColor(220, 50, 32)
                        },
                        width: 2,
                        points: run.values("time").zip(run.values(&name)).collect(),
                    }
                })
                .collect()
        }
    }
}

fn label(v: Variant) -> &'static str {
    match v {
        Variant::Reduced => "reduced model (paper, eq. 27)",
        Variant::Full => "full model",
        Variant::ReducedConsistent => "consistent reduction",
    }
}

/// A run's legend: its model, and its case if it has one.
fn run_label(run: &Run) -> String {
    match &run.case {
        Some(c) => format!("{c} ({})", run.variant.name()),
        None => label(run.variant).to_string(),
    }
}

/// Runs of cases are told apart by their order, the others by their model.
fn run_colour(run: &Run, k: usize) -> RGBColor {
    const CASES: [RGBColor; 6] = [
        RGBColor(0, 90, 181),
        RGBColor(220, 50, 32),
        RGBColor(0, 150, 70),
        RGBColor(230, 150, 0),
        RGBColor(130, 60, 170),
        RGBColor(90, 90, 90),
    ];
    match run.case {
        Some(_) => CASES[k % CASES.len()],
        None => colour(run.variant),
    }
}

fn colour(v: Variant) -> RGBColor {
    match v {
        Variant::Reduced => RGBColor(0, 90, 181),
        Variant::Full => RGBColor(220, 50, 32),
        Variant::ReducedConsistent => RGBColor(0, 150, 70),
    }
}

/// The DejaVu Sans font, embedded in the binary, as the "sans-serif" family.
fn register_embedded_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Tick labels that stay readable from 1e-6 (δ) to 1e3 (forces).
fn tick(v: &f64, span: f64) -> String {
    if span < 1e-2 {
        format!("{v:.1e}")
    } else if span < 10.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.0}")
    }
}

fn draw(path: &Path, fig: &Figure, runs: &[Run]) -> Result<(), Box<dyn std::error::Error>> {
    draw_lines(path, fig.title, fig.y_label, lines(fig, runs))
}

fn draw_lines(
    path: &Path,
    title: &str,
    y_label: &str,
    lines: Vec<Line>,
) -> Result<(), Box<dyn std::error::Error>> {
    let values = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
    let pad = if hi > lo {
        0.06 * (hi - lo)
    } else {
        lo.abs().max(1.0)
    };
    let (lo, hi) = (lo - pad, hi + pad);
    let t_end = lines
        .iter()
        .filter_map(|l| l.points.last().map(|p| p.0))
        .fold(0.0, f64::max)
        .max(1e-9);

    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 30))
        .margin(25)
        .margin_right(45)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    let span = hi - lo;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(y_label)
        .axis_desc_style(("sans-serif", 22))
        .label_style(("sans-serif", 18))
        .y_label_formatter(&|v| tick(v, span))
        .draw()?;
    draw_lines_and_legend(&mut chart, lines)?;
    root.present()?;
    Ok(())
}

/// A chart of both kinds: time or x_L along, a quantity or y_L up.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The lines, each with its legend entry, and the legend box.
fn draw_lines_and_legend<'a, 'b>(
    chart: &mut Chart<'a, 'b>,
    lines: Vec<Line>,
) -> Result<(), Box<dyn std::error::Error>>
where
    'b: 'a,
{
    for line in lines {
        let c = line.colour;
        // Gaps (NaN: no feasible distribution) break a line rather than spoil the axes.
        let points = line.points.into_iter().filter(|p| p.1.is_finite());
        let series = chart.draw_series(LineSeries::new(points, c.stroke_width(line.width)))?;
        if let Some(label) = line.label {
            series.label(label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(3))
            });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .legend_area_size(45)
        .label_font(("sans-serif", 20))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// Whether a run's hanging cable length changes.
fn hoists(run: &Run) -> bool {
    let mut l = run.values("cable.l");
    l.next().is_some_and(|l0| l.any(|l| l != l0))
}

/// Whether a run leaves the X–Z plane.
fn spatial(run: &Run) -> bool {
    ["cable.phi", "airship.y", "load.y"]
        .iter()
        .any(|name| run.values(name).any(|v| v != 0.0))
}

/// Draws every figure of [`FIGURES`] into `dir`, those of [`HOIST_FIGURES`] if a run hoists,
/// and those of [`SPATIAL_FIGURES`] and [`PATH_FIGURE`] if a run leaves the plane, and returns
/// the paths.
pub fn write_plots(dir: &Path, runs: &[Run]) -> Result<Vec<PathBuf>, String> {
    register_embedded_font();
    let hoisting = runs.iter().any(hoists);
    let leaves_plane = runs.iter().any(spatial);
    let mut paths: Vec<PathBuf> = FIGURES
        .iter()
        .chain(HOIST_FIGURES.iter().filter(|_| hoisting))
        .chain(SPATIAL_FIGURES.iter().filter(|_| leaves_plane))
        .map(|fig| {
            let path = dir.join(fig.file);
            draw(&path, fig, runs).map_err(|e| format!("{}: {e}", path.display()))?;
            Ok::<_, String>(path)
        })
        .collect::<Result<_, _>>()?;
    if leaves_plane {
        let path = dir.join(PATH_FIGURE);
        draw_path(&path, runs).map_err(|e| format!("{}: {e}", path.display()))?;
        paths.push(path);
    }
    Ok(paths)
}

/// The load's path seen from above: y_L against x_L, one line per run, equal scales on both
/// axes so that a direction on the figure is a direction over the ground.
fn draw_path(path: &Path, runs: &[Run]) -> Result<(), Box<dyn std::error::Error>> {
    let lines: Vec<Line> = runs
        .iter()
        .enumerate()
        .map(|(k, run)| Line {
            label: Some(run_label(run)),
            colour: run_colour(run, k),
            width: 2,
            points: run
                .values("load.x")
                .zip(run.values("load.y"))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect(),
        })
        .collect();
    let all = || lines.iter().flat_map(|l| l.points.iter());
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &(x, y) in all() {
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    }
    if lo[0] > hi[0] {
        (lo, hi) = ([0.0; 2], [0.0; 2]);
    }
    // One scale: the larger span, padded, around each axis' centre; the figure's aspect.
    let aspect = f64::from(PLOT_SIZE.0) / f64::from(PLOT_SIZE.1);
    let half = (0.5 * (hi[0] - lo[0]) / aspect)
        .max(0.5 * (hi[1] - lo[1]))
        .max(0.5)
        * 1.08;
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let (x_range, y_range) = (
        centre[0] - aspect * half..centre[0] + aspect * half,
        centre[1] - half..centre[1] + half,
    );
    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("The load's path seen from above", ("sans-serif", 30))
        .margin(25)
        .margin_right(45)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(x_range, y_range)?;
    chart
        .configure_mesh()
        .x_desc("x_L [m] (along the airship's axis)")
        .y_desc("y_L [m] (to port)")
        .axis_desc_style(("sans-serif", 22))
        .label_style(("sans-serif", 18))
        .draw()?;
    draw_lines_and_legend(&mut chart, lines)?;
    root.present()?;
    Ok(())
}

/// Draws the energy-balance residual E(t) − E(0) − ∫ hoist.power dt of each free run (its
/// legend, its balance) into `dir`/[`ENERGY_FIGURE`] and returns the path.
pub fn write_energy_plot(dir: &Path, runs: &[(&Run, &Balance)]) -> Result<PathBuf, String> {
    register_embedded_font();
    let path = dir.join(ENERGY_FIGURE);
    let lines = runs
        .iter()
        .enumerate()
        .map(|(k, (run, b))| Line {
            label: Some(run_label(run)),
            colour: run_colour(run, k),
            width: 2,
            points: b
                .time
                .iter()
                .copied()
                .zip(b.residual.iter().copied())
                .collect(),
        })
        .collect();
    draw_lines(
        &path,
        "Energy balance of the free run: E(t) − E(0) − ∫ hoist.power dt",
        "residual [J]",
        lines,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

/// A heat map of the crane's workspace on one horizontal slice: feasible cells coloured by
/// their `margin` (the barycentric distribution's tension margin, or the force capacity),
/// infeasible ones grey; `circles` are drawn about home (radius, label), labelled in a legend.
pub fn write_heatmap(
    path: &Path,
    title: &str,
    points: &[crane_model::cdpm::workspace::Point],
    step: f64,
    circles: &[(f64, String)],
) -> Result<(), String> {
    register_embedded_font();
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in points {
            x0 = x0.min(p.p[0]);
            x1 = x1.max(p.p[0]);
            y0 = y0.min(p.p[1]);
            y1 = y1.max(p.p[1]);
        }
        let h = 0.5 * step;
        let (mut x0, mut x1, mut y0, mut y1) = (x0 - h, x1 + h, y0 - h, y1 + h);
        if !circles.is_empty() {
            // Equal scales, so that a circle looks like one: the narrower range widened about
            // its centre to the plotting area's aspect (the size less the margins, labels and
            // caption set below).
            let (w, hgt) = (
                f64::from(PLOT_SIZE.0 - 2 * 25 - 80),
                f64::from(PLOT_SIZE.1 - 2 * 25 - 60 - 40),
            );
            let scale = ((x1 - x0) / w).max((y1 - y0) / hgt);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (x0, x1) = (cx - 0.5 * scale * w, cx + 0.5 * scale * w);
            (y0, y1) = (cy - 0.5 * scale * hgt, cy + 0.5 * scale * hgt);
        }
        let max_margin = points
            .iter()
            .map(|p| p.margin)
            .filter(|m| m.is_finite())
            .fold(1e-9, f64::max);
        let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 26))
            .margin(25)
            .x_label_area_size(60)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("x [m] (airship axis, front +)")
            .y_desc("y [m]")
            .axis_desc_style(("sans-serif", 22))
            .label_style(("sans-serif", 18))
            .draw()?;
        chart.draw_series(points.iter().map(|p| {
            let colour = if p.feasible {
                // Dark (small margin) to bright green (large margin).
                let f = (p.margin / max_margin).clamp(0.0, 1.0);
                RGBColor(
                    (20.0 + 30.0 * f) as u8,
                    (60.0 + 170.0 * f) as u8,
                    (90.0 - 40.0 * f) as u8,
                )
            } else {
                RGBColor(170, 170, 170)
            };
            Rectangle::new(
                [(p.p[0] - h, p.p[1] - h), (p.p[0] + h, p.p[1] + h)],
                colour.filled(),
            )
        }))?;
        let colours = [RED, BLUE, MAGENTA];
        for (k, (radius, label)) in circles.iter().enumerate() {
            let colour = colours[k % colours.len()];
            let ring = (0..=180).map(|i| {
                let (s, c) = (2.0 * std::f64::consts::PI * f64::from(i) / 180.0).sin_cos();
                (radius * c, radius * s)
            });
            chart
                .draw_series(LineSeries::new(ring, colour.stroke_width(3)))?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 30, y)], colour.stroke_width(3))
                });
        }
        if !circles.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 20))
                .draw()?;
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| format!("{}: {e}", path.display()))
}
