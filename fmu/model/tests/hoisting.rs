//! Hoisting (docs/hoisting.md): the code's closed forms against the derivation, trajectories
//! against the independent reference, and the checks of §7 (energy balance, momenta, the
//! identity at rest).

mod common;

use common::{max_abs, Table};
use crane_model::dynamics::Vec4;
use crane_model::hoisting::{self, Reeling};
use crane_model::params::Variant;
use crane_model::{Coefficients, CuboidEnergy, Enumerated, Model, Outputs, Params, Simulation};

/// The check data of fmu/model/derivation/hoisting.py: 200 random states per cuboid-energy
/// convention, the closed forms evaluated there in 30-digit arithmetic.
#[test]
fn closed_forms_equal_the_derivation_at_400_random_states() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/hoisting/terms.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut worst = [0.0f64; 9];
    let mut rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |name: &str| -> f64 { f[col(name)].parse().unwrap() };
        let params = Params {
            variant: Variant::Full,
            cuboid_energy: CuboidEnergy::from_name(f[0]).unwrap(),
            ..Params::default()
        };
        let model = Model::new(params).unwrap();
        let l = num("l");
        let c = Coefficients::at_length(&params, l);
        let reel = Reeling {
            l,
            l_dot: num("ldot"),
            l_ddot: num("lddot"),
        };
        let x = Vec4::new(0.0, 0.0, num("theta"), num("delta"));
        let v = Vec4::new(num("u_A"), num("u_C"), num("thetadot"), num("deltadot"));
        let acc = Vec4::new(num("a_A"), num("a_C"), num("thetaddot"), num("deltaddot"));
        let h = hoisting::h(&params, &c, &reel, &x, &v);
        let f_l = hoisting::drive_force(&params, &c, &reel, &x, &v, &acc);
        let (t_l, p_l) = hoisting::kinetic_and_momentum(&params, &c, &reel, &x, &v);
        let p = model.momenta_with(&c, &x, &v);
        let ours = [
            h[0],
            h[1],
            h[2],
            h[3],
            f_l,
            0.5 * v.dot(&p) + t_l,
            Model::potential_with(&c, &x),
            p[0] + p_l,
            p[1] + p_l,
        ];
        let names = ["H1", "H2", "H3", "H4", "F_l", "T", "V", "p_A", "p_C"];
        for (k, name) in names.iter().enumerate() {
            let want = num(name);
            let rel = (ours[k] - want).abs() / want.abs();
            worst[k] = worst[k].max(rel);
            assert!(rel <= 1e-12, "{name} at row {rows}: {} vs {want}", ours[k]);
        }
        rows += 1;
    }
    assert_eq!(rows, 400);
    println!("worst relative differences H1..p_C: {worst:?}");
}

/// One case of the independent reference (docs/hoisting-reference.md) in 10 ms communication
/// steps: the command, given at the communication point t = 5 s (and 25 s, 40 s for `rate`).
fn reference_run(case: &str, params: Params) -> Vec<Outputs> {
    let mut p = params;
    if case == "limit" {
        p.hoist.stored = 5.0;
    }
    if case == "limit" || case == "rate" {
        p.hoist.internal = false;
    }
    let mut sim = Simulation::new(p).unwrap();
    let mut out = vec![sim.outputs().unwrap()];
    for k in 1..=6000 {
        sim.advance(0.01).unwrap();
        let t = sim.time();
        let command = |sim: &mut Simulation, value: f64| {
            if p.hoist.internal {
                let mut q = *sim.params();
                q.hoist.target = Some(value);
                sim.set_params(q).unwrap();
            } else {
                let mut i = sim.inputs();
                i.hoist_rate = value;
                sim.set_inputs(i).unwrap();
            }
        };
        match (case, t) {
            ("lower", 5.0) => command(&mut sim, 25.0),
            ("raise", 5.0) => command(&mut sim, 8.0),
            ("limit", 5.0) => command(&mut sim, 0.5),
            ("rate", 5.0) => command(&mut sim, 0.3),
            ("rate", 25.0) => command(&mut sim, -0.4),
            ("rate", 40.0) => command(&mut sim, 0.0),
            _ => {}
        }
        // After the command: an output at a switching instant is the value just after it.
        if k % 5 == 0 {
            out.push(sim.outputs().unwrap());
        }
    }
    out
}

