//! The spatial (3-D) crane model of docs/spatial.md: the airship and the cuboid translate in x
//! and y, the cable swings in θ (in the X–Z plane) and φ (out of it) and bends in δ1, δ2 along
//! the chord frame's transverse directions b1, b2. Knows nothing of FMI.
//!
//! X = (x_A, y_A, x_C, y_C, θ, φ, δ1, δ2) at the fixed hanging length `cable.length`. T, V and the
//! Rayleigh function are closed forms in the coefficients of docs/model-equations.md §4 (the
//! derivation fmu/model/derivation/spatial.py proves them equal to the kinematics truncated to
//! degree 2 in the deflection); the Lagrange terms Ṁ Ẋ − ∂T/∂X and ∂V/∂X come from one pass of a
//! dual number with four tangents (θ, φ, δ1, δ2: M and V depend on nothing else).

use std::f64::consts::PI;

use nalgebra::{SMatrix, SVector};

use crate::actuation::ricker;
use crate::coefficients::Coefficients;
use crate::control::design::Gain;
use crate::control::limits::{stroke_radius, Limited2, Limits};
use crate::control::stabiliser::Stabiliser;
use crate::control::Law;
use crate::dual::{Dual, Scalar};
use crate::enumeration::Enumerated;
use crate::error::ModelError;
use crate::params::{Motion, Params, Variant, CONTROL_LAW, HOIST_INTERNAL, HOIST_TARGET};

pub mod sampler;
pub mod simulation;
pub mod swing;

pub use simulation::SpatialSimulation;

/// X or Ẋ: (x_A, y_A, x_C, y_C, θ, φ, δ1, δ2).
pub type Vec8 = SVector<f64, 8>;
/// M(X).
pub type Mat8 = SMatrix<f64, 8, 8>;
/// y = (X, Ẋ).
pub type State16 = SVector<f64, 16>;

/// Indices of X (and, plus 8, of Ẋ in the state).
pub mod ix {
    pub const XA: usize = 0;
    pub const YA: usize = 1;
    pub const XC: usize = 2;
    pub const YC: usize = 3;
    pub const THETA: usize = 4;
    pub const PHI: usize = 5;
    pub const D1: usize = 6;
    pub const D2: usize = 7;
}

/// Where each planar initial value (x_A, x_C, θ, δ1) and its out-of-plane partner (y_A, y_C,
/// φ, δ2) sit in X; their rates sit 8 further on.
const HALVES: [(usize, usize); 4] = [
    (ix::XA, ix::YA),
    (ix::XC, ix::YC),
    (ix::THETA, ix::PHI),
    (ix::D1, ix::D2),
];

/// y(0) of the spatial model from the parameters: the planar initial state (x components, θ,
/// δ1) and `params.spatial.initial` (y components, φ, δ2), in the order of [`ix`].
pub fn initial_state(p: &Params) -> State16 {
    let mut y = State16::zeros();
    for (k, (i, j)) in HALVES.into_iter().enumerate() {
        for (at, from) in [(i, &p.initial), (j, &p.spatial.initial)] {
            y[at] = from[k];
            y[at + 8] = from[k + 4];
        }
    }
    y
}

/// Sets both halves of the initial state from y(0) in the order of [`ix`] (the inverse of
/// [`initial_state`]).
pub fn set_initial_state(p: &mut Params, y: &State16) {
    for (k, (i, j)) in HALVES.into_iter().enumerate() {
        for (at, to) in [(i, &mut p.initial), (j, &mut p.spatial.initial)] {
            to[k] = y[at];
            to[k + 4] = y[at + 8];
        }
    }
}

/// The default parameters with motion = spatial and the full model (the only variant in 3-D).
pub fn defaults() -> Params {
    let mut p = Params {
        variant: Variant::Full,
        ..Params::default()
    };
    p.spatial.motion = Motion::Spatial;
    p
}

/// The entries of M(X) that vary (docs/spatial.md §3): W = the cable and load's horizontal
/// coupling rows (x and y) over (θ̇, φ̇, δ̇1, δ̇2), and N, the 4×4 block of those rates.
#[derive(Clone, Copy, Debug)]
pub struct MassTerms<T> {
    pub wx: [T; 4],
    pub wy: [T; 4],
    pub n: [[T; 4]; 4],
}

