//! A constrained linear MPC of the stabiliser force F_C, solved as a condensed QP by Clarabel.
//!
//! The design model is the discrete plant x⁺ = Ad x + Bd u at the prediction step Tp (the input is
//! held over each step: move blocking when Tp is longer than the control period). With the inputs
//! v_k = u_k / u_max as unknowns, x_k = Ad^k x0 + Σ_{j<k} Ad^{k−1−j} Bd u_j, and the QP is
//!
//! ```text
//! minimise   Σ_{k=1}^{N−1} x_kᵀ Q x_k + Σ_{k=0}^{N−1} r u_k² + x_Nᵀ P x_N  +  w (s + s²)
//! subject to |v_k| ≤ 1                    (k = 0 … N−1, hard)
//!            |x_C,k| / x_max ≤ 1 + s      (k = 1 … N, soft: one shared slack s ≥ 0)
//! ```
//!
//! so it is feasible from any state, even one already beyond the stroke. The linear penalty makes
//! the slack exact (s = 0 whenever the hard stroke can be kept, for w large enough), the quadratic one
//! makes the optimum unique.
//!
//! Scaling: states are divided by nominal magnitudes ([`MpcSettings::state_scale`]; δ and δ̇ are
//! ~1e-5), inputs by u_max, the stroke rows by x_max, and the cost by the mean diagonal of its
//! Hessian, so every entry the solver sees is of order one. `w` is in those normalised cost units.
//!
//! Everything that does not depend on x0 is computed in [`Mpc::new`] / [`Mpc::update_model`];
//! [`Mpc::solve`] forms the linear term and the stroke bounds (O(N·8)), and
//! - returns the unconstrained optimum −H⁻¹ f (precomputed gain, no iteration) when it already keeps
//!   every constraint: for a convex QP that is the solution;
//! - otherwise updates q and b in the persistent Clarabel solver and re-solves.
//!
//! Clarabel is an interior-point method and has no warm start: each solve starts from its own
//! initial point. The result is therefore a function of (model, x0) alone, independent of the call
//! history, so an FMU needs to save nothing of it in its state.

use std::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector, SVector};

/// Number of states of the design model.
pub const STATES: usize = 8;
/// Index of the cuboid stroke x_C in the state.
const STROKE: usize = 1;

/// Tuning of the MPC.
#[derive(Clone, Debug, PartialEq)]
pub struct MpcSettings {
    /// Prediction steps N.
    pub horizon: usize,
    /// Prediction step Tp (s): the input is held over each step. Only documents what `ad`, `bd`
    /// were discretised at; the MPC itself does not use it.
    pub step: f64,
    /// Interior-point iteration bound (deterministic work bound): more is an error.
    pub max_iterations: u32,
    /// Penalty w of the stroke slack, in normalised cost units (see the module doc).
    pub stroke_weight: f64,
    /// Nominal magnitude of each state, by which the QP is scaled.
    pub state_scale: [f64; STATES],
    /// Return the unconstrained optimum without calling the solver when it keeps every constraint.
    pub shortcut: bool,
}

impl Default for MpcSettings {
    fn default() -> MpcSettings {
        MpcSettings {
            horizon: 25,
            step: 0.2,
            max_iterations: 50,
            stroke_weight: 1e3,
            state_scale: [1.0, 1.0, 1.0, 1e-5, 1.0, 1.0, 1.0, 1e-5],
            shortcut: true,
        }
    }
}

/// Why the MPC gave no move; the host then falls back to its LQR.
#[derive(Clone, Debug, PartialEq)]
pub enum MpcError {
    /// A matrix or vector of the wrong size.
    Shape(&'static str),
    /// A NaN or infinite value, or one out of its domain (weights, bounds, settings).
    Invalid(&'static str),
    /// The condensed Hessian is not positive definite (Q, P not positive semidefinite, r ≤ 0).
    NotConvex,
    /// The solver refused the problem data.
    Setup(String),
    /// The solver ended with another status than solved (the iteration bound included).
    NotSolved { status: String, iterations: u32 },
}

impl fmt::Display for MpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MpcError::Shape(what) => write!(f, "MPC: wrong size of {what}"),
            MpcError::Invalid(what) => write!(f, "MPC: invalid {what}"),
            MpcError::NotConvex => write!(f, "MPC: the QP's Hessian is not positive definite"),
            MpcError::Setup(why) => write!(f, "MPC: solver setup failed: {why}"),
            MpcError::NotSolved { status, iterations } => {
                write!(
                    f,
                    "MPC: solver ended {status} after {iterations} iterations"
                )
            }
        }
    }
}

