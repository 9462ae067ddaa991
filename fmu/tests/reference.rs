//! Trajectories at the default solver settings against the reference CSVs (MODEL.md §7).

mod common;

use common::{max_abs, run, Table};
use crane_fmu::model::{Outputs, Params, Variant};

/// A compared column: reference name, our value, bound relative to the reference's peak.
type Column = (&'static str, fn(&Outputs) -> f64, f64);

/// Runs the 100 s gust scenario with 10 ms communication steps (as an FMU master does) and
/// checks every reference row (every 0.1 s) within the bounds.
fn check_against(variant: Variant, file: &str) -> Vec<Outputs> {
    let out = run(
        Params {
            variant,
            ..Params::default()
        },
        0.01,
        10_000,
    );
    let reference = Table::read(file);
    assert_eq!(reference.rows.len(), 1001);
    let columns: [Column; 6] = [
        ("x_A", |o| o.y[0], 1e-8),
        ("x_C", |o| o.y[1], 1e-8),
        ("theta", |o| o.y[2], 1e-8),
        ("delta", |o| o.y[3], 1e-7),
        ("F_A", |o| o.forces.fa, 1e-8),
        ("F_C", |o| o.forces.fc, 1e-8),
    ];
    let times = reference.column("time");
    for (k, t) in times.iter().enumerate() {
        assert!((out[10 * k].time - t).abs() < 1e-9);
    }
    for (name, get, bound) in columns {
        let want = reference.column(name);
        let got: Vec<f64> = (0..want.len()).map(|k| get(&out[10 * k])).collect();
        let err = max_abs(got.iter().zip(&want).map(|(a, b)| a - b));
        let scale = max_abs(want.iter().copied());
        println!(
            "{file} {name}: max error {:.3e} of max {scale:.3e} ({:.2e} relative)",
            err,
            err / scale
        );
        assert!(
            err <= bound * scale,
            "{file} {name}: {err:e} > {bound:e} x {scale:e}"
        );
    }
    let gust = reference.column("F_gust");
    for (k, g) in gust.iter().enumerate() {
        assert!((out[10 * k].forces.gust - g).abs() <= 1e-9 * 200.0);
    }
    out
}

fn at(out: &[Outputs], t: f64) -> &Outputs {
    &out[(t * 100.0).round() as usize]
}

/// A checkpoint of MODEL.md §7 (printed to 10 significant digits) within the trajectory bounds.
fn checkpoint(o: &Outputs, x: [f64; 4], scale: [f64; 4]) {
    for i in 0..4 {
        let bound = if i == 3 { 1e-7 } else { 1e-8 } * scale[i];
        assert!(
            (o.y[i] - x[i]).abs() <= bound + 5e-10 * x[i].abs(),
            "t={} component {i}: {} vs {}",
            o.time,
            o.y[i],
            x[i]
        );
    }
}

#[test]
fn paper_reduced_model_matches_reference() {
    let out = check_against(Variant::Reduced, "default_reduced.csv");
    checkpoint(
        at(&out, 30.0),
        [
            -8.512125338e-01,
            -3.232005804e-01,
            -3.844193184e-02,
            -3.653622484e-05,
        ],
        [1.28, 0.324, 0.0412, 4.11e-5],
    );
}

#[test]
fn full_model_matches_reference_and_checkpoints() {
    let out = check_against(Variant::Full, "default_full.csv");
    let scale = [1.28, 0.324, 0.0412, 4.11e-5];
    checkpoint(
        at(&out, 10.0),
        [
            -2.070464333e-01,
            1.762362839e-02,
            2.503234247e-03,
            1.559921342e-06,
        ],
        scale,
    );
    checkpoint(
        at(&out, 30.0),
        [
            -8.512257573e-01,
            -3.230574273e-01,
            -3.840301967e-02,
            -3.761800344e-05,
        ],
        scale,
    );
    checkpoint(
        at(&out, 50.0),
        [
            3.007241720e-02,
            3.903913222e-03,
            -1.705257763e-03,
            -3.770215416e-06,
        ],
        scale,
    );
    // The expected behaviour of §7: peaks and settling.
    let peak = |f: fn(&Outputs) -> f64| max_abs(out.iter().map(f));
    assert!((peak(|o| o.y[1]) - 0.324).abs() < 5e-4);
    assert!((peak(|o| o.y[2]) - 0.0412).abs() < 5e-5);
    assert!((peak(|o| o.y[3]) - 4.11e-5).abs() < 5e-8);
    assert!((peak(|o| o.forces.fa) - 274.0).abs() < 0.5);
    assert!((peak(|o| o.forces.fc) - 28.6).abs() < 0.05);
    let settled = out.iter().filter(|o| o.time >= 61.0);
    for o in settled {
        assert!(
            o.y[0].abs() < 0.01 && o.y[1].abs() < 0.01 && o.y[2].abs() < 1e-3,
            "t={}",
            o.time
        );
    }
}

#[test]
fn consistent_reduction_matches_reference() {
    check_against(Variant::ReducedConsistent, "default_reduced_consistent.csv");
}
