//! The crane's cables seen from the planar model (documented in docs/crane.md): the
//! cuboid pose is the home pose shifted by x_C along X with R = I (airship-fixed frame F0), its
//! twist and acceleration come from ẋ_C and ẍ_C, and the eight cables must produce
//!
//!   w_req = (F_C, 0, (m_C + m_L + ρ l_c) g, 0, 0, 0):
//!
//! the crane force F_C (the net horizontal cable force on the cuboid, the generalised force on
//! x_C) plus the static weight of cuboid, load and lifting cable hanging from the pivot at the
//! cuboid's centre. Vertical dynamics and the lifting cable's small horizontal lever are
//! neglected, as in the planar model. This replaces the rigid-load F_ext of docs/crane-equations.md §4.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::geometry::Geometry;
use super::kinematics::{kinematics, Tensions};
use super::tension::{distribute, Method, TensionResult, TensionStatus};

/// What the crane computes from: its geometry and its tension-distribution method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Crane {
    pub geometry: Geometry,
    pub method: Method,
}

/// The crane at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CraneState {
    pub length: [f64; 8],
    pub q_dot: [f64; 8],
    pub q_ddot: [f64; 8],
    /// The distributed tensions (NaN where there is no solution).
    pub tension: [f64; 8],
    /// 0 ok, 1 infeasible, 2 method failed, 3 singular (docs/crane-equations.md §5.6).
    pub status: TensionStatus,
    /// The distance of the closest cable to a tension limit, N (NaN without a distribution).
    pub margin: f64,
    /// ‖W t − w_req‖ / ‖w_req‖ for the reported tensions.
    pub residual: f64,
}

impl Default for CraneState {
    fn default() -> Self {
        CraneState {
            length: [f64::NAN; 8],
            q_dot: [f64::NAN; 8],
            q_ddot: [f64::NAN; 8],
            tension: [f64::NAN; 8],
            status: TensionStatus::Singular,
            margin: f64::NAN,
            residual: f64::NAN,
        }
    }
}

impl Crane {
    /// The cables for the cuboid at x_C (velocity, acceleration) with crane force F_C and a
    /// hanging weight `weight` = (m_C + m_L + ρ l_c) g.
    pub fn state(&self, x_c: f64, v_c: f64, a_c: f64, f_c: f64, weight: f64) -> CraneState {
        self.state_at([x_c, 0.0], [v_c, 0.0], [a_c, 0.0], [f_c, 0.0], weight)
    }

    /// The cables for the cuboid at home + (x_C, y_C, 0) (velocity, acceleration, each (x, y))
    /// with the horizontal crane force (F_Cx, F_Cy): w_req = (F_Cx, F_Cy, weight, 0, 0, 0)
    /// (docs/spatial.md §7, the crane in 3-D).
    pub fn state_at(
        &self,
        x_c: [f64; 2],
        v_c: [f64; 2],
        a_c: [f64; 2],
        f_c: [f64; 2],
        weight: f64,
    ) -> CraneState {
        let g = &self.geometry;
        let p = Vector3::from(g.home) + Vector3::new(x_c[0], x_c[1], 0.0);
        let twist = Vector6::new(v_c[0], v_c[1], 0.0, 0.0, 0.0, 0.0);
        let acc = Vector6::new(a_c[0], a_c[1], 0.0, 0.0, 0.0, 0.0);
        let Some(k) = kinematics(g, &p, &Vector3::zeros(), &twist, &acc) else {
            return CraneState::default();
        };
        let w_req = Vector6::new(f_c[0], f_c[1], weight, 0.0, 0.0, 0.0);
        let result = distribute(&k.wrench, &w_req, g.t_min, g.t_max, self.method);
        // A closed form that fails where Λ ≠ ∅ falls back to the barycentric solution (§5.2):
        // the status still says the chosen method failed; the tensions are valid.
        let tension = match &result {
            TensionResult::Ok { t, .. } => Some(*t),
            TensionResult::MethodFailed { .. } => {
                distribute(&k.wrench, &w_req, g.t_min, g.t_max, Method::Barycentric).tensions()
            }
            _ => None,
        };
        let (margin, residual) = match tension {
            Some(t) => {
                let margin = t
                    .iter()
                    .map(|x| (x - g.t_min).min(g.t_max - x))
                    .fold(f64::INFINITY, f64::min);
                let r = (k.wrench * Tensions::from(t) - w_req).norm()
                    / w_req.norm().max(f64::MIN_POSITIVE);
                (margin, r)
            }
            None => (f64::NAN, f64::NAN),
        };
        CraneState {
            length: k.length,
            q_dot: k.q_dot,
            q_ddot: k.q_ddot,
            tension: tension.unwrap_or([f64::NAN; 8]),
            status: result.status(),
            margin,
            residual,
        }
    }
}
