//! The sampled laws in 3-D (docs/spatial.md §5, eq. 5.3): the per-axis LQR, sampled at
//! ctrl.period and held, against independent references: the planar model's own sampled law
//! (its adaptive stepper, its stabiliser), the 0° run rotated, and the planar design with the
//! sway axis' airship mass.

use crane_model::control::design::gain_at;
use crane_model::control::Law;
use crane_model::spatial::{self, deg, SpatialModel, SpatialSimulation};
use crane_model::{Model, Motion, Params, Simulation, Statistics};

/// One 10 ms point: the airship and the cuboid (absolute), (x, y) each, F_C applied, and the
/// law's counters.
#[derive(Clone, Copy, Debug)]
struct Point {
    airship: [f64; 2],
    cuboid: [f64; 2],
    fc: [f64; 2],
    updates: u64,
    active: Option<Law>,
}

fn point(sim: &SpatialSimulation) -> Point {
    let y = sim.state();
    let o = sim.outputs().unwrap();
    Point {
        airship: [y[0], y[1]],
        cuboid: [y[0] + y[2], y[1] + y[3]],
        fc: [o.forces.fc, o.lateral.fc],
        updates: o.control.counts.updates,
        active: o.control.active,
    }
}

/// `steps` advances of 10 ms; each retune is applied before the advance of its index. The
/// points and the run statistics at the end.
fn run_stats(p: Params, steps: usize, retunes: &[(usize, Params)]) -> (Vec<Point>, Statistics) {
    let mut sim = SpatialSimulation::new(p).unwrap();
    let mut out = vec![point(&sim)];
    for k in 0..steps {
        for (_, q) in retunes.iter().filter(|(at, _)| *at == k) {
            sim.set_params(*q).unwrap();
        }
        sim.advance(0.01).unwrap();
        out.push(point(&sim));
    }
    (out, *sim.statistics())
}

fn run(p: Params, steps: usize, retune: Option<(usize, Params)>) -> Vec<Point> {
    run_stats(p, steps, retune.as_slice()).0
}

/// The planar model's run of the same parameters (x only): x_A, x_C absolute, F_C and
/// ctrl.updates; its adaptive stepper at tolerance 1e-13, cut at the control instants.
fn planar_stats(
    p: Params,
    steps: usize,
    retunes: &[(usize, Params)],
) -> (Vec<[f64; 4]>, Statistics) {
    let plane = |mut q: Params| {
        q.spatial.motion = Motion::Planar;
        q.solver.tolerance = 1e-13;
        q.solver.max_step = 0.01;
        q
    };
    let mut sim = Simulation::new(plane(p)).unwrap();
    let at = |sim: &Simulation| {
        let y = sim.state();
        let o = sim.outputs().unwrap();
        [
            y[0],
            y[0] + y[1],
            o.forces.fc,
            o.control.counts.updates as f64,
        ]
    };
    let mut out = vec![at(&sim)];
    for k in 0..steps {
        for (_, q) in retunes.iter().filter(|(at, _)| *at == k) {
            sim.set_params(plane(*q)).unwrap();
        }
        sim.advance(0.01).unwrap();
        out.push(at(&sim));
    }
    (out, *sim.statistics())
}

fn planar(p: Params, steps: usize, retune: Option<(usize, Params)>) -> Vec<[f64; 4]> {
    planar_stats(p, steps, retune.as_slice()).0
}

/// max |a − b| over a run, and the peak of |b|.
fn gap(a: impl Iterator<Item = f64>, b: impl Iterator<Item = f64>) -> (f64, f64) {
    a.zip(b).fold((0.0, 0.0), |(e, m), (x, y)| {
        (f64::max(e, (x - y).abs()), f64::max(m, y.abs()))
    })
}

fn with_law(law: Law) -> Params {
    let mut p = spatial::defaults();
    p.control.law = law;
    p
}