impl std::error::Error for MpcError {}

/// One solve's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcStep {
    /// The first move F_C (N), within ±u_max.
    pub u: f64,
    /// max |x_C| (m) over the predicted steps 1 … N.
    pub predicted_stroke: f64,
    /// Interior-point iterations; 0 when the unconstrained optimum was taken.
    pub iterations: u32,
    /// Stroke violation (m) the solution accepts: max(predicted_stroke − x_max, 0).
    pub slack: f64,
}

/// The condensed, scaled QP data that depend on the model but not on x0.
struct Condensed {
    /// Hessian (normalised) of the cost in v: the cost is vᵀ H v + 2 ξ0ᵀ Fᵀ v + const.
    h: DMatrix<f64>,
    /// N × 8: the linear term is 2 F ξ0 (normalised).
    f: DMatrix<f64>,
    /// N × 8: the unconstrained optimum v* = −K ξ0.
    k: DMatrix<f64>,
    /// N × N: stroke x_C,k / x_max = G v + E ξ0 (rows k = 1 … N).
    g: DMatrix<f64>,
    /// N × 8.
    e: DMatrix<f64>,
}

/// Constrained linear MPC of F_C; see the module doc.
pub struct Mpc {
    settings: MpcSettings,
    u_max: f64,
    x_max: f64,
    /// Scaled Q, r (r u_max²), kept for update_model.
    q: DMatrix<f64>,
    r: f64,
    data: Condensed,
    solver: DefaultSolver<f64>,
    /// Buffers of q and b, so solve allocates little.
    q_buf: Vec<f64>,
    b_buf: Vec<f64>,
}

fn all_finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

fn check_square(m: &DMatrix<f64>, what: &'static str) -> Result<(), MpcError> {
    if m.shape() != (STATES, STATES) {
        return Err(MpcError::Shape(what));
    }
    if !all_finite(m) {
        return Err(MpcError::Invalid(what));
    }
    Ok(())
}

fn check_model(
    ad: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    p_terminal: &DMatrix<f64>,
) -> Result<(), MpcError> {
    check_square(ad, "ad")?;
    check_square(p_terminal, "p_terminal")?;
    if bd.shape() != (STATES, 1) {
        return Err(MpcError::Shape("bd"));
    }
    if !all_finite(bd) {
        return Err(MpcError::Invalid("bd"));
    }
    Ok(())
}

/// Symmetric part of a square matrix.
fn sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

