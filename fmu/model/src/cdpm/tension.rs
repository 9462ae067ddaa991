//! Tension distribution (docs/crane-equations.md §5): find t with W t = w_req and t_min ≤ t ≤ t_max.
//! W is 6×8, so at a regular pose the solutions form a plane t = t_p + N λ, λ ∈ R², cut by the
//! 16 bounds into a convex polygon Λ: the exact feasibility test, the minimum-norm (QP) and
//! the barycentric solution all work on that polygon.

use nalgebra::{DMatrix, DVector, SMatrix, Vector2, Vector6};
use serde::{Deserialize, Serialize};

use super::kinematics::{Tensions, WrenchMatrix};

/// The distribution methods of §5.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// §5.1, Pott et al. 2009.
    ClosedForm,
    /// §5.2, Pott 2013/2014.
    ImprovedClosedForm,
    /// §5.4: minimum ‖t‖₂ (projection of λ = 0 onto Λ).
    MinimumNorm,
    /// §5.5: the centroid of Λ, smooth along a trajectory (the default).
    #[default]
    Barycentric,
}

crate::enumeration!(Method, "TensionMethod", "Crane cable tension distribution (docs/crane-equations.md §5)", [
    Method::ClosedForm => ("closed_form", 1, "Closed form (Pott et al. 2009)"),
    Method::ImprovedClosedForm => ("improved_closed_form", 2, "Improved closed form (Pott 2013)"),
    Method::MinimumNorm => ("minimum_norm", 3, "Minimum 2-norm tensions (exact)"),
    Method::Barycentric => ("barycentric", 4, "Centroid of the feasible polygon, smooth along a trajectory"),
]);

/// The outcome of a tension distribution, as the `cdpm.status` output reports it (§5.6).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TensionStatus {
    #[default]
    Ok,
    Infeasible,
    MethodFailed,
    Singular,
    InvalidInput,
}

crate::enumeration!(TensionStatus, "TensionStatus", "Outcome of the crane's tension distribution (docs/crane-equations.md §5.6)", [
    TensionStatus::Ok => ("ok", 0, "Tensions within the limits by the chosen method"),
    TensionStatus::Infeasible => ("infeasible", 1, "No feasible distribution within the tension limits: tensions NaN"),
    TensionStatus::MethodFailed => ("method_failed", 2, "The chosen closed form failed; the tensions are the barycentric fallback's"),
    TensionStatus::Singular => ("singular", 3, "The structure matrix W is rank-deficient: tensions NaN"),
    TensionStatus::InvalidInput => ("invalid_input", 4, "A non-finite input or t_min >= t_max: tensions NaN"),
]);

impl TensionStatus {
    /// Whether the cables carry a valid distribution (ok, or the fallback's after a failed
    /// closed form): what the bridge's ground-station telemetry reports as tensions.
    pub fn usable(self) -> bool {
        matches!(self, TensionStatus::Ok | TensionStatus::MethodFailed)
    }
}

/// The return contract of §5.6.
#[derive(Clone, Debug, PartialEq)]
pub enum TensionResult {
    Ok {
        t: [f64; 8],
        method: Method,
    },
    /// The closed form (or its improved form) failed although Λ ≠ ∅.
    MethodFailed {
        partial: [f64; 8],
    },
    /// No feasible distribution: the bounded least-squares tensions and W t_fb − w_req.
    Infeasible {
        fallback: [f64; 8],
        residual: [f64; 6],
    },
    /// rank W < 6 (or a cable of zero length).
    Singular,
    /// A non-finite input, or t_min ≥ t_max.
    InvalidInput,
}

impl TensionResult {
    pub fn status(&self) -> TensionStatus {
        match self {
            TensionResult::Ok { .. } => TensionStatus::Ok,
            TensionResult::Infeasible { .. } => TensionStatus::Infeasible,
            TensionResult::MethodFailed { .. } => TensionStatus::MethodFailed,
            TensionResult::Singular => TensionStatus::Singular,
            TensionResult::InvalidInput => TensionStatus::InvalidInput,
        }
    }

    pub fn tensions(&self) -> Option<[f64; 8]> {
        match self {
            TensionResult::Ok { t, .. } => Some(*t),
            _ => None,
        }
    }
}

