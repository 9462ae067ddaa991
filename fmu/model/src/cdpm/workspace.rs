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
    let p = Vector3::from(g.home) + Vector3::new(x_c, 0.0, 0.0);
    let z6 = Vector6::zeros();
    kinematics(g, &p, &Vector3::zeros(), &z6, &z6).is_some_and(|k| {
        let w_req = Vector6::new(f_c, 0.0, weight, 0.0, 0.0, 0.0);
        is_feasible(&k.wrench, &w_req, g.t_min, g.t_max)
    })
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
    if !all(0.0) {
        return 0.0;
    }
    let mut good = 0.0;
    while good < limit {
        let next = (good + 0.05_f64).min(limit);
        if !all(next) {
            let mut bad = next;
            while bad - good > 1e-3 {
                let mid = 0.5 * (good + bad);
                if all(mid) {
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
