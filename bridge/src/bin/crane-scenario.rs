//! `crane-scenario`: runs the paper's gust scenario (or one from a file: timed commands, cases)
//! and writes its CSV files, Figs 10–16, the hoisting figures and free runs' energy balance.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Arg, ArgAction, ArgMatches, Command};
use crane_bridge::scenario::{
    energy_balance, parse_models, write_csv, write_energy_plot, write_plots, write_table, Engine,
    Run, Scenario, ScenarioFile,
};
use crane_model::params::{Kind, LOAD_INERTIA, LOAD_INERTIA_DESCRIPTION, MODEL};
use crane_model::{Enumerated, Params, PARAMS};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

const ABOUT: &str =
    "Runs the CHAYA-SC airship on-board crane gust scenario (Guesmi, Azouz and Neji, \
Aerospace 2023, Figs 10-14) and writes a CSV of every output and PNG plots.";

const LONG_ABOUT: &str =
    "Runs the CHAYA-SC airship on-board crane gust scenario (Guesmi, Azouz and \
Neji, Aerospace 2023, Figs 10-14) and writes a CSV of every output and PNG plots.

Settings are applied in this order: the defaults (Table 1, a 200 N Ricker gust at 0.05 Hz centred \
at 20 s, 100 s horizon, 10 ms output step), then the --scenario file, then the options on the \
command line. A scenario file (.toml or .json) may set `models`, `horizon`, `output_step`, \
`output_dir` and a `parameters` table keyed by the parameter names below, e.g.

    models = [\"reduced\", \"full\"]
    horizon = 100.0
    [parameters]
    \"cable.length\" = 8.0
    \"load.m\" = 120.0
    \"ctrl.craneInternal\" = false

Timed commands set a tunable parameter or an input (in.FA, in.FC, in.Fgust, in.hoistRate, \
in.FAy, in.FCy, in.FgustY) at a communication point t (a multiple of the output step), before that point's outputs are read:

    [[at]]
    t = 5.0
    set = { \"hoist.target\" = 25.0 }

Cases (`[[cases]]` with `name`, optional `parameters`, `[[cases.at]]` and `energy_balance = \
true` for a free run) run one after the other, each on every model, their settings on top of \
everything else. bridge/scenarios/loading.toml lowers the load from 15 m to 25 m with and \
without the stabiliser, plus a free run.

Writes <out>/scenario_<model>.csv (scenario_<case>_<model>.csv with cases; columns: time and \
every output by its FMU name), <out>/fig10_gust.png ... fig16, crane_tensions.png, when the \
load is hoisted hoist_length.png, hoist_tension.png and hoist_power.png, when a run leaves \
the X-Z plane (--motion spatial --model full, e.g. with --gust.direction 0.7) spatial_phi.png, \
spatial_airship_y.png and the load's path seen from above, spatial_load_path.png, for free runs \
energy_<case>_<model>.csv and energy_balance.png, and <out>/parameters.json.";

fn command() -> Command {
    let mut cmd = Command::new("crane-scenario")
        .about(ABOUT)
        .long_about(LONG_ABOUT)
        .arg(
            Arg::new("scenario")
                .long("scenario")
                .value_name("FILE")
                .value_parser(clap::value_parser!(PathBuf))
                .help("Scenario file (.toml or .json) applied before the command-line options"),
        )
        .arg(
            Arg::new("model")
                .long("model")
                .value_name("MODEL")
                .action(ArgAction::Append)
                .value_delimiter(',')
                .help("Model variant(s): reduced (default), full, reduced_consistent, both (reduced and full) or all; repeat or separate with commas"),
        )
        .arg(
            Arg::new("horizon")
                .long("horizon")
                .allow_negative_numbers(true)
                .value_name("SECONDS")
                .value_parser(clap::value_parser!(f64))
                .help("Simulated time, s [default: 100]"),
        )
        .arg(
            Arg::new("output-step")
                .long("output-step")
                .allow_negative_numbers(true)
                .value_name("SECONDS")
                .value_parser(clap::value_parser!(f64))
                .help("Time between output rows (and the communication step), s [default: 0.01]"),
        )
        .arg(
            Arg::new("out")
                .long("out")
                .value_name("DIR")
                .value_parser(clap::value_parser!(PathBuf))
                .help("Output folder [default: out/scenario]"),
        )
        .arg(
            Arg::new("fmu")
                .long("fmu")
                .value_name("FMU")
                .value_parser(clap::value_parser!(PathBuf))
                .help("Run through this FMU's C ABI instead of the model library: FMI 2.0 or 3.0 Co-Simulation, the version read from its modelDescription.xml (e.g. target/fmu/CraneAirship.fmu or CraneAirship-fmi3.fmu from crane-package)"),
        )
        .arg(
            Arg::new("no-plots")
                .long("no-plots")
                .action(ArgAction::SetTrue)
                .help("Write the CSV files only"),
        )
        .arg(
            Arg::new("set")
                .long("set")
                .value_name("NAME=VALUE")
                .action(ArgAction::Append)
                .help("Set any parameter by name (the same names as the options below)"),
        );
    let defaults = Params::default();
    // One option per parameter of the table (`model` is --model, which takes several).
    for p in PARAMS.iter().filter(|p| p.name != MODEL) {
        let default = match &p.kind {
            Kind::Real(r) => (r.get)(&defaults).to_string(),
            Kind::Integer(i) => (i.get)(&defaults).to_string(),
            Kind::Boolean(b) => (b.get)(&defaults).to_string(),
            Kind::Enumeration(e) => e
                .info
                .name_of((e.get)(&defaults))
                .unwrap_or("?")
                .to_string(),
        };
        let unit = if p.unit.is_empty() {
            String::new()
        } else {
            format!(" [{}]", p.unit)
        };
        cmd = cmd.arg(
            Arg::new(p.name)
                .long(p.name)
                .value_name(p.accepted())
                .allow_negative_numbers(true)
                .help_heading("Model parameters")
                .help(format!("{}{unit} (default {default})", p.description)),
        );
    }
    cmd = cmd.arg(
        Arg::new(LOAD_INERTIA)
            .long(LOAD_INERTIA)
            .value_name("kg.m2")
            .help_heading("Model parameters")
            .help(format!("{LOAD_INERTIA_DESCRIPTION}, unless set")),
    );
    cmd
}

fn scenario(m: &ArgMatches) -> Result<Scenario, String> {
    let mut s = Scenario::default();
    if let Some(file) = m.get_one::<PathBuf>("scenario") {
        ScenarioFile::read(file)?.apply(&mut s)?;
    }
    for name in Params::names().filter(|n| *n != MODEL) {
        if let Some(text) = m.get_one::<String>(name) {
            s.params.set_text(name, text)?;
        }
    }
    for setting in m.get_many::<String>("set").into_iter().flatten() {
        let (name, value) = setting
            .split_once('=')
            .ok_or_else(|| format!("--set {setting}: expected NAME=VALUE"))?;
        if name.trim() == MODEL {
            s.models = parse_models(&[value])?;
        } else {
            s.params.set_text(name.trim(), value)?;
        }
    }
    if let Some(models) = m.get_many::<String>("model") {
        s.models = parse_models(&models.collect::<Vec<_>>())?;
    }
    if let Some(h) = m.get_one::<f64>("horizon") {
        s.horizon = *h;
    }
    if let Some(h) = m.get_one::<f64>("output-step") {
        s.output_step = *h;
    }
    if let Some(d) = m.get_one::<PathBuf>("out") {
        s.output_dir = d.clone();
    }
    Ok(s)
}

fn run(m: &ArgMatches) -> Result<(), String> {
    let s = scenario(m)?;
    s.check()?;
    std::fs::create_dir_all(&s.output_dir)
        .map_err(|e| format!("{}: {e}", s.output_dir.display()))?;

    let total = (s.steps()? * s.run_count()?) as u64;
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total), target);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed}")
            .map_err(|e| e.to_string())?,
    );
    bar.set_message("simulating");
    let start = std::time::Instant::now();
    let engine = match m.get_one::<PathBuf>("fmu") {
        Some(path) => Engine::Fmu(path.clone()),
        None => Engine::Library,
    };
    let runs = s.run(&engine, || bar.inc(1))?;
    bar.finish_and_clear();
    let elapsed = start.elapsed();

    let io = |e: std::io::Error| e.to_string();
    let mut written = Vec::new();
    for r in &runs {
        written.push(write_csv(&s.output_dir, r).map_err(io)?);
    }
    let params_path = s.output_dir.join("parameters.json");
    let json = serde_json::to_string_pretty(&s.params).map_err(|e| e.to_string())?;
    std::fs::write(&params_path, json + "\n").map_err(io)?;
    written.push(params_path);
    // Free runs are checks: their energy balance, not the scenario's figures.
    let plans = s.plans()?;
    let free = |k: usize| plans[k / s.models.len()].energy_balance;
    let mut notes = Vec::new();
    let mut balances = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let case = r.case.as_deref().unwrap_or("");
        if free(k) {
            let b = energy_balance(r)?;
            check_free(r, &plans[k / s.models.len()].params)?;
            let path = s
                .output_dir
                .join(format!("energy_{case}_{}.csv", r.variant.name()));
            let columns = ["time", "energy", "work", "residual"].map(String::from);
            let rows: Vec<Vec<f64>> = (0..b.time.len())
                .map(|i| vec![b.time[i], b.energy[i], b.work[i], b.residual[i]])
                .collect();
            write_table(&path, &columns, &rows).map_err(io)?;
            written.push(path);
            let params = crane_model::Params {
                variant: r.variant,
                ..plans[k / s.models.len()].params
            };
            let at_rest = crane_model::Simulation::new(crane_model::Params {
                initial: [0.0; 8],
                ..params
            })
            .and_then(|sim| sim.outputs())
            .map_err(|e| e.to_string())?;
            let above = b.energy[0] - at_rest.potential;
            notes.push(format!(
                "  energy balance, case {case} ({} model): max |E - E(0) - integral of hoist.power| = {:.3e} J = {:.2e} of E(0) - E_eq = {above:.4} J",
                r.variant.name(),
                b.max_residual(),
                b.max_residual() / above
            ));
            balances.push((r, b));
        } else if !case.is_empty() {
            let max = |name: &str| r.values(name).fold(0.0, |m: f64, v| m.max(v.abs()));
            notes.push(format!(
                "  case {case} ({} model): max |theta| = {:.4e} rad, max |delta| = {:.4e} 1/m, max |l'| = {} m/s, l from {} m to {} m",
                r.variant.name(),
                max("cable.theta"),
                max("cable.delta"),
                max("cable.lDot"),
                r.values("cable.l").next().unwrap_or(f64::NAN),
                r.values("cable.l").last().unwrap_or(f64::NAN),
            ));
        }
    }
    if !m.get_flag("no-plots") {
        let plotted: Vec<Run> = runs
            .iter()
            .enumerate()
            .filter(|(k, _)| !free(*k))
            .map(|(_, r)| Run {
                variant: r.variant,
                case: r.case.clone(),
                columns: r.columns.clone(),
                rows: r.rows.clone(),
            })
            .collect();
        if !plotted.is_empty() {
            written.extend(write_plots(&s.output_dir, &plotted)?);
        }
        if !balances.is_empty() {
            let pairs: Vec<_> = balances.iter().map(|(r, b)| (*r, b)).collect();
            written.push(write_energy_plot(&s.output_dir, &pairs)?);
        }
    }
    let names: Vec<_> = s.models.iter().map(|v| v.name()).collect();
    let through = match &engine {
        Engine::Library => "the model library".to_string(),
        Engine::Fmu(p) => format!("the FMU {}", p.display()),
    };
    let what = if s.cases.is_empty() {
        "the gust scenario".to_string()
    } else {
        let cases: Vec<_> = s.cases.iter().map(|c| c.name.as_str()).collect();
        format!("the cases {}", cases.join(", "))
    };
    println!(
        "Simulated {} s of {what} ({} model) through {through} in {:.3} s; wrote:",
        s.horizon,
        names.join(" and "),
        elapsed.as_secs_f64()
    );
    for p in written {
        println!("  {}", p.display());
    }
    for n in notes {
        println!("{n}");
    }
    Ok(())
}

/// A free run: no force on the airship or the cuboid, no gust, no cable damping, so that the
/// hoist's work is the only change of energy.
fn check_free(r: &Run, p: &crane_model::Params) -> Result<(), String> {
    if p.damping != 0.0 {
        return Err(format!(
            "case {}: energy_balance needs a free run, but cable.ke = {} (set it to 0)",
            r.case.as_deref().unwrap_or(""),
            p.damping
        ));
    }
    for name in ["force.FA", "force.FC", "force.gust"] {
        if r.values(name).any(|v| v != 0.0) {
            return Err(format!(
                "case {}: energy_balance needs a free run, but {name} is not 0 (set the gains, gust.A and the inputs to 0)",
                r.case.as_deref().unwrap_or("")
            ));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let matches = command().get_matches();
    match run(&matches) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("crane-scenario: error: {e}");
            ExitCode::from(2)
        }
    }
}