/// Bound tolerance ε of §5 (N).
pub const BOUND_TOL: f64 = 1e-6;
/// Smallest σ6/σ1 of a regular W.
const RANK_TOL: f64 = 1e-12;

/// W⁺ r = Wᵀ (W Wᵀ)⁻¹ r for a 6×k matrix of rank 6 (a Cholesky solve, not an inverse).
fn pinv_apply(w: &DMatrix<f64>, r: &DVector<f64>) -> Option<DVector<f64>> {
    let gram = w * w.transpose();
    let y = gram.cholesky()?.solve(r);
    Some(w.transpose() * y)
}

fn rank_is_full(w: &DMatrix<f64>) -> bool {
    if w.ncols() < 6 {
        return false;
    }
    let s = w.singular_values();
    let max = s.max();
    max > 0.0 && s.min() / max >= RANK_TOL
}

/// The polygon Λ of §5.3 for one (W, w_req, bounds).
struct Polygon {
    t_p: Tensions,
    n: SMatrix<f64, 8, 2>,
    g: [Vector2<f64>; 16],
    h: [f64; 16],
    /// Vertices in counter-clockwise order; empty ⇔ infeasible.
    vertices: Vec<Vector2<f64>>,
}

/// The SVD of W padded to 8×8 (two zero rows), whose right-singular vectors include a basis
/// of ker W; computed once per distribution and shared by the rank test, t_p and N.
struct Decomposition {
    /// Singular values, largest first (the last two are the padding's zeros).
    sigma: [f64; 8],
    /// Right-singular vectors in the same order, as columns.
    v: SMatrix<f64, 8, 8>,
    /// Left-singular vectors in the same order, as columns.
    u: SMatrix<f64, 8, 8>,
}

impl Decomposition {
    fn new(w: &WrenchMatrix) -> Option<Decomposition> {
        let mut padded = SMatrix::<f64, 8, 8>::zeros();
        padded.fixed_view_mut::<6, 8>(0, 0).copy_from(w);
        let svd = padded.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let mut order: [usize; 8] = std::array::from_fn(|i| i);
        order.sort_by(|a, b| svd.singular_values[*b].total_cmp(&svd.singular_values[*a]));
        Some(Decomposition {
            sigma: order.map(|k| svd.singular_values[k]),
            v: SMatrix::from_fn(|r, c| v_t[(order[c], r)]),
            u: SMatrix::from_fn(|r, c| u[(r, order[c])]),
        })
    }

    /// σ6/σ1 ≥ 1e-12 (§5 step 1).
    fn regular(&self) -> bool {
        self.sigma[0] > 0.0 && self.sigma[5] / self.sigma[0] >= RANK_TOL
    }

    /// The minimum-norm solution W⁺ w = V Σ⁺ Uᵀ (w, 0, 0).
    fn pseudo_solve(&self, w: &Vector6<f64>) -> Tensions {
        let mut t = Tensions::zeros();
        for k in 0..6 {
            let coef: f64 = (0..6).map(|r| self.u[(r, k)] * w[r]).sum::<f64>() / self.sigma[k];
            t += self.v.column(k) * coef;
        }
        t
    }
}

impl Polygon {
    fn new(d: &Decomposition, w_req: &Vector6<f64>, t_min: f64, t_max: f64) -> Polygon {
        let t_p = d.pseudo_solve(w_req);
        let n: SMatrix<f64, 8, 2> = d.v.fixed_view::<8, 2>(0, 6).into_owned();
        let mut g = [Vector2::zeros(); 16];
        let mut h = [0.0; 16];
        for k in 0..8 {
            let row = Vector2::new(n[(k, 0)], n[(k, 1)]);
            g[k] = row;
            h[k] = t_max - t_p[k];
            g[k + 8] = -row;
            h[k + 8] = t_p[k] - t_min;
        }
        let mut p = Polygon {
            t_p,
            n,
            g,
            h,
            vertices: Vec::new(),
        };
        p.vertices = p.find_vertices();
        p
    }

    fn inside(&self, l: &Vector2<f64>) -> bool {
        (0..16).all(|i| self.g[i].dot(l) <= self.h[i] + 1e-9 * (1.0 + self.h[i].abs()))
    }

