//! The crane's limits, applied to every internal law (docs/control.md §3): the stroke guard
//! keeps the cuboid's stopping point inside |x_C| ≤ ctrl.xcMax, then the force saturates at
//! |F_C| ≤ ctrl.fcMax. In 3-D ([`Limits::apply_2d`], docs/spatial.md §5) the same limits act on
//! the horizontal vectors: the stroke is the disk |r_C| ≤ ctrl.xcMax, the guard acts along the
//! radius, the saturation on the force's magnitude.

use crate::cdpm::workspace;
use crate::dual::Scalar;
use crate::dynamics::Model;
use crate::params::Params;

/// The braking deceleration the guard plans with is this share of fcMax over the suspended mass:
/// the other half is left for the law and for the load's pull on the cuboid.
const BRAKE_SHARE: f64 = 0.5;

/// Time constant of the guard's velocity loop, s: ten control periods of the sampled laws.
const GUARD_TIME: f64 = 0.1;

/// The limits at one parameter set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// |F_C| ≤ fc_max, N.
    pub fc_max: f64,
    /// |x_C| ≤ xc_max, m.
    pub xc_max: f64,
    /// a_b: the deceleration the guard plans a stop with, m/s².
    pub brake: f64,
    /// c_g: the guard's force per m/s of excess speed, N·s/m.
    pub gain: f64,
}

/// A 3-D law's demand (F_Cx, F_Cy) after the limits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Limited2 {
    /// The force applied, N.
    pub force: [f64; 2],
    /// The stroke guard changed the demand.
    pub guarded: bool,
    /// The force limit scaled it down.
    pub saturated: bool,
}

/// A law's demand after the limits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Limited {
    /// The force applied, N.
    pub force: f64,
    /// The stroke guard changed the demand.
    pub guarded: bool,
    /// The force limit clipped it.
    pub saturated: bool,
}

impl Limits {
    /// The model's limits. The suspended mass m_b = m_C + m_L + ρ l0 is what F_C must stop
    /// when the load follows the cuboid; it is constant while hoisting (the cable only moves
    /// between the drum, part of m_C, and the hanging length).
    pub fn new(model: &Model) -> Limits {
        Limits::with_stroke(model.params(), model.stroke())
    }

    /// The limits of a parameter set with the stroke (or the 3-D stroke radius) the laws keep.
    pub fn with_stroke(p: &Params, stroke: f64) -> Limits {
        let mass = p.cuboid_mass + p.load_mass + p.cable_rho * p.cable_length;
        Limits {
            fc_max: p.control.fc_max,
            xc_max: stroke,
            brake: BRAKE_SHARE * p.control.fc_max / mass,
            gain: mass / GUARD_TIME,
        }
    }

    /// Where the cuboid stops if braked at a_b from (x, v): x + v|v| / (2 a_b) (eq. 3.1).
    pub fn stopping_point(&self, x: f64, v: f64) -> f64 {
        x + v * v.abs() / (2.0 * self.brake)
    }

    /// The fastest approach towards a wall at signed distance `room` (> 0 inside the stroke)
    /// from which a stop at a_b still ends at the wall: √(2 a_b room), and beyond the wall the
    /// speed of return, −√(2 a_b |room|) (eq. 3.2).
    fn approach_speed<T: Scalar>(&self, room: T) -> T {
        (room.abs() * (2.0 * self.brake)).sqrt() * room.re().signum()
    }

    /// The demand after the guard and the saturation (eq. 3.3): the force is kept within
    /// [c_g (−v⁻ − v), c_g (v⁺ − v)], v± the approach speeds towards the two walls, then
    /// clipped to ±fc_max. Far from the walls the interval is wide and the demand passes.
    pub fn apply(&self, demand: f64, x: f64, v: f64) -> Limited {
        let (force, guarded, saturated) = self.limit(demand, x, v);
        Limited {
            force,
            guarded,
            saturated,
        }
    }

