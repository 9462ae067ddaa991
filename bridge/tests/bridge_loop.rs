//! The bridge's full loop, driving the real binaries over loopback: crane-bridge hosting the
//! packaged FMU, airship-autopilot flying the airship law over PX4's simulator protocol, and
//! gust-source on the weather endpoint. Ports are ephemeral (read from the bridge's log).

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use common::{
    packaged_fmu, packaged_fmu3, read_csv, read_stats, run_standin, start_bridge,
    start_bridge_with, Scratch,
};
use crane_bridge::fmu_host::Fmu;
use crane_model::actuation::ricker;
use crane_model::Params;

const AUTOPILOT: &str = env!("CARGO_BIN_EXE_airship-autopilot");
const GUST_SOURCE: &str = env!("CARGO_BIN_EXE_gust-source");

/// What every loop here shares: an ephemeral port, ODOMETRY for the autopilot's float position
/// and velocity, and a first reply that may take up to 2 s (a loaded machine) without
/// zero-thrust start-up steps, so runs are deterministic.
macro_rules! loop_base {
    () => {
        "[sim]\nstartup_wait = 2.0\n[autopilot]\nlisten = \"127.0.0.1:0\"\n[sensors]\nodometry_rate = 250.0\n"
    };
}

/// The paper's scenario with the airship law in the autopilot and the Ricker gust coming over
/// the autopilot link in direct-force mode, one sample per step.
const LOOP: &str = concat!(
    loop_base!(),
    "[weather]\nfrom_autopilot = true\nmode = \"force\"\n"
);

fn os<S: AsRef<OsStr> + ?Sized>(s: &S) -> &OsStr {
    s.as_ref()
}

/// One lockstep run of the bridge with the stand-in; returns the run's CSV and the stats.
fn lockstep_run(
    dir: &Path,
    config: &Path,
    autopilot_args: &[&str],
) -> (PathBuf, serde_json::Value) {
    lockstep_run_with(&packaged_fmu(), dir, config, autopilot_args)
}

/// [`lockstep_run`] hosting the archive `fmu`.
fn lockstep_run_with(
    fmu: &Path,
    dir: &Path,
    config: &Path,
    autopilot_args: &[&str],
) -> (PathBuf, serde_json::Value) {
    let (mut bridge, stats) = start_bridge_with(fmu, config, dir, &["--exit-when-done"]);
    let addr = bridge
        .address("autopilot link listening on tcp")
        .to_string();
    let mut args = vec![
        os("--connect"),
        os(&addr),
        os("--config"),
        config.as_os_str(),
    ];
    args.extend(autopilot_args.iter().map(os));
    let (code, err) = run_standin(AUTOPILOT, &args);
    assert_eq!(code, 0, "airship-autopilot failed:\n{err}");
    let (code, log) = bridge.wait();
    assert_eq!(code, 0, "crane-bridge failed:\n{log}");
    let stats = read_stats(&stats);
    (dir.join("run_1.csv"), stats)
}

