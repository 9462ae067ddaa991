//! The energy balance of a free run: the residual E(t) − E(0) − ∫₀ᵗ hoist.power dt, with
//! E = energy.T + energy.V, from the rows of a run.
//!
//! Without forces, damping or gust (F_A = F_C = F_gust = 0, cable.ke = 0) the hoist is the only
//! source of work, so the residual is the model's (and this quadrature's) error. The power jumps
//! where the drive switches (l̈ jumps, and with it the accelerations and the drive's force), so
//! the integral is taken per piece: the rows are cut where cable.lDdot changes, each piece is
//! integrated with the degree-5 interpolant through six of its own rows nearest to each interval
//! (never a row of the neighbouring piece), and the interval in which the drive switches is split
//! at the switching instant, found from the rows' l̇ on either side (l̇ is continuous and linear on
//! each piece), each part integrated with its own piece's interpolant carried up to the switch.
//! The error is O(h⁶) per unit time, without the O(h · jump) of a rule that takes a node across
//! a switch.

use super::Run;

/// Rows per local interpolant (degree 5).
const NODES: usize = 6;

/// The balance of one run, row by row.
pub struct Balance {
    pub time: Vec<f64>,
    /// E = energy.T + energy.V, J.
    pub energy: Vec<f64>,
    /// ∫₀ᵗ hoist.power dt, J.
    pub work: Vec<f64>,
    /// E(t) − E(0) − work(t), J.
    pub residual: Vec<f64>,
}

impl Balance {
    /// max |residual|, J.
    pub fn max_residual(&self) -> f64 {
        self.residual.iter().fold(0.0, |m, r| m.max(r.abs()))
    }
}

/// The integral over [u0, u1] of the polynomial through (xs[j], ys[j]) (Lagrange form).
fn integral(xs: &[f64], ys: &[f64], u0: f64, u1: f64) -> f64 {
    let mut total = 0.0;
    for (j, (&xj, &yj)) in xs.iter().zip(ys).enumerate() {
        // Coefficients of the basis polynomial L_j, lowest degree first.
        let mut c = vec![1.0];
        for (k, &xk) in xs.iter().enumerate() {
            if k == j {
                continue;
            }
            let d = xj - xk;
            let mut next = vec![0.0; c.len() + 1];
            for (m, &cm) in c.iter().enumerate() {
                next[m + 1] += cm / d;
                next[m] -= cm * xk / d;
            }
            c = next;
        }
        let anti = |u: f64| {
            c.iter()
                .enumerate()
                .rev()
                .fold(0.0, |acc, (m, &cm)| acc * u + cm / (m + 1) as f64)
                * u
        };
        total += yj * (anti(u1) - anti(u0));
    }
    total
}

/// The energy balance of `run` (see the module's description). Needs the columns time,
/// energy.T, energy.V, hoist.power, cable.lDot and cable.lDdot, and at least two rows.
pub fn energy_balance(run: &Run) -> Result<Balance, String> {
    let col = |name: &str| -> Result<Vec<f64>, String> {
        let v: Vec<f64> = run.values(name).collect();
        if v.is_empty() {
            Err(format!("energy balance: no column {name}"))
        } else {
            Ok(v)
        }
    };
    let (time, kinetic, potential) = (col("time")?, col("energy.T")?, col("energy.V")?);
    let (power, l_dot, l_ddot) = (col("hoist.power")?, col("cable.lDot")?, col("cable.lDdot")?);
    let n = time.len();
    if n < 2 {
        return Err("energy balance: needs at least two rows".into());
    }
    let h = (time[n - 1] - time[0]) / (n - 1) as f64;
    // Pieces: maximal runs of rows with the same l̈; piece[r] = (first, last) row of row r's piece.
    let mut piece = vec![(0, 0); n];
    let mut start = 0;
    for r in 1..=n {
        if r == n || l_ddot[r] != l_ddot[r - 1] {
            for p in &mut piece[start..r] {
                *p = (start, r - 1);
            }
            start = r;
        }
    }
    // The integral, in units of h, of row r's piece's interpolant over [u0, u1] (row indices),
    // through the NODES rows of the piece nearest to `centre`.
    let local = |r: usize, centre: usize, u0: f64, u1: f64| {
        let (a, e) = piece[r];
        let m = NODES.min(e - a + 1);
        let first = centre
            .saturating_sub(m / 2 - usize::from(m > 1))
            .clamp(a, e + 1 - m);
        let xs: Vec<f64> = (first..first + m)
            .map(|k| k as f64 - centre as f64)
            .collect();
        let ys = &power[first..first + m];
        integral(&xs, ys, u0 - centre as f64, u1 - centre as f64)
    };
    let mut work = vec![0.0; n];
    for k in 1..n {
        let (i, j) = (k - 1, k);
        let step = if piece[i] == piece[j] {
            local(i, i, i as f64, j as f64)
        } else {
            // The switch: where the two pieces' linear l̇ meet, within the interval.
            let (v0, v1) = (l_dot[i], l_dot[j]);
            let (a0, a1) = (l_ddot[i], l_ddot[j]);
            let s = ((v1 - v0 + a0 * time[i] - a1 * time[j]) / (a0 - a1)).clamp(time[i], time[j]);
            let u = i as f64 + (s - time[i]) / h;
            local(i, i, i as f64, u) + local(j, j, u, j as f64)
        };
        work[k] = work[i] + h * step;
    }
    let energy: Vec<f64> = kinetic.iter().zip(&potential).map(|(t, v)| t + v).collect();
    let residual = energy
        .iter()
        .zip(&work)
        .map(|(e, w)| (e - energy[0]) - w)
        .collect();
    Ok(Balance {
        time,
        energy,
        work,
        residual,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_local_rule_is_exact_for_quintics() {
        let xs = [-2.0, -1.0, 0.0, 1.0, 2.0, 3.0];
        let f = |x: f64| 1.0 - 2.0 * x + 0.5 * x.powi(3) - 0.1 * x.powi(5);
        let ys: Vec<f64> = xs.iter().map(|&x| f(x)).collect();
        let exact = |x: f64| x - x * x + 0.125 * x.powi(4) - x.powi(6) / 60.0;
        for (u0, u1) in [(0.0, 1.0), (2.0, 3.4), (-2.5, -2.0)] {
            let got = integral(&xs, &ys, u0, u1);
            assert!((got - (exact(u1) - exact(u0))).abs() < 1e-12, "{u0} {u1}");
        }
    }
}
