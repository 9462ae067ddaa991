//! `crane-bridge`: hosts an FMI 2.0 or 3.0 Co-Simulation FMU beside an autopilot simulation: PX4's
//! SITL simulator protocol in lockstep over TCP, or wall-clock paced steps over UDP; gust
//! telemetry from a weather endpoint. Exit codes: 0 done, 1 an output file could not be written,
//! 2 bad command line or config (a file it names included: gcs.param_file, the signing key or its
//! timestamp file), 3 the FMU could not be loaded, refused the configuration or lacks a variable
//! the ground-station side reads, 4 the FMU failed during a run, 5 a socket could not be opened
//! (docs/bridge.md).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::OnceLock;

use clap::{Arg, ArgAction, Command};
use crane_bridge::config::{Config, Mode};
use crane_bridge::fmu_host::{Fmu, HostError};
use crane_bridge::gcs::{Crane, Gcs, StartError};
use crane_bridge::link::Links;
use crane_bridge::plant::{Plant, Record};
use crane_bridge::run::{Loop, Outcome, Realtime, Server};
use crane_bridge::scenario::{write_plots, Run};
use crane_bridge::tokens::{StatsRequest, StopToken};
use crane_bridge::wire::Stats;
use crane_model::{Enumerated, Variant};

const LONG_ABOUT: &str =
    "Hosts an FMI 2.0 or FMI 3.0 Co-Simulation FMU (the CHAYA-SC crane-airship model; \
the version is read from its modelDescription.xml) beside an autopilot simulation over MAVLink 2.

Lockstep mode (default) plays PX4's SITL simulator: a TCP server on 127.0.0.1:4560 that sends \
HIL_SENSOR every step (4 ms), HIL_GPS, HIL_STATE_QUATERNION (and optionally ODOMETRY), and applies \
each HIL_ACTUATOR_CONTROLS as the thruster force in.FA. Real-time mode paces steps on the wall \
clock over UDP and takes ACTUATOR_OUTPUT_STATUS or SERVO_OUTPUT_RAW. A weather endpoint (UDP) \
takes WIND_COV and WIND as the gust force in.Fgust.

The configuration file (TOML) is documented in bridge/bridge.toml and docs/bridge.md \
(bridge/presets/px4-cloudship.toml: beside a real PX4 airship); --set KEY=VALUE overrides one \
key; --print-config prints the one in force. A run starts at the autopilot's connection \
(sim.start = \"connect\") or when it arms (\"armed\"), with a fresh FMU instance; between runs \
the plant rests and the link stays open (closed only on exit). The bridge serves until \
SIGINT/SIGTERM, or one run that ended normally with --exit-when-done. SIGUSR1 logs the stats. \
Logs: RUST_LOG (default info).

Exit codes: 0 done, 1 an output file could not be written, 2 bad command line or configuration \
(a file it names included: gcs.param_file, the signing key or its timestamp file), 3 the FMU \
could not be loaded, refused the configuration or lacks a variable the ground-station side sets \
or reads, 4 the FMU failed during a run, 5 a socket could not be opened (docs/bridge.md).";

fn command() -> Command {
    let path = |name: &'static str, value: &'static str, help: &'static str| {
        Arg::new(name)
            .long(name)
            .value_name(value)
            .value_parser(clap::value_parser!(PathBuf))
            .help(help)
    };
    Command::new("crane-bridge")
        .about("Hosts the crane-airship FMU beside an autopilot simulation over MAVLink 2")
        .long_about(LONG_ABOUT)
        .arg(path("fmu", "FILE", "The .fmu to host").required_unless_present("print-config"))
        .arg(path(
            "config",
            "FILE",
            "Configuration (TOML); default: the built-in one, equal to bridge/bridge.toml",
        ))
        .arg(
            Arg::new("set")
                .long("set")
                .value_name("KEY=VALUE")
                .action(ArgAction::Append)
                .help(
                    "Overrides one configuration key, e.g. --set sim.speed=5 --set sim.start=armed",
                ),
        )
        .arg(
            Arg::new("mode")
                .long("mode")
                .value_parser(["lockstep", "realtime"])
                .help("Overrides `mode`"),
        )
        .arg(
            Arg::new("listen")
                .long("listen")
                .value_name("ADDR")
                .help("Overrides autopilot.listen (lockstep) or realtime.listen"),
        )
        .arg(
            Arg::new("weather")
                .long("weather")
                .value_name("ADDR")
                .help("Overrides weather.listen: the UDP weather endpoint"),
        )
        .arg(
            Arg::new("exit-when-done")
                .long("exit-when-done")
                .action(ArgAction::SetTrue)
                .help("Exit after one run that ended normally (its duration, or a disarm)"),
        )
        .arg(path(
            "output",
            "DIR",
            "Write each run's outputs to DIR/run_<n>.csv",
        ))
        .arg(
            Arg::new("plot")
                .long("plot")
                .action(ArgAction::SetTrue)
                .requires("output")
                .help("Also plot each completed run into DIR/run_<n>/ (the scenario's figures)"),
        )
        .arg(path(
            "stats",
            "FILE",
            "Write the final stats as JSON to FILE",
        ))
        .arg(
            Arg::new("log-json")
                .long("log-json")
                .action(ArgAction::SetTrue)
                .help("Log one JSON object per line (time, level, target, message)"),
        )
        .arg(
            Arg::new("print-config")
                .long("print-config")
                .action(ArgAction::SetTrue)
                .help("Print the configuration in force (TOML) and exit"),
        )
}