/// In the plane the 3-D sampled law is the planar one: the swing and deflection vectors are θ
/// and δ1 there (to rounding), the gain is the planar design's, and both sample at the same
/// instants and hold between them. The runs differ only by their steppers: the 3-D fixed 10 ms
/// step against the planar adaptive one at 1e-13, both cut at the instants, so F_C is smooth
/// within each step and the 5th-order step's error is small (measured over 60 s, lqr: x_A
/// 1.8e-14, x_C 1.3e-13, F_C 6.1e-13 of their peaks; held to 1e-11, 1e-11 and 1e-10: a sign or
/// an index wrong in the error vector moves F_C by whole per cents). F_C's y component stays 0.
/// With m_Ay = m_Ax the 40° run is the 0° run rotated, to 1e-9 of each body's peak.
#[test]
fn in_the_plane_the_sampled_laws_are_the_planar_ones_and_they_are_rotation_invariant() {
    for law in [Law::Lqr, Law::LqrScheduled] {
        let p = with_law(law);
        let steps = 6000;
        let (ours, stats) = run_stats(p, steps, &[]);
        let (theirs, planar_stats) = planar_stats(p, steps, &[]);
        let (ea, pa) = gap(
            ours.iter().map(|q| q.airship[0]),
            theirs.iter().map(|q| q[0]),
        );
        let (ec, pc) = gap(
            ours.iter().map(|q| q.cuboid[0] - q.airship[0]),
            theirs.iter().map(|q| q[1] - q[0]),
        );
        let (ef, pf) = gap(ours.iter().map(|q| q.fc[0]), theirs.iter().map(|q| q[2]));
        println!(
            "{law:?}: x_A {:.1e}, x_C {:.1e}, F_C {:.1e} of their peaks",
            ea / pa,
            ec / pc,
            ef / pf
        );
        assert!(pf > 5.0, "the law acts: F_C peaks at {pf} N");
        assert!(ea <= 1e-11 * pa && ec <= 1e-11 * pc && ef <= 1e-10 * pf);
        assert!(ours.iter().all(|q| q.fc[1] == 0.0 && q.active == Some(law)));
        // One update per 10 ms, the first at t = 0, as in the plane.
        assert_eq!(ours.last().unwrap().updates, steps as u64 + 1);
        assert!(ours
            .iter()
            .zip(&theirs)
            .all(|(a, b)| a.updates as f64 == b[3]));
        // The statistics take F_C and the stroke use as held, as the planar ones do: the peak
        // of a held force is one of the samples both models take, so it is held to the same
        // 1e-10 as F_C itself, not to the 1e-5 of a peak read between points.
        for (name, a, b) in [
            ("FCPeak", stats.fc_peak, planar_stats.fc_peak),
            (
                "strokeUsePeak",
                stats.stroke_use_peak,
                planar_stats.stroke_use_peak,
            ),
        ] {
            assert!(
                b > 0.0 && (a - b).abs() <= 1e-10 * b,
                "{name}: {a} against {b}"
            );
        }

        let mut rotated = p;
        rotated.spatial.gust_direction = deg(40.0);
        let turned = run(rotated, steps, None);
        let (s, c) = deg(40.0).sin_cos();
        let rotate = |[x, y]: [f64; 2]| [c * x - s * y, s * x + c * y];
        for body in [|q: &Point| q.airship, |q: &Point| q.cuboid] {
            let peak = ours
                .iter()
                .map(|q| body(q)[0].hypot(body(q)[1]))
                .fold(0.0, f64::max);
            let err = ours
                .iter()
                .zip(&turned)
                .map(|(a, b)| {
                    let r = rotate(body(a));
                    (body(b)[0] - r[0]).hypot(body(b)[1] - r[1])
                })
                .fold(0.0, f64::max);
            assert!(err <= 1e-9 * peak, "{law:?}: {:e}", err / peak);
        }
    }
}

/// The sway axis has its own design: with m_Ay = 900 kg (m_Ax = 500 kg) the y gain is the
/// planar design with a 900 kg airship (docs/control.md §4), not the x gain, and a gust from
/// +Y moves the crane as the planar model with that airship moves it along x: pure y motion is
/// the planar motion turned by 90° (θ = 0, δ1 = 0; the frame does not spin). Same bounds as in
/// the plane (measured: y_A 1.3e-14, y_C 9.6e-14, F_Cy 4.9e-13; the gust's cos 90° ≈ 6e-17
/// leaves an x motion of that order).
#[test]
fn the_sway_axis_is_designed_with_its_own_airship_mass() {
    let mut p = with_law(Law::Lqr);
    p.spatial.airship_mass_y = 900.0;
    let gains = *SpatialModel::new(p).unwrap().gains().unwrap();
    let mut heavy = p;
    heavy.spatial.motion = Motion::Planar;
    heavy.airship_mass = 900.0;
    let independent = gain_at(&Model::new(heavy).unwrap(), p.cable_length).unwrap();
    assert_eq!(gains.y, independent);
    assert!(
        (gains.x - gains.y).amax() > 1e-3 * gains.x.amax(),
        "{gains:?}"
    );

    p.spatial.gust_direction = deg(90.0);
    let steps = 6000;
    let ours = run(p, steps, None);
    let theirs = planar(heavy, steps, None);
    let (ea, pa) = gap(
        ours.iter().map(|q| q.airship[1]),
        theirs.iter().map(|q| q[0]),
    );
    let (ec, pc) = gap(
        ours.iter().map(|q| q.cuboid[1] - q.airship[1]),
        theirs.iter().map(|q| q[1] - q[0]),
    );
    let (ef, pf) = gap(ours.iter().map(|q| q.fc[1]), theirs.iter().map(|q| q[2]));
    println!(
        "sway: y_A {:.1e}, y_C {:.1e}, F_Cy {:.1e} of their peaks",
        ea / pa,
        ec / pc,
        ef / pf
    );
    assert!(ea <= 1e-11 * pa && ec <= 1e-11 * pc && ef <= 1e-10 * pf);
    let x = ours.iter().map(|q| q.airship[0].abs()).fold(0.0, f64::max);
    assert!(x <= 1e-9 * pa, "x_A {x}");
}

