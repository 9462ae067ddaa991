//! `crane-design`: the stabilisers' LQR designs (docs/control.md §4, §5) as JSON, so that any
//! tool can check them: the design model (A, B) at each hanging length, the weights, the
//! Riccati solution P, the gain K and the closed loop's eigenvalues, and the scheduled law's
//! gains with the closed loop between its grid points.

use std::process::ExitCode;

use clap::{Arg, ArgAction, Command};
use crane_model::control::design::{closed_loop, design_at, plant_at, Design, Schedule};
use crane_model::linear::Complex;
use crane_model::{Model, Params};
use serde_json::{json, Value};

fn command() -> Command {
    Command::new("crane-design")
        .about("Prints the crane stabilisers' LQR designs as JSON (docs/control.md §4-§5): A, B, Q, R, P, K and eig(A - B K) at each cable length, and the scheduled law's gains over [hoist.lMin, cable.length + cable.stored] with its closed loop between grid points")
        .arg(
            Arg::new("set")
                .long("set")
                .value_name("NAME=VALUE")
                .action(ArgAction::Append)
                .help("Sets a parameter by its public name (repeatable), e.g. --set ctrl.qTheta=1000"),
        )
        .arg(
            Arg::new("length")
                .long("length")
                .value_name("M")
                .action(ArgAction::Append)
                .value_parser(clap::value_parser!(f64))
                .help("Hanging cable length to design at (repeatable) [default: cable.length]"),
        )
}

fn matrix(rows: usize, cols: usize, at: impl Fn(usize, usize) -> f64) -> Value {
    Value::from(
        (0..rows)
            .map(|i| (0..cols).map(|j| at(i, j)).collect::<Vec<f64>>())
            .collect::<Vec<_>>(),
    )
}

fn eigenvalues(ev: &[Complex<f64>]) -> Value {
    Value::from(ev.iter().map(|z| vec![z.re, z.im]).collect::<Vec<_>>())
}

fn design(d: &Design) -> Value {
    json!({
        "length": d.l,
        "A": matrix(8, 8, |i, j| d.plant.a[(i, j)]),
        "B": matrix(8, 1, |i, _| d.plant.b[i]),
        "Q": matrix(8, 8, |i, j| d.q[(i, j)]),
        "R": matrix(1, 1, |i, j| d.r[(i, j)]),
        "P": matrix(8, 8, |i, j| d.p[(i, j)]),
        "K": matrix(1, 8, |_, j| d.k[j]),
        "closed_loop": eigenvalues(&d.closed_loop()),
    })
}

fn run() -> Result<Value, String> {
    let m = command().get_matches();
    let mut p = Params::default();
    for setting in m.get_many::<String>("set").into_iter().flatten() {
        let (name, value) = setting
            .split_once('=')
            .ok_or_else(|| format!("--set {setting}: expected NAME=VALUE"))?;
        p.set_text(name.trim(), value)?;
    }
    let model = Model::new(p).map_err(|e| e.to_string())?;
    let lengths: Vec<f64> = match m.get_many::<f64>("length") {
        Some(ls) => ls.copied().collect(),
        None => vec![p.cable_length],
    };
    let designs = lengths
        .iter()
        .map(|&l| design_at(&model, l).map(|d| design(&d)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let (l_min, l_max) = (p.hoist.l_min, p.hoist.l_max(p.cable_length));
    let schedule = Schedule::over(&model, l_min, l_max).map_err(|e| e.to_string())?;
    let grid = schedule.lengths();
    // Halfway between grid points the interpolated gain is furthest from any design.
    let mut between = Vec::new();
    for w in grid.windows(2) {
        let l = 0.5 * (w[0] + w[1]);
        let plant = plant_at(&model, l).map_err(|e| e.to_string())?;
        let ev = closed_loop(&plant, &schedule.gain(l));
        let worst = ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        between.push(json!({ "length": l, "max_real": worst }));
    }
    Ok(json!({
        "designs": designs,
        "schedule": {
            "lengths": grid,
            "gains": grid.iter().map(|&l| schedule.gain(l).iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>(),
            "between": between,
        },
    }))
}

fn main() -> ExitCode {
    match run() {
        Ok(v) => {
            println!("{v:#}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("crane-design: error: {e}");
            ExitCode::from(2)
        }
    }
}
