//! The exact directional derivatives of `Simulation::tangent` and `Simulation::jacobian`
//! (docs/derivatives.md) against central differences of `Simulation::derivative` and
//! `Simulation::outputs`, at random states of the three variants, while hoisting, under the
//! stroke guard and the force limit, with a sampled law and with external forces; and the
//! Jacobian at the origin and `linear::plant` against the closed form of
//! docs/model-equations.md §6, which lives here only, as the oracle.
//!
//! Each check also shows that it can fail: the term the scenario is about (H's derivative, the
//! guard's, the limit's zero, the held sample's zero, the input columns) changes the tangent by
//! far more than the tolerance.

use crane_model::control::Law;
use crane_model::hoisting::Reeling;
use crane_model::linear::{linearisation, pd_row, plant};
use crane_model::tangent::{Direction, Tangent};
use crane_model::Enumerated;
use crane_model::{Coefficients, Inputs, Model, Params, Simulation, State, Variant};
use nalgebra::{Matrix4, SMatrix, SVector, Vector4};

/// The tolerance of the comparisons with central differences, relative.
const TOL_FD: f64 = 1e-7;
/// The tolerance of the comparisons with the closed form, relative to the matrix's largest entry.
const TOL_CLOSED: f64 = 1e-12;

/// A small deterministic generator, so that every run sees the same states.
struct Lcg(u64);

impl Lcg {
    /// Uniform in [−1, 1).
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// The quantities compared: ẏ, the three forces and the ten smooth outputs.
const NAMES: [&str; 21] = [
    "dxA",
    "dxC",
    "dtheta",
    "ddelta",
    "ddxA",
    "ddxC",
    "ddtheta",
    "dddelta",
    "FA",
    "FC",
    "Fgust",
    "T",
    "V",
    "pA",
    "pC",
    "load.x",
    "load.z",
    "tip",
    "cable.tension",
    "hoist.force",
    "hoist.power",
];

fn tangent_vector(t: &Tangent) -> [f64; 21] {
    let mut v = [0.0; 21];
    v[..8].copy_from_slice(&t.dy);
    v[8..11].copy_from_slice(&[t.forces.fa, t.forces.fc, t.forces.gust]);
    v[11..].copy_from_slice(&[
        t.kinetic,
        t.potential,
        t.p_a,
        t.p_c,
        t.load_x,
        t.load_z,
        t.tip,
        t.cable_tension,
        t.hoist_force,
        t.hoist_power,
    ]);
    v
}

/// The simulation moved to state y and inputs u (same time, drive and held sample).
fn at(sim: &Simulation, y: &State, u: Inputs) -> Simulation {
    let mut s = sim.clone();
    s.restore(sim.clock(), *y, sim.next_step()).unwrap();
    s.set_inputs(u).unwrap();
    s
}

/// What is differentiated, as the f64 code computes it, and the crane law's flags
/// (guarded, saturated) there.
fn values(s: &Simulation) -> ([f64; 21], (bool, bool)) {
    let o = s.planar_outputs().unwrap();
    let (dy, _) = s.derivative(s.time(), s.state()).unwrap();
    let mut v = [0.0; 21];
    v[..8].copy_from_slice(dy.as_slice());
    v[8..11].copy_from_slice(&[o.forces.fa, o.forces.fc, o.forces.gust]);
    v[11..].copy_from_slice(&[
        o.kinetic,
        o.potential,
        o.p_a,
        o.p_c,
        o.load_x,
        o.load_z,
        o.tip,
        o.cable_tension,
        o.hoist_force,
        o.hoist_power,
    ]);
    (v, (o.control.guarded, o.control.saturated))
}

/// The step of the central differences along a direction of the state's scales.
const H: f64 = 1e-3;

/// The central difference of order 4 along d with step h, (−g(2h) + 8g(h) − 8g(−h) + g(−2h))/12h;
/// its rounding level, 20 ε max|g| / h over the stencil (below which it cannot resolve a
/// tangent); and whether the law's flags stayed those at the centre on the whole stencil (no
/// kink crossed).
fn central(sim: &Simulation, d: &Direction, h: f64) -> ([f64; 21], [f64; 21], bool) {
    let (y0, u0) = (*sim.state(), sim.inputs());
    let flags0 = values(sim).1;
    let mut same = true;
    let mut g = |s: f64| {
        let y = y0 + State::from(d.y) * s;
        let u = Inputs {
            fa: u0.fa + s * d.fa,
            fc: u0.fc + s * d.fc,
            fgust: u0.fgust + s * d.fgust,
            ..u0
        };
        let (v, flags) = values(&at(sim, &y, u));
        same &= flags == flags0;
        v
    };
    let (p2, p1, m1, m2) = (g(2.0 * h), g(h), g(-h), g(-2.0 * h));
    let mut fd = [0.0; 21];
    let mut noise = [0.0; 21];
    for k in 0..21 {
        fd[k] = (-p2[k] + 8.0 * p1[k] - 8.0 * m1[k] + m2[k]) / (12.0 * h);
        let g = [p2[k], p1[k], m1[k], m2[k]].map(f64::abs);
        noise[k] = 20.0 * f64::EPSILON * g.iter().fold(0.0, |a: f64, &b| a.max(b)) / h;
    }
    (fd, noise, same)
}

/// The largest relative error of `ad` against `fd` over the quantities, each relative to
/// max(|ad|, floor): a quantity whose tangent is below the floor is compared absolutely there.
/// The floor is the larger of 1e-9 of the largest tangent of its kind in the sample and the
/// central difference's rounding level over the tolerance: below it, |ad − fd| must be within
/// that rounding level.
fn error(ad: &[f64; 21], fd: &[f64; 21], floors: &[f64; 21]) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for k in 0..21 {
        let e = (ad[k] - fd[k]).abs() / ad[k].abs().max(floors[k]);
        if e > worst.0 || e.is_nan() {
            worst = (e, k);
        }
    }
    worst
}

