//! Algebraic Riccati equations, LQR gains and the zero-order-hold discretisation, for design-time
//! use (docs/control-riccati.md). Dense `DMatrix<f64>`; no function here panics, whatever its input.
//!
//! **Method.** Both equations are solved with the structure-preserving doubling algorithm (SDA):
//!
//! - DARE `P = AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q`, written `P = Q + AᵀP(I + GP)⁻¹A` with
//!   `G = BR⁻¹Bᵀ`: the doubling iteration of E. K.-W. Chu, H.-Y. Fan, W.-W. Lin and C.-S. Wang,
//!   "Structure-preserving algorithms for periodic discrete-time algebraic Riccati equations",
//!   Int. J. Control 77 (2004) 767–788, and T.-M. Huang, R.-C. Li, W.-W. Lin, *Structure-Preserving
//!   Doubling Algorithms for Nonlinear Matrix Equations*, SIAM 2018 (`A_k → 0`, `H_k → P`
//!   quadratically when the symplectic pencil has no eigenvalue on the unit circle).
//! - CARE `AᵀP + PA − PGP + Q = 0`: the Cayley transform `(H + γI)(H − γI)⁻¹` of the Hamiltonian
//!   `H = [[A, −G], [−Q, −Aᵀ]]` put in standard symplectic form, then the same doubling
//!   (E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm for
//!   continuous-time algebraic Riccati equations", Linear Algebra Appl. 396 (2005) 55–80).
//!   γ is the RMS size of the balanced Hamiltonian's entries (its eigenvalues are ± the closed
//!   loop's), with four other shifts tried if A − γI or W is singular or a check fails.
//! - Then up to three Newton steps (Kleinman 1968 for the CARE, Hewer 1971 for the DARE; the
//!   Lyapunov/Stein equations solved in Kronecker form, n ≤ 30) while they lower the residual:
//!   doubling alone left a residual of 3e-8 on an ill-conditioned problem (‖P‖ ~ 2e8; scipy's
//!   3e-8), 1e-9 after them.
//!
//! **Scaling.** The state is first scaled by a diagonal `D` of powers of two (x = D x̃) chosen by a
//! symplectic Parlett–Reinsch balancing of the Hamiltonian (in the spirit of P. Benner, "Symplectic
//! balancing of Hamiltonian matrices", SIAM J. Sci. Comput. 22 (2001) 1885–1904): Ã = D⁻¹AD,
//! B̃ = D⁻¹B, Q̃ = DQD, and P = D⁻¹P̃D⁻¹ exactly (powers of two round nothing). The crane's state
//! mixes the cable curvature δ (≈ 1e-5) with angles and metres; its A has entries up to ~3e4 at
//! 2 m, ~1e3 after balancing. In the model's own units the doubling copes without it (a few more
//! steps); expressed in other units (δ in 1e-6, x_A in 1e-8 …) the raw doubling needs 35 steps or
//! fails and the balanced one gives the same P per coordinate (tests). Residuals are judged in the
//! balanced coordinates, where every state counts, not only the largest entries.
//!
//! **Checks.** Inputs: shapes, finiteness, Q and R symmetric (to 1e-10 relative, then
//! symmetrised), R positive definite, Q positive semidefinite. Outputs: finite, symmetrised, P ≥ 0,
//! the relative residual (in the scaled coordinates, where every entry counts) at most
//! [`RESIDUAL_TOLERANCE`], the closed loop A − BK Hurwitz (CARE) or Schur (DARE), and the doubling's
//! `A_k` vanished (otherwise the pencil has eigenvalues on the stability boundary: (A, B) not
//! stabilisable or (Q, A) with unobservable modes there). When the doubling breaks down in such a
//! case and its result fails the checks, a Popov–Belevitch–Hautus rank test names the error
//! [`RiccatiError::NotStabilisable`] (the crane without the airship's own law).
//!
//! [`zoh`] uses a scaling-and-squaring Padé-13 exponential (N. J. Higham, "The scaling and squaring
//! method for the matrix exponential revisited", SIAM J. Matrix Anal. Appl. 26 (2005) 1179–1193)
//! of the balanced block matrix `[[A, B], [0, 0]]·dt`. nalgebra's `Matrix::exp` (scipy's older
//! Al-Mohy–Higham-style `expm`) agrees with it to rounding on the crane's and on random matrices
//! (tests); this one is kept because it balances before choosing the scaling (fewer squarings for
//! the crane's badly scaled A) and reports overflow as an error where nalgebra returns NaN (and
//! `unwrap`s its Padé solve).

use std::fmt;

use nalgebra::linalg::{Schur, SymmetricEigen};
use nalgebra::DMatrix;

/// Largest accepted relative residual of a solution (scaled coordinates, Frobenius norms).
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;
/// Doubling steps before giving up; quadratic convergence needs about log₂(40/(1−ρ)) of them,
/// ρ the spectral radius of the transformed closed loop, so 100 covers 1 − ρ ≥ 1e-28.
const MAX_ITERATIONS: usize = 100;
/// Relative asymmetry of Q or R tolerated before it is refused.
const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// Why a Riccati solution (or a discretisation) was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum RiccatiError {
    /// Dimensions that do not fit together (or are empty).
    BadShape(String),
    /// A NaN or infinity in the named input, or in an intermediate result or the solution.
    NotFinite(&'static str),
    /// The named input (Q or R) is not symmetric.
    NotSymmetric(&'static str),
    /// R is not positive definite, Q or the solution P not positive semidefinite.
    NotDefinite(&'static str),
    /// A matrix that had to be inverted is singular.
    Singular(&'static str),
    /// The doubling did not settle within this many steps.
    NoConvergence { iterations: usize },
    /// No stabilising solution: the Hamiltonian (symplectic) pencil has eigenvalues on the
    /// imaginary axis (unit circle), or the closed loop is not stable — (A, B) not stabilisable,
    /// or (Q, A) with unobservable modes on the stability boundary.
    NotStabilisable,
    /// The solution's relative residual exceeds [`RESIDUAL_TOLERANCE`].
    Inaccurate { residual: f64 },
}

impl fmt::Display for RiccatiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadShape(what) => write!(f, "bad shape: {what}"),
            Self::NotFinite(what) => write!(f, "{what} is not finite"),
            Self::NotSymmetric(what) => write!(f, "{what} is not symmetric"),
            Self::NotDefinite(what) => write!(f, "{what} is not definite as required"),
            Self::Singular(what) => write!(f, "{what} is singular"),
            Self::NoConvergence { iterations } => {
                write!(f, "the doubling did not converge in {iterations} steps")
            }
            Self::NotStabilisable => write!(
                f,
                "no stabilising solution: eigenvalues on the stability boundary or an \
                 unstabilisable mode"
            ),
            Self::Inaccurate { residual } => {
                write!(f, "solution refused: relative residual {residual:e}")
            }
        }
    }
}

impl std::error::Error for RiccatiError {}

/// An LQR design: u = −K x.
#[derive(Clone, Debug, PartialEq)]
pub struct Lqr {
    /// m × n gain.
    pub k: DMatrix<f64>,
    /// The stabilising Riccati solution, n × n, symmetric, ≥ 0.
    pub p: DMatrix<f64>,
}

/// A solution with its diagnostics (crate-internal; the tests read them).
#[derive(Clone, Debug)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) struct Solution {
    pub p: DMatrix<f64>,
    pub k: DMatrix<f64>,
    /// Doubling steps taken.
    pub iterations: usize,
    /// Relative residual in the scaled coordinates.
    pub residual: f64,
    /// The balancing D (x = D x̃).
    pub scaling: Vec<f64>,
    /// Cayley shift (CARE only; 0 for the DARE).
    pub gamma: f64,
}