/// The force is held between instants: at ctrl.period = 0.05 s it changes only every fifth
/// 10 ms point, and at 0.015 s (not a multiple of the 10 ms step: the step is cut at each
/// instant) the run is still the planar one. A switch from the PD law to lqr mid-run starts a
/// new grid of instants at the switch with a sample there, as the planar stabiliser does.
#[test]
fn the_force_is_held_between_instants_that_need_not_fall_on_steps() {
    let mut p = with_law(Law::Lqr);
    p.control.period = 0.05;
    let ours = run(p, 1000, None);
    let mut changes = 0;
    for (k, w) in ours.windows(2).enumerate() {
        if (k + 1) % 5 != 0 {
            assert_eq!(w[1].fc, w[0].fc, "held at point {}", k + 1);
        } else if w[1].fc != w[0].fc {
            changes += 1;
        }
    }
    assert!(changes > 150, "{changes} of 200 instants changed F_C");
    assert_eq!(ours.last().unwrap().updates, 201);

    for (period, switch) in [(0.015, None), (0.01, Some(500))] {
        let mut p = with_law(Law::Lqr);
        p.control.period = period;
        let retune = switch.map(|at| (at, p));
        let start = match switch {
            Some(_) => with_law(Law::Pd),
            None => p,
        };
        let ours = run(start, 3000, retune);
        let theirs = planar(start, 3000, retune);
        let (ec, pc) = gap(
            ours.iter().map(|q| q.cuboid[0] - q.airship[0]),
            theirs.iter().map(|q| q[1] - q[0]),
        );
        let (ef, pf) = gap(ours.iter().map(|q| q.fc[0]), theirs.iter().map(|q| q[2]));
        println!(
            "period {period}, switch {switch:?}: x_C {:.1e}, F_C {:.1e}",
            ec / pc,
            ef / pf
        );
        // Measured: x_C 9.1e-14 and F_C 4.3e-13 of their peaks at 0.015 s; 8.8e-13 and 1.3e-10
        // with the switch (the PD law's F_C, continuous, is what the fixed step meets first).
        let bound = if switch.is_some() { 1e-9 } else { 1e-10 };
        assert!(ec <= 1e-11 * pc && ef <= bound * pf);
        if let Some(at) = switch {
            assert_eq!(ours[at].active, Some(Law::Pd));
            assert_eq!(ours[at + 1].active, Some(Law::Lqr));
            // The first sample at the switch, then one per 10 ms.
            assert_eq!(ours.last().unwrap().updates, (3000 - at) as u64 + 1);
        } else {
            // Instants at 0, 0.015, ..., 30 s: 2001.
            assert_eq!(ours.last().unwrap().updates, 2001);
        }
    }
}

/// Switching the law mid-run as the planar model does (docs/control.md §7): pd → lqr starts a
/// grid of instants at the switch with a sample there, lqr → lqr_scheduled a new grid too,
/// → pd holds no more, the internal law off takes in.FC (0 here), and back on with lqr samples
/// again. At every 10 ms point the counters equal the planar model's (they run on across the
/// switches) and the cuboid's path is the planar one (to 1e-11 of its peak: measured 2.8e-12).
#[test]
fn switching_laws_mid_run_is_the_planar_models_switching() {
    let pd = with_law(Law::Pd);
    let lqr = with_law(Law::Lqr);
    let scheduled = with_law(Law::LqrScheduled);
    let mut off = lqr;
    off.control.crane_internal = false;
    let retunes = [
        (300, lqr),
        (600, scheduled),
        (900, pd),
        (1200, off),
        (1500, lqr),
    ];
    let (ours, _) = run_stats(pd, 2000, &retunes);
    let (theirs, _) = planar_stats(pd, 2000, &retunes);
    for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert_eq!(a.updates as f64, b[3], "updates at point {k}");
    }
    let updates = |k: usize| ours[k].updates;
    assert_eq!(updates(300), 0);
    assert_eq!(
        updates(600),
        301,
        "301 samples of lqr, the first at the switch"
    );
    assert_eq!(updates(900), 602);
    assert_eq!(
        updates(1500),
        602,
        "the counters stay under pd and with the law off"
    );
    assert_eq!(updates(2000), 602 + 501);
    assert!(ours[1300].fc == [0.0, 0.0] && ours[1300].active.is_none());
    let (ec, pc) = gap(
        ours.iter().map(|q| q.cuboid[0] - q.airship[0]),
        theirs.iter().map(|q| q[1] - q[0]),
    );
    println!("switches: x_C {:.1e} of its peak", ec / pc);
    assert!(ec <= 1e-11 * pc);
}

/// The MPC is still planar: its stroke constraint is a box, which in 3-D is a disk and not a QP.
#[test]
fn the_mpc_is_refused_in_3d_with_the_reason() {
    let err = SpatialModel::new(with_law(Law::Mpc))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ctrl.law = pd, lqr or lqr_scheduled") && err.contains("MPC"),
        "{err}"
    );
}
