//! One fmi2DoStep of 10 ms of the packaged CraneAirship.fmu, called natively through its C ABI
//! by the FMU host (the cost every master pays at least). Figures: docs/fmu.md.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};

use crane_bridge::fmu_host::{Fmu, Instance};
use crane_bridge::package::{build_library, default_fmu_path, write_fmu};

fn fmu_path() -> std::path::PathBuf {
    let path = std::env::var_os("CRANE_FMU").map_or_else(default_fmu_path, Into::into);
    if !path.exists() {
        write_fmu(&build_library().unwrap(), &path).unwrap();
    }
    path
}

/// Times stretches of the paper's 100 s scenario from its start (so that every step is a step
/// of the gust response; the re-initialisation is not timed): each step is `fmi2DoStep` of
/// 10 ms followed by `after`.
fn scenario_steps(
    c: &mut Criterion,
    name: &str,
    inst: &mut Instance,
    settings: &[(&str, f64)],
    mut after: impl FnMut(&mut Instance),
) {
    let mut k = 10_000u64;
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                if k == 10_000 {
                    inst.reset().unwrap();
                    for &(name, value) in settings {
                        inst.set_by_name(name, value).unwrap();
                    }
                    inst.setup_experiment(0.0, None).unwrap();
                    inst.enter_initialization_mode().unwrap();
                    inst.exit_initialization_mode().unwrap();
                    k = 0;
                }
                let n = left.min(10_000 - k);
                let start = std::time::Instant::now();
                for _ in 0..n {
                    inst.do_step(black_box(k as f64 * 0.01), 0.01).unwrap();
                    after(inst);
                    k += 1;
                }
                total += start.elapsed();
                left -= n;
            }
            total
        })
    });
}

fn bench(c: &mut Criterion) {
    let fmu = Fmu::load(&fmu_path()).unwrap();
    for (model, code) in [("reduced", 1.0), ("full", 2.0), ("reduced_consistent", 3.0)] {
        let mut inst = fmu.instantiate("bench", false).unwrap();
        scenario_steps(
            c,
            &format!("fmi2DoStep_10ms/{model}"),
            &mut inst,
            &[("model", code)],
            |_| {},
        );
        let vrs = inst
            .real_refs(&["airship.x", "cuboid.x", "cable.theta", "cable.delta"])
            .unwrap();
        let mut out = [0.0; 4];
        c.bench_function(&format!("fmi2GetReal_4/{model}"), |b| {
            b.iter(|| inst.get_real(black_box(&vrs), &mut out).unwrap())
        });
    }
    // What a master pays per step when it reads after each step: the planar outputs (the crane's
    // cables are then not computed), or one winch output too (they are).
    let mut inst = fmu.instantiate("bench-read", false).unwrap();
    let planar = inst
        .real_refs(&["airship.x", "airship.v", "airship.a"])
        .unwrap();
    let with_crane = inst
        .real_refs(&["airship.x", "airship.v", "winch[1].tension"])
        .unwrap();
    for (name, vrs) in [("planar_3", planar), ("with_winch_tension", with_crane)] {
        let mut out = [0.0; 3];
        scenario_steps(
            c,
            &format!("fmi2DoStep_10ms+fmi2GetReal_{name}/reduced"),
            &mut inst,
            &[("model", 1.0)],
            |inst| inst.get_real(&vrs, &mut out).unwrap(),
        );
    }
    // motion = spatial (docs/spatial.md §8): the 3-D model in a 40° gust, and a read of the
    // load's horizontal position after each step.
    let mut inst = fmu.instantiate("bench-spatial", false).unwrap();
    let spatial = [
        ("model", 2.0),
        ("motion", 2.0),
        ("gust.direction", 40f64.to_radians()),
    ];
    scenario_steps(c, "fmi2DoStep_10ms/spatial", &mut inst, &spatial, |_| {});
    let load = inst.real_refs(&["load.x", "load.y"]).unwrap();
    let mut out = [0.0; 2];
    scenario_steps(
        c,
        "fmi2DoStep_10ms+fmi2GetReal_load_xy/spatial",
        &mut inst,
        &spatial,
        |inst| inst.get_real(&load, &mut out).unwrap(),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
