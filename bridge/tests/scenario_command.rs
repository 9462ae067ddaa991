//! The scenario command end to end: the real binary, its CSV against the library, its PNGs.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use crane_bridge::scenario::{ENERGY_FIGURE, FIGURES, HOIST_FIGURES};
use crane_model::Enumerated;
use crane_model::{all_outputs, Params, Simulation, Variant};

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("crane-scenario-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn crane_scenario(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crane-scenario"))
        .args(args)
        .output()
        .unwrap()
}

fn last_row(csv: &Path) -> (Vec<String>, Vec<f64>, usize) {
    let (header, rows) = table(csv);
    let n = rows.len();
    (header, rows.last().unwrap().clone(), n)
}

/// The library's own outputs at the end of the same run.
fn library_final(params: Params, h: f64, steps: usize) -> crane_model::Outputs {
    let mut sim = Simulation::new(params).unwrap();
    for _ in 0..steps {
        sim.advance(h).unwrap();
    }
    sim.outputs().unwrap()
}

#[test]
fn paper_scenario_writes_csv_matching_the_library_and_its_figures() {
    let out = scratch("paper");
    let run = crane_scenario(&["--model", "both", "--out", out.to_str().unwrap()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    for variant in [Variant::Reduced, Variant::Full] {
        let csv = out.join(format!("scenario_{}.csv", variant.name()));
        assert!(stdout.contains(csv.to_str().unwrap()), "{stdout}");
        let (header, last, rows) = last_row(&csv);
        assert_eq!(rows, 10_001);
        assert_eq!(header[0], "time");
        assert_eq!(
            &header[1..],
            all_outputs().map(|o| o.name).collect::<Vec<_>>()
        );
        let want = library_final(
            Params {
                variant,
                ..Params::default()
            },
            0.01,
            10_000,
        );
        assert_eq!(last[0], want.time);
        for (o, got) in all_outputs().zip(&last[1..]) {
            // Shortest round-trip formatting: the values read back bit for bit.
            assert_eq!(*got, (o.get)(&want), "{} {}", variant.name(), o.name);
        }
    }
    for fig in &FIGURES {
        let path = out.join(fig.file);
        assert!(stdout.contains(path.to_str().unwrap()));
        common::assert_plot_png(&path);
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn scenario_files_and_options_set_parameters() {
    let out = scratch("file");
    std::fs::create_dir_all(&out).unwrap();
    let toml = out.join("case2.toml");
    std::fs::write(
        &toml,
        "models = [\"full\"]\nhorizon = 5.0\noutput_step = 0.05\n[parameters]\n\"cable.length\" = 8.0\n\"load.m\" = 120\n\"ctrl.craneInternal\" = false\n",
    )
    .unwrap();
    let json = out.join("case2.json");
    std::fs::write(
        &json,
        r#"{"models": ["full"], "horizon": 5.0, "output_step": 0.05, "parameters": {"cable.length": 8.0, "load.m": 120, "ctrl.craneInternal": false}}"#,
    )
    .unwrap();
    let mut want = Params {
        variant: Variant::Full,
        cable_length: 8.0,
        load_mass: 120.0,
        ..Params::default()
    };
    want.control.crane_internal = false;
    // The command line wins over the file.
    want.gust.amplitude = 300.0;
    let expected = library_final(want, 0.05, 100);
    for file in [&toml, &json] {
        let dir = out.join(file.extension().unwrap());
        let run = crane_scenario(&[
            "--scenario",
            file.to_str().unwrap(),
            "--gust.A",
            "300",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let (_, last, rows) = last_row(&dir.join("scenario_full.csv"));
        assert_eq!(rows, 101);
        assert_eq!(last[1], expected.y[0]);
        assert_eq!(
            last[all_outputs().position(|o| o.name == "force.FC").unwrap() + 1],
            0.0
        );
        assert!(!dir.join(FIGURES[0].file).exists());
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let out = scratch("bad");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--cable.length", "-3"], "cable.length = -3"),
        (vec!["--set", "no.such=1"], "unknown parameter 'no.such'"),
        (vec!["--model", "fast"], "unknown model 'fast'"),
        (vec!["--horizon", "0"], "horizon"),
        (vec!["--ctrl.sign", "2"], "ctrl.sign"),
        (
            vec!["--scenario", "/nonexistent/s.toml"],
            "/nonexistent/s.toml",
        ),
    ] {
        let mut all = args.clone();
        all.extend(["--out", o]);
        let run = crane_scenario(&all);
        assert_eq!(run.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote output");
    }
    let help = crane_scenario(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    for name in Params::names() {
        assert!(text.contains(name), "--help does not mention {name}");
    }
}

/// Runs crane-scenario with `args` on the library, the FMI 2.0 FMU and the FMI 3.0 FMU (the
/// same binary, its version detected from its modelDescription.xml), each into its own
/// directory under `out`; returns the three directories.
fn on_every_engine(out: &Path, args: &[&str]) -> [PathBuf; 3] {
    let (fmu, fmu3) = (common::packaged_fmu(), common::packaged_fmu3());
    let dirs = [out.join("lib"), out.join("fmu"), out.join("fmu3")];
    for (dir, extra) in dirs.iter().zip([
        vec![],
        vec!["--fmu", fmu.to_str().unwrap()],
        vec!["--fmu", fmu3.to_str().unwrap()],
    ]) {
        let mut all = args.to_vec();
        all.extend(["--out", dir.to_str().unwrap()]);
        all.extend(extra);
        let run = crane_scenario(&all);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    dirs
}

#[test]
fn the_fmu_engine_gives_the_library_results_bit_for_bit() {
    // Either archive: the FMI 2.0 one and the FMI 3.0 one (the same binary, its version
    // detected from its modelDescription.xml).
    let out = scratch("engines");
    let [lib_dir, fmu_dir, fmu3_dir] = on_every_engine(
        &out,
        &[
            "--model",
            "all",
            "--horizon",
            "30",
            "--no-plots",
            "--cable.length",
            "8",
        ],
    );
    for &v in Variant::ALL {
        let name = format!("scenario_{}.csv", v.name());
        let a = std::fs::read(lib_dir.join(&name)).unwrap();
        let b = std::fs::read(fmu_dir.join(&name)).unwrap();
        assert!(a == b, "{name} differs between the library and the FMU");
        let c = std::fs::read(fmu3_dir.join(&name)).unwrap();
        assert!(
            a == c,
            "{name} differs between the library and the FMI 3.0 FMU"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// motion = spatial in the scenario command: a 40° gust on the full model gives y motion, the
/// three spatial figures, a load path along 40° (m_Ay = m_Ax: the response is the axial one
/// rotated, so y_L = x_L tan 40° to 1e-9 of the path's extent), and the same CSV bit for bit
/// through the FMI 2.0 and the FMI 3.0 FMU as through the library.
#[test]
fn a_spatial_scenario_draws_the_path_from_above_and_both_engines_agree() {
    let out = scratch("spatial");
    let [lib_dir, fmu_dir, fmu3_dir] = on_every_engine(
        &out,
        &[
            "--model",
            "full",
            "--motion",
            "spatial",
            "--gust.direction",
            "0.6981317007977318",
            "--horizon",
            "60",
        ],
    );
    for fig in [
        "spatial_phi.png",
        "spatial_airship_y.png",
        "spatial_load_path.png",
    ] {
        assert!(lib_dir.join(fig).is_file(), "{fig}");
    }
    let a = std::fs::read(lib_dir.join("scenario_full.csv")).unwrap();
    let b = std::fs::read(fmu_dir.join("scenario_full.csv")).unwrap();
    assert!(
        a == b,
        "the spatial run differs between the library and the FMU"
    );
    let c = std::fs::read(fmu3_dir.join("scenario_full.csv")).unwrap();
    assert!(
        a == c,
        "the spatial run differs between the library and the FMI 3.0 FMU"
    );
    let t = table(&lib_dir.join("scenario_full.csv"));
    let (x, y) = (column(&t, "load.x"), column(&t, "load.y"));
    let extent = x
        .iter()
        .zip(&y)
        .map(|(x, y)| x.hypot(*y))
        .fold(0.0, f64::max);
    assert!(extent > 0.5, "{extent}");
    let tan = 40f64.to_radians().tan();
    let worst = x
        .iter()
        .zip(&y)
        .map(|(x, y)| (y - x * tan).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-9 * extent, "{worst} of {extent}");
    let _ = std::fs::remove_dir_all(&out);
}

/// A CSV file as (header, rows).
fn table(csv: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn column(t: &(Vec<String>, Vec<Vec<f64>>), name: &str) -> Vec<f64> {
    let j = t.0.iter().position(|c| c == name).unwrap();
    t.1.iter().map(|r| r[j]).collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

const LOADING: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/loading.toml");

#[test]
fn the_loading_scenario_lowers_the_load_identically_through_both_engines() {
    let fmu = common::packaged_fmu();
    let out = scratch("loading");
    let (lib_dir, fmu_dir) = (out.join("lib"), out.join("fmu"));
    let mut stdout = String::new();
    for (dir, extra) in [
        (&lib_dir, vec![]),
        (&fmu_dir, vec!["--fmu", fmu.to_str().unwrap(), "--no-plots"]),
    ] {
        let mut args = vec!["--scenario", LOADING, "--out", dir.to_str().unwrap()];
        args.extend(extra);
        let run = crane_scenario(&args);
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        if stdout.is_empty() {
            stdout = String::from_utf8_lossy(&run.stdout).into_owned();
        }
    }
    let cases = ["stabilised", "unstabilised", "no_swing_feedback", "free"];
    let mut files: Vec<String> = cases
        .iter()
        .map(|c| format!("scenario_{c}_full.csv"))
        .collect();
    files.push("energy_free_full.csv".into());
    for name in &files {
        let a = std::fs::read(lib_dir.join(name)).unwrap();
        let b = std::fs::read(fmu_dir.join(name)).unwrap();
        assert!(a == b, "{name} differs between the library and the FMU");
        assert!(stdout.contains(lib_dir.join(name).to_str().unwrap()));
    }

    // l(t): held at 15 m until the command at 5 s, 25 m at the end, at most 0.5 m/s.
    let loaded: Vec<_> = cases[..3]
        .iter()
        .map(|c| table(&lib_dir.join(format!("scenario_{c}_full.csv"))))
        .collect();
    for t in &loaded {
        let (time, l, l_dot) = (
            column(t, "time"),
            column(t, "cable.l"),
            column(t, "cable.lDot"),
        );
        assert_eq!(time.len(), 10_001);
        for (t, l) in time.iter().zip(&l) {
            if *t <= 5.0 {
                assert_eq!(*l, 15.0, "t = {t}");
            }
        }
        assert!((l[l.len() - 1] - 25.0).abs() < 1e-12, "{}", l[l.len() - 1]);
        assert!((max_abs(&l_dot) - 0.5).abs() < 1e-12, "{}", max_abs(&l_dot));
        // Cruising from 7 s to 25 s, braked onto 25 m by 27 s.
        assert!((l_dot[1500] - 0.5).abs() < 1e-12 && l[2700] == 25.0);
    }

    // The swing. The brief expected the stabiliser to reduce max |θ|; in this model it does
    // not: the PD law holds the cuboid (x_C) against the gust-driven airship, which drives the
    // pendulum's suspension point, while with F_C = 0 the cuboid slides and isolates the load
    // (the paper's fixed-length scenario shows the same: 0.0412 rad against 0.0115 rad).
    // Measured: stabilised 4.777e-2 rad, F_C = 0 9.040e-3 rad, θ/δ gains 0 4.643e-2 rad.
    let theta: Vec<f64> = loaded
        .iter()
        .map(|t| max_abs(&column(t, "cable.theta")))
        .collect();
    let x_c: Vec<f64> = loaded
        .iter()
        .map(|t| max_abs(&column(t, "cuboid.x")))
        .collect();
    for (got, want) in theta.iter().zip([4.777e-2, 9.040e-3, 4.643e-2]) {
        assert!(
            (got / want - 1.0).abs() < 1e-3,
            "max |theta| {got} against {want}"
        );
    }
    assert!(theta[0] > theta[1] && theta[0] > theta[2], "{theta:?}");
    assert!(
        x_c[0] < 0.5 * x_c[1],
        "the stabiliser holds the cuboid: {x_c:?}"
    );
    for (c, th) in cases.iter().zip(&theta) {
        assert!(stdout.contains(&format!("case {c} (full model): max |theta| = {th:.4e}")));
    }

    // The free run's energy balance against E0 − E_eq, E_eq = V at rest at l0 = G_rr(l0).
    let rest = Simulation::new(Params {
        variant: Variant::Full,
        ..Params::default()
    })
    .unwrap()
    .outputs()
    .unwrap();
    assert!(
        (rest.potential + 7737.64).abs() < 0.01,
        "{}",
        rest.potential
    );
    let free = table(&lib_dir.join("scenario_free_full.csv"));
    let e0 = column(&free, "energy.T")[0] + column(&free, "energy.V")[0];
    let above = e0 - rest.potential;
    assert!((above - 10.2404).abs() < 1e-4, "{above}");
    let l = column(&free, "cable.l");
    assert!((l[l.len() - 1] - 22.0).abs() < 1e-12);
    let energy = table(&lib_dir.join("energy_free_full.csv"));
    let residual = max_abs(&column(&energy, "residual"));
    // Measured: 2.9e-10 J = 2.8e-11 of E0 − E_eq at the 10 ms output step.
    assert!(residual < 1e-9 * above, "residual {residual} J");
    assert!(stdout.contains("energy balance, case free (full model)"));

    for fig in FIGURES.iter().chain(&HOIST_FIGURES) {
        let path = lib_dir.join(fig.file);
        assert!(stdout.contains(path.to_str().unwrap()), "{}", fig.file);
        common::assert_plot_png(&path);
    }
    common::assert_plot_png(&lib_dir.join(ENERGY_FIGURE));
    assert!(!fmu_dir.join(ENERGY_FIGURE).exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_timed_commands_are_refused_with_their_reason() {
    let out = scratch("timed");
    std::fs::create_dir_all(&out).unwrap();
    let result = out.join("result");
    for (k, (at, needle)) in [
        (
            "t = 5.0\nset = { \"no.such\" = 1.0 }",
            "timed command at t = 5 s: 'no.such' is neither a tunable parameter",
        ),
        (
            "t = 5.0\nset = { \"cable.length\" = 20.0 }",
            "timed command at t = 5 s: parameter 'cable.length' is not tunable",
        ),
        (
            "t = 5.003\nset = { \"hoist.target\" = 25.0 }",
            "timed command at t = 5.003 s: t is not on the communication grid",
        ),
        (
            "t = 50.0\nset = { \"in.hoistRate\" = 0.5 }",
            "timed command at t = 50 s: t is after the horizon (10 s)",
        ),
        (
            "t = 1.0\nset = { \"in.hoistRate\" = \"fast\" }",
            "input in.hoistRate: 'fast' is not a finite number",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let file = out.join(format!("bad{k}.toml"));
        std::fs::write(
            &file,
            format!("horizon = 10.0\n[[cases]]\nname = \"c\"\n[[cases.at]]\n{at}\n"),
        )
        .unwrap();
        let run = crane_scenario(&[
            "--scenario",
            file.to_str().unwrap(),
            "--out",
            result.to_str().unwrap(),
        ]);
        assert_eq!(run.status.code(), Some(2), "{at}");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            err.contains(&format!("case 'c': {needle}")) || err.contains(needle),
            "{at}: {err}"
        );
        assert!(!result.exists(), "{at} wrote output");
    }
    let _ = std::fs::remove_dir_all(&out);
}
