//! The wrench-feasible workspace (docs/crane-equations.md §6): grid positions at R = I under the static load of
//! a platform of mass m_T, feasible where the exact test of §5.3 finds a distribution.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::geometry::Geometry;
use super::kinematics::{external_wrench, kinematics};
use super::tension::{distribute, is_feasible, Method, TensionResult};

/// A box grid: `min` to `max` inclusive in steps of `step` along each axis (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub step: f64,
}

impl Default for Grid {
    /// The base grid of §6: x −6.5…6.5, y −4.5…4.5, z 0.5…4.5, step 0.5 m (4617 points).
    fn default() -> Self {
        Grid {
            min: [-6.5, -4.5, 0.5],
            max: [6.5, 4.5, 4.5],
            step: 0.5,
        }
    }
}

impl Grid {
    /// The coordinates along one axis.
    pub fn axis(&self, k: usize) -> Vec<f64> {
        let span = (self.max[k] - self.min[k]) / self.step;
        if !(0.0..1e6).contains(&span) {
            return Vec::new();
        }
        let n = span.round() as usize;
        (0..=n)
            .map(|i| self.min[k] + i as f64 * self.step)
            .collect()
    }
}

/// One grid point: position, feasibility, and the barycentric distribution's margin to the
/// nearest tension limit (NaN where infeasible).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub p: [f64; 3],
    pub feasible: bool,
    pub margin: f64,
}

/// Whether the crane can hold the cuboid at home + (x_c, 0, 0) at rest with the horizontal crane
/// force f_c under the hanging weight (the exact test of §5.3).
pub fn holds(g: &Geometry, x_c: f64, f_c: f64, weight: f64) -> bool {
    holds_at(g, [x_c, 0.0], [f_c, 0.0], weight)
}

/// Whether the crane can hold the cuboid at home + (x_c, y_c, 0) at rest with the horizontal
/// crane force (F_Cx, F_Cy) under the hanging weight (the exact test of §5.3).
pub fn holds_at(g: &Geometry, r_c: [f64; 2], f_c: [f64; 2], weight: f64) -> bool {
    let p = Vector3::from(g.home) + Vector3::new(r_c[0], r_c[1], 0.0);
    let z6 = Vector6::zeros();
    kinematics(g, &p, &Vector3::zeros(), &z6, &z6).is_some_and(|k| {
        let w_req = Vector6::new(f_c[0], f_c[1], weight, 0.0, 0.0, 0.0);
        is_feasible(&k.wrench, &w_req, g.t_min, g.t_max)
    })
}

/// The force directions [`holds_any_direction`] checks: the vertices of a regular 16-gon.
pub const FORCE_DIRECTIONS: usize = 16;

/// The unit vector k of n evenly spaced directions in the plane, (cos 2πk/n, sin 2πk/n).
pub fn direction(k: usize, n: usize) -> [f64; 2] {
    let (s, c) = (2.0 * std::f64::consts::PI * k as f64 / n as f64).sin_cos();
    [c, s]
}

/// Whether the crane can hold the cuboid at home + (x_c, y_c, 0) with every horizontal force of
/// magnitude up to f_max, whatever its direction. For one pose the feasible wrenches W t,
/// t_min ≤ t ≤ t_max, form a convex set, so it is enough that the vertices of a regular 16-gon
/// circumscribing the circle |F| = f_max are feasible: they lie at f_max / cos(π/16).
pub fn holds_any_direction(g: &Geometry, r_c: [f64; 2], f_max: f64, weight: f64) -> bool {
    let radius = f_max / (std::f64::consts::PI / FORCE_DIRECTIONS as f64).cos();
    (0..FORCE_DIRECTIONS).all(|k| {
        let [c, s] = direction(k, FORCE_DIRECTIONS);
        holds_at(g, r_c, [radius * c, radius * s], weight)
    })
}