    fn find_vertices(&self) -> Vec<Vector2<f64>> {
        let mut out: Vec<Vector2<f64>> = Vec::new();
        for j in 0..16 {
            for k in j + 1..16 {
                let (a, b) = (self.g[j], self.g[k]);
                let det = a.x * b.y - a.y * b.x;
                if det.abs() <= 1e-12 {
                    continue;
                }
                let l = Vector2::new(
                    (self.h[j] * b.y - a.y * self.h[k]) / det,
                    (a.x * self.h[k] - self.h[j] * b.x) / det,
                );
                if self.inside(&l) && !out.iter().any(|v| (v - l).norm() < 1e-7 * (1.0 + l.norm()))
                {
                    out.push(l);
                }
            }
        }
        if !out.is_empty() {
            let mean = out.iter().sum::<Vector2<f64>>() / out.len() as f64;
            out.sort_by(|a, b| {
                let aa = (a.y - mean.y).atan2(a.x - mean.x);
                let bb = (b.y - mean.y).atan2(b.x - mean.x);
                aa.total_cmp(&bb)
            });
        }
        out
    }

    fn tensions(&self, l: &Vector2<f64>) -> [f64; 8] {
        (self.t_p + self.n * l).into()
    }

    /// §5.4: the projection of λ = 0 onto Λ.
    fn minimum_norm(&self) -> [f64; 8] {
        // Non-empty polygon: its vertices are candidates, so there is always a best one.
        if (0..16).all(|k| self.h[k] >= -1e-9 * (1.0 + self.h[k].abs())) {
            return self.t_p.into();
        }
        let feet = (0..16).filter_map(|k| {
            let gk = self.g[k];
            let l = gk * (self.h[k] / gk.norm_squared());
            (gk.norm_squared() > 0.0 && self.inside(&l)).then_some(l)
        });
        let best = self
            .vertices
            .iter()
            .copied()
            .chain(feet)
            .min_by(|a, b| a.norm().total_cmp(&b.norm()))
            .unwrap_or_default();
        self.tensions(&best)
    }

    /// §5.5: the area centroid of Λ (the mean of its vertices when degenerate).
    fn barycentre(&self) -> [f64; 8] {
        let m = self.vertices.len();
        // Relative to the vertex mean: λ is ~10³ in size, and on a thin polygon the shoelace
        // sums of raw coordinates cancel badly enough to put the centroid outside it.
        let mean = self.vertices.iter().sum::<Vector2<f64>>() / m as f64;
        let v: Vec<Vector2<f64>> = self.vertices.iter().map(|p| p - mean).collect();
        let (mut area, mut cx, mut cy) = (0.0, 0.0, 0.0);
        for k in 0..m {
            let (a, b) = (v[k], v[(k + 1) % m]);
            let cross = a.x * b.y - b.x * a.y;
            area += 0.5 * cross;
            cx += (a.x + b.x) * cross;
            cy += (a.y + b.y) * cross;
        }
        let c = if area.abs() < 1e-14 {
            mean
        } else {
            mean + Vector2::new(cx, cy) / (6.0 * area)
        };
        self.tensions(&c)
    }
}

fn within(t: &[f64], t_min: f64, t_max: f64) -> bool {
    t.iter()
        .all(|x| *x >= t_min - BOUND_TOL && *x <= t_max + BOUND_TOL)
}

/// §5.1.
fn closed_form(wd: &DMatrix<f64>, w_req: &DVector<f64>, t_m: f64) -> Option<DVector<f64>> {
    let tm = DVector::from_element(8, t_m);
    Some(&tm + pinv_apply(wd, &(w_req - wd * &tm))?)
}

