//! The spatial model (docs/spatial.md) against independent numbers: the sympy derivation's terms,
//! the planar model, conservation laws, rotations, the planar linearisation and a quadrature of
//! the untruncated kinematics. Each tolerance is derived in its test.

mod common;

use common::Table;
use crane_model::dual::{Dual, Scalar};
use crane_model::linear;
use crane_model::spatial::{
    self, deg, set_initial_state, SpatialModel, SpatialSimulation, State16, Vec8,
};
use crane_model::{CuboidEnergy, Model, Motion, Params, Simulation, Statistics, Variant};
use nalgebra::SMatrix;

fn spatial(energy: CuboidEnergy) -> Params {
    Params {
        cuboid_energy: energy,
        ..spatial::defaults()
    }
}

/// M(X), T, V, F_R and the bias b = ṀẊ − ∂T/∂X + ∂V/∂X + ∂F_R/∂Ẋ (so M Ẍ = τ − b) at the
/// derivation's 200 random states (fmu/model/derivation/spatial.py, 30 digits, sway mass 650 kg).
/// The code evaluates in f64 with cancellations between terms of the size of the column's largest
/// entry, so each output is held to 1e-12 of its column's largest magnitude: a wrong coefficient
/// or sign moves an entry by far more; measured 3.5e-16, the bound leaves room for another
/// libm's sin and cos.
#[test]
fn terms_equal_the_sympy_derivation() {
    // Each row: its cuboid-energy convention, the state X, Ẋ (16 numbers), then the outputs.
    let (conventions, table) = Table::read_labelled("spatial/terms.csv", 1);
    let header = &table.header;
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(table.rows.len(), 200);
    let mut outputs: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let names: Vec<String> = header[16..].to_vec();
    for n in &names {
        outputs.push((n.clone(), Vec::new()));
    }
    for (conv, r) in conventions.iter().zip(&table.rows) {
        let energy = match conv[0].as_str() {
            "paper" => CuboidEnergy::Paper,
            _ => CuboidEnergy::Consistent,
        };
        let mut p = spatial(energy);
        p.spatial.airship_mass_y = 650.0;
        let model = SpatialModel::new(p).unwrap();
        let x = Vec8::from_fn(|i, _| r[i]);
        let v = Vec8::from_fn(|i, _| r[8 + i]);
        let (m, b) = model.bias(&x, &v);
        let mut ours = vec![
            model.kinetic(&x, &v),
            model.potential(&x),
            model.rayleigh(&x, &v),
        ];
        ours.extend(b.iter());
        for i in 0..8 {
            for j in i..8 {
                ours.push(m[(i, j)]);
            }
        }
        assert_eq!(ours.len(), names.len());
        for (k, o) in ours.iter().enumerate() {
            outputs[k].1.push((*o, r[col(&names[k])]));
        }
    }
    let mut worst = 0.0f64;
    for (name, pairs) in outputs {
        let scale = pairs.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        for (ours, theirs) in pairs {
            if scale > 0.0 {
                worst = worst.max((ours - theirs).abs() / scale);
            }
            assert!(
                (ours - theirs).abs() <= 1e-12 * scale + 1e-300,
                "{name}: {ours} vs {theirs} (scale {scale})"
            );
        }
    }
    println!("worst difference: {worst:.2e} of the column's largest");
}

/// The planar quantities of a spatial state: (x_A, x_C, θ, δ1, rates) and the load's x.
fn planar_part(model: &SpatialModel, y: &State16) -> [f64; 9] {
    let x = Vec8::from_fn(|i, _| y[i]);
    [
        y[0],
        y[2],
        y[4],
        y[6],
        y[8],
        y[10],
        y[12],
        y[14],
        model.load_position(&x)[0],
    ]
}

