//! The FMU's own time for the runs of sweep/bench.py, without fmpy or FMI: Simulation::new and
//! 60 s of 10 ms advances on the full model (gust at t0 = 20 s, amplitude 50 … 800 N in 24
//! steps), each run timed, the fastest of three repetitions of the whole set; and the cost of one
//! tension distribution (what the run statistics sample every 0.05 s).
//!
//!     cargo run --release -p crane-model --example run_time [-- RUNS HORIZON LAW]

use std::hint::black_box;
use std::time::Instant;

use crane_model::control::Law;
use crane_model::{Enumerated, Params, Simulation, Variant};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: usize = args.first().map_or(24, |a| a.parse().expect("RUNS"));
    let horizon: f64 = args.get(1).map_or(60.0, |a| a.parse().expect("HORIZON"));
    let law = args.get(2).map_or(Law::Pd, |a| {
        Law::from_code(a.parse().expect("LAW: a ctrl.law code")).expect("LAW: 1 … 4")
    });
    let steps = (horizon / 0.01).round() as usize;
    let mut best = f64::INFINITY;
    let mut samples = 0;
    for _ in 0..3 {
        let start = Instant::now();
        for k in 0..runs {
            let mut p = Params {
                variant: Variant::Full,
                ..Params::default()
            };
            p.gust.t0 = 20.0;
            p.gust.amplitude = 50.0 + 750.0 * k as f64 / (runs.max(2) - 1) as f64;
            p.control.law = law;
            let mut sim = Simulation::new(p).unwrap();
            for _ in 0..steps {
                sim.advance(0.01).unwrap();
            }
            samples = sim.statistics().tension_samples;
            black_box(sim.statistics());
        }
        best = best.min(start.elapsed().as_secs_f64() / runs as f64);
    }
    println!(
        "{runs} runs of {horizon} s in 10 ms advances ({steps} advances, law {}): {:.2} ms per run \
         (Simulation::new + advance, fastest of 3)",
        law.name(),
        best * 1e3
    );
    // One tension distribution, as the statistics sample it.
    let p = Params::default();
    let weight = p.crane_weight();
    let n = 20_000;
    let start = Instant::now();
    for k in 0..n {
        let x = 0.5 * (k as f64 / n as f64 - 0.5);
        black_box(p.crane.state(black_box(x), 0.1, 0.01, 50.0, weight));
    }
    let each = start.elapsed().as_secs_f64() / n as f64;
    println!(
        "one tension distribution: {:.2} µs; {samples} samples per run: {:.2} ms",
        each * 1e6,
        each * samples as f64 * 1e3
    );
}