/// The stabilising solution of AᵀP + PA − PBR⁻¹BᵀP + Q = 0.
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    solve_care(a, b, q, r).map(|s| s.p)
}

/// The stabilising solution of P = AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q.
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    solve_dare(a, b, q, r).map(|s| s.p)
}

/// Continuous LQR: K = R⁻¹BᵀP with P from [`care`]; A − BK is Hurwitz.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Lqr, RiccatiError> {
    solve_care(a, b, q, r).map(|s| Lqr { k: s.k, p: s.p })
}

/// Discrete LQR: K = (R + BᵀPB)⁻¹BᵀPA with P from [`dare`]; Ad − BdK is Schur.
pub fn dlqr(
    ad: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Lqr, RiccatiError> {
    solve_dare(ad, bd, q, r).map(|s| Lqr { k: s.k, p: s.p })
}

/// Exact zero-order-hold discretisation: exp([[A, B], [0, 0]]·dt) = [[Ad, Bd], [0, I]].
/// Never panics: inputs [`try_zoh`] refuses give matrices of NaN (n × n and n × m), which
/// [`dlqr`] and [`dare`] refuse in turn.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    try_zoh(a, b, dt).unwrap_or_else(|_| {
        (
            DMatrix::from_element(a.nrows(), a.nrows(), f64::NAN),
            DMatrix::from_element(a.nrows(), b.ncols(), f64::NAN),
        )
    })
}

/// [`zoh`] with the reason when it cannot be computed.
pub fn try_zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if n == 0 || a.ncols() != n {
        return Err(RiccatiError::BadShape(format!(
            "A is {}×{}, not square",
            a.nrows(),
            a.ncols()
        )));
    }
    if b.nrows() != n {
        return Err(RiccatiError::BadShape(format!(
            "B has {} rows, A {}",
            b.nrows(),
            n
        )));
    }
    finite(a, "A")?;
    finite(b, "B")?;
    if !dt.is_finite() {
        return Err(RiccatiError::NotFinite("dt"));
    }
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    big.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = expm(&big)?;
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// ‖AᵀP + PA − PBR⁻¹BᵀP + Q‖_F / (‖Q‖_F + 2‖AᵀP‖_F + ‖PBR⁻¹BᵀP‖_F) in the given coordinates.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64, RiccatiError> {
    let pr = Problem::new(a, b, q, r)?;
    same_shape(p, pr.n, "P")?;
    Ok(care_residual_g(&pr.a, &pr.g, &pr.q, p))
}

/// ‖AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q − P‖_F / (‖P‖_F + ‖AᵀPA‖_F + ‖AᵀPB(R+BᵀPB)⁻¹BᵀPA‖_F + ‖Q‖_F)
/// in the given coordinates.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64, RiccatiError> {
    let pr = Problem::new(a, b, q, r)?;
    same_shape(p, pr.n, "P")?;
    Ok(dare_residual_b(&pr.a, &pr.b, &pr.q, &pr.r, p).unwrap_or(f64::INFINITY))
}

// ---------------------------------------------------------------------------------------------
// Validation and scaling.

/// Validated, symmetrised inputs with G = BR⁻¹Bᵀ.
struct Problem {
    n: usize,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    g: DMatrix<f64>,
}

impl Problem {
    fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> Result<Self, RiccatiError> {
        let n = a.nrows();
        let m = b.ncols();
        if n == 0 || a.ncols() != n {
            return Err(RiccatiError::BadShape(format!(
                "A is {}×{}, not square",
                a.nrows(),
                a.ncols()
            )));
        }
        if b.nrows() != n || m == 0 {
            return Err(RiccatiError::BadShape(format!(
                "B is {}×{}, A {n}×{n}",
                b.nrows(),
                m
            )));
        }
        same_shape(q, n, "Q")?;
        same_shape(r, m, "R")?;
        finite(a, "A")?;
        finite(b, "B")?;
        finite(q, "Q")?;
        finite(r, "R")?;
        let q = symmetrised(q, "Q")?;
        let r = symmetrised(r, "R")?;
        let chol = r.clone().cholesky().ok_or(RiccatiError::NotDefinite("R"))?;
        // G = BR⁻¹Bᵀ = YᵀY with Y = L⁻¹Bᵀ: symmetric and ≥ 0 by construction.
        let y = chol
            .l()
            .solve_lower_triangular(&b.transpose())
            .ok_or(RiccatiError::Singular("R"))?;
        let g = y.transpose() * &y;
        finite(&g, "BR⁻¹Bᵀ")?;
        Ok(Self {
            n,
            a: a.clone(),
            b: b.clone(),
            q,
            r,
            g,
        })
    }

    /// The problem in x = D x̃.
    fn scaled(&self, d: &[f64]) -> Self {
        let n = self.n;
        let mut s = Self {
            n,
            a: self.a.clone(),
            b: self.b.clone(),
            q: self.q.clone(),
            r: self.r.clone(),
            g: self.g.clone(),
        };
        for i in 0..n {
            for j in 0..n {
                s.a[(i, j)] *= d[j] / d[i];
                s.q[(i, j)] *= d[i] * d[j];
                s.g[(i, j)] /= d[i] * d[j];
            }
            for j in 0..s.b.ncols() {
                s.b[(i, j)] /= d[i];
            }
        }
        s
    }
}

fn same_shape(x: &DMatrix<f64>, n: usize, what: &str) -> Result<(), RiccatiError> {
    if x.nrows() == n && x.ncols() == n {
        Ok(())
    } else {
        Err(RiccatiError::BadShape(format!(
            "{what} is {}×{}, should be {n}×{n}",
            x.nrows(),
            x.ncols()
        )))
    }
}

fn finite(x: &DMatrix<f64>, what: &'static str) -> Result<(), RiccatiError> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(RiccatiError::NotFinite(what))
    }
}