/// §7.1 (docs/spatial.md §6, item 2): the default gust along +X from rest, 100 s, full model, both
/// cuboid energies. y, φ, δ2 and their rates stay exactly 0, and every planar quantity equals the
/// planar model's (its own adaptive Dormand–Prince at tolerance 1e-13, so its error is far below
/// the bound) to 1e-9 of its peak, δ̇ to 5e-9. The spatial run uses its default 10 ms fixed step
/// (measured: δ̇ within 3e-11 of its peak, the rest within 2e-12; docs/spatial.md §6).
#[test]
fn planar_reduction_equals_the_planar_model() {
    for energy in [CuboidEnergy::Paper, CuboidEnergy::Consistent] {
        let mut base = Params {
            variant: Variant::Full,
            cuboid_energy: energy,
            ..Params::default()
        };
        base.solver.tolerance = 1e-13;
        base.solver.max_step = 0.01;
        let mut planar = Simulation::new(base).unwrap();
        let mut sp = base;
        sp.spatial.motion = Motion::Spatial;
        let mut sim = SpatialSimulation::new(sp).unwrap();
        let pm = Model::new(base).unwrap();
        let mut peak = [0.0f64; 9];
        let mut err = [0.0f64; 9];
        for _ in 0..10_000 {
            planar.advance(0.01).unwrap();
            sim.advance(0.01).unwrap();
            let y = sim.state();
            for i in [1, 3, 5, 7, 9, 11, 13, 15] {
                assert_eq!(y[i], 0.0, "component {i} at t = {}", sim.time());
            }
            let yp = planar.state();
            let xp = crane_model::dynamics::Vec4::new(yp[0], yp[1], yp[2], yp[3]);
            let mut theirs = [0.0; 9];
            theirs[..8].copy_from_slice(yp.as_slice());
            theirs[8] = pm.load_position(&xp, base.cable_length).0;
            let ours = planar_part(sim.model(), y);
            for k in 0..9 {
                peak[k] = peak[k].max(theirs[k].abs());
                err[k] = err[k].max((ours[k] - theirs[k]).abs());
            }
        }
        let names = [
            "xA", "xC", "theta", "delta", "vA", "vC", "omega", "deltaDot", "loadX",
        ];
        for k in 0..9 {
            let bound = if k == 7 { 5e-9 } else { 1e-9 };
            let rel = err[k] / peak[k];
            println!("{energy:?} {}: {rel:.2e} of peak {:.3e}", names[k], peak[k]);
            assert!(rel <= bound, "{energy:?} {}: {rel:e}", names[k]);
        }
    }
}

/// A generic 3-D state: out of the plane in every coordinate, deflections within the model's range.
fn generic_state() -> [f64; 16] {
    [
        0.4, -0.3, 0.2, -0.1, 0.15, -0.12, 1.0e-3, -6e-4, 0.3, -0.2, 0.05, 0.08, 0.04, -0.06,
        -2e-4, 3e-4,
    ]
}

/// §7.2 (docs/spatial.md §6, item 3): no forces (laws off, zero inputs), k_e = 0, no gust, 100 s
/// from a generic 3-D state: E = T + V drifts by ≤ 1e-10 of (E0 − E_eq), E_eq = V(0) = G_rr the
/// rest energy; the four horizontal momenta (x_A, y_A, x_C, y_C are cyclic) stay within 1e-10 of
/// the largest. With the default 10 ms step the drift is 1.4e-10 of (E0 − E_eq) (measured), over
/// the bound, so this test uses a 2 ms step (drift 4e-14 to 5e-14; docs/spatial.md §6).
#[test]
fn energy_and_momenta_are_conserved() {
    for energy in [CuboidEnergy::Paper, CuboidEnergy::Consistent] {
        let mut p = spatial(energy);
        p.spatial.airship_mass_y = 650.0;
        p.damping = 0.0;
        p.gust.amplitude = 0.0;
        p.control.airship_internal = false;
        p.control.crane_internal = false;
        set_initial_state(&mut p, &State16::from(generic_state()));
        p.spatial.step = 0.002;
        let mut sim = SpatialSimulation::new(p).unwrap();
        let model = sim.model().clone();
        let e_eq = model.coefficients().g_rr;
        let y0 = *sim.state();
        let e0 = model.energy(&y0);
        let mom = |y: &State16| {
            model.momenta(&Vec8::from_fn(|i, _| y[i]), &Vec8::from_fn(|i, _| y[8 + i]))
        };
        let p0 = mom(&y0);
        let p_scale = (0..4).map(|i| p0[i].abs()).fold(0.0, f64::max);
        let (mut drift, mut pdrift) = (0.0f64, 0.0f64);
        for _ in 0..10_000 {
            sim.advance(0.01).unwrap();
            let y = sim.state();
            drift = drift.max((model.energy(y) - e0).abs());
            let pn = mom(y);
            for i in 0..4 {
                pdrift = pdrift.max((pn[i] - p0[i]).abs());
            }
        }
        let rel = drift / (e0 - e_eq);
        println!(
            "{energy:?}: energy drift {rel:.2e} of E0 − E_eq = {:.4} J; momenta {:.2e}",
            e0 - e_eq,
            pdrift / p_scale
        );
        assert!(rel <= 1e-10, "{energy:?}: {rel:e}");
        assert!(
            pdrift <= 1e-10 * p_scale,
            "{energy:?}: {:e}",
            pdrift / p_scale
        );
    }
}