/// Horizontal forces on the two bodies and the gust, N: (x, y) each.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialForces {
    pub fa: [f64; 2],
    pub fc: [f64; 2],
    pub gust: [f64; 2],
}

/// Inputs held between steps: used when the internal laws are off (`in.FA`, `in.FAy`, …); the
/// external gust is always added to the wavelet.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpatialInputs {
    pub fa: [f64; 2],
    pub fc: [f64; 2],
    pub fgust: [f64; 2],
}

/// A validated spatial parameter set with its coefficients.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialModel {
    params: Params,
    c: Coefficients,
    /// The crane's limits on the horizontal plane, with the stroke radius the workspace allows
    /// (docs/spatial.md §5).
    limits: Limits,
    /// M's constant translational block, inverted once ([`SpatialModel::solve`]).
    translation: Translation,
    /// The sampled LQR laws' gains, one per axis (docs/spatial.md §5, eq. 5.3); `None` for the PD
    /// law and without the internal crane law.
    gains: Option<AxisGains>,
}

/// The per-axis LQR gains of the sampled laws in 3-D: each is the planar design (docs/control.md
/// §4, §5) with that axis' airship mass, at the hanging length. With m_Ay = m_Ax they are one
/// gain, and the law is rotation-invariant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisGains {
    /// Surge: the planar design with m_Ax.
    pub x: Gain,
    /// Sway: the planar design with m_Ay.
    pub y: Gain,
}

impl AxisGains {
    /// The planar designs of `ctrl.law` for both axes' airship masses. The planar model's design
    /// cache serves a retune that changes nothing they depend on.
    pub fn design(params: &Params) -> Result<AxisGains, ModelError> {
        let planar = Params {
            spatial: crate::params::Spatial {
                motion: Motion::Planar,
                ..params.spatial
            },
            ..*params
        };
        let design = |airship_mass: f64| -> Result<Gain, ModelError> {
            let p = Params {
                airship_mass,
                ..planar
            };
            let model = crate::dynamics::Model::new(p)?;
            let law =
                Stabiliser::default()
                    .design_for(&model)?
                    .ok_or_else(|| ModelError::Control {
                        reason: format!("ctrl.law = {} has no LQR design", p.control.law.name()),
                    })?;
            Ok(law.gain(p.cable_length))
        };
        Ok(AxisGains {
            x: design(params.airship_mass)?,
            y: design(params.spatial.airship_mass_y)?,
        })
    }
}

/// One axis' 2×2 translational block A = [[m_A, ½ a2], [½ a2, a1]] over (airship, cuboid),
/// inverted: A⁻¹, u = A⁻¹ (1, 1) and α = (1, 1)·u.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Axis {
    inv: [[f64; 2]; 2],
    u: [f64; 2],
    alpha: f64,
}

impl Axis {
    /// `None` unless A is positive definite.
    fn new(m_a: f64, a1: f64, h2: f64) -> Option<Axis> {
        let det = m_a * a1 - h2 * h2;
        if !(m_a > 0.0 && det > 0.0) {
            return None;
        }
        let inv = [[a1 / det, -h2 / det], [-h2 / det, m_a / det]];
        let u = [inv[0][0] + inv[0][1], inv[1][0] + inv[1][1]];
        Some(Axis {
            inv,
            u,
            alpha: u[0] + u[1],
        })
    }

    fn u_dot(&self, r: [f64; 2]) -> f64 {
        self.u[0] * r[0] + self.u[1] * r[1]
    }

    /// A⁻¹ (r − (1, 1) c) = A⁻¹ r − u c.
    fn solve(&self, r: [f64; 2], c: f64) -> [f64; 2] {
        [
            self.inv[0][0] * r[0] + self.inv[0][1] * r[1] - self.u[0] * c,
            self.inv[1][0] * r[0] + self.inv[1][1] * r[1] - self.u[1] * c,
        ]
    }
}

/// Both axes' [`Axis`] (surge with m_Ax, sway with m_Ay).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Translation {
    x: Axis,
    y: Axis,
}