/// A random state of the gust response's size (within the stroke, M positive definite).
fn random_state(r: &mut Lcg) -> State {
    State::from([
        r.next(),
        0.8 * r.next(),
        0.3 * r.next(),
        3e-4 * r.next(),
        0.5 * r.next(),
        0.3 * r.next(),
        0.3 * r.next(),
        1e-3 * r.next(),
    ])
}

/// A random direction with the state's scales, and along the three force inputs.
fn random_direction(r: &mut Lcg) -> Direction {
    let scale = [1.0, 1.0, 0.1, 1e-4, 1.0, 1.0, 0.1, 1e-4];
    Direction {
        y: std::array::from_fn(|i| scale[i] * r.next()),
        fa: 10.0 * r.next(),
        fc: 10.0 * r.next(),
        fgust: 10.0 * r.next(),
    }
}

fn random_inputs(r: &mut Lcg) -> Inputs {
    Inputs {
        fa: 100.0 * r.next(),
        fc: 50.0 * r.next(),
        fgust: 50.0 * r.next(),
        ..Inputs::default()
    }
}

/// One checked sample: the tangent, the central difference, and the largest error.
struct Sample {
    sim: Simulation,
    d: Direction,
    ad: [f64; 21],
    fd: [f64; 21],
    noise: [f64; 21],
}