/// Every reference column within the trajectory bounds of fmu/model/tests/reference.rs, relative to the
/// column's peak: 1e-8 for the rigid coordinates, their rates and the forces, 1e-7 for δ, δ̇;
/// l, l̇, l̈ are exact piecewise polynomials in both (rounding only).
#[test]
fn trajectories_match_the_independent_reference() {
    type Get = fn(&Outputs) -> f64;
    let columns: [(&str, Get, f64); 18] = [
        ("x_A", |o| o.y[0], 1e-8),
        ("x_C", |o| o.y[1], 1e-8),
        ("theta", |o| o.y[2], 1e-8),
        ("delta", |o| o.y[3], 1e-7),
        ("x_A_dot", |o| o.y[4], 1e-8),
        ("x_C_dot", |o| o.y[5], 1e-8),
        ("theta_dot", |o| o.y[6], 1e-8),
        ("delta_dot", |o| o.y[7], 1e-7),
        ("l", |o| o.reel.l, 1e-13),
        ("l_dot", |o| o.reel.l_dot, 1e-12),
        ("l_ddot", |o| o.reel.l_ddot, 1e-12),
        ("F_A", |o| o.forces.fa, 1e-8),
        ("F_C", |o| o.forces.fc, 1e-8),
        ("hoist_force", |o| o.hoist_force, 1e-8),
        ("T", |o| o.kinetic, 1e-8),
        ("V", |o| o.potential, 1e-8),
        ("p_A", |o| o.p_a, 1e-8),
        ("p_C", |o| o.p_c, 1e-8),
    ];
    let mut cases = vec![];
    for case in ["lower", "raise", "limit", "rate"] {
        for variant in Variant::ALL {
            cases.push((case, *variant, CuboidEnergy::Paper));
        }
    }
    cases.push(("lower", Variant::Full, CuboidEnergy::Consistent));
    for (case, variant, energy) in cases {
        let suffix = match energy {
            CuboidEnergy::Paper => "",
            CuboidEnergy::Consistent => "_consistent",
        };
        let file = format!("hoisting/{case}_{}{suffix}.csv", variant.name());
        let reference = Table::read(&file);
        let params = Params {
            variant,
            cuboid_energy: energy,
            ..Params::default()
        };
        let out = reference_run(case, params);
        assert_eq!(reference.rows.len(), out.len(), "{file}");
        let times = reference.column("time");
        for (o, t) in out.iter().zip(&times) {
            assert!((o.time - t).abs() < 1e-9);
        }
        for (name, get, bound) in columns {
            let want = reference.column(name);
            let err = max_abs(out.iter().zip(&want).map(|(o, w)| get(o) - w));
            let scale = max_abs(want.iter().copied());
            println!(
                "{file} {name}: max error {err:.2e} of peak {scale:.3e} ({:.1e})",
                err / scale
            );
            assert!(
                err <= bound * scale,
                "{file} {name}: {err:e} > {bound:e} x {scale:e}"
            );
        }
    }
}

/// The free system of docs/hoisting.md §7.2–7.3: gains 0, k_e = 0, no gust, θ0 = 0.05,
/// δ0 = 1e-4, hoisting from t = 0.
fn free(energy: CuboidEnergy, target: f64) -> Params {
    let mut p = Params {
        variant: Variant::Full,
        cuboid_energy: energy,
        damping: 0.0,
        ..Params::default()
    }
    .open_loop();
    p.gust.amplitude = 0.0;
    p.initial[2] = 0.05;
    p.initial[3] = 1e-4;
    p.hoist.target = Some(target);
    // The bound is 1e-9 of the 10 J above equilibrium while the drive moves ~4000 J in or out:
    // the solver's tolerance must be well below 1e-12 of that.
    p.solver.tolerance = 1e-13;
    p
}