/// What the crane's internal law asks and applies at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CraneDemand {
    /// The rotation-invariant law's (F_Cx, F_Cy) before the limits, N.
    pub demand: [f64; 2],
    /// After the stroke guard and the force limit.
    pub limited: Limited2,
}

impl SpatialModel {
    /// Validates the parameters (their domains hold m_Ay, ψ_g, the y set points and the step),
    /// refuses planar motion and the reduced variants (docs/spatial.md §4: the paper's reduction
    /// has no unique 3-D analogue) and checks M at the initial state.
    pub fn new(params: Params) -> Result<SpatialModel, ModelError> {
        SpatialModel::with_stroke(params, None)
    }

    /// The model of a retuned parameter set (mid-run): as [`SpatialModel::new`], with this
    /// model's stroke radius when nothing it depends on changed (the search costs ≈ 500
    /// feasibility tests, docs/spatial.md §5).
    pub fn retuned(&self, params: Params) -> Result<SpatialModel, ModelError> {
        let inputs = |p: &Params| {
            (
                p.crane.geometry,
                p.control.crane_internal,
                p.control.fc_max.to_bits(),
                p.control.xc_max.to_bits(),
                p.crane_weight().to_bits(),
            )
        };
        let same = inputs(&self.params) == inputs(&params);
        SpatialModel::with_stroke(params, same.then_some(self.limits.xc_max))
    }

