//! The MPC's time per control update over the 800 N, 0.08 Hz gust (140 s at 10 ms, the full
//! model): p50, p99 and the largest, and how many updates needed the QP solver (the others took
//! the unconstrained optimum). Figures: docs/control.md §10.
//!
//!     cargo run --release -p crane-model --example mpc_solve_times

use std::time::Instant;

use crane_model::control::stabiliser::Stabiliser;
use crane_model::control::Law;
use crane_model::{Params, Simulation, Variant};

fn main() {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.gust.amplitude = 800.0;
    p.gust.frequency = 0.08;
    p.gust.t0 = 60.0;
    p.control.law = Law::Mpc;
    let mut sim = Simulation::new(p).expect("the defaults are valid");
    let mut st = Stabiliser::new(sim.model(), 0.0).expect("the MPC's design");
    let (mut times, mut solved) = (Vec::new(), 0);
    for _ in 0..14_000 {
        sim.advance(0.01).expect("the run");
        let (y, l) = (*sim.state(), sim.reeling().l);
        let start = Instant::now();
        st.update(sim.model(), &y, l).expect("an update");
        times.push(start.elapsed().as_secs_f64() * 1e6);
        solved += usize::from(st.sample().iterations > 0);
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((times.len() - 1) as f64 * q) as usize];
    println!(
        "MPC update over {} samples: p50 {:.1} us, p99 {:.1} us, max {:.1} us; QP solved in {} \
         ({:.1} %), fallbacks {}",
        times.len(),
        at(0.5),
        at(0.99),
        times[times.len() - 1],
        solved,
        100.0 * solved as f64 / times.len() as f64,
        st.counts().fallbacks
    );
}
