//! The stabilisers in time (docs/control.md §3, §7): a law switched on mid-run samples on its own
//! grid from the switch, a refused design changes nothing, hoisting under the scheduled LQR and
//! the MPC stays stable and within the limits over the hoist's whole range, and the guard keeps
//! the PD law's stroke.

use crane_model::control::Law;
use crane_model::{Params, Simulation, Variant};

fn params(law: Law) -> Params {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.control.law = law;
    p
}

#[test]
fn a_law_switched_on_mid_run_samples_from_the_switch() {
    let mut sim = Simulation::new(params(Law::Pd)).unwrap();
    for _ in 0..1003 {
        sim.advance(0.001).unwrap(); // t = 1.003 s: between the 10 ms grid's points
    }
    let mut p = *sim.params();
    p.control.law = Law::Lqr;
    sim.set_params(p).unwrap();
    // The first sample is taken at the switch; then every 10 ms from it.
    let first = sim.outputs().unwrap().control;
    assert_eq!(first.counts.updates, 1);
    assert_eq!(first.active, Some(Law::Lqr));
    let mut changes = Vec::new();
    let mut last = sim.outputs().unwrap().forces.fc;
    for k in 1..=40 {
        sim.advance(0.001).unwrap();
        let fc = sim.outputs().unwrap().forces.fc;
        if fc != last {
            changes.push(k);
        }
        last = fc;
    }
    assert_eq!(
        changes,
        vec![10, 20, 30, 40],
        "F_C changes 10, 20, ... ms after the switch"
    );
    assert_eq!(sim.outputs().unwrap().control.counts.updates, 5);
}

#[test]
fn a_refused_design_leaves_the_simulation_as_it_was() {
    let mut sim = Simulation::new(params(Law::LqrScheduled)).unwrap();
    for _ in 0..500 {
        sim.advance(0.01).unwrap();
    }
    let before = sim.clone();
    // Without the airship's position gain, F_C cannot stabilise the design model (docs/control.md §2).
    let mut p = *sim.params();
    p.control.kp_a = 0.0;
    let e = sim.set_params(p).unwrap_err().to_string();
    assert!(e.contains("ctrl.kpA"), "{e}");
    assert_eq!(sim, before);
    sim.advance(0.01).unwrap();
}

#[test]
fn hoisting_over_the_whole_range_under_the_sampled_laws_stays_within_the_limits() {
    for law in [Law::LqrScheduled, Law::Mpc] {
        for target in [2.0, 25.0] {
            let mut p = params(law);
            p.hoist.target = Some(target);
            p.gust.amplitude = 400.0;
            p.gust.frequency = 0.05;
            p.gust.t0 = 30.0;
            let mut sim = Simulation::new(p).unwrap();
            let (mut fc, mut xc, mut theta_late): (f64, f64, f64) = (0.0, 0.0, 0.0);
            for k in 0..12_000 {
                sim.advance(0.01).unwrap();
                let o = sim.planar_outputs().unwrap();
                fc = fc.max(o.forces.fc.abs());
                xc = xc.max(o.y[1].abs());
                if k >= 11_000 {
                    theta_late = theta_late.max(o.y[2].abs());
                }
            }
            let o = sim.planar_outputs().unwrap();
            assert_eq!(o.reel.l, target, "{law:?}");
            assert!(
                fc <= 300.0 && xc <= 1.6,
                "{law:?} to {target} m: {fc} N, {xc} m"
            );
            assert_eq!(o.control.counts.fallbacks, 0, "{law:?}");
            // 80 s after the gust the swing has died out (a stable closed loop at the new length).
            assert!(theta_late < 2e-3, "{law:?} to {target} m: {theta_late} rad");
        }
    }
}