/// Draws states (and inputs) until `n` samples satisfy `accept` with no kink on the stencil,
/// and checks each tangent against the central difference. Returns the samples and the largest
/// error.
fn check(
    label: &str,
    base: &Simulation,
    n: usize,
    seed: u64,
    mut state: impl FnMut(&mut Lcg) -> State,
    accept: impl Fn(&Simulation) -> bool,
) -> (Vec<Sample>, f64) {
    let mut r = Lcg(seed);
    let mut samples = Vec::new();
    let mut tries = 0;
    while samples.len() < n {
        tries += 1;
        assert!(tries < 50 * n, "{label}: too few states accepted");
        let y = state(&mut r);
        let u = random_inputs(&mut r);
        let d = random_direction(&mut r);
        let sim = at(base, &y, u);
        if sim.derivative(sim.time(), sim.state()).is_err() || !accept(&sim) {
            continue;
        }
        let (fd, noise, same) = central(&sim, &d, H);
        if !same {
            continue;
        }
        let ad = tangent_vector(&sim.tangent(&d).unwrap());
        samples.push(Sample {
            sim,
            d,
            ad,
            fd,
            noise,
        });
    }
    // 1e-9 of the largest |tangent| of each quantity over the samples (at least 1e-300).
    let mut largest = [1e-300_f64; 21];
    for s in &samples {
        for (m, a) in largest.iter_mut().zip(s.ad) {
            *m = m.max(1e-9 * a.abs());
        }
    }
    let mut worst: f64 = 0.0;
    for (i, s) in samples.iter().enumerate() {
        let floors: [f64; 21] = std::array::from_fn(|k| largest[k].max(s.noise[k] / TOL_FD));
        let (e, k) = error(&s.ad, &s.fd, &floors);
        assert!(
            e <= TOL_FD,
            "{label} sample {i}: {} tangent {} vs central difference {} (relative error {e:e})",
            NAMES[k],
            s.ad[k],
            s.fd[k]
        );
        worst = worst.max(e);
        // The check can fail: 1e-6 relative on any one quantity would be seen.
        let mut wrong = s.ad;
        let j = (i * 7) % 21;
        if wrong[j].abs() > floors[j] {
            wrong[j] *= 1.0 + 1e-6;
            assert!(
                error(&wrong, &s.fd, &floors).0 > TOL_FD,
                "{label}: blind check"
            );
        }
    }
    println!("{label}: {n} states, max relative error {worst:.2e}");
    (samples, worst)
}

fn params(variant: Variant) -> Params {
    Params {
        variant,
        ..Params::default()
    }
}

fn flags(s: &Simulation) -> (bool, bool) {
    values(s).1
}

/// The F_C tangent the unlimited PD law would give along d.
fn pd_tangent(s: &Simulation, d: &Direction) -> f64 {
    (pd_row(s.model()) * SVector::<f64, 8>::from(d.y))[0]
}

#[test]
fn pd_law_inside_its_limits() {
    for &variant in Variant::ALL {
        let base = Simulation::new(params(variant)).unwrap();
        let (samples, _) = check(
            &format!("{variant:?} pd, limits inactive"),
            &base,
            100,
            1,
            random_state,
            |s| flags(s) == (false, false),
        );
        for s in &samples {
            // Inside the limits dF_C is the PD law's row, exactly.
            assert!((s.ad[9] - pd_tangent(&s.sim, &s.d)).abs() <= 1e-12 * s.ad[9].abs().max(1.0));
        }
    }
}

#[test]
fn while_hoisting() {
    for &variant in Variant::ALL {
        let mut p = params(variant);
        p.hoist.target = Some(25.0);
        // t = 1 s: ramping up (l̈ = a), t = 5 s: cruising (l̈ = 0, l̇ = 0.5 m/s).
        for (time, seed) in [(1.0, 2), (5.0, 3)] {
            let mut base = Simulation::new(p).unwrap();
            for _ in 0..(time / 0.01f64).round() as usize {
                base.advance(0.01).unwrap();
            }
            let reel = base.reeling();
            assert!(reel.l_dot != 0.0 && reel.l > p.cable_length, "{reel:?}");
            assert_eq!(reel.l_ddot != 0.0, time == 1.0);
            let label = format!("{variant:?} hoisting at t = {time} s ({reel:?})");
            let (samples, _) = check(&label, &base, 50, seed, random_state, |_| true);
            // What H contributes to the tangent of Ẍ: a tangent without it would be off by far
            // more than the tolerance.
            let model = base.model();
            let c = model.coefficients_at(reel.l);
            let rest = Reeling {
                l_dot: 0.0,
                l_ddot: 0.0,
                ..reel
            };
            let mut seen: f64 = 0.0;
            for s in &samples {
                let f = |sign: f64, reel: &Reeling| {
                    let y = s.sim.state() + State::from(s.d.y) * (sign * 1e-6);
                    let forces = s.sim.forces_at(s.sim.time(), &y);
                    let x = Vector4::new(y[0], y[1], y[2], y[3]);
                    let v = Vector4::new(y[4], y[5], y[6], y[7]);
                    // The inputs' share is the same with and without H: left out.
                    let tau = Vector4::new(forces.fa + forces.gust, forces.fc, 0.0, 0.0);
                    model.accelerations_reeling(&c, reel, &x, &v, &tau).unwrap()
                };
                let with_h = (f(1.0, &reel) - f(-1.0, &reel)) / 2e-6;
                let without = (f(1.0, &rest) - f(-1.0, &rest)) / 2e-6;
                for k in 0..4 {
                    seen = seen.max((with_h[k] - without[k]).abs() / s.ad[4 + k].abs());
                }
            }
            assert!(seen > 1e3 * TOL_FD, "{label}: H's share {seen:e}");
            println!("{label}: H moves the tangent of Ẍ by up to {seen:.1e} relative");
        }
    }
}

