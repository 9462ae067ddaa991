//! Criterion benchmarks of the spatial model (docs/spatial.md): one right-hand side of the 16
//! states and one 10 ms advance (one fixed Dormand–Prince step, six right-hand sides), in the
//! middle of a 40° gust's response where every term is non-zero. Figures: docs/spatial.md §7.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use crane_model::spatial::{self, deg, SpatialSimulation};

fn bench(c: &mut Criterion) {
    let mut p = spatial::defaults();
    p.spatial.gust_direction = deg(40.0);
    p.spatial.airship_mass_y = 650.0;
    let mut sim = SpatialSimulation::new(p).unwrap();
    for _ in 0..2500 {
        sim.advance(0.01).unwrap();
    }
    let y = *sim.state();
    let inputs = Default::default();
    c.bench_function("spatial/rhs", |b| {
        b.iter(|| {
            sim.model()
                .derivative(black_box(&inputs), black_box(25.0), black_box(&y))
                .unwrap()
        })
    });
    // The right-hand side's parts: the forces (the stabiliser's dual pass and the limits), and
    // the accelerations (the Lagrange terms' dual pass and the block solve).
    c.bench_function("spatial/forces", |b| {
        b.iter(|| {
            sim.model()
                .forces(black_box(&inputs), black_box(25.0), black_box(&y))
        })
    });
    let (x, v) = (
        spatial::Vec8::from_fn(|i, _| y[i]),
        spatial::Vec8::from_fn(|i, _| y[8 + i]),
    );
    let tau = spatial::Vec8::from_fn(|i, _| if i < 4 { 10.0 } else { 0.0 });
    c.bench_function("spatial/accelerations", |b| {
        b.iter(|| {
            sim.model()
                .accelerations(black_box(&x), black_box(&v), black_box(&tau))
                .unwrap()
        })
    });
    // 100 s from rest in 10 ms advances: the average advance, with the statistics' tension
    // sample every 0.05 s that the cloned advance below mostly misses.
    let start = SpatialSimulation::new(p).unwrap();
    c.bench_function("spatial/scenario_100s", |b| {
        b.iter_batched_ref(
            || start.clone(),
            |s| {
                for _ in 0..10_000 {
                    s.advance(black_box(0.01)).unwrap();
                }
            },
            criterion::BatchSize::SmallInput,
        )
    });
    c.bench_function("spatial/advance_10ms", |b| {
        b.iter_batched_ref(
            || sim.clone(),
            |s| s.advance(black_box(0.01)).unwrap(),
            criterion::BatchSize::SmallInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