    /// [`Limits::apply`] generic over the scalar (docs/derivatives.md §2): the force, whether
    /// the guard changed it, whether the limit clipped it. The branches are taken on the
    /// values, and the derivative is the active branch's: the demand's inside, the guard's
    /// bound where it holds (a function of x_C, ẋ_C), 0 where the force saturates.
    pub(crate) fn limit<T: Scalar>(&self, demand: T, x: T, v: T) -> (T, bool, bool) {
        let guarded_force = self.guard(demand, x, v);
        let force = guarded_force.clamp(-self.fc_max, self.fc_max);
        (
            force,
            guarded_force.re() != demand.re(),
            force.re() != guarded_force.re(),
        )
    }

    /// The stroke guard alone: the demand kept within [c_g (−v⁻ − v), c_g (v⁺ − v)] (eq. 3.3).
    fn guard<T: Scalar>(&self, demand: T, x: T, v: T) -> T {
        let upper = (self.approach_speed(T::cst(self.xc_max) - x) - v) * self.gain;
        let lower = (-self.approach_speed(x + self.xc_max) - v) * self.gain;
        demand.min(upper).max(lower)
    }

    /// The stroke use of the stopping point, |x_stop| / xc_max (1: the stop ends on a wall).
    pub fn stroke_use(&self, x: f64, v: f64) -> f64 {
        // At most f64::MAX: a force limit so small (subnormal) that a_b is 0 makes the stop
        // infinitely far, and an infinite statistic could not be saved and read back.
        (self.stopping_point(x, v).abs() / self.xc_max).min(f64::MAX)
    }

    /// The limits on the horizontal plane (docs/spatial.md §5, eq. 5.2), rotation-invariant:
    /// with e_r the unit vector from home towards the cuboid r_C, the guard of
    /// eq. 3.3 acts on the demand's radial component (position |r_C|, speed v·e_r, the wall at
    /// xc_max), the tangential component passes; then |F| ≤ fc_max with the radial part first:
    /// it is clipped to ±fc_max, the tangential part scaled into the rest. On the x axis (y = 0, ẏ = 0, F_y = 0) it is [`Limits::apply`]
    /// bit for bit: at x < 0, e_r = −e_x and the guard's interval is the planar one mirrored.
    pub fn apply_2d(&self, demand: [f64; 2], r: [f64; 2], v: [f64; 2]) -> Limited2 {
        let rho = r[0].hypot(r[1]);
        // At home the radius has no direction: the velocity's, else the demand's, else e_x, so
        // that the limits stay rotation-invariant there too.
        let unit = |p: [f64; 2]| {
            let n = p[0].hypot(p[1]);
            (n > 0.0).then(|| [p[0] / n, p[1] / n])
        };
        let e = if rho > 0.0 {
            Some([r[0] / rho, r[1] / rho])
        } else {
            unit(v).or_else(|| unit(demand))
        }
        .unwrap_or([1.0, 0.0]);
        let radial = demand[0] * e[0] + demand[1] * e[1];
        let tangential = [demand[0] - radial * e[0], demand[1] - radial * e[1]];
        let speed = v[0] * e[0] + v[1] * e[1];
        let guarded_radial = self.guard(radial, rho, speed);
        let guarded = guarded_radial != radial;
        // The force limit with the radial part first: the guard's braking must not be given up
        // to a tangential demand. F_r is clipped to ±fc_max as the planar force is, and the
        // tangential part is scaled into what is left, √(fc_max² − F_r²).
        let fc = self.fc_max;
        let f_r = guarded_radial.clamp(-fc, fc);
        let room = (fc * fc - f_r * f_r).max(0.0).sqrt();
        let t_norm = tangential[0].hypot(tangential[1]);
        let scale = if t_norm > room { room / t_norm } else { 1.0 };
        // Rebuilt from the two components (not demand + change), so that on an axis the
        // tangential part is an exact 0 and the force the planar limits' bits.
        let force = [
            f_r * e[0] + tangential[0] * scale,
            f_r * e[1] + tangential[1] * scale,
        ];
        Limited2 {
            force,
            guarded,
            saturated: f_r != guarded_radial || t_norm > room,
        }
    }