/// The same scenario with everything inside the FMU (internal airship law, its own Ricker
/// gust), stepped at the bridge's 4 ms: the named columns at every step, t = 0 included.
fn internal_run(names: &[&str], steps: usize) -> Vec<Vec<f64>> {
    let fmu = Fmu::load(&packaged_fmu()).unwrap();
    let mut inst = fmu.instantiate("internal", false).unwrap();
    inst.setup_experiment(0.0, None).unwrap();
    inst.enter_initialization_mode().unwrap();
    inst.exit_initialization_mode().unwrap();
    let vrs = inst.real_refs(names).unwrap();
    let mut rows = Vec::with_capacity(steps + 1);
    let mut v = vec![0.0; names.len()];
    for k in 0..=steps {
        if k > 0 {
            inst.do_step((k - 1) as f64 * 0.004, 0.004).unwrap();
        }
        inst.get_real(&vrs, &mut v).unwrap();
        rows.push(v.clone());
    }
    rows
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// The zero-order hold bound: the autopilot's force is computed from the state at the start of
/// each 4 ms step and held, and so is the gust sample; on average the inputs lag by h/2. A
/// response delayed by h/2 differs by at most (h/2)·max|q̇|; the lag also acts inside the
/// feedback loop (the delayed force changes the state it is computed from), for which we allow
/// a factor 2: |Δq| ≤ h·max|q̇| over the run. At 250 Hz that is 0.14 % (x_A) to 0.25 % (δ) of
/// each peak.
#[test]
fn lockstep_loop_matches_the_internal_run_within_the_zero_order_hold_bound_and_repeats_exactly() {
    let scratch = Scratch::new("loop");
    let config = scratch.file("loop.toml", LOOP);
    let first = scratch.0.join("first");
    let second = scratch.0.join("second");
    std::fs::create_dir_all(&first).unwrap();
    std::fs::create_dir_all(&second).unwrap();
    let (csv1, stats) = lockstep_run(&first, &config, &["--gust"]);
    let (csv2, _) = lockstep_run(&second, &config, &["--gust"]);
    assert_eq!(stats["steps"], 25_000);
    assert_eq!(stats["lockstep_timeouts"], 0);
    assert_eq!(
        stats["startup_steps"], 0,
        "the stand-in answers the first HIL_SENSOR"
    );
    assert_eq!(stats["messages_in"]["HIL_ACTUATOR_CONTROLS"], 25_000);
    assert_eq!(stats["messages_in"]["WIND_COV"], 25_000);
    eprintln!(
        "lockstep: 100 s simulated in {:.2} s wall, real-time factor {:.0}",
        stats["wall_seconds"].as_f64().unwrap(),
        stats["real_time_factor"].as_f64().unwrap()
    );
    // Two runs: the same bytes.
    assert!(
        std::fs::read(&csv1).unwrap() == std::fs::read(&csv2).unwrap(),
        "two lockstep runs gave different CSVs"
    );

    let (header, rows) = read_csv(&csv1);
    assert_eq!(rows.len(), 25_001);
    let pairs = [
        ("airship.x", "airship.v"),
        ("cuboid.x", "cuboid.v"),
        ("cable.theta", "cable.omega"),
        ("cable.delta", "cable.deltaDot"),
    ];
    let names: Vec<&str> = pairs.iter().flat_map(|(q, d)| [*q, *d]).collect();
    let internal = internal_run(&names, 25_000);
    let h = 0.004;
    for (j, (q, _)) in pairs.iter().enumerate() {
        let c = column(&header, q);
        let diff = rows
            .iter()
            .zip(&internal)
            .map(|(a, b)| (a[c] - b[2 * j]).abs())
            .fold(0.0, f64::max);
        let peak = internal.iter().map(|r| r[2 * j].abs()).fold(0.0, f64::max);
        let rate = internal
            .iter()
            .map(|r| r[2 * j + 1].abs())
            .fold(0.0, f64::max);
        let bound = h * rate;
        eprintln!(
            "{q}: max |Δ| {diff:.3e} ({:.3} % of the peak {peak:.3e}); bound h·max|q̇| {bound:.3e}",
            100.0 * diff / peak
        );
        assert!(diff <= bound, "{q}: {diff:e} > {bound:e}");
        assert!(
            diff < 0.01 * peak,
            "{q}: {diff:e} is not well under 1 % of {peak:e}"
        );
        // The external law really ran: the runs are not the same to rounding.
        assert!(diff > 1e-6 * peak, "{q}: suspiciously identical");
    }
    // The thruster force in the FMU is the autopilot's, not the internal law's.
    let fa = column(&header, "force.FA");
    assert!(rows.iter().map(|r| r[fa].abs()).fold(0.0, f64::max) > 250.0);
}

/// The bridge hosting the FMI 3.0 archive (its version detected from the XML) runs the same
/// lockstep loop as with the FMI 2.0 archive: the same binary underneath, so the same bytes
/// (every output of the FMU, the winch[k] array elements as FMI 2 scalar columns, same order).
#[test]
fn the_lockstep_loop_gives_the_same_csv_with_either_archive() {
    let scratch = Scratch::new("loop-fmi3");
    let config = scratch.file("loop.toml", LOOP);
    let (two, three) = (scratch.0.join("fmi2"), scratch.0.join("fmi3"));
    std::fs::create_dir_all(&two).unwrap();
    std::fs::create_dir_all(&three).unwrap();
    let (csv2, stats2) = lockstep_run_with(&packaged_fmu(), &two, &config, &["--gust"]);
    let (csv3, stats3) = lockstep_run_with(&packaged_fmu3(), &three, &config, &["--gust"]);
    assert_eq!(stats2["steps"], 25_000);
    assert_eq!(stats3["steps"], 25_000);
    let (a, b) = (std::fs::read(&csv2).unwrap(), std::fs::read(&csv3).unwrap());
    assert!(a == b, "the FMI 3.0 archive's run CSV differs");
    let (header, _) = read_csv(&csv3);
    assert!(header.iter().any(|h| h == "winch[3].tension"));
}

/// One lockstep run with the weather endpoint: the bridge, `gust-source` (with `gust_args`)
/// sending the whole series to it, then the stand-in autopilot flying the run; both stand-ins
/// and the bridge exit 0. Returns the bridge's stats.
fn weather_run(dir: &Path, config: &Path, gust_args: &[&str]) -> serde_json::Value {
    let (mut bridge, stats) = start_bridge(config, dir, &["--exit-when-done"]);
    let weather = bridge
        .address("weather endpoint listening on udp")
        .to_string();
    let autopilot = bridge
        .address("autopilot link listening on tcp")
        .to_string();
    let mut args = vec![os("--to"), os(&weather), os("--config"), config.as_os_str()];
    args.extend(gust_args.iter().map(os));
    let (code, err) = run_standin(GUST_SOURCE, &args);
    assert_eq!(code, 0, "gust-source failed:\n{err}");
    let (code, err) = run_standin(
        AUTOPILOT,
        &[
            os("--connect"),
            os(&autopilot),
            os("--config"),
            config.as_os_str(),
        ],
    );
    assert_eq!(code, 0, "airship-autopilot failed:\n{err}");
    let (code, log) = bridge.wait();
    assert_eq!(code, 0, "{log}");
    read_stats(&stats)
}

/// Drag-law mode: gust-source sends the Ricker profile as wind speeds (50 samples/s, the whole
/// series before the run starts); the bridge turns each into ½ ρ C_d A |v| v, which gives back
/// the Ricker force of the sample held at each step; the FMU's own gust is off. (An integration
/// test of the loop: the two directions of the drag law are each pinned to hand numbers in
/// gust.rs, and test_bridge_realtime.py checks the bridge's against ½ρC_dA v² written out.)
#[test]
fn drag_mode_with_gust_source_on_the_weather_endpoint_gives_the_ricker_force() {
    let scratch = Scratch::new("drag");
    let config = scratch.file(
        "drag.toml",
        concat!(
            loop_base!(),
            "[weather]\nlisten = \"127.0.0.1:0\"\nmode = \"drag\"\n"
        ),
    );
    let stats = weather_run(&scratch.0, &config, &[]);
    assert_eq!(
        stats["messages_in"]["WIND_COV"], 5001,
        "every sample arrived"
    );

    let (header, rows) = read_csv(&scratch.0.join("run_1.csv"));
    let gust = column(&header, "force.gust");
    let g = Params::default().gust;
    // Row k holds the input of step k − 1, at t = 0.004 (k − 1): the sample of 20 ms before.
    let mut worst: f64 = 0.0;
    for (k, r) in rows.iter().enumerate().skip(1) {
        let sample = ((k - 1) / 5) as f64 / 50.0;
        worst = worst.max((r[gust] - ricker(&g, sample)).abs());
    }
    eprintln!("drag mode: worst |F_gust − Ricker(held sample)| = {worst:.3e} N");
    // f32 wind speeds: relative 6e-8 on v, twice that on v².
    assert!(worst < 1e-4, "{worst}");
    // A plausible run: the airship moves as in the internal run (peaks within 2 %).
    let x = column(&header, "airship.x");
    let peak = rows.iter().map(|r| r[x].abs()).fold(0.0, f64::max);
    let internal = internal_run(&["airship.x"], 25_000);
    let want = internal.iter().map(|r| r[0].abs()).fold(0.0, f64::max);
    assert!((peak - want).abs() < 0.02 * want, "{peak} vs {want}");
}

/// motion = spatial through the whole loop: a weather station blows the Ricker gust at 40° off
/// the bow (drag mode, equal surge and sway areas), the stand-in autopilot holds the airship
/// along its axis only (no lateral thruster, as PX4's cloudship). The run's CSV shows the gust
/// force split cos 40° : sin 40° between the axes, the airship and the load moving sideways,
/// and the crane's stabiliser damping the swing in both planes.
#[test]
fn an_oblique_weather_gust_moves_the_airship_sideways_and_both_swings_are_damped() {
    let scratch = Scratch::new("oblique");
    let config = scratch.file(
        "oblique.toml",
        concat!(
            loop_base!(),
            "[weather]\nlisten = \"127.0.0.1:0\"\nmode = \"drag\"\n",
            "[fmu.parameters]\nmotion = 2\nmodel = 2\n"
        ),
    );
    weather_run(&scratch.0, &config, &["--direction", "40"]);

    let (header, rows) = read_csv(&scratch.0.join("run_1.csv"));
    let col = |name: &str| column(&header, name);
    let g = Params::default().gust;
    let (s, c) = 40f64.to_radians().sin_cos();
    // Row k holds the input of step k − 1: the sample of 20 ms before (as in drag mode above).
    // With equal areas the drag of the oblique wind is the Ricker force along 40°; f32 wind
    // components (relative 6e-8) move it by far less than 1e-4 N.
    let mut worst: f64 = 0.0;
    for (k, r) in rows.iter().enumerate().skip(1) {
        let f = ricker(&g, ((k - 1) / 5) as f64 / 50.0);
        worst = worst
            .max((r[col("force.gust")] - f * c).abs())
            .max((r[col("force.gustY")] - f * s).abs());
    }
    eprintln!("oblique: worst |F_gust − Ricker (cos 40°, sin 40°)| = {worst:.3e} N");
    assert!(worst < 1e-4, "{worst}");
    let t = col("time");
    let peak = |name: &str, from: f64, to: f64| {
        let k = col(name);
        rows.iter()
            .filter(|r| (from..to).contains(&r[t]))
            .map(|r| r[k].abs())
            .fold(0.0, f64::max)
    };
    for name in ["airship.y", "load.y"] {
        let p = peak(name, 0.0, 101.0);
        eprintln!("oblique: peak |{name}| = {p:.3} m");
        assert!(p > 0.1, "{name} {p}");
    }
    for name in ["cable.theta", "cable.phi"] {
        let (during, after) = (peak(name, 15.0, 45.0), peak(name, 80.0, 101.0));
        eprintln!("oblique: |{name}| peak {during:.4} rad in the gust, {after:.2e} rad after 80 s");
        assert!(during > 0.005, "{name} swung: {during}");
        assert!(after < 0.1 * during, "{name} damped: {after} vs {during}");
    }
}

/// The FMU host's errors through the binary: a clear message and exit code 3, no panic.
#[test]
fn fmu_host_errors_are_clear_messages_and_exit_code_3() {
    let scratch = Scratch::new("host-errors");
    let good = packaged_fmu();
    let zip_with = |name: &str, files: &[(&str, Vec<u8>)]| {
        let path = scratch.0.join(name);
        let mut z = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        for (entry, bytes) in files {
            z.start_file(*entry, zip::write::SimpleFileOptions::default())
                .unwrap();
            std::io::Write::write_all(&mut z, bytes).unwrap();
        }
        z.finish().unwrap();
        path
    };
    let mut archive = zip::ZipArchive::new(std::fs::File::open(&good).unwrap()).unwrap();
    let mut read = |entry: &str| {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut archive.by_name(entry).unwrap(), &mut v).unwrap();
        v
    };
    let xml = read("modelDescription.xml");
    let so = read("binaries/linux64/CraneAirship.so");
    let libm = std::fs::read("/lib/x86_64-linux-gnu/libm.so.6")
        .or_else(|_| std::fs::read("/usr/lib/x86_64-linux-gnu/libm.so.6"))
        .expect("a shared library without fmi2 symbols");
    let bad_config = scratch.file("bad.toml", "[fmu.parameters]\n\"cable.length\" = -5.0\n");
    let missing = scratch.0.join("missing.fmu");
    let no_xml = zip_with(
        "no_xml.fmu",
        &[("binaries/linux64/CraneAirship.so", so.clone())],
    );
    let wrong_platform = zip_with(
        "win.fmu",
        &[
            ("modelDescription.xml", xml.clone()),
            ("binaries/win64/CraneAirship.dll", so.clone()),
        ],
    );
    let no_symbols = zip_with(
        "no_symbols.fmu",
        &[
            ("modelDescription.xml", xml),
            ("binaries/linux64/CraneAirship.so", libm),
        ],
    );
    let cases: [(&Path, Option<&Path>, &str); 5] = [
        (&missing, None, "missing.fmu: No such file"),
        (&no_xml, None, "reading modelDescription.xml"),
        (&wrong_platform, None, "binaries/linux64/CraneAirship.so"),
        (&no_symbols, None, "missing function fmi2"),
        (&good, Some(&bad_config), "fmi2SetReal returned fmi2Error"),
    ];
    for (fmu, config, expect) in cases {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_crane-bridge"));
        cmd.arg("--fmu").arg(fmu).arg("--exit-when-done");
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{}: {err}", fmu.display());
        assert!(
            err.contains(expect),
            "{}: expected '{expect}' in: {err}",
            fmu.display()
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // A bad configuration is exit code 2, with the field named.
    let typo = scratch.file("typo.toml", "[sim]\nstep = 0.0045678\n");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_crane-bridge"))
        .arg("--fmu")
        .arg(&good)
        .arg("--config")
        .arg(&typo)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("sim.step"), "{err}");
}

/// One WIND frame (ardupilotmega: the direction the wind comes from, its speed), as a
/// weather station would send it: no time, so it applies at once.
fn wind_datagram(direction: f32, speed: f32) -> Vec<u8> {
    use mavlink::dialects::ardupilotmega::{MavMessage, WIND_DATA};
    let msg = MavMessage::WIND(WIND_DATA {
        direction,
        speed,
        speed_z: 0.0,
    });
    let mut bytes = Vec::new();
    let h = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut bytes, h, &msg).unwrap();
    bytes
}

