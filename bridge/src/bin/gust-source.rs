//! `gust-source`: a stand-in weather station sending the scenario's Ricker gust as WIND_COV to
//! the bridge's weather endpoint (see `crane_bridge::standin::gust_source`). With no arguments
//! it sends the paper's 100 s gust to 127.0.0.1:14570 and exits 0.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Arg, ArgAction, Command};
use crane_bridge::config::{parse_addr, Config, WindMode};
use crane_bridge::standin::gust_source::{send, Options};
use crane_model::Params;

/// Where the weather endpoint is when the config names none.
const DEFAULT_TO: &str = "127.0.0.1:14570";

fn main() -> ExitCode {
    let p = Params::default();
    let num = crane_bridge::cli::number;
    let m = Command::new("gust-source")
        .about("Stand-in weather station: sends the scenario's Ricker gust as WIND_COV over UDP")
        .arg(Arg::new("to").long("to").value_name("ADDR").help(format!("The bridge's weather endpoint [default: weather.listen of the config, else {DEFAULT_TO}]")))
        .arg(Arg::new("config").long("config").value_name("FILE").value_parser(clap::value_parser!(PathBuf)).help("The bridge's configuration: site, clock, duration, weather mode and drag law"))
        .arg(Arg::new("mode").long("mode").value_parser(["drag", "force"]).help("Overrides weather.mode: a wind speed through the drag law, or the force itself"))
        .arg(num("amplitude", format!("Gust amplitude, N [default: {}]", p.gust.amplitude)))
        .arg(num("frequency", format!("Gust peak frequency, Hz [default: {}]", p.gust.frequency)))
        .arg(num("t0", format!("Time of the gust peak, s [default: {}]", p.gust.t0)))
        .arg(num("rate", "Samples per simulated second [default: 50]".into()))
        .arg(num("direction", "Direction the gust pushes along, degrees from the airship's axis towards port (the FMU's gust.direction with motion = spatial) [default: 0]".into()))
        .arg(Arg::new("log-json").long("log-json").action(ArgAction::SetTrue).help("Log one JSON object per line"))
        .arg(Arg::new("realtime").long("realtime").action(ArgAction::SetTrue).help("One sample per period on the wall clock, instead of the whole series at once"))
        .get_matches();
    crane_bridge::logging::init(m.get_flag("log-json"));
    let mut config =
        match Config::read_or_default(m.get_one::<PathBuf>("config").map(PathBuf::as_path)) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("gust-source: {e}");
                return ExitCode::from(2);
            }
        };
    if let Some(mode) = m.get_one::<String>("mode") {
        config.weather.mode = if mode == "force" {
            WindMode::Force
        } else {
            WindMode::Drag
        };
    }
    let to = m.get_one::<String>("to").cloned().unwrap_or_else(|| {
        if config.weather.listen.is_empty() {
            DEFAULT_TO.into()
        } else {
            config.weather.listen.clone()
        }
    });
    let to = match parse_addr("--to", &to) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("gust-source: {e}");
            return ExitCode::from(2);
        }
    };
    let f = |name: &str, default: f64| m.get_one::<f64>(name).copied().unwrap_or(default);
    let mut gust = p.gust;
    gust.amplitude = f("amplitude", gust.amplitude);
    gust.frequency = f("frequency", gust.frequency);
    gust.t0 = f("t0", gust.t0);
    let rate = f("rate", 50.0);
    if !(rate.is_finite() && rate > 0.0) {
        eprintln!("gust-source: --rate must be > 0");
        return ExitCode::from(2);
    }
    let o = Options {
        to,
        config,
        gust,
        direction: f("direction", 0.0).to_radians(),
        rate,
        realtime: m.get_flag("realtime"),
    };
    match send(&o) {
        Ok(n) => {
            log::info!("sent {n} gust samples to {to}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("gust-source: {e}");
            ExitCode::FAILURE
        }
    }
}