    /// The 3-D stroke use: |r_stop| / xc_max with the stopping point r + v|v| / (2 a_b) of a
    /// stop along the velocity (on the x axis, [`Limits::stroke_use`]).
    pub fn stroke_use_2d(&self, r: [f64; 2], v: [f64; 2]) -> f64 {
        let speed = v[0].hypot(v[1]);
        let stop = [
            r[0] + v[0] * speed / (2.0 * self.brake),
            r[1] + v[1] * speed / (2.0 * self.brake),
        ];
        (stop[0].hypot(stop[1]) / self.xc_max).min(f64::MAX)
    }
}

/// The stroke the laws keep (docs/control.md §3): ctrl.xcMax where the crane's wrench-feasible
/// workspace at the cuboid's height holds the cuboid at both ends pushing either way with
/// ctrl.fcMax (the workspace along x is an interval there), else the widest stroke it allows.
pub fn stroke(p: &Params) -> f64 {
    let (g, c, w) = (&p.crane.geometry, &p.control, p.crane_weight());
    let holds_ends = [c.xc_max, -c.xc_max]
        .iter()
        .all(|&x| workspace::holds(g, x, c.fc_max, w) && workspace::holds(g, x, -c.fc_max, w));
    if holds_ends {
        c.xc_max
    } else {
        workspace::stroke(g, c.fc_max, w, c.xc_max)
    }
}