impl Mpc {
    /// The MPC of the discrete model (`ad`, `bd`: ZOH at the prediction step), weights `q` (8×8),
    /// `r` (1/N²), terminal weight `p_terminal` (8×8, e.g. the DARE's solution), input bound
    /// `u_max` (N) and stroke `x_max` (m).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ad: &DMatrix<f64>,
        bd: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: f64,
        p_terminal: &DMatrix<f64>,
        u_max: f64,
        x_max: f64,
        settings: MpcSettings,
    ) -> Result<Mpc, MpcError> {
        check_model(ad, bd, p_terminal)?;
        check_square(q, "q")?;
        let valid = |v: f64| v.is_finite() && v > 0.0;
        if !valid(r) {
            return Err(MpcError::Invalid("r"));
        }
        if !valid(u_max) {
            return Err(MpcError::Invalid("u_max"));
        }
        if !valid(x_max) {
            return Err(MpcError::Invalid("x_max"));
        }
        if settings.horizon == 0 || settings.horizon > 1000 {
            return Err(MpcError::Invalid("horizon"));
        }
        if !valid(settings.step) {
            return Err(MpcError::Invalid("step"));
        }
        if settings.max_iterations == 0 {
            return Err(MpcError::Invalid("max_iterations"));
        }
        if !valid(settings.stroke_weight) {
            return Err(MpcError::Invalid("stroke_weight"));
        }
        if !settings.state_scale.iter().all(|&s| valid(s)) {
            return Err(MpcError::Invalid("state_scale"));
        }
        let s = DMatrix::from_diagonal(&DVector::from_row_slice(&settings.state_scale));
        let q_scaled = sym(&(&s * q * &s));
        let r_scaled = r * u_max * u_max;
        let data = condense(
            ad, bd, &q_scaled, r_scaled, p_terminal, u_max, x_max, &settings,
        )?;
        let solver = build_solver(&data, &settings)?;
        let n = settings.horizon;
        Ok(Mpc {
            q_buf: vec![0.0; n + 1],
            b_buf: {
                let mut b = vec![1.0; 4 * n + 1];
                b[4 * n] = 0.0;
                b
            },
            settings,
            u_max,
            x_max,
            q: q_scaled,
            r: r_scaled,
            data,
            solver,
        })
    }

    /// A new linearisation (the cable length changed): `ad`, `bd` at the same prediction step and
    /// its terminal weight. Rebuilds the QP and the solver (Clarabel's setup: equilibration and
    /// the KKT system's ordering), so the MPC behaves exactly as one built new on this model.
    /// On error the MPC keeps its previous model.
    pub fn update_model(
        &mut self,
        ad: &DMatrix<f64>,
        bd: &DMatrix<f64>,
        p_terminal: &DMatrix<f64>,
    ) -> Result<(), MpcError> {
        check_model(ad, bd, p_terminal)?;
        let data = condense(
            ad,
            bd,
            &self.q,
            self.r,
            p_terminal,
            self.u_max,
            self.x_max,
            &self.settings,
        )?;
        let solver = build_solver(&data, &self.settings)?;
        self.data = data;
        self.solver = solver;
        Ok(())
    }

    /// The settings in force.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The first move from the state `x0` (unscaled: m, rad, 1, m/s, rad/s, 1/s).
    pub fn solve(&mut self, x0: &[f64; STATES]) -> Result<MpcStep, MpcError> {
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(MpcError::Invalid("x0"));
        }
        let xi = SVector::<f64, STATES>::from_fn(|i, _| x0[i] / self.settings.state_scale[i]);
        let n = self.settings.horizon;
        let d = &self.data;
        // Stroke offsets h = E ξ0 (x_C,k / x_max with no input).
        let h: DVector<f64> = &d.e * xi;
        let stroke_of = |v: &[f64]| -> f64 {
            (0..n)
                .map(|k| (h[k] + (0..n).map(|j| d.g[(k, j)] * v[j]).sum::<f64>()).abs())
                .fold(0.0, f64::max)
        };
        if self.settings.shortcut {
            let v: DVector<f64> = -(&d.k * xi);
            let worst = stroke_of(v.as_slice());
            if v.iter().all(|vk| vk.abs() <= 1.0) && worst <= 1.0 && v.iter().all(|x| x.is_finite())
            {
                return Ok(MpcStep {
                    u: v[0] * self.u_max,
                    predicted_stroke: worst * self.x_max,
                    iterations: 0,
                    slack: 0.0,
                });
            }
        }
        // q = (2 F ξ0; w): the slack's linear penalty.
        let lin: DVector<f64> = (&d.f * xi) * 2.0;
        self.q_buf[..n].copy_from_slice(lin.as_slice());
        self.q_buf[n] = self.settings.stroke_weight;
        // b: box rows (1), stroke rows (1 ∓ h), slack row (0); see build_solver.
        for k in 0..n {
            self.b_buf[2 * n + k] = 1.0 - h[k];
            self.b_buf[3 * n + k] = 1.0 + h[k];
        }
        self.solver
            .update_q(&self.q_buf)
            .map_err(|e| MpcError::Setup(e.to_string()))?;
        self.solver
            .update_b(&self.b_buf)
            .map_err(|e| MpcError::Setup(e.to_string()))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        if sol.status != SolverStatus::Solved || !sol.x.iter().all(|v| v.is_finite()) {
            return Err(MpcError::NotSolved {
                status: format!("{:?}", sol.status),
                iterations: sol.iterations,
            });
        }
        let v0 = sol.x[0].clamp(-1.0, 1.0);
        let worst = stroke_of(&sol.x[..n]);
        let predicted_stroke = worst * self.x_max;
        Ok(MpcStep {
            u: v0 * self.u_max,
            predicted_stroke,
            iterations: sol.iterations,
            slack: (predicted_stroke - self.x_max).max(0.0),
        })
    }
}