/// The positions (airship, cuboid, load) of a run, every 10 ms, as (x, y) pairs.
fn positions(p: Params, steps: usize) -> Vec<[[f64; 2]; 3]> {
    let mut sim = SpatialSimulation::new(p).unwrap();
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        sim.advance(0.01).unwrap();
        let y = sim.state();
        let load = sim.model().load_position(&Vec8::from_fn(|i, _| y[i]));
        out.push([[y[0], y[1]], [y[0] + y[2], y[1] + y[3]], [load[0], load[1]]]);
    }
    out
}

/// §7.3 (docs/spatial.md §6, item 4): m_Ay = m_Ax, the default gust with the stabiliser of §3 and
/// the airship's PD on, 60 s; at ψ_g = 30°, 45°, 90° the positions are the ψ_g = 0 run's rotated by
/// ψ_g to ≤ 1e-9 of their peak, for both cuboid energies. The fixed step makes the two runs the
/// same computation up to rounding (docs/spatial.md §4).
#[test]
fn an_oblique_gust_gives_the_rotated_response() {
    for energy in [CuboidEnergy::Paper, CuboidEnergy::Consistent] {
        let p = spatial(energy);
        let reference = positions(p, 6000);
        for psi in [30.0, 45.0, 90.0] {
            let mut rotated = p;
            rotated.spatial.gust_direction = deg(psi);
            let run = positions(rotated, 6000);
            let (s, c) = deg(psi).sin_cos();
            for body in 0..3 {
                let peak = reference
                    .iter()
                    .map(|r| r[body][0].hypot(r[body][1]))
                    .fold(0.0, f64::max);
                let err = reference
                    .iter()
                    .zip(&run)
                    .map(|(r, q)| {
                        let [x, y] = r[body];
                        (q[body][0] - (c * x - s * y)).hypot(q[body][1] - (s * x + c * y))
                    })
                    .fold(0.0, f64::max);
                println!(
                    "{energy:?} {psi}° body {body}: {:.2e} of peak {peak:.3}",
                    err / peak
                );
                assert!(
                    err <= 1e-9 * peak,
                    "{energy:?} {psi}° body {body}: {:e}",
                    err / peak
                );
            }
        }
    }
}

