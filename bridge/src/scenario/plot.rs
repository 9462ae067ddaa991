//! The paper's Figs 10–14 as PNG files: one figure per quantity, every run on the same axes.

use std::path::{Path, PathBuf};
use std::sync::Once;

use crane_fmu::model::Variant;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::Run;

/// Width and height of every figure, pixels.
pub const PLOT_SIZE: (u32, u32) = (1200, 700);

/// One figure: file name, title, y-axis label, and the plotted output (by name).
pub struct Figure {
    pub file: &'static str,
    pub title: &'static str,
    pub y_label: &'static str,
    pub output: &'static str,
}

/// The paper's Figs 10–14 (Section 4).
pub const FIGURES: [Figure; 5] = [
    Figure {
        file: "fig10_gust.png",
        title: "Fig. 10 — Gust force on the airship (Ricker wavelet)",
        y_label: "F_gust [N]",
        output: "force.gust",
    },
    Figure {
        file: "fig11_airship_position.png",
        title: "Fig. 11 — Position of the airship",
        y_label: "x_A [m]",
        output: "airship.x",
    },
    Figure {
        file: "fig12_cuboid_position.png",
        title: "Fig. 12 — Position of the cuboid (relative to the airship)",
        y_label: "x_C [m]",
        output: "cuboid.x",
    },
    Figure {
        file: "fig13_theta.png",
        title: "Fig. 13 — Oscillation angle θ",
        y_label: "θ [rad]",
        output: "cable.theta",
    },
    Figure {
        file: "fig14_delta.png",
        title: "Fig. 14 — Deformation of the cable δ",
        y_label: "δ [1/m]",
        output: "cable.delta",
    },
];

fn label(v: Variant) -> &'static str {
    match v {
        Variant::Reduced => "reduced model (paper, eq. 27)",
        Variant::Full => "full model",
        Variant::ReducedConsistent => "consistent reduction",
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
    let values = runs.iter().flat_map(|r| r.values(fig.output));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let pad = if hi > lo {
        0.06 * (hi - lo)
    } else {
        lo.abs().max(1.0)
    };
    let (lo, hi) = (lo - pad, hi + pad);
    let t_end = runs
        .iter()
        .filter_map(|r| r.values("time").last())
        .fold(0.0, f64::max)
        .max(1e-9);

    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(fig.title, ("sans-serif", 30))
        .margin(25)
        .margin_right(45)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    let span = hi - lo;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(fig.y_label)
        .axis_desc_style(("sans-serif", 22))
        .label_style(("sans-serif", 18))
        .y_label_formatter(&|v| tick(v, span))
        .draw()?;
    // Later runs are drawn thinner on top, so that coinciding curves stay visible.
    for (k, run) in runs.iter().enumerate() {
        let c = colour(run.variant);
        let width = 3u32.saturating_sub(k as u32).max(1);
        chart
            .draw_series(LineSeries::new(
                run.values("time").zip(run.values(fig.output)),
                c.stroke_width(width),
            ))?
            .label(label(run.variant))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .legend_area_size(45)
        .label_font(("sans-serif", 20))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Draws every figure of [`FIGURES`] into `dir` and returns the paths.
pub fn write_plots(dir: &Path, runs: &[Run]) -> Result<Vec<PathBuf>, String> {
    register_embedded_font();
    FIGURES
        .iter()
        .map(|fig| {
            let path = dir.join(fig.file);
            draw(&path, fig, runs).map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(path)
        })
        .collect()
}