fn symmetrised(x: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>, RiccatiError> {
    let scale = x.amax();
    let skew = (x - x.transpose()).amax();
    if skew > SYMMETRY_TOLERANCE * scale {
        return Err(RiccatiError::NotSymmetric(what));
    }
    Ok(sym(x))
}

/// x < y, false when either is NaN (the comparisons that refuse must refuse NaN).
fn lt(x: f64, y: f64) -> bool {
    x < y
}

/// x ≤ y, false when either is NaN.
fn le(x: f64, y: f64) -> bool {
    x <= y
}

fn sym(x: &DMatrix<f64>) -> DMatrix<f64> {
    (x + x.transpose()) * 0.5
}

fn norm1(x: &DMatrix<f64>) -> f64 {
    x.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Nearest power of two to `x` > 0, its exponent clamped to ±`limit`.
fn pow2(x: f64, limit: i32) -> f64 {
    2f64.powi((x.log2().round() as i32).clamp(-limit, limit))
}

/// Symplectic balancing: D = diag(d) of powers of two making, for each i, the entries that x = D x̃
/// multiplies by d_i (column i of A, row and column i of Q) and those it divides by d_i (row i of
/// A, row and column i of G) of similar size — Parlett–Reinsch balancing of the Hamiltonian
/// restricted to the similarities diag(D⁻¹, D), which keep it Hamiltonian. The diagonal of A is
/// unaffected and left out.
fn symplectic_balance(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0f64; n];
    for _sweep in 0..60 {
        let mut changed = false;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                let s = d[j] / d[i];
                if j != i {
                    c += (a[(j, i)] / s).abs();
                    r += (a[(i, j)] * s).abs();
                }
                c += (q[(j, i)] * d[i] * d[j]).abs();
                r += (g[(i, j)] / (d[i] * d[j])).abs();
            }
            if c == 0.0 || r == 0.0 || !c.is_finite() || !r.is_finite() {
                continue;
            }
            let f = pow2((r / c).sqrt(), 60);
            if f != 1.0 && c * f + r / f < 0.95 * (c + r) {
                let next = d[i] * f;
                if next.log2().abs() <= 300.0 {
                    d[i] = next;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// Parlett–Reinsch balancing of a square matrix by powers of two: M̃ = D⁻¹MD.
fn balance(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut d = vec![1.0f64; n];
    for _sweep in 0..60 {
        let mut changed = false;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in (0..n).filter(|&j| j != i) {
                c += (m[(j, i)] * d[i] / d[j]).abs();
                r += (m[(i, j)] * d[j] / d[i]).abs();
            }
            if c == 0.0 || r == 0.0 || !c.is_finite() || !r.is_finite() {
                continue;
            }
            let f = pow2((r / c).sqrt(), 60);
            if f != 1.0 && c * f + r / f < 0.95 * (c + r) {
                let next = d[i] * f;
                if next.log2().abs() <= 300.0 {
                    d[i] = next;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    d
}

/// x̃-coordinates back to x: P = D⁻¹P̃D⁻¹.
fn unscale_p(p: &DMatrix<f64>, d: &[f64]) -> DMatrix<f64> {
    DMatrix::from_fn(p.nrows(), p.ncols(), |i, j| p[(i, j)] / (d[i] * d[j]))
}

/// K̃ = KD, so K = K̃D⁻¹.
fn unscale_k(k: &DMatrix<f64>, d: &[f64]) -> DMatrix<f64> {
    DMatrix::from_fn(k.nrows(), k.ncols(), |i, j| k[(i, j)] / d[j])
}

// ---------------------------------------------------------------------------------------------
// The solvers.

/// The checked problem, scaled by the symplectic balancing (or not, `balanced = false`), and
/// the scaling: the common start of both solvers.
fn prepared(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    balanced: bool,
) -> Result<(Problem, Vec<f64>), RiccatiError> {
    let original = Problem::new(a, b, q, r)?;
    let d = if balanced {
        symplectic_balance(&original.a, &original.g, &original.q)
    } else {
        vec![1.0; original.n]
    };
    let pr = original.scaled(&d);
    psd(&pr.q, "Q")?;
    Ok((pr, d))
}

fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Solution, RiccatiError> {
    solve_care_balanced(a, b, q, r, true)
}

/// `balanced = false` only to show (tests) what the balancing buys.
fn solve_care_balanced(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    balanced: bool,
) -> Result<Solution, RiccatiError> {
    let (pr, d) = prepared(a, b, q, r, balanced)?;
    let n = pr.n;
    let id = DMatrix::<f64>::identity(n, n);

    // Cayley shifts to try, the first from the size of the scaled Hamiltonian: its eigenvalues
    // (±closed-loop poles) map to (μ+γ)/(μ−γ), inside the unit circle for Re μ < 0.
    let hnorm = (pr.a.norm_squared() * 2.0 + pr.g.norm_squared() + pr.q.norm_squared()).sqrt()
        / ((2 * n) as f64).sqrt();
    let gamma0 = if hnorm > 0.0 { hnorm } else { 1.0 };
    let mut last_err = RiccatiError::Singular("A − γI");
    for gamma in [
        gamma0,
        gamma0 * 3.1,
        gamma0 / 2.9,
        gamma0 * 11.3,
        gamma0 / 10.7,
    ] {
        // Standard symplectic form of the Cayley-transformed Hamiltonian (Chu, Fan, Lin 2005, §3):
        // A_γ = A − γI, W = A_γ + G A_γ⁻ᵀ Q, A₀ = I + 2γW⁻¹, G₀ = 2γW⁻¹GA_γ⁻ᵀ,
        // H₀ = 2γW⁻ᵀQA_γ⁻¹; then P solves the DARE P = H₀ + A₀ᵀP(I + G₀P)⁻¹A₀.
        let a_g = &pr.a - &id * gamma;
        let Some(a_g_inv) = a_g.clone().try_inverse() else {
            continue;
        };
        let w = &a_g + &pr.g * a_g_inv.transpose() * &pr.q;
        let Some(w_inv) = w.try_inverse() else {
            last_err = RiccatiError::Singular("A_γ + G A_γ⁻ᵀ Q");
            continue;
        };
        let a0 = &id + &w_inv * (2.0 * gamma);
        let g0 = sym(&(&w_inv * &pr.g * a_g_inv.transpose() * (2.0 * gamma)));
        let h0 = sym(&(w_inv.transpose() * &pr.q * &a_g_inv * (2.0 * gamma)));
        if [&a0, &g0, &h0]
            .iter()
            .any(|x| x.iter().any(|v| !v.is_finite()))
        {
            last_err = RiccatiError::NotFinite("the Cayley transform");
            continue;
        }
        let (pt, iterations) = match doubling(a0, g0, h0) {
            Ok(x) => x,
            Err(e) => {
                // Boundary eigenvalues do not depend on γ; other failures might.
                if e == RiccatiError::NotStabilisable {
                    return Err(e);
                }
                last_err = e;
                continue;
            }
        };
        match finish_care(&pr, &d, pt, iterations, gamma) {
            Ok(s) => return Ok(s),
            Err(e @ RiccatiError::NotStabilisable) => return Err(e),
            Err(e) => last_err = e,
        }
    }
    if pbh_fails(&pr.a, &pr.b, &pr.q, true) {
        return Err(RiccatiError::NotStabilisable);
    }
    Err(last_err)
}

/// Checks and unscales a CARE solution P̃ of the scaled problem `pr`.
fn finish_care(
    pr: &Problem,
    d: &[f64],
    pt: DMatrix<f64>,
    iterations: usize,
    gamma: f64,
) -> Result<Solution, RiccatiError> {
    finite(&pt, "the solution")?;
    let (pt, residual) = refine_care(&pr.a, &pr.g, &pr.q, pt);
    finite(&pt, "the solution")?;
    psd(&pt, "P")?;
    if !le(residual, RESIDUAL_TOLERANCE) {
        return Err(RiccatiError::Inaccurate { residual });
    }
    // K̃ = R⁻¹B̃ᵀP̃.
    let kt =
        pr.r.clone()
            .cholesky()
            .ok_or(RiccatiError::NotDefinite("R"))?
            .solve(&(pr.b.transpose() * &pt));
    finite(&kt, "the gain")?;
    let closed = &pr.a - &pr.b * &kt;
    if !lt(spectral_abscissa(&closed)?, 0.0) {
        return Err(RiccatiError::NotStabilisable);
    }
    let p = sym(&unscale_p(&pt, d));
    let k = unscale_k(&kt, d);
    finite(&p, "the solution")?;
    finite(&k, "the gain")?;
    Ok(Solution {
        p,
        k,
        iterations,
        residual,
        scaling: d.to_vec(),
        gamma,
    })
}

fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Solution, RiccatiError> {
    solve_dare_balanced(a, b, q, r, true)
}

/// `balanced = false` only to show (tests) what the balancing buys.
fn solve_dare_balanced(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    balanced: bool,
) -> Result<Solution, RiccatiError> {
    let (pr, d) = prepared(a, b, q, r, balanced)?;
    // SDA for the DARE (Chu, Fan, Lin, Wang 2004): A₀ = A, G₀ = BR⁻¹Bᵀ, H₀ = Q.
    let result = doubling(pr.a.clone(), pr.g.clone(), pr.q.clone())
        .and_then(|(pt, iterations)| finish_dare(&pr, &d, pt, iterations));
    match result {
        Err(e) if e != RiccatiError::NotStabilisable && pbh_fails(&pr.a, &pr.b, &pr.q, false) => {
            Err(RiccatiError::NotStabilisable)
        }
        other => other,
    }
}

/// Checks and unscales a DARE solution P̃ of the scaled problem `pr`.
fn finish_dare(
    pr: &Problem,
    d: &[f64],
    pt: DMatrix<f64>,
    iterations: usize,
) -> Result<Solution, RiccatiError> {
    finite(&pt, "the solution")?;
    let (pt, residual) = refine_dare(&pr.a, &pr.b, &pr.q, &pr.r, pt);
    finite(&pt, "the solution")?;
    psd(&pt, "P")?;
    if !le(residual, RESIDUAL_TOLERANCE) {
        return Err(RiccatiError::Inaccurate { residual });
    }
    // K̃ = (R + B̃ᵀP̃B̃)⁻¹B̃ᵀP̃Ã.
    let btp = pr.b.transpose() * &pt;
    let kt = sym(&(&pr.r + &btp * &pr.b))
        .cholesky()
        .ok_or(RiccatiError::NotDefinite("R + BᵀPB"))?
        .solve(&(&btp * &pr.a));
    finite(&kt, "the gain")?;
    let closed = &pr.a - &pr.b * &kt;
    if !lt(spectral_radius(&closed)?, 1.0) {
        return Err(RiccatiError::NotStabilisable);
    }
    let p = sym(&unscale_p(&pt, d));
    let k = unscale_k(&kt, d);
    finite(&p, "the solution")?;
    finite(&k, "the gain")?;
    Ok(Solution {
        p,
        k,
        iterations,
        residual,
        scaling: d.to_vec(),
        gamma: 0.0,
    })
}

/// The structure-preserving doubling algorithm (Chu, Fan, Lin, Wang 2004; Huang, Li, Lin 2018)
/// for X = H₀ + A₀ᵀX(I + G₀X)⁻¹A₀ with G₀, H₀ ≥ 0:
///
/// W_k = I + G_kH_k,
/// A_{k+1} = A_k W_k⁻¹ A_k,
/// G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,
/// H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k.
///
/// H_k increases monotonically to the stabilising X and A_k → 0, both quadratically, when the
/// pencil has no eigenvalue on the unit circle. On the circle (the critical case) H_k may still
/// converge, linearly, but A_k does not vanish: that is how the missing stabilising solution shows.
fn doubling(
    mut a: DMatrix<f64>,
    mut g: DMatrix<f64>,
    mut h: DMatrix<f64>,
) -> Result<(DMatrix<f64>, usize), RiccatiError> {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let a0_norm = norm1(&a).max(1.0);
    // A_k has vanished (relative to A₀) when the next step cannot change H any more.
    let vanished = |a: &DMatrix<f64>| norm1(a) <= 1e-6 * a0_norm;
    let mut settled = false;
    for k in 1..=MAX_ITERATIONS {
        let lu = (&id + &g * &h).lu();
        // I + GH is non-singular for G, H ≥ 0 (the eigenvalues of GH are ≥ 0).
        let (Some(wa), Some(wg)) = (lu.solve(&a), lu.solve(&g)) else {
            return Err(if vanished(&a) {
                RiccatiError::Singular("I + G_k H_k")
            } else {
                RiccatiError::NotStabilisable
            });
        };
        let a_next = &a * &wa;
        let g_next = sym(&(&g + &a * wg * a.transpose()));
        let h_next = sym(&(&h + a.transpose() * &h * &wa));
        let all_finite = [&a_next, &g_next, &h_next]
            .iter()
            .all(|x| x.iter().all(|v| v.is_finite()));
        if !all_finite {
            return Err(if vanished(&a) {
                RiccatiError::NotFinite("the doubling iterates")
            } else {
                RiccatiError::NotStabilisable
            });
        }
        let step = norm1(&(&h_next - &h));
        let size = norm1(&h_next);
        a = a_next;
        g = g_next;
        h = h_next;
        if settled {
            // One step after H settled, A_k should be ~ the square of what it was.
            return if vanished(&a) {
                Ok((h, k))
            } else {
                Err(RiccatiError::NotStabilisable)
            };
        }
        if step <= 4.0 * f64::EPSILON * size {
            settled = true;
        }
    }
    Err(if vanished(&a) {
        RiccatiError::NoConvergence {
            iterations: MAX_ITERATIONS,
        }
    } else {
        RiccatiError::NotStabilisable
    })
}

/// Refuses a matrix with an eigenvalue below −1e-10·(its largest |eigenvalue|).
fn psd(x: &DMatrix<f64>, what: &'static str) -> Result<(), RiccatiError> {
    let eig = SymmetricEigen::try_new(x.clone(), f64::EPSILON, 10_000)
        .ok_or(RiccatiError::NoConvergence { iterations: 10_000 })?;
    let big = eig.eigenvalues.amax();
    if eig.eigenvalues.min() < -1e-10 * big {
        Err(RiccatiError::NotDefinite(what))
    } else {
        Ok(())
    }
}

fn eigenvalues(x: &DMatrix<f64>) -> Result<Vec<nalgebra::Complex<f64>>, RiccatiError> {
    let schur =
        Schur::try_new(x.clone(), f64::EPSILON, 100_000).ok_or(RiccatiError::NoConvergence {
            iterations: 100_000,
        })?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// max Re λ.
fn spectral_abscissa(x: &DMatrix<f64>) -> Result<f64, RiccatiError> {
    Ok(eigenvalues(x)?
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max))
}

/// max |λ|.
fn spectral_radius(x: &DMatrix<f64>) -> Result<f64, RiccatiError> {
    Ok(eigenvalues(x)?
        .iter()
        .map(|l| l.norm())
        .fold(f64::NEG_INFINITY, f64::max))
}

fn care_residual_g(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let (res, scale) = care_defect(a, g, q, p);
    relative(res.norm(), scale)
}

/// AᵀP + PA − PGP + Q and ‖Q‖_F + 2‖AᵀP‖_F + ‖PGP‖_F.
fn care_defect(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> (DMatrix<f64>, f64) {
    let atp = a.transpose() * p;
    let pgp = p * g * p;
    let res = &atp + atp.transpose() - &pgp + q;
    let scale = q.norm() + 2.0 * atp.norm() + pgp.norm();
    (res, scale)
}

fn relative(x: f64, scale: f64) -> f64 {
    if scale == 0.0 {
        x
    } else {
        x / scale
    }
}

fn dare_residual_b(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<f64> {
    let (res, scale, _) = dare_defect(a, b, q, r, p)?;
    Some(relative(res.norm(), scale))
}

/// AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q − P, ‖P‖_F + ‖AᵀPA‖_F + ‖AᵀPB(R+BᵀPB)⁻¹BᵀPA‖_F + ‖Q‖_F and
/// K = (R+BᵀPB)⁻¹BᵀPA.
fn dare_defect(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, f64, DMatrix<f64>)> {
    let atpa = a.transpose() * p * a;
    let btpa = b.transpose() * p * a;
    let s = sym(&(r + b.transpose() * p * b));
    let k = s.cholesky()?.solve(&btpa);
    let corr = btpa.transpose() * &k;
    let res = &atpa - &corr + q - p;
    let scale = p.norm() + atpa.norm() + corr.norm() + q.norm();
    Some((res, scale, k))
}

// ---------------------------------------------------------------------------------------------
// Newton defect correction.

/// Largest n refined: the Kronecker form of the Lyapunov/Stein equations is n² × n².
const REFINE_MAX_N: usize = 30;
const REFINE_STEPS: usize = 3;

/// A few Newton steps (D. L. Kleinman, IEEE Trans. Autom. Control 13 (1968) 114–115) on the CARE
/// from the doubling's P: solve (A − GP)ᵀΔ + Δ(A − GP) = −(AᵀP + PA − PGP + Q) and keep P + Δ
/// while the residual drops. They bring the residual of ill-conditioned problems (large ‖P‖)
/// down to rounding level.
fn refine_care(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: DMatrix<f64>,
) -> (DMatrix<f64>, f64) {
    let mut best_r = care_residual_g(a, g, q, &p);
    let mut best = p;
    if a.nrows() > REFINE_MAX_N {
        return (best, best_r);
    }
    for _ in 0..REFINE_STEPS {
        if !lt(1e-15, best_r) {
            break;
        }
        let (res, _) = care_defect(a, g, q, &best);
        let ac = a - g * &best;
        let Some(delta) = lyapunov(&ac, &(-res)) else {
            break;
        };
        let next = sym(&(&best + delta));
        let r = care_residual_g(a, g, q, &next);
        if !lt(r, best_r) {
            break;
        }
        best = next;
        best_r = r;
    }
    (best, best_r)
}

/// Newton steps (G. A. Hewer, IEEE Trans. Autom. Control 16 (1971) 382–384) on the DARE: with K
/// from P and A_c = A − BK, solve Δ − A_cᵀΔA_c = AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q − P and keep
/// P + Δ while the residual drops.
fn refine_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: DMatrix<f64>,
) -> (DMatrix<f64>, f64) {
    let mut best_r = dare_residual_b(a, b, q, r, &p).unwrap_or(f64::INFINITY);
    let mut best = p;
    if a.nrows() > REFINE_MAX_N {
        return (best, best_r);
    }
    for _ in 0..REFINE_STEPS {
        if !lt(1e-15, best_r) {
            break;
        }
        let Some((res, _, k)) = dare_defect(a, b, q, r, &best) else {
            break;
        };
        let ac = a - b * k;
        let Some(delta) = stein(&ac, &res) else {
            break;
        };
        let next = sym(&(&best + delta));
        let rr = dare_residual_b(a, b, q, r, &next).unwrap_or(f64::INFINITY);
        if !lt(rr, best_r) {
            break;
        }
        best = next;
        best_r = rr;
    }
    (best, best_r)
}

/// X with AᵀX + XA = C, by its Kronecker form (I ⊗ Aᵀ + Aᵀ ⊗ I) vec X = vec C.
fn lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let at = a.transpose();
    let m = id.kronecker(&at) + at.kronecker(&id);
    let x = m
        .lu()
        .solve(&DMatrix::from_column_slice(n * n, 1, c.as_slice()))?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// X with X − AᵀXA = C, by its Kronecker form (I − Aᵀ ⊗ Aᵀ) vec X = vec C.
fn stein(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let at = a.transpose();
    let m = DMatrix::<f64>::identity(n * n, n * n) - at.kronecker(&at);
    let x = m
        .lu()
        .solve(&DMatrix::from_column_slice(n * n, 1, c.as_slice()))?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    x.iter().all(|v| v.is_finite()).then_some(x)
}

// ---------------------------------------------------------------------------------------------
// Diagnosis of a refused solution.

/// Whether an eigenvalue λ of A in the closed unstable region (Re λ ≥ −tol‖[A, B]‖ for
/// `continuous`, |λ| ≥ 1 − tol otherwise) fails the Popov–Belevitch–Hautus test
/// rank [A − λI, B] = n (numerically: smallest singular value ≤ tol‖[A, B]‖, tol = 1e-6), or, on
/// the boundary, rank [A − λI; Q] = n. Only names the error once a solution has been refused.
fn pbh_fails(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, continuous: bool) -> bool {
    use nalgebra::Complex;
    const TOL: f64 = 1e-6;
    let n = a.nrows();
    let Ok(eig) = eigenvalues(a) else {
        return false;
    };
    let scale = (a.norm_squared() + b.norm_squared()).sqrt();
    let qscale = (a.norm_squared() + q.norm_squared()).sqrt();
    let smallest = |m: DMatrix<Complex<f64>>| -> Option<f64> {
        let svd = nalgebra::linalg::SVD::try_new(m, false, false, f64::EPSILON, 10_000)?;
        Some(svd.singular_values.min())
    };
    let complex = |x: &DMatrix<f64>| x.map(|v| Complex::new(v, 0.0));
    for l in eig {
        let (unstable, boundary) = if continuous {
            (l.re >= -TOL * scale, l.re.abs() <= TOL * scale)
        } else {
            (l.norm() >= 1.0 - TOL, (l.norm() - 1.0).abs() <= TOL)
        };
        if !unstable {
            continue;
        }
        let shifted = complex(a) - DMatrix::<Complex<f64>>::identity(n, n) * l;
        let mut ab = DMatrix::<Complex<f64>>::zeros(n, n + b.ncols());
        ab.view_mut((0, 0), (n, n)).copy_from(&shifted);
        ab.view_mut((0, n), (n, b.ncols())).copy_from(&complex(b));
        if smallest(ab).is_some_and(|s| s <= TOL * scale) {
            return true;
        }
        if boundary {
            let mut aq = DMatrix::<Complex<f64>>::zeros(2 * n, n);
            aq.view_mut((0, 0), (n, n)).copy_from(&shifted);
            aq.view_mut((n, 0), (n, n)).copy_from(&complex(q));
            if smallest(aq).is_some_and(|s| s <= TOL * qscale) {
                return true;
            }
        }
    }
    false
}

// ---------------------------------------------------------------------------------------------
// The matrix exponential.

/// exp(M) by balancing, scaling and squaring and the [13/13] Padé approximant (Higham 2005,
/// Algorithm 2.3, always at degree 13: accuracy over speed at design time).
fn expm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    const THETA13: f64 = 5.371_920_351_148_152;
    const B: [f64; 14] = [
        64_764_752_532_480_000.0,
        32_382_376_266_240_000.0,
        7_771_770_303_897_600.0,
        1_187_353_796_428_800.0,
        129_060_195_264_000.0,
        10_559_470_521_600.0,
        670_442_572_800.0,
        33_522_128_640.0,
        1_323_241_920.0,
        40_840_800.0,
        960_960.0,
        16_380.0,
        182.0,
        1.0,
    ];
    let n = m.nrows();
    let d = balance(m);
    let mb = DMatrix::from_fn(n, n, |i, j| m[(i, j)] * d[j] / d[i]);
    let norm = norm1(&mb);
    if !norm.is_finite() {
        return Err(RiccatiError::NotFinite("the exponent"));
    }
    // ‖M‖₁ ≤ f64::MAX < 2¹⁰²⁴ bounds the squarings by about 1024.
    let s = if norm > THETA13 {
        (norm / THETA13).log2().ceil().max(0.0) as i32
    } else {
        0
    };
    let mut x = mb;
    for _ in 0..s {
        x *= 0.5;
    }
    let id = DMatrix::<f64>::identity(n, n);
    let x2 = &x * &x;
    let x4 = &x2 * &x2;
    let x6 = &x4 * &x2;
    let u = &x
        * (&x6 * (&x6 * B[13] + &x4 * B[11] + &x2 * B[9])
            + &x6 * B[7]
            + &x4 * B[5]
            + &x2 * B[3]
            + &id * B[1]);
    let v = &x6 * (&x6 * B[12] + &x4 * B[10] + &x2 * B[8])
        + &x6 * B[6]
        + &x4 * B[4]
        + &x2 * B[2]
        + &id * B[0];
    let mut e = (&v - &u)
        .lu()
        .solve(&(&v + &u))
        .ok_or(RiccatiError::Singular("the Padé denominator"))?;
    for _ in 0..s {
        e = &e * &e;
    }
    let e = DMatrix::from_fn(n, n, |i, j| e[(i, j)] * d[i] / d[j]);
    finite(&e, "the exponential")?;
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{linear::plant, Model, Params};

    /// xorshift64* — deterministic, no dev-dependency.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let x = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn matrix(&mut self, r: usize, c: usize) -> DMatrix<f64> {
            DMatrix::from_fn(r, c, |_, _| self.next())
        }
    }

    fn m(r: usize, c: usize, v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_row_slice(r, c, v)
    }

    fn rel(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
        (x - y).norm() / y.norm().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn scalar_care_and_dare_match_closed_forms() {
        for &(a, b, q, r) in &[
            (1.0, 1.0, 1.0, 1.0),
            (-2.0, 0.5, 3.0, 0.1),
            (0.0, 2.0, 1e-3, 1e3),
            (5.0, 1e-3, 1.0, 1e-4),
        ] {
            let p = care(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            let exact = (a + (a * a + b * b * q / r).sqrt()) * r / (b * b);
            assert!(
                (p[0] - exact).abs() <= 1e-12 * exact,
                "{a} {b} {q} {r}: {} vs {exact}",
                p[0]
            );
            let lq = lqr(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            assert!((lq.k[0] - b * exact / r).abs() <= 1e-12 * (b * exact / r).abs());

            let pd = dare(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            let c1 = r * (1.0 - a * a) - q * b * b;
            let exact = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
            assert!(
                (pd[0] - exact).abs() <= 1e-11 * exact,
                "{a} {b} {q} {r}: {} vs {exact}",
                pd[0]
            );
            let dl = dlqr(
                &m(1, 1, &[a]),
                &m(1, 1, &[b]),
                &m(1, 1, &[q]),
                &m(1, 1, &[r]),
            )
            .unwrap();
            let k = b * exact * a / (r + b * b * exact);
            assert!((dl.k[0] - k).abs() <= 1e-11 * k.abs().max(1e-300));
        }
    }

    #[test]
    fn double_integrator_matches_its_analytic_solution() {
        let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        for &(q1, q2, r) in &[(1.0, 1.0, 1.0), (100.0, 0.0, 1e-4), (1e-6, 3.0, 2.0)] {
            let q = m(2, 2, &[q1, 0.0, 0.0, q2]);
            let p = care(&a, &b, &q, &m(1, 1, &[r])).unwrap();
            let p2 = (q1 * r).sqrt();
            let p3 = (r * (q2 + 2.0 * p2)).sqrt();
            let exact = m(2, 2, &[p2 * p3 / r, p2, p2, p3]);
            assert!(rel(&p, &exact) <= 1e-12, "{p} vs {exact}");
        }
        // Q = I, R = 1: the textbook P = [[√3, 1], [1, √3]], K = [1, √3].
        let s = lqr(&a, &b, &DMatrix::identity(2, 2), &m(1, 1, &[1.0])).unwrap();
        let r3 = 3f64.sqrt();
        assert!(rel(&s.p, &m(2, 2, &[r3, 1.0, 1.0, r3])) <= 1e-13);
        assert!(rel(&s.k, &m(1, 2, &[1.0, r3])) <= 1e-13);
    }

    #[test]
    fn random_problems_are_solved_accurately() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut worst = (0.0f64, 0.0f64, 0usize, 0usize);
        for case in 0..300 {
            let n = 1 + case % 10;
            // At least n/2 inputs: one input steering ten random states makes ‖P‖ ~ 1e8 and the
            // attainable residual ~ 1e-8 (scipy's too): ill-conditioned, not wrong.
            let mm = (1 + case % 3).max(n / 2);
            // Spectral radius about 0.5 … 2.
            let a = rng.matrix(n, n) * ((0.5 + 1.5 * rng.next().abs()) / (n as f64).sqrt());
            let b = rng.matrix(n, mm);
            let c = rng.matrix(n.max(2) - 1, n);
            let q = c.transpose() * &c + DMatrix::identity(n, n) * 1e-3;
            let e = rng.matrix(mm, mm);
            let r = e.transpose() * &e + DMatrix::identity(mm, mm) * 0.1;

            let s = solve_care(&a, &b, &q, &r).unwrap_or_else(|e| panic!("case {case}: {e}"));
            let res = care_residual(&a, &b, &q, &r, &s.p).unwrap();
            assert!(
                s.residual <= 1e-9 && res <= 1e-9,
                "case {case}: {} {res}",
                s.residual
            );
            assert!(s.p == s.p.transpose());
            assert!(SymmetricEigen::new(s.p.clone()).eigenvalues.min() >= -1e-10 * s.p.norm());
            assert!(spectral_abscissa(&(&a - &b * &s.k)).unwrap() < 0.0);
            worst.0 = worst.0.max(res);
            worst.2 = worst.2.max(s.iterations);

            // Discrete: scale A to spectral radius around 1 (some unstable).
            let ad = &a / (spectral_radius(&a).unwrap() * (0.7 + 0.5 * rng.next().abs()));
            let s = solve_dare(&ad, &b, &q, &r).unwrap_or_else(|e| panic!("case {case}: {e}"));
            let res = dare_residual(&ad, &b, &q, &r, &s.p).unwrap();
            assert!(
                s.residual <= 1e-9 && res <= 1e-9,
                "case {case}: {} {res}",
                s.residual
            );
            assert!(s.p == s.p.transpose());
            assert!(SymmetricEigen::new(s.p.clone()).eigenvalues.min() >= -1e-10 * s.p.norm());
            assert!(spectral_radius(&(&ad - &b * &s.k)).unwrap() < 1.0);
            worst.1 = worst.1.max(res);
            worst.3 = worst.3.max(s.iterations);
        }
        println!(
            "worst residuals care {:e} dare {:e}, iterations {} {}",
            worst.0, worst.1, worst.2, worst.3
        );
    }

    #[test]
    fn zoh_matches_closed_forms() {
        // Double integrator: Ad = [[1, dt], [0, 1]], Bd = [dt²/2, dt].
        let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        for dt in [1e-3, 0.01, 0.5, 3.0, 100.0] {
            let (ad, bd) = zoh(&a, &b, dt);
            assert!(rel(&ad, &m(2, 2, &[1.0, dt, 0.0, 1.0])) <= 1e-15, "{ad}");
            assert!(rel(&bd, &m(2, 1, &[dt * dt / 2.0, dt])) <= 1e-15, "{bd}");
        }
        // Scalar: Ad = e^{a dt}, Bd = (e^{a dt} − 1)/a · b.
        for (av, bv, dt) in [
            (-3.0, 2.0, 0.1),
            (0.7, -1.0, 2.0),
            (-50.0, 1.0, 1.0),
            (1e-9, 1.0, 1.0),
        ] {
            let (ad, bd) = zoh(&m(1, 1, &[av]), &m(1, 1, &[bv]), dt);
            let e = (av * dt).exp();
            let exact_b = (av * dt).exp_m1() / av * bv;
            assert!(
                (ad[0] - e).abs() <= 1e-14 * e,
                "{av} {dt}: {} vs {e}",
                ad[0]
            );
            assert!(
                (bd[0] - exact_b).abs() <= 1e-13 * exact_b.abs(),
                "{av} {dt}: {} vs {exact_b}",
                bd[0]
            );
        }
        // An undamped oscillator: a rotation.
        let w = 7.0;
        let (ad, bd) = zoh(&m(2, 2, &[0.0, w, -w, 0.0]), &m(2, 1, &[0.0, 1.0]), 0.3);
        let (sn, cs) = (w * 0.3).sin_cos();
        assert!(rel(&ad, &m(2, 2, &[cs, sn, -sn, cs])) <= 1e-14);
        assert!(rel(&bd, &m(2, 1, &[(1.0 - cs) / w, sn / w])) <= 1e-14);
        // dt = 0.
        let (ad, bd) = zoh(&a, &b, 0.0);
        assert_eq!((ad, bd), (DMatrix::identity(2, 2), DMatrix::zeros(2, 1)));
    }

    #[test]
    fn expm_agrees_with_nalgebra() {
        let mut rng = Rng(7);
        for case in 0..100 {
            let n = 1 + case % 9;
            let x = rng.matrix(n, n) * (0.01 + 10.0 * rng.next().abs());
            let mine = expm(&x).unwrap();
            assert!(rel(&mine, &x.exp()) <= 1e-12, "case {case}");
        }
        let (a, b) = crane(15.0, true);
        for dt in [0.001, 0.01, 0.1] {
            let mut big = DMatrix::zeros(9, 9);
            big.view_mut((0, 0), (8, 8)).copy_from(&(&a * dt));
            big.view_mut((0, 8), (8, 1)).copy_from(&(&b * dt));
            let mine = expm(&big).unwrap();
            let theirs = big.exp();
            // Entry by entry, the δ rows being 1e5 smaller than the others.
            let worst = mine
                .iter()
                .zip(theirs.iter())
                .map(|(x, y)| (x - y).abs() / y.abs().max(1e-300))
                .filter(|e| e.is_finite())
                .fold(0.0, f64::max);
            println!("crane dt = {dt}: largest entrywise relative difference {worst:e}");
            assert!(rel(&mine, &theirs) <= 1e-13);
        }
    }

    #[test]
    fn refuses_bad_input() {
        let i2 = DMatrix::<f64>::identity(2, 2);
        let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        let r = m(1, 1, &[1.0]);
        let bad_shape =
            |e: Result<DMatrix<f64>, RiccatiError>| matches!(e, Err(RiccatiError::BadShape(_)));
        assert!(bad_shape(care(&m(2, 3, &[0.0; 6]), &b, &i2, &r)));
        assert!(bad_shape(care(&a, &m(3, 1, &[0.0; 3]), &i2, &r)));
        assert!(bad_shape(care(&a, &b, &DMatrix::identity(3, 3), &r)));
        assert!(bad_shape(dare(&a, &b, &i2, &i2)));
        assert!(bad_shape(care(
            &DMatrix::zeros(0, 0),
            &DMatrix::zeros(0, 1),
            &DMatrix::zeros(0, 0),
            &r
        )));
        assert!(bad_shape(care(
            &a,
            &DMatrix::zeros(2, 0),
            &i2,
            &DMatrix::zeros(0, 0)
        )));
        let mut nan = a.clone();
        nan[(0, 1)] = f64::NAN;
        assert_eq!(care(&nan, &b, &i2, &r), Err(RiccatiError::NotFinite("A")));
        assert_eq!(
            dare(&a, &b, &i2, &m(1, 1, &[f64::INFINITY])),
            Err(RiccatiError::NotFinite("R"))
        );
        assert_eq!(
            care(&a, &b, &m(2, 2, &[1.0, 0.5, 0.0, 1.0]), &r),
            Err(RiccatiError::NotSymmetric("Q"))
        );
        assert_eq!(
            care(&a, &b, &i2, &m(1, 1, &[0.0])),
            Err(RiccatiError::NotDefinite("R"))
        );
        assert_eq!(
            dare(&a, &b, &i2, &m(1, 1, &[-1.0])),
            Err(RiccatiError::NotDefinite("R"))
        );
        assert_eq!(
            care(&a, &b, &m(2, 2, &[1.0, 0.0, 0.0, -1.0]), &r),
            Err(RiccatiError::NotDefinite("Q"))
        );
        assert!(matches!(
            care_residual(&a, &b, &i2, &r, &DMatrix::zeros(3, 3)),
            Err(RiccatiError::BadShape(_))
        ));
        assert!(matches!(
            try_zoh(&a, &b, f64::NAN),
            Err(RiccatiError::NotFinite("dt"))
        ));
        assert!(matches!(
            try_zoh(&a, &m(3, 1, &[0.0; 3]), 0.1),
            Err(RiccatiError::BadShape(_))
        ));
        let (ad, bd) = zoh(&a, &b, f64::INFINITY);
        assert!(ad.shape() == (2, 2) && bd.shape() == (2, 1) && ad[0].is_nan() && bd[0].is_nan());
        assert!(dlqr(&ad, &bd, &i2, &r).is_err());
        assert!(matches!(
            try_zoh(&m(1, 1, &[1e300]), &m(1, 1, &[1.0]), 1e10),
            Err(RiccatiError::NotFinite(_))
        ));
        let e = RiccatiError::NoConvergence { iterations: 3 };
        assert!(e.to_string().contains('3'));
        let _: &dyn std::error::Error = &e;
    }

    #[test]
    fn refuses_problems_without_a_stabilising_solution() {
        let one = m(1, 1, &[1.0]);
        let zero = m(1, 1, &[0.0]);
        // Unstable and uncontrollable; marginal and uncontrollable.
        assert_eq!(
            care(&one, &zero, &one, &one),
            Err(RiccatiError::NotStabilisable)
        );
        assert_eq!(
            care(&zero, &zero, &one, &one),
            Err(RiccatiError::NotStabilisable)
        );
        assert_eq!(
            dare(&m(1, 1, &[2.0]), &zero, &one, &one),
            Err(RiccatiError::NotStabilisable)
        );
        assert_eq!(
            dare(&one, &zero, &one, &one),
            Err(RiccatiError::NotStabilisable)
        );
        // Controllable, but an undamped oscillator that Q does not see: closed-loop poles on the
        // imaginary axis / unit circle.
        let osc = m(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let b = m(2, 1, &[0.0, 1.0]);
        assert_eq!(
            care(&osc, &b, &DMatrix::zeros(2, 2), &one),
            Err(RiccatiError::NotStabilisable)
        );
        let (ad, bd) = zoh(&osc, &b, 0.1);
        assert_eq!(
            dare(&ad, &bd, &DMatrix::zeros(2, 2), &one),
            Err(RiccatiError::NotStabilisable)
        );
        // Stable and uncontrollable is fine: P = q/(2|a|).
        let p = care(&m(1, 1, &[-2.0]), &zero, &one, &one).unwrap();
        assert!((p[0] - 0.25).abs() <= 1e-15);
    }

    #[test]
    fn never_panics() {
        let mut rng = Rng(12345);
        let specials = [
            0.0,
            1.0,
            -1.0,
            1e-300,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            1e-8,
            1e8,
        ];
        for case in 0..400 {
            let n = 1 + case % 4;
            let mm = 1 + case % 2;
            let mut pick = |r: usize, c: usize| {
                DMatrix::from_fn(r, c, |_, _| {
                    let u = rng.next();
                    if u.abs() < 0.3 {
                        specials[((u.abs() * 1e6) as usize) % specials.len()]
                    } else {
                        u * 10.0
                    }
                })
            };
            let a = pick(n, n);
            let b = pick(n, mm);
            let q0 = pick(n, n);
            let q = &q0 * q0.transpose();
            let r0 = pick(mm, mm);
            let r = &r0 * r0.transpose();
            let dt = [0.01, 1e300, -1.0, 0.0][case % 4];
            for p in [care(&a, &b, &q, &r), dare(&a, &b, &q, &r)]
                .iter()
                .flatten()
            {
                assert!(p.iter().all(|v| v.is_finite()));
            }
            let _ = lqr(&a, &b, &q, &r);
            let _ = dlqr(&a, &b, &q, &r);
            let _ = zoh(&a, &b, dt);
        }
    }

    /// The same crane in other units (δ in 1e-6, x_C in km, …): x = S x' gives P' = SPS exactly
    /// in exact arithmetic; balanced doubling reproduces it per coordinate, the raw one need not.
    #[test]
    fn solution_follows_a_change_of_units() {
        let (q, r) = crane_weights();
        let (a, b) = crane(15.0, true);
        let base = solve_care(&a, &b, &q, &r).unwrap();
        let based = {
            let (ad, bd) = zoh(&a, &b, 0.01);
            (solve_dare(&ad, &bd, &q, &r).unwrap(), ad, bd)
        };
        for sv in [
            [1.0, 1e3, 1.0, 1e-6, 1.0, 1e3, 1.0, 1e-6],
            [1e-8, 1.0, 1e8, 1e-8, 1e4, 1.0, 1e-4, 1e6],
        ] {
            let (sa, sb, sq) = (
                DMatrix::from_fn(8, 8, |i, j| a[(i, j)] * sv[j] / sv[i]),
                DMatrix::from_fn(8, 1, |i, j| b[(i, j)] / sv[i]),
                DMatrix::from_fn(8, 8, |i, j| q[(i, j)] * sv[i] * sv[j]),
            );
            let expect = DMatrix::from_fn(8, 8, |i, j| base.p[(i, j)] * sv[i] * sv[j]);
            let per_coordinate = |p: &DMatrix<f64>| {
                (0..64)
                    .map(|k| (k / 8, k % 8))
                    .map(|(i, j)| {
                        (p[(i, j)] - expect[(i, j)]).abs()
                            / (expect[(i, i)] * expect[(j, j)]).sqrt().max(1e-300)
                    })
                    .fold(0.0, f64::max)
            };
            let s = solve_care(&sa, &sb, &sq, &r).unwrap();
            let err = per_coordinate(&s.p);
            let raw = solve_care_balanced(&sa, &sb, &sq, &r, false)
                .map(|raw| format!("{:.1e} ({} steps)", per_coordinate(&raw.p), raw.iterations))
                .unwrap_or_else(|e| e.to_string());
            println!(
                "units {sv:?}: balanced {err:.1e} ({} steps), unbalanced {raw}",
                s.iterations
            );
            assert!(err <= 1e-11, "{err:e}");

            let (dbase, ad, bd) = &based;
            let sad = DMatrix::from_fn(8, 8, |i, j| ad[(i, j)] * sv[j] / sv[i]);
            let sbd = DMatrix::from_fn(8, 1, |i, j| bd[(i, j)] / sv[i]);
            let expect_d = DMatrix::from_fn(8, 8, |i, j| dbase.p[(i, j)] * sv[i] * sv[j]);
            let sd = solve_dare(&sad, &sbd, &sq, &r).unwrap();
            let err_d = (0..64)
                .map(|k| (k / 8, k % 8))
                .map(|(i, j)| {
                    (sd.p[(i, j)] - expect_d[(i, j)]).abs()
                        / (expect_d[(i, i)] * expect_d[(j, j)]).sqrt().max(1e-300)
                })
                .fold(0.0, f64::max);
            println!("  DARE balanced {err_d:.1e} ({} steps)", sd.iterations);
            assert!(err_d <= 1e-11, "{err_d:e}");
        }
    }

    fn crane(l: f64, closed: bool) -> (DMatrix<f64>, DMatrix<f64>) {
        let model = Model::new(Params::default()).unwrap();
        let pl = plant(&model, &model.coefficients_at(l), closed).unwrap();
        (
            DMatrix::from_column_slice(8, 8, pl.a.as_slice()),
            DMatrix::from_column_slice(8, 1, pl.b.as_slice()),
        )
    }

    fn crane_weights() -> (DMatrix<f64>, DMatrix<f64>) {
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&[
            1.0, 10.0, 1000.0, 0.0, 1.0, 1.0, 100.0, 0.0,
        ]));
        (q, m(1, 1, &[1e-4]))
    }

    /// The crane at 2–25 m: few doubling steps, rounding-level residual in the scaled
    /// coordinates (where every state counts), and what the balancing buys in its own units (not
    /// much: a few steps; the unbalanced solution agrees to ~1e-13).
    #[test]
    fn crane_doubling_steps_and_scaling() {
        let (q, r) = crane_weights();
        for l in [2.0, 5.0, 8.0, 15.0, 25.0] {
            let (a, b) = crane(l, true);
            let s = solve_care(&a, &b, &q, &r).unwrap_or_else(|e| panic!("l = {l}: {e}"));
            let (ad, bd) = zoh(&a, &b, 0.01);
            let sd = solve_dare(&ad, &bd, &q, &r).unwrap_or_else(|e| panic!("l = {l}: {e}"));
            assert!(s.iterations <= 25 && sd.iterations <= 25);
            assert!(s.residual <= 1e-12 && sd.residual <= 1e-12);
            // Raw doubling (no balancing) on the same problem, before any Newton step.
            let pr = Problem::new(&a, &b, &q, &r).unwrap();
            let raw = solve_care_balanced(&a, &b, &q, &r, false);
            let diag: Vec<f64> = (0..8).map(|i| s.p[(i, i)]).collect();
            let range = diag
                .iter()
                .copied()
                .filter(|&x| x > 0.0)
                .fold(0.0, f64::max)
                / diag
                    .iter()
                    .copied()
                    .filter(|&x| x > 0.0)
                    .fold(f64::INFINITY, f64::min);
            let cond_p = {
                let e = SymmetricEigen::new(s.p.clone()).eigenvalues;
                e.max() / e.min()
            };
            println!(
                "l = {l:>4}: CARE {} steps (γ = {:.3}), DARE {} steps; scaled residuals {:.1e} / {:.1e}; \
                 D = 2^{:?}; P_ii span {range:.1e}, κ(P) = {cond_p:.1e}, ‖A‖ = {:.1e} → {:.1e}; unbalanced: {}",
                s.iterations,
                s.gamma,
                sd.iterations,
                s.residual,
                sd.residual,
                s.scaling.iter().map(|d| d.log2() as i32).collect::<Vec<_>>(),
                pr.a.norm(),
                pr.scaled(&s.scaling).a.norm(),
                match raw {
                    Ok(raw) => {
                        let scaled = (0..8)
                            .flat_map(|i| (0..8).map(move |j| (i, j)))
                            .map(|(i, j)| {
                                (raw.p[(i, j)] - s.p[(i, j)]).abs()
                                    / (s.p[(i, i)] * s.p[(j, j)]).sqrt().max(1e-300)
                            })
                            .fold(0.0, f64::max);
                        format!(
                            "{} steps, P differs by {:.1e} (per coordinate {scaled:.1e})",
                            raw.iterations,
                            rel(&raw.p, &s.p)
                        )
                    }
                    Err(e) => format!("{e}"),
                }
            );
        }
    }
}