#[test]
fn under_the_stroke_guard() {
    for &variant in Variant::ALL {
        let base = Simulation::new(params(variant)).unwrap();
        // Towards the +x wall faster than the guard allows: x_C in [1.0, 1.4], ẋ_C in [0.9, 1.3].
        let guarded = |r: &mut Lcg| {
            let mut y = random_state(r);
            y[1] = 1.2 + 0.2 * r.next();
            y[5] = 1.1 + 0.2 * r.next();
            y[2] *= 0.3;
            y
        };
        let (samples, _) = check(
            &format!("{variant:?} pd, stroke guard active"),
            &base,
            100,
            4,
            guarded,
            |s| flags(s) == (true, false),
        );
        // The guard's bound, not the PD row: dF_C differs from it by far more than the tolerance.
        let seen = samples
            .iter()
            .map(|s| (s.ad[9] - pd_tangent(&s.sim, &s.d)).abs() / s.ad[9].abs())
            .fold(0.0, f64::max);
        assert!(seen > 1e3 * TOL_FD, "guard's share {seen:e}");
        println!("{variant:?}: the guard moves dF_C off the PD row by up to {seen:.1e} relative");
    }
}

#[test]
fn at_the_force_limit() {
    for &variant in Variant::ALL {
        let mut p = params(variant);
        p.control.fc_max = 60.0;
        let base = Simulation::new(p).unwrap();
        // A swing asks for more than ctrl.fcMax = 60 N; the cuboid slow and away from the walls.
        let saturating = |r: &mut Lcg| {
            let mut y = random_state(r);
            y[1] *= 0.3;
            y[5] *= 0.1;
            y[6] = 0.4 + 0.2 * r.next();
            y[2] = 0.3 + 0.1 * r.next();
            y
        };
        let (samples, _) = check(
            &format!("{variant:?} pd, force limit active"),
            &base,
            100,
            5,
            saturating,
            |s| flags(s) == (false, true),
        );
        // dF_C = 0 exactly, where the unlimited law's row would give up to:
        let mut unlimited: f64 = 0.0;
        for s in &samples {
            assert_eq!(s.ad[9], 0.0);
            unlimited = unlimited.max(pd_tangent(&s.sim, &s.d).abs());
        }
        assert!(unlimited > 10.0, "{unlimited}");
    }
}

#[test]
fn a_sampled_law_holds_its_force() {
    for &variant in Variant::ALL {
        let mut p = params(variant);
        p.control.law = Law::Lqr;
        let mut base = Simulation::new(p).unwrap();
        for _ in 0..200 {
            base.advance(0.01).unwrap();
        }
        let held = base.planar_outputs().unwrap().forces.fc;
        assert!(held != 0.0);
        let (samples, _) = check(
            &format!("{variant:?} lqr (held F_C)"),
            &base,
            100,
            6,
            random_state,
            |_| true,
        );
        for s in &samples {
            assert_eq!(s.ad[9], 0.0);
            assert_eq!(s.sim.planar_outputs().unwrap().forces.fc, held);
        }
    }
}

