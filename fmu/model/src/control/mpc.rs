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
    /// Prediction steps N (default 15: with Tp = 0.3 s a 4.5 s horizon; the terminal weight
    /// covers the rest. A QP's cost grows with N², see the tuning notes in mpc_timing).
    pub horizon: usize,
    /// Prediction step Tp (s, default 0.3): the input is held over each step. Only documents what
    /// `ad`, `bd` were discretised at; the MPC itself does not use it.
    pub step: f64,
    /// Interior-point iteration bound (deterministic work bound): more is an error. Default 25;
    /// the closed loops of the tests need at most 15.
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
            horizon: 15,
            step: 0.3,
            max_iterations: 25,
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
        if !lin.iter().chain(h.iter()).all(|v| v.is_finite()) {
            return Err(MpcError::Invalid("x0 (too large for the QP)"));
        }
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
        // The scaled problem is well conditioned: iterative refinement of the KKT solves cost a
        // third of the time without changing the iterations, and 1e-6 (of the normalised cost,
        // u in units of u_max) is accurate far beyond what the actuator resolves.
        iterative_refinement_enable: false,
        tol_gap_abs: 1e-6,
        tol_gap_rel: 1e-6,
        tol_feas: 1e-6,
        ..DefaultSettings::default()
    };
    DefaultSolver::new(&p, &q, &a, &b, &cones, solver_settings)
        .map_err(|e| MpcError::Setup(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{linear::plant, Model, Params};

    const U_MAX: f64 = 300.0;
    const X_MAX: f64 = 1.5;
    const PERIOD: f64 = 0.01;

    fn tp() -> f64 {
        MpcSettings::default().step
    }

    /// ZOH of (a, b) over `t`: the exponential of the augmented matrix [[a, b], [0, 0]] t.
    fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut m = DMatrix::zeros(STATES + 1, STATES + 1);
        m.view_mut((0, 0), (STATES, STATES)).copy_from(&(a * t));
        m.view_mut((0, STATES), (STATES, 1)).copy_from(&(b * t));
        let e = m.exp();
        (
            e.view((0, 0), (STATES, STATES)).into_owned(),
            e.view((0, STATES), (STATES, 1)).into_owned(),
        )
    }

    /// The DARE's solution and the LQR gain by plain value iteration (Riccati recursion).
    fn dare(
        ad: &DMatrix<f64>,
        bd: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: f64,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut p = q.clone();
        for _ in 0..200_000 {
            let btp = bd.transpose() * &p;
            let s = r + (&btp * bd)[(0, 0)];
            let k = (&btp * ad) / s;
            let next = q + ad.transpose() * &p * ad - (ad.transpose() * &p * bd) * &k;
            let next = (&next + next.transpose()) * 0.5;
            let change = (&next - &p).norm() / next.norm();
            p = next;
            if change < 1e-14 {
                let btp = bd.transpose() * &p;
                let k = (&btp * ad) / (r + (&btp * bd)[(0, 0)]);
                return (p, k);
            }
        }
        panic!("DARE value iteration did not converge");
    }

    /// The weights of the tests: the swing and its rate dominate, the stroke is kept by the
    /// constraint more than by its weight.
    fn weights() -> (DMatrix<f64>, f64) {
        let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[
            0.01, 0.5, 1000.0, 0.0, 0.0, 0.1, 100.0, 0.0,
        ]));
        (q, 1.0 / (U_MAX * U_MAX))
    }

    /// Continuous design model at hanging length `l`.
    fn continuous(l: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let model = Model::new(Params::default()).unwrap();
        let pl = plant(&model, &model.coefficients_at(l), true).unwrap();
        (
            DMatrix::from_column_slice(8, 8, pl.a.as_slice()),
            DMatrix::from_column_slice(8, 1, pl.b.as_slice()),
        )
    }

    struct Design {
        ad: DMatrix<f64>,
        bd: DMatrix<f64>,
        p: DMatrix<f64>,
        k: DMatrix<f64>,
        plant_a: DMatrix<f64>,
        plant_b: DMatrix<f64>,
    }

    fn design(l: f64, tp: f64) -> Design {
        let (a, b) = continuous(l);
        let (ad, bd) = zoh(&a, &b, tp);
        let (q, r) = weights();
        let (p, k) = dare(&ad, &bd, &q, r);
        let (plant_a, plant_b) = zoh(&a, &b, PERIOD);
        Design {
            ad,
            bd,
            p,
            k,
            plant_a,
            plant_b,
        }
    }

    fn mpc(d: &Design, settings: MpcSettings) -> Mpc {
        let (q, r) = weights();
        Mpc::new(&d.ad, &d.bd, &q, r, &d.p, U_MAX, X_MAX, settings).unwrap()
    }

    struct Run {
        max_u: f64,
        max_stroke: f64,
        /// max |θ| over the first and the last 10 s.
        theta_start: f64,
        theta_end: f64,
        iterations: Vec<u32>,
        solved: usize,
        times: Vec<f64>,
    }

    /// The discrete closed loop at the control period for `seconds`, re-solving every period.
    fn closed_loop(d: &Design, mpc: &mut Mpc, x0: [f64; 8], seconds: f64) -> Run {
        closed_loop_timed(d, mpc, x0, seconds, 1)
    }

    /// The same, each solve repeated `repeats` times and timed by the fastest: solves do not
    /// depend on history, so this removes the host's preemptions from the figures.
    fn closed_loop_timed(
        d: &Design,
        mpc: &mut Mpc,
        x0: [f64; 8],
        seconds: f64,
        repeats: usize,
    ) -> Run {
        let steps = (seconds / PERIOD).round() as usize;
        let mut x = DVector::from_row_slice(&x0);
        let mut run = Run {
            max_u: 0.0,
            max_stroke: 0.0,
            theta_start: 0.0,
            theta_end: 0.0,
            iterations: Vec::with_capacity(steps),
            solved: 0,
            times: Vec::with_capacity(steps),
        };
        let last = steps.saturating_sub((10.0 / PERIOD) as usize);
        for i in 0..steps {
            let state: [f64; 8] = std::array::from_fn(|j| x[j]);
            let mut fastest = f64::INFINITY;
            let mut step = None;
            for _ in 0..repeats {
                let start = std::time::Instant::now();
                let s = mpc.solve(&state).expect("MPC solve");
                fastest = fastest.min(start.elapsed().as_secs_f64());
                assert!(step.is_none_or(|p| p == s), "a repeated solve differs");
                step = Some(s);
            }
            let step = step.expect("repeats ≥ 1");
            run.times.push(fastest);
            run.iterations.push(step.iterations);
            if step.iterations > 0 {
                run.solved += 1;
            }
            run.max_u = run.max_u.max(step.u.abs());
            x = &d.plant_a * &x + &d.plant_b * step.u;
            run.max_stroke = run.max_stroke.max(x[1].abs());
            if i < (10.0 / PERIOD) as usize {
                run.theta_start = run.theta_start.max(x[2].abs());
            }
            if i >= last {
                run.theta_end = run.theta_end.max(x[2].abs());
            }
        }
        run
    }

    fn swing() -> [f64; 8] {
        [0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    fn outward() -> [f64; 8] {
        [0.0, 1.4, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0]
    }

    /// The stroke is constrained on the prediction grid (every Tp) only, and the plant moves at
    /// 10 ms in between: the tolerance (2 % of x_max) is that overshoot.
    #[test]
    fn closed_loop_keeps_the_bounds_and_damps_the_swing() {
        for l in [15.0, 5.0, 25.0] {
            let d = design(l, tp());
            let cases = [
                ("swing", swing(), true),
                ("outward", outward(), true),
                // Every move through the QP solver, not the unconstrained shortcut.
                ("swing, solver only", swing(), false),
                ("outward, solver only", outward(), false),
                // Big enough for the input bound and the stroke to be active.
                ("big swing", [0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0], true),
            ];
            for (name, x0, shortcut) in cases {
                if !shortcut && l != 15.0 {
                    continue; // the solver-only runs are slow in the dev profile: one length
                }
                let settings = MpcSettings {
                    shortcut,
                    ..MpcSettings::default()
                };
                let mut m = mpc(&d, settings);
                let run = closed_loop(&d, &mut m, x0, 60.0);
                let max_it = run.iterations.iter().max().copied().unwrap_or(0);
                eprintln!(
                    "l = {l} m, {name}: max|u| = {:.1} N, max|x_C| = {:.4} m, max|θ| first 10 s = {:.4}, last 10 s = {:.2e}, QP solves {} of {}, max iterations {max_it}",
                    run.max_u, run.max_stroke, run.theta_start, run.theta_end, run.solved, run.iterations.len()
                );
                assert!(run.max_u <= U_MAX, "{l} {name}");
                assert!(
                    run.max_stroke <= X_MAX + 0.03,
                    "{l} {name}: {}",
                    run.max_stroke
                );
                assert!(
                    run.theta_end < 0.1 * x0[2].max(0.05),
                    "{l} {name}: {}",
                    run.theta_end
                );
            }
        }
    }

    /// With no constraint active the first move is the finite-horizon LQR's, by batch least
    /// squares on the stacked prediction; with the DARE's P as terminal weight that is also the
    /// infinite-horizon LQR's −K x0.
    #[test]
    fn unconstrained_move_is_the_lqr_move() {
        let (q, r) = weights();
        for l in [15.0, 5.0, 25.0] {
            let d = design(l, tp());
            let n = MpcSettings::default().horizon;
            // Stacked x_1 … x_N = Φ x0 + Γ u.
            let mut phi = DMatrix::zeros(8 * n, 8);
            let mut gamma = DMatrix::zeros(8 * n, n);
            let mut w = DMatrix::zeros(8 * n, 8 * n);
            let mut pow = DMatrix::<f64>::identity(8, 8);
            for k in 0..n {
                pow = &d.ad * &pow;
                phi.view_mut((8 * k, 0), (8, 8)).copy_from(&pow);
                for j in 0..=k {
                    let mut c = d.bd.clone();
                    for _ in 0..(k - j) {
                        c = &d.ad * &c;
                    }
                    gamma.view_mut((8 * k, j), (8, 1)).copy_from(&c);
                }
                let wk = if k + 1 == n { &d.p } else { &q };
                w.view_mut((8 * k, 8 * k), (8, 8)).copy_from(wk);
            }
            let hess = gamma.transpose() * &w * &gamma + DMatrix::identity(n, n) * r;
            let x0 = [0.01, 0.05, 0.004, 2e-7, -0.01, 0.02, -0.003, 1e-7];
            let x = DVector::from_row_slice(&x0);
            let u_ls = -hess
                .cholesky()
                .unwrap()
                .solve(&(gamma.transpose() * &w * &phi * &x));
            let u_lqr = -(&d.k * &x)[0];
            for shortcut in [true, false] {
                let settings = MpcSettings {
                    shortcut,
                    ..MpcSettings::default()
                };
                let step = mpc(&d, settings).solve(&x0).unwrap();
                eprintln!(
                    "l = {l} m, shortcut {shortcut}: u = {:.9} N, batch LS {:.9} N, LQR {:.9} N, {} iterations",
                    step.u, u_ls[0], u_lqr, step.iterations
                );
                assert!(u_ls.iter().all(|u| u.abs() < U_MAX));
                assert!(step.predicted_stroke < X_MAX && step.slack == 0.0);
                let tol = if shortcut { 1e-9 } else { 1e-5 } * U_MAX;
                assert!((step.u - u_ls[0]).abs() < tol, "{} {}", step.u, u_ls[0]);
                assert!((step.u - u_lqr).abs() < 1e-6 * U_MAX + tol);
                assert_eq!(step.iterations == 0, shortcut);
            }
        }
    }

    /// Clarabel has no warm start: a solve's result does not depend on the solves before it, and
    /// a nearby state costs about as many iterations as the first.
    #[test]
    fn solves_are_independent_of_history() {
        let d = design(15.0, tp());
        let settings = MpcSettings {
            shortcut: false,
            ..MpcSettings::default()
        };
        let x1 = outward();
        let mut x2 = outward();
        x2[5] += 0.01;
        x2[2] += 0.001;
        let mut m = mpc(&d, settings.clone());
        let first = m.solve(&x1).unwrap();
        let nearby = m.solve(&x2).unwrap();
        let far = m.solve(&[0.0, -1.0, 0.2, 0.0, 0.0, 0.3, 0.0, 0.0]).unwrap();
        let again = m.solve(&x1).unwrap();
        let fresh = mpc(&d, settings).solve(&x1).unwrap();
        eprintln!(
            "iterations: first {}, nearby {}, far {}, first again {}",
            first.iterations, nearby.iterations, far.iterations, again.iterations
        );
        assert_eq!(first, again);
        assert_eq!(first, fresh);
        assert!(first.u.to_bits() == fresh.u.to_bits());
    }

    /// update_model gives the MPC one built new on that model, bit for bit, and keeps the old
    /// model when it fails.
    #[test]
    fn update_model_equals_new() {
        let d15 = design(15.0, tp());
        let d25 = design(25.0, tp());
        let settings = MpcSettings {
            shortcut: false,
            ..MpcSettings::default()
        };
        let mut m = mpc(&d15, settings.clone());
        let before = m.solve(&outward()).unwrap();
        m.update_model(&d25.ad, &d25.bd, &d25.p).unwrap();
        let updated = m.solve(&outward()).unwrap();
        let fresh = mpc(&d25, settings).solve(&outward()).unwrap();
        assert_eq!(updated, fresh);
        assert_ne!(updated, before);
        let mut bad = d25.ad.clone();
        bad[(3, 3)] = f64::NAN;
        assert!(m.update_model(&bad, &d15.bd, &d15.p).is_err());
        assert_eq!(m.solve(&outward()).unwrap(), fresh);
    }

    /// From beyond the stroke the QP stays feasible: the slack takes the violation and the move
    /// still respects ±u_max, and the closed loop brings the cuboid back.
    #[test]
    fn beyond_the_stroke_the_slack_takes_it() {
        let d = design(15.0, tp());
        let mut m = mpc(&d, MpcSettings::default());
        let step = m.solve(&[0.0, 2.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0]).unwrap();
        eprintln!("from 2 m: {step:?}");
        assert!(step.slack > 0.4 && step.u.abs() <= U_MAX);
        assert!(
            (step.u + U_MAX).abs() < 1e-6 * U_MAX,
            "pushes back at full force"
        );
        // Too fast to stop within the stroke: 1.5 m/s at 1.4 m.
        let run = closed_loop(&d, &mut m, outward_fast(), 60.0);
        eprintln!(
            "1.5 m/s at 1.4 m: max|x_C| = {:.4} m, max|u| = {:.1} N",
            run.max_stroke, run.max_u
        );
        assert!(run.max_u <= U_MAX);
        assert!(run.max_stroke < 1.7);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let d = design(15.0, tp());
        let (q, r) = weights();
        let s = MpcSettings::default;
        let new = |ad: &DMatrix<f64>,
                   bd: &DMatrix<f64>,
                   q: &DMatrix<f64>,
                   r,
                   p: &DMatrix<f64>,
                   u,
                   x,
                   set| { Mpc::new(ad, bd, q, r, p, u, x, set).err() };
        let nan_ad = d.ad.map(|v| if v == 1.0 { f64::NAN } else { v });
        let small = DMatrix::<f64>::zeros(7, 7);
        let b_wide = DMatrix::<f64>::zeros(8, 2);
        let blow_up = DMatrix::<f64>::identity(8, 8) * 1e30;
        let neg_p = -d.p.clone();
        let cases = [
            new(&nan_ad, &d.bd, &q, r, &d.p, U_MAX, X_MAX, s()),
            new(&small, &d.bd, &q, r, &d.p, U_MAX, X_MAX, s()),
            new(&d.ad, &b_wide, &q, r, &d.p, U_MAX, X_MAX, s()),
            new(&d.ad, &d.bd, &small, r, &d.p, U_MAX, X_MAX, s()),
            new(&d.ad, &d.bd, &q, r, &small, U_MAX, X_MAX, s()),
            new(&d.ad, &d.bd, &q, 0.0, &d.p, U_MAX, X_MAX, s()),
            new(&d.ad, &d.bd, &q, f64::NAN, &d.p, U_MAX, X_MAX, s()),
            new(&d.ad, &d.bd, &q, r, &d.p, -1.0, X_MAX, s()),
            new(&d.ad, &d.bd, &q, r, &d.p, U_MAX, f64::INFINITY, s()),
            new(&blow_up, &d.bd, &q, r, &d.p, U_MAX, X_MAX, s()),
            new(
                &d.ad,
                &d.bd,
                &(-q.clone() * 1e3),
                r,
                &neg_p,
                U_MAX,
                X_MAX,
                s(),
            ),
            new(
                &d.ad,
                &d.bd,
                &q,
                r,
                &d.p,
                U_MAX,
                X_MAX,
                MpcSettings { horizon: 0, ..s() },
            ),
            new(
                &d.ad,
                &d.bd,
                &q,
                r,
                &d.p,
                U_MAX,
                X_MAX,
                MpcSettings {
                    max_iterations: 0,
                    ..s()
                },
            ),
            new(
                &d.ad,
                &d.bd,
                &q,
                r,
                &d.p,
                U_MAX,
                X_MAX,
                MpcSettings {
                    stroke_weight: -1.0,
                    ..s()
                },
            ),
            new(
                &d.ad,
                &d.bd,
                &q,
                r,
                &d.p,
                U_MAX,
                X_MAX,
                MpcSettings {
                    state_scale: [0.0; 8],
                    ..s()
                },
            ),
        ];
        for (i, e) in cases.iter().enumerate() {
            eprintln!("case {i}: {e:?}");
            assert!(e.is_some(), "case {i}");
        }
        let mut m = mpc(&d, s());
        assert!(m.solve(&[f64::NAN; 8]).is_err());
        assert!(m
            .solve(&[0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .is_err());
        assert!(m.update_model(&small, &d.bd, &d.p).is_err());
        // Absurd but finite states: no panic, a bounded move or an error.
        for x in [1e6, 1e150, -1e300] {
            if let Ok(step) = m.solve(&[x; 8]) {
                assert!(step.u.abs() <= U_MAX);
            }
        }
        // The iteration bound: a constrained state needs more than 2 interior-point iterations.
        let mut tight = mpc(
            &d,
            MpcSettings {
                max_iterations: 2,
                ..s()
            },
        );
        let e = tight.solve(&outward_fast()).unwrap_err();
        eprintln!("{e}");
        assert!(matches!(e, MpcError::NotSolved { iterations: 2, .. }));
    }

    fn outward_fast() -> [f64; 8] {
        [0.0, 1.4, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0]
    }

    fn percentile(sorted: &[f64], p: f64) -> f64 {
        sorted[((sorted.len() - 1) as f64 * p).round() as usize]
    }

    /// Solve times over 60 s closed loops at 10 ms. Timing only, no assertion on it:
    /// `cargo test --release -p crane-model --lib mpc_timing -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn mpc_timing() {
        for (horizon, step) in [(15, 0.3), (20, 0.25), (25, 0.2)] {
            for l in [15.0, 5.0, 25.0] {
                if horizon != MpcSettings::default().horizon && l != 15.0 {
                    continue;
                }
                let d = design(l, step);
                for (name, x0) in [
                    ("swing 0.05", swing()),
                    ("outward", outward()),
                    ("big swing 0.2", [0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]),
                    ("outward 1.5 m/s", outward_fast()),
                ] {
                    for shortcut in [true, false] {
                        let settings = MpcSettings {
                            horizon,
                            step,
                            shortcut,
                            ..MpcSettings::default()
                        };
                        let mut m = mpc(&d, settings);
                        let wall = closed_loop(&d, &mut m, x0, 60.0);
                        let run = closed_loop_timed(&d, &mut m, x0, 60.0, 3);
                        let mut wall_t = wall.times.clone();
                        wall_t.sort_by(f64::total_cmp);
                        let mut t = run.times.clone();
                        t.sort_by(f64::total_cmp);
                        let mut it: Vec<f64> = run.iterations.iter().map(|&i| i as f64).collect();
                        it.sort_by(f64::total_cmp);
                        let us = 1e6;
                        eprintln!(
                            "N={horizon} Tp={step} l={l} {name} shortcut={shortcut}: QP {}/{}; wall µs p50 {:.1} p99 {:.1} max {:.1}; fastest of 3 µs p50 {:.1} p99 {:.1} max {:.1}; iterations p50 {} p99 {} max {}; max|x_C| {:.3} max|u| {:.0} θ last 10 s {:.1e}",
                            run.solved, run.times.len(),
                            percentile(&wall_t, 0.5) * us, percentile(&wall_t, 0.99) * us, wall_t[wall_t.len() - 1] * us,
                            percentile(&t, 0.5) * us, percentile(&t, 0.99) * us, t[t.len() - 1] * us,
                            percentile(&it, 0.5), percentile(&it, 0.99), it[it.len() - 1],
                            run.max_stroke, run.max_u, run.theta_end
                        );
                    }
                }
            }
        }
        // update_model's cost (a new linearisation while hoisting).
        let d = design(15.0, tp());
        let d2 = design(15.1, tp());
        let mut m = mpc(&d, MpcSettings::default());
        let mut t = Vec::new();
        for i in 0..200 {
            let dd = if i % 2 == 0 { &d2 } else { &d };
            let start = std::time::Instant::now();
            m.update_model(&dd.ad, &dd.bd, &dd.p).unwrap();
            t.push(start.elapsed().as_secs_f64());
        }
        t.sort_by(f64::total_cmp);
        eprintln!(
            "update_model µs: p50 {:.1} p99 {:.1} max {:.1}",
            percentile(&t, 0.5) * 1e6,
            percentile(&t, 0.99) * 1e6,
            t[t.len() - 1] * 1e6
        );
    }
}
