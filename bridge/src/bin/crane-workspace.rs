//! `crane-workspace`: the wrench-feasible workspace of the crane's eight-cable robot on a grid
//! (docs/crane-equations.md §6: static, R = I), its feasible fraction, and a PNG heat map of one slice.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Arg, ArgAction, Command};
use crane_bridge::scenario::write_heatmap;
use crane_model::cdpm::workspace::{
    capacity_map, force_capacity, holds_any_direction, stroke_radius, workspace, Grid, Point,
};
use crane_model::cdpm::Geometry;
use crane_model::Params;

fn command() -> Command {
    let num = |name: &'static str, help: &'static str| {
        Arg::new(name)
            .long(name)
            .value_parser(clap::value_parser!(f64))
            .allow_negative_numbers(true)
            .help(help)
    };
    Command::new("crane-workspace")
        .about("Wrench-feasible workspace of the crane's 8-cable robot (docs/crane-equations.md §6): the share of a grid of positions (R = I, static load) where the cables can hold the platform within their tension limits, and a heat map of one horizontal slice")
        .arg(Arg::new("geometry").long("geometry").value_name("FILE").value_parser(clap::value_parser!(PathBuf)).help("Geometry file (.toml or .json) [default: G1, the corrected Table 2]"))
        .arg(Arg::new("g2").long("g2").action(ArgAction::SetTrue).help("Use G2 (odd cables on the platform's bottom face)"))
        .arg(Arg::new("as-printed").long("as-printed").action(ArgAction::SetTrue).help("Use Table 2 exactly as printed (typos T1 and T2 kept), to see why the corrections matter").conflicts_with_all(["geometry", "g2"]))
        .arg(num("mass", "Platform mass m_T carried, kg [default: 90, cuboid and load; with --plane 112.5, the cable's 22.5 kg too]"))
        .arg(num("step", "Grid step, m [default: 0.5; with --plane 0.25]"))
        .arg(num("slice-z", "Height of the heat map's slice, m [default: 2.5]"))
        .arg(Arg::new("plane").long("plane").action(ArgAction::SetTrue).help("Instead: the 3-D stabiliser's workspace at the cuboid's height (docs/spatial.md §5): the largest horizontal force the crane can apply in every direction at each (x_C, y_C), with the stroke disk at --fc-max; heat map workspace_plane.png"))
        .arg(num("fc-max", "With --plane: the crane force the stroke disk must allow in every direction, N [default: 300, ctrl.fcMax]"))
        .arg(Arg::new("out").long("out").value_name("DIR").value_parser(clap::value_parser!(PathBuf)).help("Output folder [default: out/workspace]"))
}

fn run() -> Result<(), String> {
    let m = command().get_matches();
    let g = match m.get_one::<PathBuf>("geometry") {
        Some(f) => Geometry::read(f)?,
        None if m.get_flag("as-printed") => Geometry::as_printed(),
        None if m.get_flag("g2") => Geometry::g2(),
        None => Geometry::default(),
    };
    let mass = m.get_one::<f64>("mass").copied().unwrap_or(90.0);
    if !(mass.is_finite() && mass > 0.0) {
        return Err(format!("--mass {mass}: must be a finite number > 0"));
    }
    if m.get_flag("plane") {
        return plane(&m, &g);
    }
    let mut grid = Grid::default();
    if let Some(s) = m.get_one::<f64>("step") {
        if !(s.is_finite() && *s >= 0.01) {
            return Err(format!("--step {s}: must be at least 0.01 m"));
        }
        grid.step = *s;
    }
    let z = m.get_one::<f64>("slice-z").copied().unwrap_or(2.5);
    let out = m
        .get_one::<PathBuf>("out")
        .cloned()
        .unwrap_or_else(|| PathBuf::from("out/workspace"));
    let points = workspace(&g, &grid, mass, 9.81);
    let feasible = points.iter().filter(|p| p.feasible).count();
    println!(
        "feasible: {feasible}/{} = {:.4} of the grid x {}..{}, y {}..{}, z {}..{} step {} m",
        points.len(),
        feasible as f64 / points.len() as f64,
        grid.min[0],
        grid.max[0],
        grid.min[1],
        grid.max[1],
        grid.min[2],
        grid.max[2],
        grid.step
    );
    let slice: Vec<_> = points
        .iter()
        .filter(|p| (p.p[2] - z).abs() < 0.5 * grid.step)
        .copied()
        .collect();
    if slice.is_empty() {
        return Err(format!("--slice-z {z} is outside the grid"));
    }
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let png = out.join("workspace_slice.png");
    let zs = slice[0].p[2];
    let title = format!("Wrench-feasible workspace at z = {zs} m: {}/{} feasible (grey: infeasible; green: tension margin)", slice.iter().filter(|p| p.feasible).count(), slice.len());
    write_heatmap(&png, &title, &slice, grid.step, &[])?;
    println!("wrote {}", png.display());
    Ok(())
}