/// What the signals ask of this process's loops: SIGINT/SIGTERM to stop (the loop finishes its
/// step, writes its outputs and stats, frees the FMU), SIGUSR1 for the stats of the plant loop
/// and of the ground-station thread.
struct Signals {
    stop: StopToken,
    stats: StatsRequest,
    gcs_stats: StatsRequest,
}

static SIGNALS: OnceLock<Signals> = OnceLock::new();

extern "C" fn on_stop(_: libc::c_int) {
    if let Some(s) = SIGNALS.get() {
        s.stop.stop();
    }
}

extern "C" fn on_stats(_: libc::c_int) {
    if let Some(s) = SIGNALS.get() {
        s.stats.request();
        s.gcs_stats.request();
    }
}

/// Installs the handlers (once, at start-up); the tokens they set.
fn install_signals() -> &'static Signals {
    let signals = SIGNALS.get_or_init(|| Signals {
        stop: StopToken::default(),
        stats: StatsRequest::default(),
        gcs_stats: StatsRequest::default(),
    });
    // SAFETY: the handlers are async-signal-safe: an atomic load of the initialised OnceLock
    // and one atomic store per token, no allocation, no lock.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_stop as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGTERM,
            on_stop as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGUSR1,
            on_stats as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
    signals
}

/// Why the bridge stopped early.
struct Failure(u8, String);

fn config(m: &clap::ArgMatches) -> Result<Config, Failure> {
    let bad = |e: String| Failure(2, e);
    // The file, then --set, then the flags (which win).
    let sets: Vec<String> = m
        .get_many::<String>("set")
        .into_iter()
        .flatten()
        .cloned()
        .collect();
    let mut c = Config::read_or_default(m.get_one::<PathBuf>("config").map(PathBuf::as_path))
        .and_then(|c| c.with_overrides(&sets))
        .map_err(bad)?;
    if let Some(mode) = m.get_one::<String>("mode") {
        c.mode = if mode == "realtime" {
            Mode::Realtime
        } else {
            Mode::Lockstep
        };
    }
    if let Some(a) = m.get_one::<String>("listen") {
        match c.mode {
            Mode::Lockstep => c.autopilot.listen = a.clone(),
            Mode::Realtime => c.realtime.listen = a.clone(),
        }
    }
    if let Some(a) = m.get_one::<String>("weather") {
        c.weather.listen = a.clone();
    }
    c.check().map_err(bad)?;
    Ok(c)
}

/// The variant a run used, for the plots' legend: the `model` start value if the config sets
/// one, else the FMU's default (reduced).
fn variant(config: &Config) -> Variant {
    let code = config
        .fmu
        .parameters
        .get("model")
        .map_or(1, |v| v.as_f64() as i32);
    Variant::from_code(code).unwrap_or_default()
}

fn save(dir: &Path, n: u64, record: Record, plot: bool, config: &Config) -> Result<(), String> {
    let csv = dir.join(format!("run_{n}.csv"));
    record
        .write_csv(&csv)
        .map_err(|e| format!("{}: {e}", csv.display()))?;
    log::info!("wrote {}", csv.display());
    if plot {
        let figs = dir.join(format!("run_{n}"));
        std::fs::create_dir_all(&figs).map_err(|e| format!("{}: {e}", figs.display()))?;
        let run = Run {
            variant: variant(config),
            case: None,
            columns: record.columns,
            rows: record.rows,
        };
        write_plots(&figs, &[run])?;
        log::info!("wrote the plots into {}", figs.display());
    }
    Ok(())
}