/// §5.2; `Err(partial)` when it fails.
fn improved_closed_form(
    wd: &DMatrix<f64>,
    w_req: &DVector<f64>,
    t_min: f64,
    t_max: f64,
) -> Result<[f64; 8], [f64; 8]> {
    let t_m = 0.5 * (t_min + t_max);
    let mut t: Vec<f64> = match closed_form(wd, w_req, t_m) {
        Some(t) => t.iter().copied().collect(),
        None => return Err([f64::NAN; 8]),
    };
    let mut free: Vec<usize> = (0..8).collect();
    let mut rhs = w_req.clone();
    let as_array = |t: &[f64]| -> [f64; 8] { t.try_into().expect("8 tensions") };
    loop {
        let (mut lo, mut i_lo) = (f64::NEG_INFINITY, 0);
        let (mut hi, mut i_hi) = (f64::NEG_INFINITY, 0);
        for &i in &free {
            if t_min - t[i] > lo {
                lo = t_min - t[i];
                i_lo = i;
            }
            if t[i] - t_max > hi {
                hi = t[i] - t_max;
                i_hi = i;
            }
        }
        if lo <= BOUND_TOL && hi <= BOUND_TOL {
            return Ok(as_array(&t));
        }
        let i = if hi > lo {
            t[i_hi] = t_max;
            i_hi
        } else {
            t[i_lo] = t_min;
            i_lo
        };
        free.retain(|&k| k != i);
        rhs -= wd.column(i) * t[i];
        let w_free = wd.select_columns(free.iter());
        if free.len() < 6 || !rank_is_full(&w_free) {
            return Err(as_array(&t));
        }
        let tm = DVector::from_element(free.len(), t_m);
        let Some(step) = pinv_apply(&w_free, &(&rhs - &w_free * &tm)) else {
            return Err(as_array(&t));
        };
        for (k, &i) in free.iter().enumerate() {
            t[i] = t_m + step[k];
        }
    }
}

/// The bounded least-squares fallback of §5.6: argmin ‖W t − w_req‖ over the box, by the
/// bounded-variable least-squares active-set method (Stark and Parker 1995): cables start at
/// t_min; the cable whose bound most blocks descent is freed, the free cables take their
/// least-squares values, and a step that would leave the box stops at it and binds that cable.
/// It ends when the KKT conditions hold (tested against an exhaustive search of all 3⁸ active
/// sets). Returns the tensions and the residual W t − w_req.
pub fn bounded_least_squares(
    w: &WrenchMatrix,
    w_req: &Vector6<f64>,
    t_min: f64,
    t_max: f64,
) -> ([f64; 8], [f64; 6]) {
    #[derive(Clone, Copy, PartialEq)]
    enum Bound {
        Lower,
        Upper,
        Free,
    }
    let wd = DMatrix::from_fn(6, 8, |r, c| w[(r, c)]);
    let target = DVector::from_column_slice(w_req.as_slice());
    let mut t = DVector::from_element(8, t_min);
    let mut state = [Bound::Lower; 8];
    let scale = wd.norm() * (target.norm() + wd.norm() * t_max).max(1.0);
    let tol = 1e-12 * scale;
    let mut blocked = [false; 8];
    for _ in 0..100 {
        let g = wd.transpose() * (&target - &wd * &t);
        // The bound cable whose gradient most wants it inside the box.
        let pick = (0..8)
            .filter(|&i| !blocked[i])
            .filter(|&i| {
                (state[i] == Bound::Lower && g[i] > tol)
                    || (state[i] == Bound::Upper && g[i] < -tol)
            })
            .max_by(|&a, &b| g[a].abs().total_cmp(&g[b].abs()));
        let Some(i) = pick else { break };
        state[i] = Bound::Free;
        let mut progressed = false;
        loop {
            let free: Vec<usize> = (0..8).filter(|&k| state[k] == Bound::Free).collect();
            if free.is_empty() {
                // Every cable is at a bound again: nothing left to solve for (an SVD of no
                // columns would panic).
                break;
            }
            let mut rhs = target.clone();
            for k in (0..8).filter(|&k| state[k] != Bound::Free) {
                rhs -= wd.column(k) * t[k];
            }
            let w_free = wd.select_columns(free.iter());
            let Ok(z) = w_free.svd(true, true).solve(&rhs, 1e-12) else {
                break;
            };
            // The largest step towards z that stays in the box.
            let mut alpha: f64 = 1.0;
            for (n, &k) in free.iter().enumerate() {
                if z[n] < t_min {
                    alpha = alpha.min((t[k] - t_min) / (t[k] - z[n]));
                } else if z[n] > t_max {
                    alpha = alpha.min((t_max - t[k]) / (z[n] - t[k]));
                }
            }
            for (n, &k) in free.iter().enumerate() {
                t[k] += alpha * (z[n] - t[k]);
            }
            if alpha >= 1.0 {
                progressed = true;
                break;
            }
            // Cables that reached a bound are bound again.
            let mut bound_again = false;
            for (n, &k) in free.iter().enumerate() {
                if z[n] < t_min && t[k] <= t_min + 1e-12 * (1.0 + t_min.abs()) {
                    t[k] = t_min;
                    state[k] = Bound::Lower;
                    bound_again = true;
                } else if z[n] > t_max && t[k] >= t_max - 1e-12 * (1.0 + t_max.abs()) {
                    t[k] = t_max;
                    state[k] = Bound::Upper;
                    bound_again = true;
                }
            }
            if alpha > 0.0 {
                progressed = true;
            }
            if !bound_again {
                break;
            }
        }
        // A cable freed and at once bound again made no progress: try the next one first.
        if progressed {
            blocked = [false; 8];
        } else {
            blocked[i] = true;
        }
    }
    for v in t.iter_mut() {
        *v = v.clamp(t_min, t_max);
    }
    let t: [f64; 8] = t.as_slice().try_into().expect("8 tensions");
    let r = w * Tensions::from(t) - w_req;
    (t, [r[0], r[1], r[2], r[3], r[4], r[5]])
}