/// docs/bridge.md, "Gust telemetry": samples belong to a run; each run starts from calm with
/// the samples that arrived since the previous one ended. Three runs of 50 steps in force mode
/// (the axis component of the wind is the force in N) on a 30° heading: a WIND sent before run 1
/// holds through run 1; run 2, with nothing sent, is calm (0 N exactly: with a weather source
/// the FMU's own gust is off); a WIND sent between runs 2 and 3 holds through run 3.
/// The axis component, written out: the wind blows towards direction + 180°, so along a heading
/// ψ it is −speed·cos(direction − ψ): from 150° at 7 m/s, −7·cos 120° = +3.5; from 0° at 4
/// m/s, −4·cos(−30°) = −2√3 = −3.4641.
#[test]
fn wind_samples_belong_to_the_run_they_arrived_before() {
    let scratch = Scratch::new("wind-runs");
    let config = scratch.file(
        "wind.toml",
        concat!(
            "[sim]\nstartup_wait = 2.0\nduration = 0.2\n[autopilot]\nlisten = \"127.0.0.1:0\"\n",
            "[site]\nheading = 30.0\n",
            "[weather]\nlisten = \"127.0.0.1:0\"\nmode = \"force\"\n"
        ),
    );
    let (mut bridge, stats) = start_bridge(&config, &scratch.0, &[]);
    let weather = bridge.address("weather endpoint listening on udp");
    let autopilot = bridge
        .address("autopilot link listening on tcp")
        .to_string();
    let station = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let fly = || {
        let (code, err) = run_standin(
            AUTOPILOT,
            &[
                os("--connect"),
                os(&autopilot),
                os("--config"),
                config.as_os_str(),
            ],
        );
        assert_eq!(code, 0, "airship-autopilot failed:\n{err}");
    };
    // On loopback the datagram is in the bridge's socket before the autopilot connects; the
    // bridge drains the socket before every step.
    station
        .send_to(&wind_datagram(150.0, 7.0), weather)
        .unwrap();
    fly();
    // Run 1 ended (the event, not a pause) before anything else is sent.
    bridge.line("run 1 completed");
    fly();
    bridge.line("run 2 completed");
    station.send_to(&wind_datagram(0.0, 4.0), weather).unwrap();
    fly();
    bridge.line("run 3 completed");
    bridge.signal(libc::SIGTERM);
    let (code, log) = bridge.wait();
    assert_eq!(code, 0, "{log}");
    assert_eq!(read_stats(&stats)["messages_in"]["WIND"], 2);
    for (run, want) in [(1, 3.5), (2, 0.0), (3, -2.0 * 3f64.sqrt())] {
        let (header, rows) = read_csv(&scratch.0.join(format!("run_{run}.csv")));
        assert_eq!(rows.len(), 51, "run {run}");
        let gust = column(&header, "force.gust");
        // Row k holds the input of step k − 1; f32 speed and direction: relative 1e-6.
        for (k, r) in rows.iter().enumerate().skip(1) {
            assert!(
                (r[gust] - want).abs() <= 1e-6 * 7.0,
                "run {run}, row {k}: F_gust {} N, want {want} N",
                r[gust]
            );
        }
    }
}