#[test]
fn external_forces() {
    for &variant in Variant::ALL {
        let mut p = params(variant);
        p.control.airship_internal = false;
        p.control.crane_internal = false;
        let base = Simulation::new(p).unwrap();
        let (samples, _) = check(
            &format!("{variant:?} external F_A, F_C"),
            &base,
            100,
            7,
            random_state,
            |_| true,
        );
        for s in &samples {
            assert_eq!((s.ad[8], s.ad[9], s.ad[10]), (s.d.fa, s.d.fc, s.d.fgust));
            // The Jacobian's input columns: each a tangent along one input, each nonzero.
            let (a, b) = s.sim.jacobian().unwrap();
            for (j, dir) in [
                (0, [1.0, 0.0, 0.0]),
                (1, [0.0, 1.0, 0.0]),
                (2, [0.0, 0.0, 1.0]),
            ] {
                let t = s
                    .sim
                    .tangent(&Direction {
                        y: [0.0; 8],
                        fa: dir[0],
                        fc: dir[1],
                        fgust: dir[2],
                    })
                    .unwrap();
                let col = b.column(j);
                assert!(col.norm() > 1e-3);
                for i in 0..8 {
                    assert!((col[i] - t.dy[i]).abs() <= 1e-14 * col.norm(), "{i} {j}");
                }
            }
            // And the state columns: J d = the tangent along d.
            let jd = a * SVector::<f64, 8>::from(s.d.y)
                + b * nalgebra::Vector3::new(s.d.fa, s.d.fc, s.d.fgust);
            // (to the rounding of the sums: relative to Σ|J_ij d_j|)
            let size = a.abs() * SVector::<f64, 8>::from(s.d.y).abs()
                + b.abs() * nalgebra::Vector3::new(s.d.fa, s.d.fc, s.d.fgust).abs();
            for i in 0..8 {
                let e = (jd[i] - s.ad[i]).abs() / size[i];
                assert!(e <= 1e-12, "{i}: {e:e}");
            }
        }
    }
}

/// docs/model-equations.md §6, written out: M0, K0 + airship PD, D0 + airship PD, and the open
/// loop's A and B = (0; M0⁻¹ e₂). The oracle of `plant`, which is the AD Jacobian.
fn closed_form(
    model: &Model,
    c: &Coefficients,
    airship_closed: bool,
) -> (SMatrix<f64, 8, 8>, SVector<f64, 8>, Matrix4<f64>) {
    let k = &model.params().control;
    #[rustfmt::skip]
    let m0 = Matrix4::new(
        c.a0,       0.5 * c.a2, 0.5 * c.a8, 0.5 * c.a5,
        0.5 * c.a2, c.a1,       0.5 * c.a8, 0.5 * c.a5,
        0.5 * c.a8, 0.5 * c.a8, c.a3,       0.5 * c.a7,
        0.5 * c.a5, 0.5 * c.a5, 0.5 * c.a7, c.a11,
    );
    let mut stiffness = Matrix4::zeros();
    stiffness[(2, 2)] = -c.g_rr;
    stiffness[(2, 3)] = c.g_ff;
    stiffness[(3, 2)] = c.g_ff;
    stiffness[(3, 3)] = c.k_ff + c.g_rf;
    let mut damping = Matrix4::zeros();
    damping[(3, 3)] = c.b44;
    if airship_closed {
        stiffness[(0, 0)] += k.kp_a;
        damping[(0, 0)] += k.kv_a;
    }
    let m_inv = m0.try_inverse().unwrap();
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    a.fixed_view_mut::<4, 4>(0, 4).fill_with_identity();
    a.fixed_view_mut::<4, 4>(4, 0)
        .copy_from(&(-m_inv * stiffness));
    a.fixed_view_mut::<4, 4>(4, 4)
        .copy_from(&(-m_inv * damping));
    let mut b = SVector::<f64, 8>::zeros();
    b.fixed_rows_mut::<4>(4).copy_from(&m_inv.column(1));
    (a, b, m_inv)
}