/// The exact feasibility test of §5.3: whether any t within the bounds gives W t = w_req
/// (false at singular poses and for invalid input).
pub fn is_feasible(w: &WrenchMatrix, w_req: &Vector6<f64>, t_min: f64, t_max: f64) -> bool {
    let finite = w.iter().chain(w_req.iter()).all(|v| v.is_finite());
    finite
        && t_min < t_max
        && Decomposition::new(w)
            .filter(Decomposition::regular)
            .is_some_and(|d| !Polygon::new(&d, w_req, t_min, t_max).vertices.is_empty())
}

/// Distributes the required wrench over the eight cables with `method` (docs/crane-equations.md §5).
pub fn distribute(
    w: &WrenchMatrix,
    w_req: &Vector6<f64>,
    t_min: f64,
    t_max: f64,
    method: Method,
) -> TensionResult {
    let finite = w.iter().chain(w_req.iter()).all(|v| v.is_finite())
        && t_min.is_finite()
        && t_max.is_finite();
    if !finite || t_min >= t_max {
        return TensionResult::InvalidInput;
    }
    let Some(d) = Decomposition::new(w).filter(Decomposition::regular) else {
        return TensionResult::Singular;
    };
    let polygon = Polygon::new(&d, w_req, t_min, t_max);
    let infeasible = || {
        let (fallback, residual) = bounded_least_squares(w, w_req, t_min, t_max);
        TensionResult::Infeasible { fallback, residual }
    };
    let decide = |attempt: Result<[f64; 8], [f64; 8]>| match attempt {
        Ok(t) if within(&t, t_min, t_max) => TensionResult::Ok { t, method },
        Ok(partial) | Err(partial) if !polygon.vertices.is_empty() => {
            TensionResult::MethodFailed { partial }
        }
        _ => infeasible(),
    };
    let wd = DMatrix::from_fn(6, 8, |r, c| w[(r, c)]);
    let target = DVector::from_column_slice(w_req.as_slice());
    match method {
        Method::ClosedForm => match closed_form(&wd, &target, 0.5 * (t_min + t_max)) {
            Some(t) => decide(Ok(t.as_slice().try_into().expect("8 tensions"))),
            None => TensionResult::Singular,
        },
        Method::ImprovedClosedForm => decide(improved_closed_form(&wd, &target, t_min, t_max)),
        Method::MinimumNorm | Method::Barycentric if polygon.vertices.is_empty() => infeasible(),
        // Exact by construction; checked all the same, since a solution outside the bounds
        // must never be reported as one.
        Method::MinimumNorm => decide(Ok(polygon.minimum_norm())),
        Method::Barycentric => decide(Ok(polygon.barycentre())),
    }
}

/// The tolerances and tie-breaks of §5, each at its boundary, on matrices whose singular values
/// and distributions can be written out by hand (the crane's own poses are tested in
/// fmu/model/tests/cdpm_*.rs).
#[cfg(test)]
mod tests {
    use super::*;

    /// W = [diag(σ) | 0 0]: its singular values are σ and two padding zeros, exactly.
    fn diagonal(sigma: [f64; 6]) -> WrenchMatrix {
        let mut w = WrenchMatrix::zeros();
        for (k, s) in sigma.into_iter().enumerate() {
            w[(k, k)] = s;
        }
        w
    }