/// The largest horizontal force the crane can apply with the cuboid at home + (x_c, y_c, 0) in
/// every direction as [`holds_any_direction`] tests it, at most f_hi, to 1 N by bisection (the
/// largest it passes, rounded down: the 16-gon makes it a lower bound of the true capacity by
/// at most 1/cos(π/16) − 1 = 2 %); NaN where it cannot hold the cuboid even at rest. The map of it over the plane is the 3-D stabiliser's
/// workspace (docs/spatial.md §5).
pub fn force_capacity(g: &Geometry, r_c: [f64; 2], weight: f64, f_hi: f64) -> f64 {
    if !holds_at(g, r_c, [0.0, 0.0], weight) {
        return f64::NAN;
    }
    if holds_any_direction(g, r_c, f_hi, weight) {
        return f_hi;
    }
    let (mut good, mut bad) = (0.0, f_hi);
    while bad - good > 1.0 {
        let mid = 0.5 * (good + bad);
        if holds_any_direction(g, r_c, mid, weight) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    good
}

/// [`force_capacity`] on the grid `min` to `max` (inclusive, m) in steps of `step` over the
/// horizontal plane, x fastest: ((x_c, y_c), capacity).
pub fn capacity_map(
    g: &Geometry,
    min: [f64; 2],
    max: [f64; 2],
    step: f64,
    weight: f64,
    f_hi: f64,
) -> Vec<([f64; 2], f64)> {
    let grid = Grid {
        min: [min[0], min[1], 0.0],
        max: [max[0], max[1], 0.0],
        step,
    };
    let (xs, ys) = (grid.axis(0), grid.axis(1));
    ys.iter()
        .flat_map(|&y| xs.iter().map(move |&x| [x, y]))
        .map(|r| (r, force_capacity(g, r, weight, f_hi)))
        .collect()
}

/// The rays along which [`stroke_radius`] scans the disk.
pub const RAYS: usize = 32;

/// The stroke radius the workspace allows in the horizontal plane at the cuboid's height (the
/// 3-D stabiliser's, docs/spatial.md §5): the largest s (to 1 mm, at most `limit`) such that the
/// cuboid holds any force up to f_max ([`holds_any_direction`]) at every point of [`RAYS`] rays
/// from home out to s, scanned outwards in 5 cm steps and refined by bisection at the first
/// failure. The rays sample the disk: a hole narrower than their spacing at s (2π s / 32, 29 cm
/// at 1.5 m) between two of them would be missed.
pub fn stroke_radius(g: &Geometry, f_max: f64, weight: f64, limit: f64) -> f64 {
    let all = |s: f64| {
        (0..RAYS).all(|k| {
            let [c, sn] = direction(k, RAYS);
            holds_any_direction(g, [s * c, s * sn], f_max, weight)
        })
    };
    outwards(all, limit)
}

/// The stroke the workspace allows along x at the cuboid's height: the largest s (to 1 mm, at
/// most `limit`) such that every |x_c| ≤ s holds both ±f_max, scanned outwards in 5 cm steps and
/// refined by bisection at the first failure.
pub fn stroke(g: &Geometry, f_max: f64, weight: f64, limit: f64) -> f64 {
    let all = |x: f64| {
        [(x, f_max), (x, -f_max), (-x, f_max), (-x, -f_max)]
            .iter()
            .all(|&(x, f)| holds(g, x, f, weight))
    };
    outwards(all, limit)
}

/// The largest s ≤ limit with `holds(s')` for every scanned s' ≤ s: 0 if it fails at 0, else
/// outwards in 5 cm steps and, at the first failure, bisection to 1 mm.
fn outwards(holds: impl Fn(f64) -> bool, limit: f64) -> f64 {
    if !holds(0.0) {
        return 0.0;
    }
    let mut good = 0.0;
    while good < limit {
        let next = (good + 0.05_f64).min(limit);
        if !holds(next) {
            let mut bad = next;
            while bad - good > 1e-3 {
                let mid = 0.5 * (good + bad);
                if holds(mid) {
                    good = mid;
                } else {
                    bad = mid;
                }
            }
            return good;
        }
        good = next;
    }
    limit
}

/// Every grid point, x fastest, then y, then z.
pub fn workspace(g: &Geometry, grid: &Grid, mass: f64, gravity: f64) -> Vec<Point> {
    let (xs, ys, zs) = (grid.axis(0), grid.axis(1), grid.axis(2));
    let mut out = Vec::with_capacity(xs.len() * ys.len() * zs.len());
    let z6 = Vector6::zeros();
    for &z in &zs {
        for &y in &ys {
            for &x in &xs {
                let p = Vector3::new(x, y, z);
                let point = match kinematics(g, &p, &Vector3::zeros(), &z6, &z6) {
                    None => Point {
                        p: [x, y, z],
                        feasible: false,
                        margin: f64::NAN,
                    },
                    Some(k) => {
                        let w_req = -external_wrench(
                            g,
                            mass,
                            gravity,
                            &k.rotation,
                            &z6,
                            &z6,
                            &Vector3::zeros(),
                        );
                        let feasible = is_feasible(&k.wrench, &w_req, g.t_min, g.t_max);
                        let margin = match feasible.then(|| {
                            distribute(&k.wrench, &w_req, g.t_min, g.t_max, Method::Barycentric)
                        }) {
                            Some(TensionResult::Ok { t, .. }) => t
                                .iter()
                                .map(|v| (v - g.t_min).min(g.t_max - v))
                                .fold(f64::INFINITY, f64::min),
                            _ => f64::NAN,
                        };
                        Point {
                            p: [x, y, z],
                            feasible,
                            margin,
                        }
                    }
                };
                out.push(point);
            }
        }
    }
    out
}