    fn with_stroke(params: Params, stroke: Option<f64>) -> Result<SpatialModel, ModelError> {
        params.validate()?;
        if params.spatial.motion != Motion::Spatial {
            return Err(ModelError::Parameter {
                name: crate::params::MOTION,
                value: f64::from(params.spatial.motion.code()),
                reason: "the spatial model needs motion = spatial".into(),
            });
        }
        if params.variant != Variant::Full {
            return Err(ModelError::Parameter {
                name: crate::params::MODEL,
                value: f64::from(params.variant.code()),
                reason: "motion = spatial supports only model = full: the reduced models have \
                         no unique 3-D analogue (docs/spatial.md §4)"
                    .into(),
            });
        }
        // What the 3-D model does not have yet is refused, not ignored.
        let planar_only = if params.control.crane_internal && params.control.law == Law::Mpc {
            Some((
                CONTROL_LAW,
                f64::from(params.control.law.code()),
                "ctrl.law = pd, lqr or lqr_scheduled",
            ))
        } else if !params.hoist.internal {
            Some((HOIST_INTERNAL, 0.0, "hoist.internal = true"))
        } else if params.hoist_target() != params.cable_length {
            Some((
                HOIST_TARGET,
                params.hoist_target(),
                "hoist.target = cable.length",
            ))
        } else {
            None
        };
        if let Some((name, value, needed)) = planar_only {
            return Err(ModelError::Parameter {
                name,
                value,
                reason: format!(
                    "motion = spatial needs {needed}: the MPC (its stroke is a disk, not a \
                     box) and hoisting are planar in this release (docs/spatial.md §7)"
                ),
            });
        }
        // The limits act on the internal law only; without it the stroke is not searched.
        let ctl = &params.control;
        let stroke = match stroke {
            Some(s) => s,
            None if ctl.crane_internal => stroke_radius(&params),
            None => ctl.xc_max,
        };
        if stroke == 0.0 {
            let at_rest = crate::cdpm::workspace::holds_at(
                &params.crane.geometry,
                [0.0, 0.0],
                [0.0, 0.0],
                params.crane_weight(),
            );
            return Err(if at_rest {
                ModelError::Parameter {
                    name: crate::params::CTRL_FC_MAX,
                    value: ctl.fc_max,
                    reason: "motion = spatial: the crane cannot apply this force in every \
                             horizontal direction even at home (docs/spatial.md §5); lower it"
                        .into(),
                }
            } else {
                ModelError::Parameter {
                    name: crate::params::LOAD_MASS,
                    value: params.load_mass,
                    reason: "the crane cannot hold the cuboid and its load even at rest at \
                             home, within the cables' tension limits"
                        .into(),
                }
            });
        }
        let c = Coefficients::new(&params);
        let h2 = 0.5 * c.a2;
        let a0y = c.a0 - params.airship_mass + params.spatial.airship_mass_y;
        let translation = match (Axis::new(c.a0, c.a1, h2), Axis::new(a0y, c.a1, h2)) {
            (Some(x), Some(y)) => Translation { x, y },
            _ => {
                return Err(ModelError::MassMatrix {
                    t: 0.0,
                    theta: params.initial[2],
                    delta: params.initial[3].hypot(params.spatial.initial[3]),
                })
            }
        };
        let gains = if ctl.crane_internal && ctl.law.is_sampled() {
            Some(AxisGains::design(&params)?)
        } else {
            None
        };
        let model = SpatialModel {
            c,
            limits: Limits::with_stroke(&params, stroke),
            translation,
            gains,
            params,
        };
        let y0 = initial_state(&params);
        let x0 = Vec8::from_fn(|i, _| y0[i]);
        if model.mass_matrix(&x0).cholesky().is_none() {
            return Err(ModelError::MassMatrix {
                t: 0.0,
                theta: x0[ix::THETA],
                delta: x0[ix::D1].hypot(x0[ix::D2]),
            });
        }
        Ok(model)
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn coefficients(&self) -> &Coefficients {
        &self.c
    }

    /// The crane's limits; `xc_max` is the stroke radius the laws keep.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The sampled laws' per-axis gains (`None`: the PD law, or F_C from the input).
    pub fn gains(&self) -> Option<&AxisGains> {
        self.gains.as_ref()
    }

    /// a0 for the sway axis: the surge mass m_Ax replaced by m_Ay.
    fn a0y(&self) -> f64 {
        self.c.a0 - self.params.airship_mass + self.params.spatial.airship_mass_y
    }

    /// W and N at (θ, φ, δ1, δ2), generic over the scalar. With Ω1 = θ̇ cos φ, Ω2 = φ̇,
    /// Ω3 = θ̇ sin φ, c = (δ̇1 − δ2 Ω3, δ̇2 + δ1 Ω3), e = δ1 Ω1 + δ2 Ω2, D = δ1² + δ2²:
    /// T_rel = ½ A |Ω|² + ½ a11 (e² + |c|²) + ½ a7 Ω·c with A = a3 − (a11 − a4) D, and
    /// T_cross = U·[a (a9 Ḋ/2 − a5 e/2) + b_i (½(a8 + a9 D) Ω_i + a5 c_i / 2)] (docs/spatial.md §3).
    pub fn mass_terms<T: Scalar>(&self, q: [T; 4]) -> MassTerms<T> {
        let c = &self.c;
        let [th, ph, d1, d2] = q;
        let (st, ct) = th.sin_cos();
        let (sp, cp) = ph.sin_cos();
        let dd = d1 * d1 + d2 * d2;
        let big_a = T::cst(c.a3) - dd * (c.a11 - c.a4);
        let (h5, h7) = (0.5 * c.a5, 0.5 * c.a7);
        let e = (dd * c.a9 + c.a8) * 0.5;
        let zero = T::cst(0.0);
        // The horizontal parts of a (a9 Dh − h5 e) + b1 (E Ω1 + h5 c1) + b2 (E Ω2 + h5 c2) per
        // rate, Dh = Ḋ/2, with a = (st cp, sp, −ct cp), b1 = (ct, 0, st), b2 = (−st sp, cp, ct sp),
        // and cp² + sp² = 1 used so that what vanishes is an exact zero (y row of θ̇).
        let wx = [
            e * ct * cp - (d1 * st + d2 * ct * sp) * h5,
            -(d2 * st * cp * h5 + e * st * sp),
            d1 * st * cp * c.a9 + ct * h5,
            d2 * st * cp * c.a9 - st * sp * h5,
        ];
        let wy = [
            zero,
            e * cp - d2 * sp * h5,
            d1 * sp * c.a9,
            d2 * sp * c.a9 + cp * h5,
        ];
        let n00 = big_a * cp * cp + (d1 * d1 + d2 * d2 * sp * sp) * c.a11 - d2 * sp * cp * c.a7;
        let n01 = d1 * d2 * cp * c.a11 + d1 * sp * h7;
        let n02 = cp * h7 - d2 * sp * c.a11;
        let n03 = d1 * sp * c.a11;
        let n11 = big_a + d2 * d2 * c.a11;
        let a11 = T::cst(c.a11);
        let n = [
            [n00, n01, n02, n03],
            [n01, n11, zero, T::cst(h7)],
            [n02, zero, a11, zero],
            [n03, T::cst(h7), zero, a11],
        ];
        MassTerms { wx, wy, n }
    }

    /// M(X) from its terms.
    fn assemble(&self, m: &MassTerms<f64>) -> Mat8 {
        let c = &self.c;
        let h2 = 0.5 * c.a2;
        let mut mass = Mat8::zeros();
        mass[(0, 0)] = c.a0;
        mass[(1, 1)] = self.a0y();
        mass[(2, 2)] = c.a1;
        mass[(3, 3)] = c.a1;
        for (i, j) in [(0, 2), (1, 3)] {
            mass[(i, j)] = h2;
            mass[(j, i)] = h2;
        }
        for k in 0..4 {
            for (row, w) in [(0, m.wx[k]), (2, m.wx[k]), (1, m.wy[k]), (3, m.wy[k])] {
                mass[(row, 4 + k)] = w;
                mass[(4 + k, row)] = w;
            }
            for j in 0..4 {
                mass[(4 + k, 4 + j)] = m.n[k][j];
            }
        }
        mass
    }

    /// M(X).
    pub fn mass_matrix(&self, x: &Vec8) -> Mat8 {
        self.assemble(&self.mass_terms([x[4], x[5], x[6], x[7]]))
    }

    /// M(X) Ẋ, generic over the scalar (the angles' and deflections' scalar; Ẋ a constant).
    fn momenta_t<T: Scalar>(&self, m: &MassTerms<T>, v: &[f64; 8]) -> [T; 8] {
        let c = &self.c;
        let h2 = 0.5 * c.a2;
        let r = [v[4], v[5], v[6], v[7]];
        let dot = |w: &[T; 4]| w[0] * r[0] + w[1] * r[1] + w[2] * r[2] + w[3] * r[3];
        let (wxr, wyr) = (dot(&m.wx), dot(&m.wy));
        let (ux, uy) = (v[0] + v[2], v[1] + v[3]);
        let mut p = [
            wxr + (v[0] * c.a0 + v[2] * h2),
            wyr + (v[1] * self.a0y() + v[3] * h2),
            wxr + (v[0] * h2 + v[2] * c.a1),
            wyr + (v[1] * h2 + v[3] * c.a1),
            T::cst(0.0),
            T::cst(0.0),
            T::cst(0.0),
            T::cst(0.0),
        ];
        for k in 0..4 {
            p[4 + k] = m.wx[k] * ux + m.wy[k] * uy + dot(&m.n[k]);
        }
        p
    }

    /// Generalised momenta M(X) Ẋ; components 0–3 are p_Ax, p_Ay, p_Cx, p_Cy.
    pub fn momenta(&self, x: &Vec8, v: &Vec8) -> Vec8 {
        let m = self.mass_terms([x[4], x[5], x[6], x[7]]);
        Vec8::from(self.momenta_t(&m, &arr(v)))
    }

    /// T = ½ Ẋᵀ M(X) Ẋ.
    pub fn kinetic(&self, x: &Vec8, v: &Vec8) -> f64 {
        0.5 * v.dot(&self.momenta(x, v))
    }

    /// V(X) = ½ K_ff D + cos θ cos φ (G_rr + ½ G_rf D) + G_ff d_z, d_z = δ1 sin θ + δ2 cos θ sin φ
    /// (bending, and the weight of cable and load; docs/spatial.md §3), generic over the scalar.
    pub fn potential_t<T: Scalar>(&self, q: [T; 4]) -> T {
        let c = &self.c;
        let [th, ph, d1, d2] = q;
        let (st, ct) = th.sin_cos();
        let (sp, cp) = ph.sin_cos();
        let dd = d1 * d1 + d2 * d2;
        dd * (0.5 * c.k_ff)
            + ct * cp * (dd * (0.5 * c.g_rf) + c.g_rr)
            + (d1 * st + d2 * ct * sp) * c.g_ff
    }

    pub fn potential(&self, x: &Vec8) -> f64 {
        self.potential_t([x[4], x[5], x[6], x[7]])
    }

    /// The deflection's rate within the chord frame, c = (δ̇1 − δ2 θ̇ sin φ, δ̇2 + δ1 θ̇ sin φ):
    /// (ẇ_zz)_⊥ = 2 (c1 b1 + c2 b2), so F_R = ½ B44 |c|² (docs/spatial.md §2).
    fn frame_rate(x: &Vec8, v: &Vec8) -> (f64, f64, f64) {
        let sp = x[5].sin();
        let o3 = v[4] * sp;
        (v[6] - x[7] * o3, v[7] + x[6] * o3, sp)
    }

    /// The Rayleigh function F_R = ½ B44 |c|².
    pub fn rayleigh(&self, x: &Vec8, v: &Vec8) -> f64 {
        let (c1, c2, _) = SpatialModel::frame_rate(x, v);
        0.5 * self.c.b44 * (c1 * c1 + c2 * c2)
    }

    /// The bias b = Ṁ Ẋ − ∂T/∂X + ∂V/∂X + ∂F_R/∂Ẋ, so that M Ẍ = τ − b, with M(X).
    pub fn bias(&self, x: &Vec8, v: &Vec8) -> (Mat8, Vec8) {
        let (m, b) = self.bias_terms(x, v);
        (self.assemble(&m), b)
    }

    /// [`SpatialModel::bias`] with M's varying terms instead of M.
    fn bias_terms(&self, x: &Vec8, v: &Vec8) -> (MassTerms<f64>, Vec8) {
        type D = Dual<4>;
        let q: [D; 4] = std::array::from_fn(|k| D::seed(x[4 + k], k));
        let m = self.mass_terms(q);
        let va = arr(v);
        let p = self.momenta_t(&m, &va);
        let dv = self.potential_t(q);
        let r = [v[4], v[5], v[6], v[7]];
        let mut b = Vec8::zeros();
        for i in 0..8 {
            // Ṁ Ẋ: the momenta's rate along the motion at Ẍ = 0.
            b[i] =
                p[i].eps[0] * r[0] + p[i].eps[1] * r[1] + p[i].eps[2] * r[2] + p[i].eps[3] * r[3];
        }
        for k in 0..4 {
            // ∂T/∂q_k = ½ Ẋᵀ (∂M/∂q_k) Ẋ.
            let dt: f64 = (0..8).map(|i| va[i] * p[i].eps[k]).sum::<f64>() * 0.5;
            b[4 + k] += dv.eps[k] - dt;
        }
        let (c1, c2, sp) = SpatialModel::frame_rate(x, v);
        let b44 = self.c.b44;
        b[4] += b44 * sp * (x[6] * c2 - x[7] * c1);
        b[6] += b44 * c1;
        b[7] += b44 * c2;
        let re = MassTerms {
            wx: m.wx.map(|d| d.re),
            wy: m.wy.map(|d| d.re),
            n: m.n.map(|row| row.map(|d| d.re)),
        };
        (re, b)
    }

    /// Ẍ = M⁻¹(τ − b) for generalised forces τ; `None` where M(X) is not positive definite.
    pub fn accelerations(&self, x: &Vec8, v: &Vec8, tau: &Vec8) -> Option<Vec8> {
        let (m, b) = self.bias_terms(x, v);
        self.solve(&m, &(tau - b))
    }

    /// M⁻¹ r by blocks (docs/spatial.md §4). M = [[A, B], [Bᵀ, N]]: A the constant
    /// translational block, two 2×2 blocks A_x over (x_A, x_C) and A_y over (y_A, y_C); B's rows
    /// are w_x for x_A and x_C alike and w_y for y_A and y_C. With u = A_x⁻¹ (1, 1) and
    /// α = (1, 1)·u per axis, Bᵀ A⁻¹ B = α_x w_x w_xᵀ + α_y w_y w_yᵀ, so the swing block is the
    /// 4×4 Schur complement S = N − α_x w_x w_xᵀ − α_y w_y w_yᵀ: S z = r_q − w_x (u_x·r_x) −
    /// w_y (u_y·r_y) gives (θ̈, φ̈, δ̈1, δ̈2), then each axis A⁻¹ r less u (w·z). M is positive
    /// definite exactly when A (checked once) and S are; `None` otherwise.
    fn solve(&self, m: &MassTerms<f64>, r: &Vec8) -> Option<Vec8> {
        let t = &self.translation;
        let mut s = nalgebra::Matrix4::from_fn(|i, j| {
            m.n[i][j] - t.x.alpha * m.wx[i] * m.wx[j] - t.y.alpha * m.wy[i] * m.wy[j]
        });
        // Exactly symmetric, as nalgebra's Cholesky reads the lower triangle only.
        for i in 0..4 {
            for j in 0..i {
                s[(j, i)] = s[(i, j)];
            }
        }
        let (rx, ry) = ([r[0], r[2]], [r[1], r[3]]);
        let (bx, by) = (t.x.u_dot(rx), t.y.u_dot(ry));
        let rq = nalgebra::Vector4::from_fn(|k, _| r[4 + k] - m.wx[k] * bx - m.wy[k] * by);
        let z = s.cholesky()?.solve(&rq);
        let dot = |w: &[f64; 4]| w[0] * z[0] + w[1] * z[1] + w[2] * z[2] + w[3] * z[3];
        let ax = t.x.solve(rx, dot(&m.wx));
        let ay = t.y.solve(ry, dot(&m.wy));
        Some(Vec8::from([
            ax[0], ay[0], ax[1], ay[1], z[0], z[1], z[2], z[3],
        ]))
    }

    /// The horizontal position (x, y) of the load centre p_L = G + S_L a + P d, with
    /// S_L = l + r_L − ½ Q D, P = l² + 2 r_L l, Q = 4l²(l + 3 r_L)/3 (docs/spatial.md §1), and its
    /// height z from the suspension point.
    pub fn load_position(&self, x: &Vec8) -> [f64; 3] {
        let p = &self.params;
        let (l, r) = (p.cable_length, p.load_radius);
        let (st, ct) = x[4].sin_cos();
        let (sp, cp) = x[5].sin_cos();
        let (d1, d2) = (x[6], x[7]);
        let big_p = l * (l + 2.0 * r);
        let big_q = 4.0 * l * l * (l + 3.0 * r) / 3.0;
        let s_l = l + r - 0.5 * big_q * (d1 * d1 + d2 * d2);
        let a = [st * cp, sp, -ct * cp];
        let d = [d1 * ct - d2 * st * sp, d2 * cp, d1 * st + d2 * ct * sp];
        [
            x[0] + x[2] + s_l * a[0] + big_p * d[0],
            x[1] + x[3] + s_l * a[1] + big_p * d[1],
            s_l * a[2] + big_p * d[2],
        ]
    }

    /// The forces at time t and state y: the airship's PD per axis (or the inputs), the crane's
    /// rotation-invariant stabiliser (docs/spatial.md §5, or the inputs) and the Ricker gust along
    /// ψ_g plus the external gust.
    pub fn forces(&self, inputs: &SpatialInputs, t: f64, y: &State16) -> SpatialForces {
        self.forces_holding(inputs, None, t, y)
    }

    /// The forces with F_C = `held` where a sampled law holds it (the law's value at y
    /// otherwise).
    pub fn forces_holding(
        &self,
        inputs: &SpatialInputs,
        held: Option<[f64; 2]>,
        t: f64,
        y: &State16,
    ) -> SpatialForces {
        let p = &self.params;
        let ctl = &p.control;
        let sp = &p.spatial;
        let fa = if ctl.airship_internal {
            [
                -(y[ix::XA] - ctl.xa_d) * ctl.kp_a - y[8 + ix::XA] * ctl.kv_a,
                -(y[ix::YA] - sp.ya_d) * ctl.kp_a - y[8 + ix::YA] * ctl.kv_a,
            ]
        } else {
            inputs.fa
        };
        // A held force is the internal law's: it is not computed again at each evaluation.
        let fc = match held.filter(|_| ctl.crane_internal) {
            Some(f) => f,
            None => self.crane_demand(y).map_or(inputs.fc, |c| c.limited.force),
        };
        let g = ricker(&p.gust, t);
        let (s, c) = sp.gust_direction.sin_cos();
        // ψ_g = 0 exactly: the wavelet along +X with no rounding of cos 0 = 1, sin 0 = 0.
        SpatialForces {
            fa,
            fc,
            gust: [inputs.fgust[0] + g * c, inputs.fgust[1] + g * s],
        }
    }

    /// The crane law's demand at y, the rotation-invariant PD law (docs/spatial.md §5, eq. 5.1)
    /// or a sampled law's LQR (eq. 5.3, evaluated at y: the simulation samples and holds it),
    /// and the force after the limits (eq. 5.2); `None` when F_C is the input
    /// (`ctrl.craneInternal = false`).
    pub fn crane_demand(&self, y: &State16) -> Option<CraneDemand> {
        let ctl = &self.params.control;
        if !ctl.crane_internal {
            return None;
        }
        let sw = swing::Swing::of(y);
        let demand: [f64; 2] = match &self.gains {
            Some(g) => {
                let sp = &self.params.spatial;
                let (set_a, set_c) = ([ctl.xa_d, sp.ya_d], [ctl.xc_d, sp.yc_d]);
                // Each axis' error in the planar state's order (x_A, x_C, θ, δ and their
                // rates), with the swing and deflection vectors for θ and δ.
                std::array::from_fn(|k| {
                    let e = SVector::<f64, 8>::from([
                        y[ix::XA + k] - set_a[k],
                        y[ix::XC + k] - set_c[k],
                        sw.s[k],
                        sw.d_h[k],
                        y[8 + ix::XA + k],
                        y[8 + ix::XC + k],
                        sw.s_dot[k],
                        sw.d_h_dot[k],
                    ]);
                    -((if k == 0 { g.x } else { g.y }) * e)[0]
                })
            }
            None => {
                let set = [ctl.xc_d, self.params.spatial.yc_d];
                std::array::from_fn(|k| {
                    (sw.s[k] * ctl.kp_theta
                        + sw.s_dot[k] * ctl.kv_theta
                        + sw.d_h[k] * ctl.kp_delta
                        + sw.d_h_dot[k] * ctl.kv_delta)
                        * ctl.sign
                        - (y[ix::XC + k] - set[k]) * ctl.kp_c
                        - y[8 + ix::XC + k] * ctl.kv_c
                })
            }
        };
        let r = [y[ix::XC], y[ix::YC]];
        let v = [y[8 + ix::XC], y[8 + ix::YC]];
        Some(CraneDemand {
            demand,
            limited: self.limits.apply_2d(demand, r, v),
        })
    }

    /// ẏ = (Ẋ, Ẍ) at time t.
    pub fn derivative(
        &self,
        inputs: &SpatialInputs,
        t: f64,
        y: &State16,
    ) -> Result<State16, ModelError> {
        self.derivative_holding(inputs, None, t, y)
    }

    /// ẏ with F_C = `held` where a sampled law holds it ([`SpatialModel::forces_holding`]).
    pub fn derivative_holding(
        &self,
        inputs: &SpatialInputs,
        held: Option<[f64; 2]>,
        t: f64,
        y: &State16,
    ) -> Result<State16, ModelError> {
        let f = self.forces_holding(inputs, held, t, y);
        let x = Vec8::from_fn(|i, _| y[i]);
        let v = Vec8::from_fn(|i, _| y[8 + i]);
        let tau = Vec8::from([
            f.fa[0] + f.gust[0],
            f.fa[1] + f.gust[1],
            f.fc[0],
            f.fc[1],
            0.0,
            0.0,
            0.0,
            0.0,
        ]);
        let acc = self
            .accelerations(&x, &v, &tau)
            .ok_or(ModelError::MassMatrix {
                t,
                theta: x[4],
                delta: x[6].hypot(x[7]),
            })?;
        Ok(State16::from_fn(
            |i, _| if i < 8 { v[i] } else { acc[i - 8] },
        ))
    }

    /// E = T + V.
    pub fn energy(&self, y: &State16) -> f64 {
        let x = Vec8::from_fn(|i, _| y[i]);
        let v = Vec8::from_fn(|i, _| y[8 + i]);
        self.kinetic(&x, &v) + self.potential(&x)
    }
}

/// The components of a Vec8.
#[inline(always)]
fn arr(x: &Vec8) -> [f64; 8] {
    std::array::from_fn(|i| x[i])
}

/// Degrees to radians, for tests and docs.
pub fn deg(d: f64) -> f64 {
    d * PI / 180.0
}