/// §7.4 (docs/spatial.md §6, item 5): the Jacobian of the spatial right-hand side at rest at the
/// origin (central differences, no gust, the internal PD laws on, m_Ay = m_Ax) has the planar
/// linearisation's eigenvalues (crane_model::linear, exact by dual numbers) each twice, and no
/// coupling between the planar and the out-of-plane coordinates. The differences' error is ≈ h²
/// |f'''| + ε |f| / h ≈ 1e-9 relative, so the eigenvalues are held to 1e-6 of the largest |λ|.
#[test]
fn linearisation_is_two_copies_of_the_planar_one() {
    for energy in [CuboidEnergy::Paper, CuboidEnergy::Consistent] {
        let mut p = spatial(energy);
        p.gust.amplitude = 0.0;
        let model = SpatialModel::new(p).unwrap();
        let inputs = Default::default();
        let steps: [f64; 16] = std::array::from_fn(|i| if i % 8 >= 6 { 1e-8 } else { 1e-5 });
        let mut a = SMatrix::<f64, 16, 16>::zeros();
        for j in 0..16 {
            let mut yp = State16::zeros();
            let mut ym = State16::zeros();
            yp[j] = steps[j];
            ym[j] = -steps[j];
            let fp = model.derivative(&inputs, 0.0, &yp).unwrap();
            let fm = model.derivative(&inputs, 0.0, &ym).unwrap();
            for i in 0..16 {
                a[(i, j)] = (fp[i] - fm[i]) / (2.0 * steps[j]);
            }
        }
        let planar_idx = [0, 2, 4, 6, 8, 10, 12, 14];
        let out_idx = [1, 3, 5, 7, 9, 11, 13, 15];
        let amax = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for &i in &planar_idx {
            for &j in &out_idx {
                assert!(a[(i, j)].abs() <= 1e-9 * amax && a[(j, i)].abs() <= 1e-9 * amax);
            }
        }
        let mut ev: Vec<_> = a.complex_eigenvalues().iter().copied().collect();
        linear::sort_eigenvalues(&mut ev);
        let planar = linear::eigenvalues(&Model::new(p).unwrap()).unwrap();
        let lmax = planar.iter().map(|l| l.norm()).fold(0.0, f64::max);
        // Each planar eigenvalue (with its planar multiplicity m) appears 2m times.
        let tol = 1e-6 * lmax;
        assert_eq!(ev.len(), 2 * planar.len());
        for l in &planar {
            let m = planar.iter().filter(|k| (*k - l).norm() <= tol).count();
            let n = ev.iter().filter(|k| (*k - l).norm() <= tol).count();
            assert_eq!(
                n,
                2 * m,
                "{energy:?}: {l} appears {n} times, planar {m}: {ev:?}"
            );
        }
        println!("{energy:?}: {} eigenvalues, |λ|max {lmax:.3}", ev.len());
    }
}

