//! The run statistics (`stats.*`, statistics.rs) against the same quantities taken from the
//! outputs of a run sampled every millisecond.

use crane_model::cdpm::TensionStatus;
use crane_model::control::Law;
use crane_model::statistics::{DEFAULT_BAND, TENSION_INTERVAL};
use crane_model::{Outputs, Params, Simulation, Statistics, Variant};

/// A hard gust on the full model: the swing leaves the 0.5° band and settles within the run.
fn scenario(law: Law) -> Params {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.gust.amplitude = 400.0;
    p.gust.frequency = 0.1;
    p.gust.t0 = 10.0;
    p.control.law = law;
    p
}

const HORIZON: f64 = 50.0;

/// The outputs (with the crane's cables) at t = k·h, k = 0 … HORIZON/h, and the statistics at
/// the end.
fn run(p: Params, h: f64) -> (Vec<Outputs>, Statistics) {
    let mut sim = Simulation::new(p).unwrap();
    let n = (HORIZON / h).round() as usize;
    let mut out = vec![sim.outputs().unwrap()];
    for _ in 0..n {
        sim.advance(h).unwrap();
        out.push(sim.outputs().unwrap());
    }
    (out, *sim.statistics())
}

fn peak(out: &[Outputs], f: impl Fn(&Outputs) -> f64) -> f64 {
    out.iter().map(|o| f(o).abs()).fold(0.0, f64::max)
}