    /// §5 step 1: W is regular when σ6/σ1 ≥ 1e-12, the boundary included; the distribution's
    /// test and the improved closed form's test of its free columns agree. σ1 = 10 with
    /// σ6 = 5e-12 is singular (5e-13), though σ6·σ1 or σ6 mod σ1 would pass.
    #[test]
    fn the_rank_test_is_sigma6_over_sigma1_at_least_1e_12() {
        let cases = [
            ([1.0, 1.0, 1.0, 1.0, 1.0, 1e-12], true),
            ([1.0, 1.0, 1.0, 1.0, 1.0, 0.999e-12], false),
            ([10.0, 10.0, 10.0, 10.0, 10.0, 5e-12], false),
            ([3.0, 1.0, 2.0, 1.0, 1.0, 0.5], true),
            ([0.0; 6], false),
        ];
        for (sigma, regular) in cases {
            let w = diagonal(sigma);
            let d = Decomposition::new(&w).unwrap();
            assert_eq!(d.regular(), regular, "{sigma:?}");
            let wd = DMatrix::from_fn(6, 8, |r, c| w[(r, c)]);
            assert_eq!(rank_is_full(&wd), regular, "{sigma:?}");
        }
        assert!(
            !rank_is_full(&DMatrix::from_element(6, 5, 1.0)),
            "five columns"
        );
    }

    /// The statuses whose tensions are a distribution: ok, and the fallback's of a failed
    /// closed form; not the NaN ones.
    #[test]
    fn usable_statuses_are_ok_and_method_failed() {
        use TensionStatus::*;
        for (status, usable) in [
            (Ok, true),
            (MethodFailed, true),
            (Infeasible, false),
            (Singular, false),
            (InvalidInput, false),
        ] {
            assert_eq!(status.usable(), usable, "{status:?}");
        }
    }

    /// t_min = t_max is invalid input: not feasible, even for the demand that equal tensions
    /// meet exactly (W·(50 N, …) with W = [I | I₂]: every tension 50 N); with a 1 N box around
    /// it, feasible.
    #[test]
    fn equal_bounds_are_invalid_even_where_they_would_be_met() {
        let mut w = WrenchMatrix::zeros();
        for k in 0..6 {
            w[(k, k)] = 1.0;
        }
        w[(0, 6)] = 1.0;
        w[(1, 7)] = 1.0;
        let w_req = w * Tensions::from_element(50.0);
        assert!(!is_feasible(&w, &w_req, 50.0, 50.0));
        assert_eq!(
            distribute(&w, &w_req, 50.0, 50.0, Method::MinimumNorm),
            TensionResult::InvalidInput
        );
        assert!(is_feasible(&w, &w_req, 49.5, 50.5));
    }

    /// A tension within BOUND_TOL (1e-6 N) of a limit is within; beyond it, not.
    #[test]
    fn within_allows_bound_tol_on_both_sides() {
        let (lo, hi) = (10.0, 5000.0);
        assert!(within(&[lo - 0.9e-6, hi + 0.9e-6, lo, hi], lo, hi));
        assert!(!within(&[hi + 1.1e-6], lo, hi));
        assert!(!within(&[lo - 1.1e-6], lo, hi));
    }

    /// A polygon of `g`, `h` rows (the unused ones 0·λ ≤ 1), λ mapped to the first two
    /// tensions, with its vertices found.
    fn polygon(rows: &[([f64; 2], f64)]) -> Polygon {
        let mut n = SMatrix::<f64, 8, 2>::zeros();
        n[(0, 0)] = 1.0;
        n[(1, 1)] = 1.0;
        let mut p = Polygon {
            t_p: Tensions::zeros(),
            n,
            g: [Vector2::zeros(); 16],
            h: [1.0; 16],
            vertices: Vec::new(),
        };
        for (k, (g, h)) in rows.iter().enumerate() {
            p.g[k] = Vector2::new(g[0], g[1]);
            p.h[k] = *h;
        }
        p.vertices = p.find_vertices();
        p
    }

