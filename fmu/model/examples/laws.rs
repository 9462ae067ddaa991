//! The stabilisers on the benchmark's 45 gusts: `cargo run --release -p crane-model --example
//! laws` prints, per law, how many cases keep the peak swing within 2°, the worst peak and its
//! ratio to the paper's PD (19.6°), and the peak force and stroke. `-- A f` runs one gust.
//! Overrides for tuning: LAWS=pd,lqr,lqr_scheduled,mpc Q="8 weights" R=.. H=.. S=..

use crane_model::control::Law;
use crane_model::{Params, Simulation, Variant};
use std::time::Instant;

/// The paper's PD without stroke guard: worst peak swing over the 45 cases, degrees.
const PAPER_PD_WORST: f64 = 19.6;

#[derive(Clone, Copy, Default)]
struct Peak {
    theta: f64,
    fc: f64,
    xc: f64,
    guarded: u64,
    fallbacks: u64,
    ms: f64,
}

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|s| s.parse().ok())
}

fn params(law: Law, amp: f64, f: f64) -> Params {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.gust.amplitude = amp;
    p.gust.frequency = f;
    p.gust.t0 = 60.0;
    p.control.law = law;
    if let Ok(q) = std::env::var("Q") {
        let v: Vec<f64> = q.split_whitespace().map(|s| s.parse().unwrap()).collect();
        p.control.q.copy_from_slice(&v);
    }
    if let Some(r) = env("R") {
        p.control.r = r;
    }
    if let Some(h) = env("H") {
        p.control.mpc_horizon = h;
    }
    if let Some(s) = env("S") {
        p.control.mpc_step = s;
    }
    if let Some(l) = env("L") {
        p.cable_length = l;
    }
    if let Some(t) = env::<f64>("HOIST") {
        p.hoist.target = Some(t);
    }
    p
}

fn run(law: Law, amp: f64, f: f64) -> Peak {
    let t = Instant::now();
    let mut sim = Simulation::new(params(law, amp, f)).unwrap();
    let mut k = Peak::default();
    for _ in 0..14000 {
        sim.advance(0.01).unwrap();
        let o = sim.planar_outputs().unwrap();
        k.theta = k.theta.max(o.y[2].abs().to_degrees());
        k.fc = k.fc.max(o.forces.fc.abs());
        k.xc = k.xc.max(o.y[1].abs());
    }
    let o = sim.planar_outputs().unwrap();
    k.guarded = o.control.counts.guarded;
    k.fallbacks = o.control.counts.fallbacks;
    k.ms = t.elapsed().as_secs_f64() * 1e3;
    k
}

fn laws() -> Vec<Law> {
    let all = [
        ("pd", Law::Pd),
        ("lqr", Law::Lqr),
        ("lqr_scheduled", Law::LqrScheduled),
        ("mpc", Law::Mpc),
    ];
    match std::env::var("LAWS") {
        Ok(s) => s
            .split(',')
            .filter_map(|n| all.iter().find(|(m, _)| *m == n).map(|x| x.1))
            .collect(),
        Err(_) => all.iter().map(|x| x.1).collect(),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() == 3 {
        let amp: f64 = args[1].parse().unwrap();
        let f: f64 = args[2].parse().unwrap();
        for law in laws() {
            let k = run(law, amp, f);
            println!(
                "{law:?}: peak theta {:.2} deg, |F_C| {:.0} N, |x_C| {:.3} m, guard {} fallbacks {}  {:.0} ms",
                k.theta, k.fc, k.xc, k.guarded, k.fallbacks, k.ms
            );
        }
        return;
    }
    let cases: Vec<(f64, f64)> = (0..9)
        .flat_map(|i| (0..5).map(move |j| (50.0 + 750.0 * i as f64 / 8.0, 0.02 + 0.02 * j as f64)))
        .collect();
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    println!(
        "{:<14} {:>6} {:>8} {:>6} {:>10} {:>7} {:>7} {:>9} {:>8} {:>8}",
        "law", "<=2deg", "worst", "ratio", "at", "|F_C|", "|x_C|", "fallback", "ms/run", "wall s"
    );
    for law in laws() {
        let t = Instant::now();
        let peaks: Vec<Peak> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|w| {
                    let cases = &cases;
                    s.spawn(move || {
                        (w..cases.len())
                            .step_by(threads)
                            .map(|i| (i, run(law, cases[i].0, cases[i].1)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            let mut all: Vec<(usize, Peak)> = handles
                .into_iter()
                .flat_map(|h| h.join().unwrap())
                .collect();
            all.sort_by_key(|x| x.0);
            all.into_iter().map(|x| x.1).collect()
        });
        let ok = peaks.iter().filter(|k| k.theta <= 2.0).count();
        let (wi, worst) = peaks
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.theta.total_cmp(&b.1.theta))
            .unwrap();
        let fc = peaks.iter().map(|k| k.fc).fold(0.0, f64::max);
        let xc = peaks.iter().map(|k| k.xc).fold(0.0, f64::max);
        let fb: u64 = peaks.iter().map(|k| k.fallbacks).sum();
        let ms = peaks.iter().map(|k| k.ms).sum::<f64>() / peaks.len() as f64;
        println!(
            "{:<14} {:>3}/45 {:>7.2}° {:>6.3} {:>4.0}N/{:.2} {:>5.0} N {:>5.3} m {:>9} {:>8.0} {:>8.1}",
            format!("{law:?}"),
            ok,
            worst.theta,
            worst.theta / PAPER_PD_WORST,
            cases[wi].0,
            cases[wi].1,
            fc,
            xc,
            fb,
            ms,
            t.elapsed().as_secs_f64()
        );
        if std::env::var("CASES").is_ok() {
            for (c, k) in cases.iter().zip(&peaks) {
                print!("{:.0}/{:.2}:{:.2} ", c.0, c.1, k.theta);
            }
            println!();
        }
    }
}