/// Condenses the scaled problem; see the module doc.
#[allow(clippy::too_many_arguments)]
fn condense(
    ad: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    q_scaled: &DMatrix<f64>,
    r_scaled: f64,
    p_terminal: &DMatrix<f64>,
    u_max: f64,
    x_max: f64,
    settings: &MpcSettings,
) -> Result<Condensed, MpcError> {
    let n = settings.horizon;
    let scale = &settings.state_scale;
    let s = DMatrix::from_diagonal(&DVector::from_row_slice(scale));
    let s_inv = DMatrix::from_diagonal(&DVector::from_iterator(
        STATES,
        scale.iter().map(|v| 1.0 / v),
    ));
    let a = &s_inv * ad * &s;
    let b: DVector<f64> = (&s_inv * bd).column(0) * u_max;
    let p = sym(&(&s * p_terminal * &s));
    // Φ_k = A^k (k = 1 … N) and the columns Γ_k e_j = A^{k−1−j} b: Γ_k e_j depends on k − j only,
    // so keep the impulse responses A^i b (i = 0 … N−1).
    let mut phi = Vec::with_capacity(n);
    let mut pow = a.clone();
    for _ in 0..n {
        phi.push(pow.clone());
        pow = &a * &pow;
    }
    let mut impulse = Vec::with_capacity(n);
    let mut col = b.clone();
    for _ in 0..n {
        impulse.push(col.clone());
        col = &a * &col;
    }
    let mut h = DMatrix::<f64>::identity(n, n) * r_scaled;
    let mut f = DMatrix::<f64>::zeros(n, STATES);
    let mut g = DMatrix::<f64>::zeros(n, n);
    let mut e = DMatrix::<f64>::zeros(n, STATES);
    let stroke_unit = scale[STROKE] / x_max;
    let mut gamma = DMatrix::<f64>::zeros(STATES, n);
    for k in 1..=n {
        // Γ_k: column j < k is A^{k−1−j} b.
        for j in 0..k {
            gamma.set_column(j, &impulse[k - 1 - j]);
        }
        let w = if k == n { &p } else { q_scaled };
        let wg = w * &gamma; // 8 × N
        h += gamma.transpose() * &wg;
        f += wg.transpose() * &phi[k - 1];
        for j in 0..n {
            g[(k - 1, j)] = gamma[(STROKE, j)] * stroke_unit;
        }
        for i in 0..STATES {
            e[(k - 1, i)] = phi[k - 1][(STROKE, i)] * stroke_unit;
        }
    }
    let h = sym(&h);
    if !all_finite(&h) || !all_finite(&f) || !all_finite(&g) || !all_finite(&e) {
        return Err(MpcError::Invalid(
            "condensed QP (model too unstable over the horizon?)",
        ));
    }
    let c = h.diagonal().mean();
    if !(c.is_finite() && c > 0.0) {
        return Err(MpcError::NotConvex);
    }
    let h = h / c;
    let f = f / c;
    let chol = h.clone().cholesky().ok_or(MpcError::NotConvex)?;
    let k = chol.solve(&f);
    if !all_finite(&k) {
        return Err(MpcError::NotConvex);
    }
    Ok(Condensed { h, f, k, g, e })
}

/// The Clarabel problem in z = (v_0 … v_{N−1}, s): ½ zᵀ P z + qᵀ z, A z + σ = b, σ ≥ 0 with rows
/// [v ≤ 1; −v ≤ 1; G v − s ≤ 1 − h; −G v − s ≤ 1 + h; −s ≤ 0]. Only q and b change per solve.
fn build_solver(data: &Condensed, settings: &MpcSettings) -> Result<DefaultSolver<f64>, MpcError> {
    let n = settings.horizon;
    let w = settings.stroke_weight;
    // P = 2 blockdiag(H, w), upper triangle, every entry kept (no structural zero is dropped).
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(2.0 * data.h[(i, j)]);
        }
        colptr.push(rowval.len());
    }
    rowval.push(n);
    nzval.push(2.0 * w);
    colptr.push(rowval.len());
    let p = CscMatrix::new(n + 1, n + 1, colptr, rowval, nzval);
    let m = 4 * n + 1;
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        rowval.push(j);
        nzval.push(1.0);
        rowval.push(n + j);
        nzval.push(-1.0);
        // The stroke at step k + 1 depends on v_j for j ≤ k.
        for k in j..n {
            rowval.push(2 * n + k);
            nzval.push(data.g[(k, j)]);
        }
        for k in j..n {
            rowval.push(3 * n + k);
            nzval.push(-data.g[(k, j)]);
        }
        colptr.push(rowval.len());
    }
    for k in 0..2 * n {
        rowval.push(2 * n + k);
        nzval.push(-1.0);
    }
    rowval.push(4 * n);
    nzval.push(-1.0);
    colptr.push(rowval.len());
    let a = CscMatrix::new(m, n + 1, colptr, rowval, nzval);
    let mut q = vec![0.0; n + 1];
    q[n] = w;
    let mut b = vec![1.0; m];
    b[4 * n] = 0.0;
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(m)];
    let solver_settings = DefaultSettings {
        max_iter: settings.max_iterations,
        verbose: false,
        presolve_enable: false,
        input_sparse_dropzeros: false,
        ..DefaultSettings::default()
    };
    DefaultSolver::new(&p, &q, &a, &b, &cones, solver_settings)
        .map_err(|e| MpcError::Setup(e.to_string()))
}