/// (name, statistic, quantity at one instant).
type Peak = (&'static str, fn(&Statistics) -> f64, fn(&Outputs) -> f64);
const PEAKS: [Peak; 6] = [
    ("theta", |s| s.theta_peak, |o| o.y[2]),
    ("delta", |s| s.delta_peak, |o| o.y[3]),
    ("xA", |s| s.xa_peak, |o| o.y[0]),
    ("xC", |s| s.xc_peak, |o| o.y[1]),
    ("FA", |s| s.fa_peak, |o| o.forces.fa),
    ("FC", |s| s.fc_peak, |o| o.forces.fc),
];

/// With 1 ms advances every output instant is an observed point (the stepper's steps are longer
/// than 1 ms here, so each advance is one step): the running extrema are those of the samples
/// (to rounding, should an advance take two steps), the settling time lies between the last
/// sample outside the band and the next, and the tension statistics are those of the samples at
/// k · 50 ms.
#[test]
fn the_running_statistics_are_the_extrema_of_a_run_sampled_every_millisecond() {
    for law in [Law::Pd, Law::Lqr] {
        let (out, s) = run(scenario(law), 1e-3);
        for (name, stat, get) in PEAKS {
            let (a, b) = (stat(&s), peak(&out, get));
            assert!(b > 0.0, "{law:?} {name}: nothing moved");
            assert!(
                a >= b && a - b <= 1e-9 * b,
                "{law:?} {name}: running {a} vs sampled {b}"
            );
        }
        // θ leaves the band and settles before the horizon.
        let outside: Vec<usize> = (0..out.len())
            .filter(|&k| out[k].y[2].abs() > DEFAULT_BAND)
            .collect();
        let last = *outside.last().expect("the swing leaves the band");
        assert!(last + 1 < out.len(), "{law:?}: not settled");
        let (t0, t1) = (out[last].time, out[last + 1].time);
        assert!(
            t0 <= s.settling_time && s.settling_time <= t1,
            "{law:?}: settling {} not in [{t0}, {t1}]",
            s.settling_time
        );
        // Tensions: the samples at k · 50 ms.
        let every = (TENSION_INTERVAL / 1e-3).round() as usize;
        let grid: Vec<&Outputs> = out.iter().step_by(every).collect();
        assert_eq!(s.tension_samples, grid.len() as u64, "{law:?}");
        let margin = grid.iter().map(|o| o.crane.margin).fold(f64::NAN, f64::min);
        let tension = grid
            .iter()
            .flat_map(|o| o.crane.tension)
            .fold(f64::NAN, f64::min);
        // At a control instant (every 50 ms is one) the statistics see the force held up to it,
        // and the outputs the one held from it (docs/control.md §7): for a sampled law the
        // running minimum also holds the left-hand values, so it is at most the grid's.
        for (name, a, b) in [
            ("margin", s.margin_min, margin),
            ("tension", s.tension_min, tension),
        ] {
            if law == Law::Pd {
                assert!(
                    (a - b).abs() <= 1e-9 * b.abs(),
                    "{law:?} {name}: running {a} vs sampled {b}"
                );
            } else {
                assert!(
                    a <= b + 1e-9 * b.abs() && a >= 0.95 * b,
                    "{law:?} {name}: running {a} vs sampled {b}"
                );
            }
        }
        // The 50 ms grid misses the dips between its instants: measured 0.01 N under the PD law,
        // 10.6 N (3 %) under the LQR, whose held F_C jumps every 10 ms.
        let all = out.iter().map(|o| o.crane.margin).fold(f64::NAN, f64::min);
        assert!(
            s.margin_min >= 0.97 * all && s.margin_min - all < 0.05 * all,
            "{law:?}: {} vs {all}",
            s.margin_min
        );
        let ok = grid.iter().all(|o| o.crane.status == TensionStatus::Ok);
        assert_eq!(s.not_ok, !ok, "{law:?}");
        assert_eq!(s.status_worst == 0, ok, "{law:?}");
    }
}

/// With the studies' 10 ms advances the internal steps are the observed points: the extrema
/// agree with the millisecond samples' to 1e-5 and are never below the 10 ms samples'.
#[test]
fn with_10_ms_advances_the_extrema_agree_with_the_millisecond_samples() {
    let p = scenario(Law::Pd);
    let (fine, _) = run(p, 1e-3);
    let (coarse, s) = run(p, 1e-2);
    for (name, stat, get) in PEAKS {
        let (a, f, c) = (stat(&s), peak(&fine, get), peak(&coarse, get));
        assert!(
            a >= c * (1.0 - 1e-12),
            "{name}: {a} below the 10 ms samples' {c}"
        );
        assert!((a - f).abs() <= 1e-5 * f, "{name}: {a} vs 1 ms {f}");
    }
    assert_eq!(s.tension_samples, (HORIZON / TENSION_INTERVAL) as u64 + 1);
}

/// A new simulation starts its statistics afresh (from its initial point only); the band is a
/// tunable parameter.
#[test]
fn a_new_run_starts_empty_and_the_band_is_a_parameter() {
    let p = scenario(Law::Pd);
    let fresh = *Simulation::new(p).unwrap().statistics();
    assert_eq!(fresh.theta_peak, 0.0);
    assert_eq!(fresh.tension_samples, 1, "the initial point");
    let mut sim = Simulation::new(p).unwrap();
    for _ in 0..2000 {
        sim.advance(0.01).unwrap();
    }
    assert!(sim.statistics().theta_peak > 0.01);
    assert_eq!(*Simulation::new(p).unwrap().statistics(), fresh);
    // A wider band settles earlier.
    let settle = |band: f64| {
        let mut q = p;
        q.stats_band = band;
        let mut sim = Simulation::new(q).unwrap();
        for _ in 0..4000 {
            sim.advance(0.01).unwrap();
        }
        sim.statistics().settling_time
    };
    let (narrow, wide) = (settle(DEFAULT_BAND), settle(4.0 * DEFAULT_BAND));
    assert!(wide < narrow, "{wide} vs {narrow}");
    assert!(wide > p.gust.t0);
    // Without a gust θ never leaves the band.
    let mut q = p;
    q.gust.amplitude = 0.0;
    let mut sim = Simulation::new(q).unwrap();
    sim.advance(5.0).unwrap();
    assert_eq!(sim.statistics().settling_time, 0.0);
}