/// E(t) − E(0) equals the drive's work ∫ hoist.power dt (2-point Gauss–Legendre on 1 ms
/// intervals, whose nodes are never at a switching instant, where the power jumps), to 1e-9 of
/// E0 − E_eq; and p_A, p_C stay constant (x_A, x_C are cyclic and τ = 0).
#[test]
fn energy_balance_and_momenta_while_lowering_and_raising() {
    for energy in CuboidEnergy::ALL {
        for target in [22.0, 8.0] {
            let p = free(*energy, target);
            let mut sim = Simulation::new(p).unwrap();
            let o0 = sim.outputs().unwrap();
            let e0 = o0.kinetic + o0.potential;
            let e_eq = sim.model().coefficients().g_rr;
            let h = 1e-3;
            let node = 0.5 / 3f64.sqrt();
            let (mut work, mut worst, mut p_worst, mut p_scale) = (0.0, 0.0f64, 0.0f64, 0.0f64);
            for _ in 0..20_000 {
                let mut power = 0.0;
                for dt in [(0.5 - node) * h, 2.0 * node * h, (0.5 - node) * h] {
                    sim.advance(dt).unwrap();
                    power += sim.outputs().unwrap().hoist_power;
                }
                // The last sample is at the interval's end, not a node.
                let o = sim.outputs().unwrap();
                power -= o.hoist_power;
                work += 0.5 * h * power;
                worst = worst.max((o.kinetic + o.potential - e0 - work).abs());
                p_worst = p_worst.max(o.p_a.abs().max(o.p_c.abs()));
                p_scale = p_scale.max(p.airship_mass * o.y[4].abs() + p.cuboid_mass * o.y[5].abs());
            }
            let o = sim.outputs().unwrap();
            assert_eq!(o.reel.l, target, "the drive arrived");
            let rel = worst / (e0 - e_eq);
            println!(
                "{energy:?} 15 -> {target} m: energy residual {worst:.2e} J = {rel:.1e} of E0 - E_eq = {:.3} J \
                 (drive work {work:.1} J); |p_A|, |p_C| <= {p_worst:.1e} N s of {p_scale:.2} N s",
                e0 - e_eq
            );
            assert!(rel <= 1e-9, "{energy:?} {target}: {rel:e}");
            // From rest both momenta start at 0.
            assert!(
                p_worst <= 1e-9 * p_scale,
                "{energy:?} {target}: {p_worst:e}"
            );
        }
    }
}

/// docs/hoisting.md §7.5: the variants share H; they differ only through their own M and C.
#[test]
fn every_variant_adds_the_same_h() {
    let reel = Reeling {
        l: 18.0,
        l_dot: 0.4,
        l_ddot: -0.25,
    };
    let x = Vec4::new(0.3, -0.2, 0.1, 2e-4);
    let v = Vec4::new(0.5, -0.3, 0.05, -1e-4);
    let acc = Vec4::new(0.1, 0.2, -0.03, 1e-5);
    let tau = Vec4::new(100.0, 20.0, 0.0, 0.0);
    let p = Params::default();
    let c = Coefficients::at_length(&p, reel.l);
    let h = hoisting::h(&p, &c, &reel, &x, &v);
    for variant in Variant::ALL {
        let model = Model::new(Params {
            variant: *variant,
            ..p
        })
        .unwrap();
        let moving = model.residual(&c, &reel, &x, &v, &acc, &tau);
        let rest = Reeling {
            l: reel.l,
            ..Reeling::default()
        };
        let at_rest = model.residual(&c, &rest, &x, &v, &acc, &tau);
        for k in 0..4 {
            assert!(
                (moving[k] - at_rest[k] - h[k]).abs() <= 1e-12 * h[k].abs(),
                "{variant:?} row {k}"
            );
        }
    }
}