/// The untruncated kinetic energy by quadrature: the cable points p(z) = G + s(z) a + z² d with
/// s(z) = z − (2/3) z³ |d|², their velocities exactly by a dual number along Ẋ, 8-point
/// Gauss–Legendre in z (exact for the degree-12 polynomial |ṗ|²); the load at p(l) + r_L p_z(l)
/// and its rotation ½ I_L |ṫ|² with t = p_z(l)/|p_z(l)| normalised; the airship and the cuboid.
fn quadrature_kinetic(p: &Params, x: &Vec8, v: &Vec8) -> f64 {
    type D = Dual<1>;
    let b = p;
    let q: [D; 8] = std::array::from_fn(|i| D::new(x[i], [v[i]]));
    let (st, ct) = q[4].sin_cos();
    let (sp, cp) = q[5].sin_cos();
    let a = [st * cp, sp, -(ct * cp)];
    let b1 = [ct, D::cst(0.0), st];
    let b2 = [-(st * sp), cp, ct * sp];
    let d: [D; 3] = std::array::from_fn(|k| q[6] * b1[k] + q[7] * b2[k]);
    let dd = q[6] * q[6] + q[7] * q[7];
    let g = [q[0] + q[2], q[1] + q[3], D::cst(0.0)];
    let point = |z: f64| -> [D; 3] {
        let s = dd * (-2.0 / 3.0 * z * z * z) + z;
        std::array::from_fn(|k| g[k] + a[k] * s + d[k] * (z * z))
    };
    let tangent = |z: f64| -> [D; 3] {
        let s1 = dd * (-2.0 * z * z) + 1.0;
        std::array::from_fn(|k| a[k] * s1 + d[k] * (2.0 * z))
    };
    let sq = |w: [D; 3]| w.iter().map(|c| c.eps[0] * c.eps[0]).sum::<f64>();
    // 8-point Gauss–Legendre on [−1, 1].
    const GL: [(f64, f64); 4] = [
        (0.183_434_642_495_649_8, 0.362_683_783_378_362),
        (0.525_532_409_916_329, 0.313_706_645_877_887_3),
        (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
        (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    ];
    let l = b.cable_length;
    let mut cable = 0.0;
    for (xi, w) in GL {
        for z in [0.5 * l * (1.0 - xi), 0.5 * l * (1.0 + xi)] {
            cable += w * 0.5 * l * sq(point(z));
        }
    }
    let end = point(l);
    let pz = tangent(l);
    let load: [D; 3] = std::array::from_fn(|k| end[k] + pz[k] * b.load_radius);
    let norm = (pz[0] * pz[0] + pz[1] * pz[1] + pz[2] * pz[2]).sqrt();
    let t: [D; 3] = std::array::from_fn(|k| pz[k] / norm);
    let cuboid = match b.cuboid_energy {
        CuboidEnergy::Paper => v[2] * v[2] + v[3] * v[3],
        CuboidEnergy::Consistent => (v[0] + v[2]).powi(2) + (v[1] + v[3]).powi(2),
    };
    0.5 * (b.airship_mass * v[0] * v[0] + p.spatial.airship_mass_y * v[1] * v[1])
        + 0.5 * b.cuboid_mass * cuboid
        + 0.5 * b.cable_rho * cable
        + 0.5 * b.load_mass * sq(load)
        + 0.5 * b.load_inertia() * sq(t)
}

/// §7.5 (docs/spatial.md §6, item 6): at random states the quadrature of the kinematics equals
/// ½ẊᵀMẊ up to the truncated terms, which are of degree ≥ 3 in (δ, δ̇): halving every deflection
/// and its rate divides the difference by 8 (between 7 and 9: the degree-4 terms shift the ratio by
/// O(δ)).
#[test]
fn kinetic_energy_equals_a_quadrature_of_the_kinematics_to_third_order() {
    let mut rnd = common::uniform(11);
    for energy in [CuboidEnergy::Paper, CuboidEnergy::Consistent] {
        let mut p = spatial(energy);
        p.spatial.airship_mass_y = 650.0;
        let model = SpatialModel::new(p).unwrap();
        for _ in 0..20 {
            let mut x = Vec8::from_fn(|_, _| rnd());
            let mut v = Vec8::from_fn(|_, _| rnd());
            for i in [4, 5] {
                x[i] *= 0.5;
                v[i] *= 0.5;
            }
            let mut errs = Vec::new();
            for k in 0..4 {
                let scale = 5e-4 / f64::powi(2.0, k);
                for i in [6, 7] {
                    x[i] = x[i].signum() * x[i].abs().max(0.3) * scale;
                    v[i] = v[i].signum() * v[i].abs().max(0.3) * scale;
                }
                let ours = model.kinetic(&x, &v);
                let quad = quadrature_kinetic(&p, &x, &v);
                errs.push((ours - quad).abs());
                // Restore the unit-scaled deflections for the next scale.
                for i in [6, 7] {
                    x[i] /= scale;
                    v[i] /= scale;
                }
            }
            for w in errs.windows(2) {
                let ratio = w[0] / w[1];
                assert!((7.0..=9.0).contains(&ratio), "{energy:?}: {errs:?}");
            }
        }
    }
}

/// docs/spatial.md §4: the reduced variants are refused with a clear error, not a panic.
#[test]
fn reduced_is_refused_with_spatial() {
    for variant in [Variant::Reduced, Variant::ReducedConsistent] {
        let mut p = spatial::defaults();
        p.variant = variant;
        let err = SpatialModel::new(p).unwrap_err().to_string();
        assert!(
            err.contains("motion = spatial") && err.contains("full"),
            "{err}"
        );
        assert!(SpatialSimulation::new(p).is_err());
    }
}

/// The run statistics of a planar and a spatial run of `base` (motion set here), 100 s in 10 ms
/// advances, the planar stepper at tolerance 1e-13 within 10 ms steps.
fn statistics_pair(base: Params, psi: f64) -> (Statistics, Statistics) {
    let mut base = base;
    base.solver.tolerance = 1e-13;
    base.solver.max_step = 0.01;
    let mut planar = Simulation::new(base).unwrap();
    let mut sp = base;
    sp.spatial.motion = Motion::Spatial;
    sp.spatial.gust_direction = deg(psi);
    let mut sim = SpatialSimulation::new(sp).unwrap();
    for _ in 0..10_000 {
        planar.advance(0.01).unwrap();
        sim.advance(0.01).unwrap();
    }
    (*planar.statistics(), *sim.statistics())
}

/// The peaks the observer reads from the 10 ms points (the swing, the cable's bending, the
/// cuboid, both forces and the stroke use), by name.
fn peaks(s: &Statistics) -> [(&'static str, f64); 6] {
    [
        ("thetaPeak", s.theta_peak),
        ("deltaPeak", s.delta_peak),
        ("xCPeak", s.xc_peak),
        ("FAPeak", s.fa_peak),
        ("FCPeak", s.fc_peak),
        ("strokeUsePeak", s.stroke_use_peak),
    ]
}

/// Each statistic of `b` within `rel` of itself of the same one of `a`.
fn assert_close(a: &[(&str, f64)], b: &[(&str, f64)], rel: f64) {
    for (&(name, x), &(_, y)) in a.iter().zip(b) {
        assert!((x - y).abs() <= rel * x.abs(), "{name}: {x} against {y}");
    }
}

/// docs/spatial.md §8: in the plane the 3-D statistics are the planar ones. The planar stepper
/// observes at each of its internal steps (denser than 10 ms at tolerance 1e-13), the spatial
/// one every 10 ms, so a peak between two 10 ms points is read lower by at most |f''| h² / 8:
/// with the swing's ω ≈ 0.8 rad/s that is 1e-5 of θ's peak, and the forces, with the cable's
/// faster bending in them, are held to the same 1e-5 (measured: 5e-8 for θ, 2e-6 for F_C).
/// What does not depend on the density is held to 1e-9: the settling time (an exit late in
/// the run, both interpolating over the same 10 ms points), |x_A|'s slow peak, and the tension
/// samples, taken at the same instants (measured: 1e-15).
#[test]
fn statistics_in_the_plane_are_the_planar_models() {
    let base = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    let (a, b) = statistics_pair(base, 0.0);
    assert_close(&peaks(&a), &peaks(&b), 1e-5);
    let rest = |s: &Statistics| {
        [
            ("xAPeak", s.xa_peak),
            ("settlingTime", s.settling_time),
            ("tensionMin", s.tension_min),
            ("tensionMarginMin", s.margin_min),
        ]
    };
    assert_close(&rest(&a), &rest(&b), 1e-9);
    assert!(a.settling_time > 10.0, "the swing leaves the band");
    assert_eq!(
        (a.tension_samples, a.status_worst, a.not_ok),
        (b.tension_samples, b.status_worst, b.not_ok)
    );
    assert_eq!(b.tension_samples, 2001, "every 0.05 s of 100 s, both ends");
}

/// The rotation check (§7.3, docs/spatial.md §6 item 4) for the statistics: with m_Ay = m_Ax a 40°
/// gust gives the 0° run's magnitudes (the path is the same rotated to 1e-9 of its peak, so each
/// statistic is held to 1e-9 of itself). A statistic that read one component (|x_A| for |r_A|)
/// would be cos 40° = 0.77 of it. The crane's tensions differ: its eight cables are not symmetric
/// under the rotation.
#[test]
fn statistics_are_rotation_invariant() {
    let base = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    let (_, a) = statistics_pair(base, 0.0);
    let (_, b) = statistics_pair(base, 40.0);
    let rest = |s: &Statistics| [("rA", s.xa_peak), ("settling", s.settling_time)];
    assert_close(&peaks(&a), &peaks(&b), 1e-9);
    assert_close(&rest(&a), &rest(&b), 1e-9);
    assert!(b.tension_min.is_finite() && (b.tension_min - a.tension_min).abs() > 1.0);
    assert_eq!(b.tension_samples, a.tension_samples);
}

/// One 10 ms point of [`limited_run`].
struct Limited {
    /// The airship, the cuboid and the load, (x, y) each.
    path: [[f64; 2]; 3],
    /// (F_Cx, F_Cy) applied.
    fc: [f64; 2],
    saturated: bool,
    guarded: bool,
}

/// The run of [`positions`] with the crane's force and the limits' flags, every 10 ms.
fn limited_run(p: Params, steps: usize) -> Vec<Limited> {
    let mut sim = SpatialSimulation::new(p).unwrap();
    (0..steps)
        .map(|_| {
            sim.advance(0.01).unwrap();
            let o = sim.outputs().unwrap();
            let y = sim.state();
            let load = sim.model().load_position(&Vec8::from_fn(|i, _| y[i]));
            Limited {
                path: [[y[0], y[1]], [y[0] + y[2], y[1] + y[3]], [load[0], load[1]]],
                fc: [o.forces.fc, o.lateral.fc],
                saturated: o.control.saturated,
                guarded: o.control.guarded,
            }
        })
        .collect()
}

/// docs/spatial.md §5, eq. 5.2: the stabiliser's limits in 3-D, once with the stroke
/// (ctrl.xcMax = 0.2 m) and once with the force (ctrl.fcMax = 25 N) below what the default gust
/// makes the law use (0.32 m, 28.6 N), so that each binds:
/// - |F_C| ≤ fcMax at every 10 ms point (to rounding, 1e-12 N);
/// - at 40° (m_Ay = m_Ax) the positions are the 0° run's rotated, to 1e-9 of their peak: the
///   limits are rotation-invariant;
/// - the guarded cuboid stays within the stroke, to the guard's overshoot (the stop is
///   planned at half of fcMax, the rest absorbs the load's pull; measured 0.2 m + 2.4 mm);
/// - the 0° run is the planar model's with the same limits (docs/control.md §3, bit for bit
///   the same force law on the axis, `limits.rs`). Not to 1e-9 here: the limits put kinks in
///   F_C(t), which the planar adaptive stepper meets and the fixed 10 ms step straddles, an
///   error at each switch that shrinks with the step (x_C with the guard binding: 1.1e-4,
///   5.5e-5, 1.2e-5 of its peak at 10, 5, 2.5 ms; this is the step's error, not a difference of
///   the models). x_A is held to 1e-6 of its peak, x_C to 5e-4 and F_C to 1.5e-2 (the guard's
///   gain, 1125 N·s/m, turns 1 mm/s into 1 N; measured at 10 ms: 1.3e-7, 1.1e-4, 6.4e-3).
/// - a third run has both bind (0.2 m, 60 N): the force limit serves the guard's radial braking
///   first, and the cuboid stays within the stroke as with the full force (0.2024 m).
#[test]
fn the_limits_bind_alike_in_every_direction() {
    for (xc_max, fc_max) in [(0.2, 300.0), (1.5, 25.0), (0.2, 60.0)] {
        let mut p = spatial::defaults();
        p.control.xc_max = xc_max;
        p.control.fc_max = fc_max;
        let reference = limited_run(p, 6000);
        let guarded = xc_max < 1.0;
        if guarded {
            assert!(reference.iter().any(|r| r.guarded), "the stroke guard acts");
        }
        if fc_max < 100.0 {
            assert!(
                reference.iter().any(|r| r.saturated),
                "the force limit binds"
            );
        }
        let mut rotated = p;
        rotated.spatial.gust_direction = deg(40.0);
        let run = limited_run(rotated, 6000);
        for r in reference.iter().chain(&run) {
            assert!(r.fc[0].hypot(r.fc[1]) <= fc_max + 1e-12, "{:?}", r.fc);
        }
        let (s, c) = deg(40.0).sin_cos();
        for body in 0..3 {
            let peak = reference
                .iter()
                .map(|r| r.path[body][0].hypot(r.path[body][1]))
                .fold(0.0, f64::max);
            let err = reference
                .iter()
                .zip(&run)
                .map(|(r, q)| {
                    let [x, y] = r.path[body];
                    (q.path[body][0] - (c * x - s * y)).hypot(q.path[body][1] - (s * x + c * y))
                })
                .fold(0.0, f64::max);
            assert!(err <= 1e-9 * peak, "body {body}: {:e}", err / peak);
        }
        let cuboid = run
            .iter()
            .map(|r| (r.path[1][0] - r.path[0][0]).hypot(r.path[1][1] - r.path[0][1]))
            .fold(0.0, f64::max);
        println!("xcMax {xc_max}, fcMax {fc_max}: the cuboid's peak excursion {cuboid:.4} m");
        if guarded {
            assert!(cuboid > 0.19 && cuboid <= 0.203, "{cuboid}");
        }
        let mut base = p;
        base.spatial.motion = Motion::Planar;
        base.solver.tolerance = 1e-13;
        base.solver.max_step = 0.01;
        let mut planar = Simulation::new(base).unwrap();
        let mut peak = [0.0f64; 3];
        let mut err = [0.0f64; 3];
        for r in &reference {
            planar.advance(0.01).unwrap();
            let y = planar.state();
            let f = planar.outputs().unwrap().forces.fc;
            let pairs = [
                (r.path[0][0], y[0]),
                (r.path[1][0] - r.path[0][0], y[1]),
                (r.fc[0], f),
            ];
            for (k, (ours, theirs)) in pairs.into_iter().enumerate() {
                peak[k] = peak[k].max(theirs.abs());
                err[k] = err[k].max((ours - theirs).abs());
            }
        }
        for (k, bound) in [1e-6 * peak[0], 5e-4 * peak[1], 1.5e-2 * peak[2]]
            .into_iter()
            .enumerate()
        {
            println!("  planar {k}: {:.2e} of {:.3}", err[k] / peak[k], peak[k]);
            assert!(err[k] <= bound, "{k}: {:e}", err[k] / peak[k]);
        }
    }
}

/// A crane that cannot push ctrl.fcMax in every horizontal direction even at home (the
/// envelope's lightest: 5 m of cable, m_L = 10 kg, m_C = 20 kg, 368 N of weight against 300 N
/// sideways) has no stroke disk: refused, naming ctrl.fcMax, unless the force is lowered or
/// the internal law is off (then its limits do not apply). Retuning mid-run keeps the stroke.
#[test]
fn a_crane_too_light_for_fc_max_in_every_direction_is_refused() {
    let mut p = spatial::defaults();
    p.cable_length = 5.0;
    p.load_mass = 10.0;
    p.cuboid_mass = 20.0;
    let err = SpatialModel::new(p).unwrap_err().to_string();
    assert!(err.contains("ctrl.fcMax") && err.contains("every"), "{err}");
    p.control.fc_max = 200.0;
    let model = SpatialModel::new(p).unwrap();
    let stroke = model.limits().xc_max;
    assert!(stroke > 0.3 && stroke < 1.5, "{stroke}");
    let mut q = p;
    q.control.fc_max = 300.0;
    q.control.crane_internal = false;
    assert!(SpatialModel::new(q).is_ok());
    // A retune that leaves the stroke's inputs alone keeps it; one that changes them searches.
    let mut sim = SpatialSimulation::new(p).unwrap();
    let mut r = p;
    r.spatial.gust_direction = 1.0;
    sim.set_params(r).unwrap();
    assert_eq!(sim.model().limits().xc_max, stroke);
    r.control.fc_max = 150.0;
    sim.set_params(r).unwrap();
    assert!(sim.model().limits().xc_max > stroke);
    r.control.fc_max = 300.0;
    assert!(sim.set_params(r).is_err());
}

/// The block solve of M Ẍ = τ − b (docs/spatial.md §4: the constant translational block, then
/// the 4×4 Schur complement) equals an 8×8 Cholesky of the assembled M to rounding: 1e-12 of
/// the largest |Ẍ| (M's condition number is about 1e4, so rounding reaches ≈ 1e-12; a wrong
/// term in the complement moves Ẍ by whole per cents), at the generic state and at 200 random
/// ones, with m_Ay = 650 kg so that the two axes' blocks differ.
#[test]
fn the_block_solve_is_the_full_cholesky() {
    let mut p = spatial(CuboidEnergy::Paper);
    p.spatial.airship_mass_y = 650.0;
    let model = SpatialModel::new(p).unwrap();
    let mut next = common::uniform(7);
    let mut states = vec![generic_state()];
    for _ in 0..200 {
        let mut y = [0.0; 16];
        for (k, v) in y.iter_mut().enumerate() {
            // Angles within ±0.5 rad, deflections within ±2e-3 1/m, rates of order 1.
            let scale = match k % 8 {
                4 | 5 => 0.5,
                6 | 7 => 2e-3,
                _ => 1.0,
            };
            *v = scale * next();
        }
        states.push(y);
    }
    for y in states {
        let x = Vec8::from_fn(|i, _| y[i]);
        let v = Vec8::from_fn(|i, _| y[8 + i]);
        let tau = Vec8::from_fn(|i, _| [120.0, -80.0, 40.0, 25.0, 0.0, 0.0, 0.0, 0.0][i]);
        let ours = model.accelerations(&x, &v, &tau).unwrap();
        let (m, b) = model.bias(&x, &v);
        let full = m.cholesky().unwrap().solve(&(tau - b));
        let scale = full.amax();
        assert!(
            (ours - full).amax() <= 1e-12 * scale,
            "{:e}",
            (ours - full).amax() / scale
        );
    }
}