fn run(m: &clap::ArgMatches) -> Result<Stats, Failure> {
    let cfg = config(m)?;
    if m.get_flag("print-config") {
        print!(
            "{}",
            toml::to_string(&cfg).map_err(|e| Failure(2, e.to_string()))?
        );
        return Ok(Stats::default());
    }
    let path = m.get_one::<PathBuf>("fmu").expect("required");
    let fmu = Fmu::load(path).map_err(|e| Failure(3, e.to_string()))?;
    log::info!("loaded {} ({})", fmu.name(), path.display());
    // Every name and start value of the config checked against the FMU before anyone connects;
    // the same instance tells the ground-station side the values in force.
    let refused = |e: HostError| Failure(3, format!("the FMU refused the configuration: {e}"));
    let mut check = Plant::start(&fmu, &cfg, cfg.sim.step, "check", false).map_err(refused)?;
    let signals = install_signals();
    let gcs = Gcs::start(&cfg, &mut check, signals.gcs_stats.clone()).map_err(|e| {
        let code = match e {
            StartError::Config(_) => 2,
            StartError::Fmu(_) => 3,
            StartError::System(_) => 5,
        };
        Failure(code, e.to_string())
    })?;
    check.finish().map_err(refused)?;
    let crane = gcs.as_ref().map(Gcs::crane).unwrap_or_default();
    let output = m.get_one::<PathBuf>("output").cloned();
    let plot = m.get_flag("plot");
    let mut save_error = None;
    let mut done = |n: u64, outcome: Outcome, rec: Option<Record>| {
        if let (Some(dir), Some(rec)) = (&output, rec) {
            let whole = matches!(outcome, Outcome::Completed | Outcome::Disarmed);
            if let Err(e) = save(dir, n, rec, plot && whole, &cfg) {
                log::error!("{e}");
                save_error = Some(e);
            }
        }
    };
    // The run(s); an FMU failure still ends the ground-station side cleanly (EMERGENCY).
    // Real time serves one run, --exit-when-done or not.
    let once = m.get_flag("exit-when-done");
    let record = output.is_some();
    let (mut stats, result) = match cfg.mode {
        Mode::Lockstep => {
            let server = Server::bind(&cfg).map_err(|e| Failure(5, e))?;
            serve(server, crane, signals, &fmu, once, record, &mut done)
        }
        Mode::Realtime => {
            let rt = Realtime::bind(&cfg).map_err(|e| Failure(5, e))?;
            serve(rt, crane, signals, &fmu, once, record, &mut done)
        }
    };
    let fmu_error = result.as_ref().err().map(|e| e.to_string());
    if let Some(g) = gcs {
        stats.gcs = g.finish(fmu_error);
    }
    if let Err(e) = result {
        print_stats(m.get_flag("log-json"), &stats);
        return Err(Failure(4, e.to_string()));
    }
    if let Some(e) = save_error {
        return Err(Failure(1, e));
    }
    Ok(stats)
}

/// The run loop of either mode with the ground-station handle and the process's tokens: its
/// stats, and how it ended.
fn serve<L: Links>(
    mut lp: Loop<L>,
    crane: Crane,
    signals: &Signals,
    fmu: &Fmu,
    once: bool,
    record: bool,
    done: impl FnMut(u64, Outcome, Option<Record>),
) -> (Stats, Result<(), HostError>) {
    lp.crane = crane;
    lp.stop = signals.stop.clone();
    lp.stats_request = signals.stats.clone();
    let r = lp.serve(fmu, once, record, done);
    (lp.stats, r)
}

/// The final stats on stderr: plain text, or one JSON log record with `--log-json` (so that
/// every line of stderr is one).
fn print_stats(json: bool, stats: &Stats) {
    if json {
        log::info!("stats:\n{stats}");
    } else {
        eprint!("{stats}");
    }
}

fn main() -> ExitCode {
    let m = command().get_matches();
    let json = m.get_flag("log-json");
    crane_bridge::logging::init(json);
    match run(&m) {
        Ok(stats) => {
            if !m.get_flag("print-config") {
                print_stats(json, &stats);
                if let Some(p) = m.get_one::<PathBuf>("stats") {
                    let text = serde_json::to_string_pretty(&stats).expect("stats serialise");
                    if let Err(e) = crane_bridge::atomic::write(p, text.as_bytes()) {
                        log::error!("crane-bridge: {}: {e}", p.display());
                        return ExitCode::from(1);
                    }
                }
            }
            ExitCode::SUCCESS
        }
        Err(Failure(code, why)) => {
            if json {
                log::error!("crane-bridge: {why}");
            } else {
                eprintln!("crane-bridge: {why}");
            }
            ExitCode::from(code)
        }
    }
}