    /// The square 1 ≤ x ≤ 3, −1 ≤ y ≤ 1 and a fifth constraint x + y ≤ 4 through its corner
    /// (3, 1): three constraints meet there, and the corner is one vertex, not three. A point
    /// is inside within 1e-9 (1 + |h|) of each constraint (here 4e-9 for h = 3).
    #[test]
    fn vertices_are_found_once_and_inside_has_its_slack() {
        let p = polygon(&[
            ([1.0, 0.0], 3.0),
            ([-1.0, 0.0], -1.0),
            ([0.0, 1.0], 1.0),
            ([0.0, -1.0], 1.0),
            ([1.0, 1.0], 4.0),
        ]);
        assert_eq!(p.vertices.len(), 4, "{:?}", p.vertices);
        for corner in [[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]] {
            let c = Vector2::new(corner[0], corner[1]);
            assert!(p.vertices.iter().any(|v| (v - c).norm() < 1e-12), "{c:?}");
        }
        assert!(p.inside(&Vector2::new(3.0 + 3.5e-9, 0.0)));
        assert!(!p.inside(&Vector2::new(3.0 + 4.5e-9, 0.0)));
    }

    /// §5.5: the area centroid, and for a degenerate polygon (collinear vertices, area 0) the
    /// mean of its vertices.
    #[test]
    fn the_barycentre_is_the_centroid_or_the_vertex_mean_of_a_degenerate_polygon() {
        let square = polygon(&[
            ([1.0, 0.0], 3.0),
            ([-1.0, 0.0], -1.0),
            ([0.0, 1.0], 1.0),
            ([0.0, -1.0], 1.0),
        ]);
        let t = square.barycentre();
        assert!((t[0] - 2.0).abs() < 1e-15 && t[1].abs() < 1e-15, "{t:?}");
        let mut segment = square;
        segment.vertices = vec![
            Vector2::new(1.0, 0.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(6.0, 0.0),
        ];
        assert_eq!(segment.barycentre()[..2], [3.0, 0.0]);
    }

    /// The W of [`improved`]: the first six columns the unit vectors, the last two e1 and e2
    /// again, so that W t = (t1 + t7, t2 + t8, t3, t4, t5, t6): cables 3–6 take w3–w6 alone.
    fn improved(w_req: [f64; 6]) -> Result<[f64; 8], [f64; 8]> {
        let mut w = DMatrix::zeros(6, 8);
        for k in 0..6 {
            w[(k, k)] = 1.0;
        }
        w[(0, 6)] = 1.0;
        w[(1, 7)] = 1.0;
        improved_closed_form(&w, &DVector::from_row_slice(&w_req), 10.0, 100.0)
    }

    /// §5.2: within the bounds the improved closed form is the closed form (t_m = 55 N plus the
    /// minimum-norm correction: pairs share w1, w2 equally). Otherwise it clamps the cable that
    /// violates its bound most (the upper one on a tie of sizes, the lowest index among equals)
    /// and solves again; here the clamped cable alone carried its row, so the rest cannot
    /// rebalance and the partial distribution is returned.
    #[test]
    fn the_improved_closed_form_clamps_the_worst_violation_first() {
        let t = improved([100.0, 60.0, 20.0, 30.0, 40.0, 50.0]).unwrap();
        let want = [50.0, 30.0, 20.0, 30.0, 40.0, 50.0, 50.0, 30.0];
        assert!(
            t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{t:?}"
        );
        // t3 is 5 N above 100, t4 3 N below 10: t3 is clamped.
        let e = improved([100.0, 60.0, 105.0, 7.0, 40.0, 50.0]).unwrap_err();
        assert_eq!((e[2], e[3]), (100.0, 7.0), "{e:?}");
        // 3 N above and 5 N below: t4.
        let e = improved([100.0, 60.0, 103.0, 5.0, 40.0, 50.0]).unwrap_err();
        assert_eq!((e[2], e[3]), (103.0, 10.0), "{e:?}");
        // 4 N each way: the lower (the upper must violate strictly more).
        let e = improved([100.0, 60.0, 104.0, 6.0, 40.0, 50.0]).unwrap_err();
        assert_eq!((e[2], e[3]), (104.0, 10.0), "{e:?}");
        // Two equal lower violations: the first; two equal upper ones: the first.
        let e = improved([100.0, 60.0, 50.0, 6.0, 6.0, 50.0]).unwrap_err();
        assert_eq!((e[3], e[4]), (10.0, 6.0), "{e:?}");
        let e = improved([100.0, 60.0, 104.0, 50.0, 50.0, 104.0]).unwrap_err();
        assert_eq!((e[2], e[5]), (100.0, 104.0), "{e:?}");
    }
}