/// The largest entry difference over the largest entry.
fn relative<const R: usize, const C: usize>(x: &SMatrix<f64, R, C>, y: &SMatrix<f64, R, C>) -> f64 {
    (x - y).abs().max() / y.abs().max()
}

#[test]
fn plant_equals_the_closed_form() {
    let mut worst: f64 = 0.0;
    for &variant in Variant::ALL {
        for p in [
            params(variant),
            Params {
                cable_length: 8.0,
                load_mass: 120.0,
                ..params(variant)
            },
        ] {
            let model = Model::new(p).unwrap();
            for l in [2.0, 5.0, 8.0, 15.0, 22.0, 30.0] {
                let c = model.coefficients_at(l);
                for closed in [true, false] {
                    let pl = plant(&model, &c, closed).unwrap();
                    let (a, b, _) = closed_form(&model, &c, closed);
                    let (ea, eb) = (relative(&pl.a, &a), relative(&pl.b, &b));
                    assert!(
                        ea <= TOL_CLOSED && eb <= TOL_CLOSED,
                        "{variant:?} l = {l}: {ea:e} {eb:e}"
                    );
                    worst = worst.max(ea).max(eb);
                }
            }
            // The closed loop: A + B k with the PD row of §6.
            let (a, b, _) = closed_form(&model, model.coefficients(), true);
            let k = &p.control;
            let row = SMatrix::<f64, 1, 8>::from_row_slice(&[
                0.0,
                -k.kp_c,
                k.sign * k.kp_theta,
                k.sign * k.kp_delta,
                0.0,
                -k.kv_c,
                k.sign * k.kv_theta,
                k.sign * k.kv_delta,
            ]);
            assert_eq!(pd_row(&model), row);
            let e = relative(&linearisation(&model).unwrap(), &(a + b * row));
            assert!(e <= TOL_CLOSED, "{variant:?}: {e:e}");
            worst = worst.max(e);
        }
    }
    println!("plant and linearisation vs §6's closed form: max relative error {worst:.2e}");
}

/// `Simulation::jacobian` at the origin (every internal law PD, the state zero) is the closed
/// loop of §6, and its input columns are (0; M0⁻¹ e₁), (0; M0⁻¹ e₂), (0; M0⁻¹ e₁): the whole
/// simulation path, limits and all, against the closed form.
#[test]
fn jacobian_at_the_origin_equals_the_closed_form() {
    let mut worst: f64 = 0.0;
    for &variant in Variant::ALL {
        for (sign, l) in [(1.0, 15.0), (-1.0, 15.0), (1.0, 8.0)] {
            let mut p = params(variant);
            p.control.sign = sign;
            p.cable_length = l;
            p.gust.amplitude = 0.0;
            let sim = Simulation::new(p).unwrap();
            assert_eq!(*sim.state(), State::zeros());
            let (ja, jb) = sim.jacobian().unwrap();
            let (a, b, m_inv) = closed_form(sim.model(), sim.model().coefficients(), true);
            let k = &p.control;
            let row = SMatrix::<f64, 1, 8>::from_row_slice(&[
                0.0,
                -k.kp_c,
                sign * k.kp_theta,
                sign * k.kp_delta,
                0.0,
                -k.kv_c,
                sign * k.kv_theta,
                sign * k.kv_delta,
            ]);
            let e = relative(&ja, &(a + b * row));
            let mut inputs = SMatrix::<f64, 8, 3>::zeros();
            // in.FA and in.FC are not used by internal laws; in.Fgust acts as F_A.
            inputs
                .fixed_view_mut::<4, 1>(4, 2)
                .copy_from(&m_inv.column(0));
            let eb = relative(&jb, &inputs);
            assert!(
                e <= TOL_CLOSED && eb <= TOL_CLOSED,
                "{variant:?} sign {sign} l {l}: {e:e} {eb:e}"
            );
            worst = worst.max(e).max(eb);
            // With external forces the F_A and F_C columns are M0⁻¹'s first two.
            p.control.airship_internal = false;
            p.control.crane_internal = false;
            let (ja, jb) = Simulation::new(p).unwrap().jacobian().unwrap();
            let (a, _, _) = closed_form(sim.model(), sim.model().coefficients(), false);
            inputs
                .fixed_view_mut::<4, 1>(4, 0)
                .copy_from(&m_inv.column(0));
            inputs
                .fixed_view_mut::<4, 1>(4, 1)
                .copy_from(&m_inv.column(1));
            let (e, eb) = (relative(&ja, &a), relative(&jb, &inputs));
            assert!(
                e <= TOL_CLOSED && eb <= TOL_CLOSED,
                "{variant:?} external: {e:e} {eb:e}"
            );
            worst = worst.max(e).max(eb);
        }
    }
    println!("jacobian at the origin vs §6's closed form: max relative error {worst:.2e}");
}