/// docs/hoisting.md §7.1: a drive that never moves changes nothing, bit for bit: the default
/// run equals runs with the target set to cable.length and with a zero rate input, every
/// output at every step.
#[test]
fn a_drive_at_rest_changes_nothing_bit_for_bit() {
    let base = Params::default();
    let mut target = base;
    target.hoist.target = Some(base.cable_length);
    let mut rate = base;
    rate.hoist.internal = false;
    let runs = [base, target, rate].map(|p| common::run(p, 0.01, 3000));
    for k in 0..runs[0].len() {
        for spec in crane_model::all_outputs() {
            let a = (spec.get)(&runs[0][k]).to_bits();
            for r in &runs[1..] {
                assert_eq!(a, (spec.get)(&r[k]).to_bits(), "{} at step {k}", spec.name);
            }
        }
    }
}

/// docs/hoisting.md §8: while the load is lowered 15 → 25 m, the crane carries the cuboid with
/// its drum, the load and the hanging cable, (m_C(t) + m_L + ρl) g: the same weight as at rest,
/// since the cable only moves from the drum to the hanging part. The eight tensions are those
/// of that constant weight at the cuboid's state, balance the wrench, and stay feasible.
#[test]
fn the_crane_carries_the_same_weight_while_lowering() {
    let p = Params::default();
    let weight = (p.cuboid_mass + p.load_mass + p.cable_rho * p.cable_length) * p.g;
    let out = reference_run("lower", p);
    let mut moving = 0;
    for o in &out {
        let hanging = o.cuboid_mass + p.load_mass + p.cable_rho * o.reel.l;
        assert!(
            (hanging * p.g - weight).abs() <= 1e-12 * weight,
            "t = {}",
            o.time
        );
        if o.reel.l_dot != 0.0 {
            moving += 1;
        }
        let want = p.crane.state(o.y[1], o.y[5], o.acc[1], o.forces.fc, weight);
        for k in 0..8 {
            let (a, b) = (o.crane.tension[k], want.tension[k]);
            assert!(
                (a - b).abs() <= 1e-9 * b.abs(),
                "t = {} cable {k}: {a} vs {b}",
                o.time
            );
        }
        assert!(
            o.crane.residual <= 1e-9,
            "t = {}: residual {}",
            o.time,
            o.crane.residual
        );
        assert_eq!(o.crane.status, want.status);
    }
    assert!(moving > 300, "the run hoists ({moving} rows moving)");
}

/// At the instant a ramp starts, l̇ = 0 but l̈ = ±a: the accelerations already carry H's n l̈
/// (docs/hoisting.md §4). Checked on a swinging, deformed state with the residual of the
/// fixed-length equations plus H written out: zero at the reported accelerations, and H is not.
#[test]
fn accelerations_at_the_start_of_a_ramp_carry_h() {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.initial = [0.1, -0.05, 0.05, 1e-4, 0.2, -0.1, 0.03, 1e-4];
    for target in [25.0, 8.0] {
        let mut sim = Simulation::new(p).unwrap();
        sim.advance(1.0).unwrap();
        let mut q = p;
        q.hoist.target = Some(target);
        sim.set_params(q).unwrap();
        let o = sim.outputs().unwrap();
        assert_eq!((o.reel.l_dot, o.reel.l_ddot.abs()), (0.0, p.hoist.a_max));
        let x = Vec4::new(o.y[0], o.y[1], o.y[2], o.y[3]);
        let v = Vec4::new(o.y[4], o.y[5], o.y[6], o.y[7]);
        let acc = Vec4::from(o.acc);
        let tau = Vec4::new(o.forces.fa + o.forces.gust, o.forces.fc, 0.0, 0.0);
        let c = Coefficients::at_length(&q, o.reel.l);
        let rest = Reeling {
            l: o.reel.l,
            ..Reeling::default()
        };
        let fixed = sim.model().residual(&c, &rest, &x, &v, &acc, &tau);
        let h = hoisting::h(&q, &c, &o.reel, &x, &v);
        for k in 0..4 {
            assert!(h[k].abs() > 1e-6, "row {k}: H = {} is not exercised", h[k]);
            assert!(
                (fixed[k] + h[k]).abs() <= 1e-9 * h[k].abs(),
                "row {k}: residual {} with H {}",
                fixed[k] + h[k],
                h[k]
            );
        }
    }
}