/// `--plane`: the force the crane can apply in every horizontal direction over the (x_C, y_C)
/// plane at the cuboid's height, and the stroke disk the 3-D laws keep.
fn plane(m: &clap::ArgMatches, g: &Geometry) -> Result<(), String> {
    let p = Params::default();
    let mass = m
        .get_one::<f64>("mass")
        .copied()
        .unwrap_or(p.crane_weight() / p.g);
    if !(mass.is_finite() && mass > 0.0) {
        return Err(format!("--mass {mass}: must be a finite number > 0"));
    }
    let step = m.get_one::<f64>("step").copied().unwrap_or(0.25);
    if !(step.is_finite() && step >= 0.01) {
        return Err(format!("--step {step}: must be at least 0.01 m"));
    }
    let fc_max = m
        .get_one::<f64>("fc-max")
        .copied()
        .unwrap_or(p.control.fc_max);
    if !(fc_max.is_finite() && fc_max > 0.0) {
        return Err(format!("--fc-max {fc_max}: must be a finite number > 0"));
    }
    let out = m
        .get_one::<PathBuf>("out")
        .cloned()
        .unwrap_or_else(|| PathBuf::from("out/workspace"));
    let weight = mass * p.g;
    // The colour scale runs to three times the force limit: the default crane reaches it at
    // home, so the scale shows where the capacity falls off.
    let f_hi = 3.0 * fc_max;
    let grid = Grid::default();
    let (lo, hi) = ([grid.min[0], grid.min[1]], [grid.max[0], grid.max[1]]);
    let map = capacity_map(g, lo, hi, step, weight, f_hi);
    // Rounded down: the bisection's value is what the test passed.
    let at_home = force_capacity(g, [0.0, 0.0], weight, f_hi).floor();
    let disk = stroke_radius(g, fc_max, weight, 20.0);
    let holding = map.iter().filter(|(_, c)| c.is_finite()).count();
    // Exactly, not from the capacity's 1 N bisection.
    let strong = map
        .iter()
        .filter(|(r, _)| holds_any_direction(g, *r, fc_max, weight))
        .count();
    println!(
        "every horizontal direction, {mass} kg suspended: {at_home:.0} N at home (scale to {f_hi:.0} N)"
    );
    println!(
        "stroke disk at {fc_max} N: radius {disk:.3} m; {strong}/{} of the plane x {}..{}, y {}..{} step {step} m holds {fc_max} N in every direction, {holding} holds the cuboid at rest",
        map.len(),
        lo[0],
        hi[0],
        lo[1],
        hi[1]
    );
    let z = g.home[2];
    let points: Vec<Point> = map
        .iter()
        .map(|&(r, c)| Point {
            p: [r[0], r[1], z],
            feasible: c.is_finite(),
            margin: c,
        })
        .collect();
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let png = out.join("workspace_plane.png");
    let title = format!(
        "Force in every horizontal direction, 0 (dark) to {f_hi:.0} N, z = {z} m, {mass} kg"
    );
    let circles = [
        (disk, format!("stroke disk at {fc_max} N: {disk:.2} m")),
        (
            p.control.xc_max,
            format!("ctrl.xcMax default: {} m", p.control.xc_max),
        ),
    ];
    write_heatmap(&png, &title, &points, step, &circles)?;
    println!("wrote {}", png.display());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("crane-workspace: error: {e}");
            ExitCode::from(2)
        }
    }
}