#[test]
fn a_non_finite_direction_is_refused() {
    let sim = Simulation::new(Params::default()).unwrap();
    let d = Direction {
        fc: f64::NAN,
        ..Direction::default()
    };
    assert!(sim.tangent(&d).is_err());
    assert_eq!(
        tangent_vector(&sim.tangent(&Direction::default()).unwrap()),
        [0.0; 21]
    );
}

/// The LQR design on the AD plant is the design on the closed-form plant, to rounding: the
/// stabilisers do not change with the plant's new source (docs/derivatives.md §3).
#[test]
fn lqr_designs_are_those_of_the_closed_form_plant() {
    use crane_model::control::design::{gain_at, weights};
    use crane_model::control::riccati::lqr;
    use nalgebra::DMatrix;
    let mut worst: f64 = 0.0;
    for &variant in Variant::ALL {
        let model = Model::new(params(variant)).unwrap();
        let (q, r) = weights(&model);
        for l in [5.0, 15.0, 25.0] {
            let (a, b, _) = closed_form(&model, &model.coefficients_at(l), true);
            let a = DMatrix::from_column_slice(8, 8, a.as_slice());
            let b = DMatrix::from_column_slice(8, 1, b.as_slice());
            let oracle = lqr(&a, &b, &q, &r).unwrap().k;
            let k = gain_at(&model, l).unwrap();
            let e = (DMatrix::from_row_slice(1, 8, k.as_slice()) - &oracle)
                .abs()
                .max()
                / oracle.abs().max();
            assert!(e <= 1e-9, "{variant:?} l = {l}: {e:e}");
            worst = worst.max(e);
        }
    }
    println!(
        "LQR gains on the AD plant vs the closed-form plant: max relative difference {worst:.2e}"
    );
}

/// On a wall of the stroke, with the guard holding the force at its bound, the bound's √ has no
/// derivative in x_C: the tangent is refused, not returned as a NaN, while ẏ itself is fine.
/// Along a direction without x_C it exists.
#[test]
fn on_a_wall_under_the_guard_there_is_no_derivative_in_x_c() {
    let base = Simulation::new(Params::default()).unwrap();
    let stroke = base.model().stroke();
    // At rest on the +x wall, the swing asking to push further out.
    let y = State::from([0.0, stroke, 0.3, 0.0, 0.0, 0.0, 0.8, 0.0]);
    let s = at(&base, &y, Inputs::default());
    let o = s.planar_outputs().unwrap();
    assert!(o.control.guarded && o.forces.fc == 0.0, "{:?}", o.control);
    let mut d = Direction::default();
    d.y[1] = 1.0;
    let err = s.tangent(&d).unwrap_err();
    assert!(
        matches!(err, crane_model::ModelError::Derivative { .. }),
        "{err}"
    );
    assert!(s.jacobian().is_err());
    d.y = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(s.tangent(&d).unwrap().dy.iter().all(|v| v.is_finite()));
}