/// The stroke radius the 3-D laws keep (docs/spatial.md §5): ctrl.xcMax where the crane holds
/// any horizontal force up to ctrl.fcMax at home and on the circle |r_C| = ctrl.xcMax (sampled
/// on [`workspace::RAYS`] rays), else the widest disk it allows ([`workspace::stroke_radius`]).
pub fn stroke_radius(p: &Params) -> f64 {
    let (g, c, w) = (&p.crane.geometry, &p.control, p.crane_weight());
    // Home and the circle only, as the planar check takes the two ends: the disk is taken to be
    // star-shaped about home there (no dent inside a circle whose points hold), which the
    // default crane's full scan confirms out to 3.756 m (`the_default_stroke_disk_…`).
    let n = workspace::RAYS;
    let holds_circle = workspace::holds_any_direction(g, [0.0, 0.0], c.fc_max, w)
        && (0..n).all(|k| {
            let [cs, s] = workspace::direction(k, n);
            workspace::holds_any_direction(g, [c.xc_max * cs, c.xc_max * s], c.fc_max, w)
        });
    if holds_circle {
        c.xc_max
    } else {
        workspace::stroke_radius(g, c.fc_max, w, c.xc_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits::new(&Model::new(Params::default()).unwrap())
    }

    #[test]
    fn far_from_the_walls_the_demand_passes_and_the_force_saturates() {
        let l = limits();
        // m_b = 50 + 40 + 1.5·15 = 112.5 kg; a_b = 150 / 112.5 m/s².
        assert!((l.brake - 150.0 / 112.5).abs() < 1e-12);
        let r = l.apply(120.0, 0.0, 0.2);
        assert_eq!((r.force, r.guarded, r.saturated), (120.0, false, false));
        let r = l.apply(-450.0, 0.3, 0.0);
        assert_eq!((r.force, r.guarded, r.saturated), (-300.0, false, true));
    }

    #[test]
    fn near_a_wall_the_guard_brakes_so_that_the_stop_ends_on_it() {
        let l = limits();
        // At 1 m from the wall the largest approach speed is √(2 a_b) = 1.633 m/s.
        let v_max = (2.0 * l.brake).sqrt();
        assert!((l.stopping_point(0.5, v_max) - 1.5).abs() < 1e-12);
        // Slower than that: untouched. Faster: the outward push is replaced by braking.
        assert!(!l.apply(50.0, 0.5, 0.9 * v_max).guarded);
        let r = l.apply(50.0, 0.5, 1.1 * v_max);
        assert!(r.guarded && r.force < 0.0, "{r:?}");
        assert!((r.force + l.gain * 0.1 * v_max).abs() < 1e-9);
        // The same, mirrored, at the other wall.
        let m = l.apply(-50.0, -0.5, -1.1 * v_max);
        assert!(m.guarded && (m.force + r.force).abs() < 1e-9);
        // Beyond the wall at rest the guard pushes back; a demand further out is refused.
        let out = l.apply(80.0, 1.6, 0.0);
        assert!(out.guarded && out.force < 0.0);
        assert!(l.stroke_use(1.6, 0.0) > 1.0 && l.stroke_use(0.5, v_max) == 1.0);
    }

    #[test]
    fn a_guarded_stop_from_any_speed_stays_in_the_stroke() {
        // The cuboid alone as a sliding mass m_b, under a law that always pushes outwards
        // with 250 N: the guard stops it before the wall, whatever the start speed.
        let l = limits();
        let m = 112.5;
        for v0 in [0.0, 0.5, 1.0, 2.0] {
            let (mut x, mut v) = (0.0, v0);
            let mut peak: f64 = 0.0;
            for _ in 0..20_000 {
                let f = l.apply(250.0, x, v).force;
                v += f / m * 1e-3;
                x += v * 1e-3;
                peak = peak.max(x);
            }
            // A start faster than √(2 a_b xc_max) cannot stop in time at a_b, but the guard
            // brakes with all of fc_max: (v0² / (2 fc_max/m)) is what it needs then.
            let allowed = 1.5_f64.max(v0 * v0 / (2.0 * 300.0 / m)) + 0.02;
            assert!(peak <= allowed, "v0 {v0}: peak {peak}");
            assert!((x - 1.5).abs() < 0.05, "v0 {v0}: rests at {x}");
        }
    }
}

#[cfg(test)]
mod plane_tests {
    use super::*;

    fn limits() -> Limits {
        Limits::new(&Model::new(Params::default()).unwrap())
    }

    /// The cases below cover each branch: free, guarded at either wall (inside and beyond it),
    /// saturated, and both, from either side of home and at home itself.
    fn cases() -> Vec<(f64, f64, f64)> {
        let mut out = Vec::new();
        for d in [-450.0, -120.0, -0.0, 0.0, 50.0, 80.0, 299.0, 301.0, 900.0] {
            for x in [-1.7, -1.5, -0.5, -1e-3, 0.0, 1e-3, 0.5, 1.49, 1.6] {
                for v in [-3.0, -1.8, -0.2, 0.0, 0.2, 1.8, 3.0] {
                    out.push((d, x, v));
                }
            }
        }
        out
    }

    /// On the x axis the 3-D limits are the planar ones bit for bit (the 3-D model's planar
    /// identity, docs/spatial.md §6 item 2, rests on it), flags included; only a zero force may
    /// differ in its sign (the guard's bound on a wall is ±0 in the two forms).
    #[test]
    fn on_the_axis_the_plane_limits_are_the_planar_ones_bit_for_bit() {
        let l = limits();
        let (mut guarded, mut saturated) = (0, 0);
        for (d, x, v) in cases() {
            let a = l.apply(d, x, v);
            let b = l.apply_2d([d, 0.0], [x, 0.0], [v, 0.0]);
            let bits = |f: f64| if f == 0.0 { 0 } else { f.to_bits() };
            assert_eq!(
                (bits(b.force[0]), b.force[1], b.guarded, b.saturated),
                (bits(a.force), 0.0, a.guarded, a.saturated),
                "demand {d}, x {x}, v {v}"
            );
            assert_eq!(l.stroke_use_2d([x, 0.0], [v, 0.0]), l.stroke_use(x, v));
            guarded += usize::from(a.guarded);
            saturated += usize::from(a.saturated);
        }
        assert!(guarded > 50 && saturated > 50, "{guarded} {saturated}");
    }

    /// Rotating the demand, the position and the velocity together rotates the force and
    /// keeps the flags (to rounding: 1e-12 of the force scale). Not on a wall exactly: there
    /// the approach speed √(2 a_b (xc_max − |r|)) turns the rotation's rounding of |r|, 1e-16
    /// m, into 1e-8 m/s and 1e-5 N through the guard's gain.
    #[test]
    fn the_plane_limits_are_rotation_invariant() {
        let l = limits();
        let rot = |a: f64, p: [f64; 2]| {
            let (s, c) = a.sin_cos();
            [c * p[0] - s * p[1], s * p[0] + c * p[1]]
        };
        for (d, x, v) in cases().into_iter().filter(|c| c.1.abs() != 1.5) {
            // An off-axis case: a tangential demand and velocity besides the radial ones.
            let (d2, r2, v2) = ([d, 0.3 * d], [x, 0.0], [v, -0.4 * v]);
            let a = l.apply_2d(d2, r2, v2);
            for angle in [0.7, 2.0, -2.9] {
                let b = l.apply_2d(rot(angle, d2), rot(angle, r2), rot(angle, v2));
                let want = rot(angle, a.force);
                let err = (b.force[0] - want[0]).hypot(b.force[1] - want[1]);
                assert!(
                    err <= 1e-12 * 1000.0,
                    "{d2:?} {r2:?} {v2:?} at {angle}: {err:e}"
                );
                assert_eq!((b.guarded, b.saturated), (a.guarded, a.saturated));
            }
        }
    }

    /// The guard acts along the radius only: a tangential demand passes it. The force limit
    /// serves the radial part first: it is clipped to fcMax like the planar force and the
    /// tangential part gets what is left, so a large sideways demand cannot take the guard's
    /// braking away.
    #[test]
    fn the_guard_is_radial_and_the_force_limit_serves_it_first() {
        let l = limits();
        // At 1.45 m out along y, moving out fast: braked in y, the x demand untouched.
        let r = l.apply_2d([40.0, 50.0], [0.0, 1.45], [0.0, 0.5]);
        assert!(r.guarded && !r.saturated, "{r:?}");
        assert_eq!(r.force[0], 40.0);
        let planar = l.apply(50.0, 1.45, 0.5).force;
        assert_eq!(r.force[1], planar);
        assert!(planar < 0.0);
        // Saturated at 0.2 m out along x: a radial 100 N passes, the tangential 400 N is
        // scaled to √(300² − 100²) = 282.8 N; a radial 400 N takes all 300 N, none is left.
        let s = l.apply_2d([100.0, 400.0], [0.2, 0.0], [0.0, 0.0]);
        assert!(s.saturated && !s.guarded);
        let room = (300.0f64 * 300.0 - 100.0 * 100.0).sqrt();
        assert!(
            s.force[0] == 100.0 && (s.force[1] - room).abs() < 1e-12,
            "{s:?}"
        );
        let s = l.apply_2d([400.0, 300.0], [0.2, 0.0], [0.0, 0.0]);
        assert!(s.saturated && s.force == [300.0, 0.0], "{s:?}");
        // Braking hard at the wall while asked to push sideways with 900 N: the braking is
        // the planar guard's, clipped to 300 N, the sideways push what is left: nothing.
        let b = l.apply_2d([50.0, 900.0], [1.45, 0.0], [1.8, 0.0]);
        let planar = l.apply(50.0, 1.45, 1.8).force;
        assert!(b.guarded && b.saturated && planar == -300.0, "{b:?}");
        assert_eq!(b.force, [-300.0, 0.0]);
        // The stop along the velocity: from (1, 0) moving at (0, v), it ends at
        // (1, v² / (2 a_b)).
        let v = 0.5;
        let stop = v * v / (2.0 * l.brake);
        let want = 1.0_f64.hypot(stop) / l.xc_max;
        assert!((l.stroke_use_2d([1.0, 0.0], [0.0, v]) - want).abs() < 1e-15);
    }

    /// What the default crane allows in the plane, printed for docs/spatial.md §5: a disk of
    /// the full ctrl.xcMax, and a narrower one for a lighter crane, never wider than the stroke
    /// along x (the disk needs any force direction at every point, the axis only ±F_x).
    #[test]
    fn the_default_stroke_disk_lies_in_the_workspace() {
        let p = Params::default();
        let (g, w) = (&p.crane.geometry, p.crane_weight());
        let t = std::time::Instant::now();
        assert_eq!(stroke_radius(&p), p.control.xc_max);
        println!("stroke radius check: {:?}", t.elapsed());
        let disk = workspace::stroke_radius(g, p.control.fc_max, w, 20.0);
        let axis = workspace::stroke(g, p.control.fc_max, w, 20.0);
        println!("disk {disk:.3} m, axis {axis:.3} m");
        assert!(
            disk >= p.control.xc_max && disk <= axis + 1e-3,
            "{disk} {axis}"
        );
        // The envelope's lightest crane (5 m of cable, m_L = 10 kg, m_C = 20 kg) holds
        // ±300 N along x out to 1.03 m but not 300 N sideways even at home: no disk at all
        // (SpatialModel::new refuses it, with the reason); at 200 N it has one, narrower than
        // its stroke along x.
        let mut light = Params {
            cable_length: 5.0,
            load_mass: 10.0,
            cuboid_mass: 20.0,
            ..p
        };
        assert_eq!(stroke_radius(&light), 0.0);
        light.control.fc_max = 200.0;
        let narrow = stroke_radius(&light);
        println!(
            "light crane at 200 N: {narrow:.3} m (axis {:.3} m)",
            stroke(&light)
        );
        assert!(narrow < stroke(&light) + 1e-3 && narrow > 0.3, "{narrow}");
        // Just outside the disk some point on some ray fails some force direction.
        let n = workspace::RAYS;
        let fails = (0..n).any(|k| {
            let (s, c) = (2.0 * std::f64::consts::PI * k as f64 / n as f64).sin_cos();
            let r = narrow + 2e-3;
            !workspace::holds_any_direction(
                &light.crane.geometry,
                [r * c, r * s],
                light.control.fc_max,
                light.crane_weight(),
            )
        });
        assert!(fails);
    }

    /// holds_any_direction's 16-gon argument, checked independently: where it holds, forces of
    /// magnitude fcMax in 64 directions (between the vertices too) are each feasible.
    #[test]
    fn holding_the_sixteen_gon_holds_every_direction() {
        let p = Params::default();
        let (g, w, f) = (&p.crane.geometry, p.crane_weight(), p.control.fc_max);
        for r in [[0.0, 0.0], [1.0, 0.5], [-1.2, 0.9], [0.3, -1.4]] {
            assert!(workspace::holds_any_direction(g, r, f, w), "{r:?}");
            for k in 0..64 {
                let (s, c) = (2.0 * std::f64::consts::PI * (k as f64 + 0.5) / 64.0).sin_cos();
                assert!(workspace::holds_at(g, r, [f * c, f * s], w), "{r:?} {k}");
            }
        }
    }
}

#[cfg(test)]
mod workspace_tests {
    use crate::cdpm::workspace::stroke;
    use crate::Params;

    /// What the default crane allows: printed for docs/control.md §3 and checked against the
    /// default stroke.
    #[test]
    fn the_default_stroke_lies_in_the_workspace() {
        let p = Params::default();
        let s = stroke(&p.crane.geometry, p.control.fc_max, p.crane_weight(), 20.0);
        let s0 = stroke(&p.crane.geometry, 0.0, p.crane_weight(), 20.0);
        println!("stroke allowed: {s:.3} m at |F_C| <= 300 N, {s0:.3} m at rest");
        assert!(s >= p.control.xc_max && s0 >= s, "{s} {s0}");
        assert_eq!(super::stroke(&p), 1.5);
        // Beyond the workspace the guard keeps the workspace's stroke.
        let mut q = p;
        q.control.xc_max = s + 1.0;
        assert!(
            (super::stroke(&q) - s).abs() < 2e-3,
            "{}",
            super::stroke(&q)
        );
        // A lighter crane narrows it: the lateral force needs the cables' weight-borne tension
        // (the envelope's lightest case: 5 m of cable, m_L = 10 kg, m_C = 20 kg).
        let light = Params {
            cable_length: 5.0,
            load_mass: 10.0,
            cuboid_mass: 20.0,
            ..p
        };
        let narrow = super::stroke(&light);
        println!("light crane: {narrow:.3} m");
        assert!(narrow < 1.5 && narrow > 0.5, "{narrow}");
    }
}
