//! The linearisation at the origin (docs/model-equations.md §6): the same for all three variants, because
//! dM = O(δ, θ²) and C = O(Ẋ²). [`plant`] is the open loop in F_C at any hanging length, the
//! design model of the stabilisers (docs/control.md §2); [`linearisation`] closes it with the
//! internal PD law's gains.

pub use nalgebra::Complex;
use nalgebra::{Matrix4, SMatrix, SVector};

use super::coefficients::Coefficients;
use super::dynamics::Model;

/// ẏ = A y + B F_C near the origin, at one hanging length, with the airship on its own PD law
/// (ctrl.kpA, ctrl.kvA) when `airship_closed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plant {
    pub a: SMatrix<f64, 8, 8>,
    /// ∂ẏ/∂F_C: the crane force's column, (0; M0⁻¹ e₂).
    pub b: SVector<f64, 8>,
}

/// M0, K0 + airship PD, D0 + airship PD (§6) for the coefficients `c`.
fn matrices(model: &Model, c: &Coefficients, airship_closed: bool) -> [Matrix4<f64>; 3] {
    let k = &model.params().control;
    #[rustfmt::skip]
    let m0 = Matrix4::new(
        c.a0,       0.5 * c.a2, 0.5 * c.a8, 0.5 * c.a5,
        0.5 * c.a2, c.a1,       0.5 * c.a8, 0.5 * c.a5,
        0.5 * c.a8, 0.5 * c.a8, c.a3,       0.5 * c.a7,
        0.5 * c.a5, 0.5 * c.a5, 0.5 * c.a7, c.a11,
    );
    let mut stiffness = Matrix4::zeros();
    stiffness[(2, 2)] = -c.g_rr;
    stiffness[(2, 3)] = c.g_ff;
    stiffness[(3, 2)] = c.g_ff;
    stiffness[(3, 3)] = c.k_ff + c.g_rf;
    let mut damping = Matrix4::zeros();
    damping[(3, 3)] = c.b44;
    if airship_closed {
        stiffness[(0, 0)] += k.kp_a;
        damping[(0, 0)] += k.kv_a;
    }
    [m0, stiffness, damping]
}

/// The open loop in F_C at the coefficients `c` (of any hanging length: `Model::coefficients_at`).
/// `None` when M0 is singular.
pub fn plant(model: &Model, c: &Coefficients, airship_closed: bool) -> Option<Plant> {
    let [m0, stiffness, damping] = matrices(model, c, airship_closed);
    let m_inv = m0.try_inverse()?;
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    a.fixed_view_mut::<4, 4>(0, 4).fill_with_identity();
    a.fixed_view_mut::<4, 4>(4, 0)
        .copy_from(&(-m_inv * stiffness));
    a.fixed_view_mut::<4, 4>(4, 4)
        .copy_from(&(-m_inv * damping));
    let mut b = SVector::<f64, 8>::zeros();
    b.fixed_rows_mut::<4>(4).copy_from(&m_inv.column(1));
    Some(Plant { a, b })
}

/// The internal PD law's F_C as a row: F_C = k y (eq. 29, docs/model-equations.md §6).
pub fn pd_row(model: &Model) -> SMatrix<f64, 1, 8> {
    let k = &model.params().control;
    let s = k.sign;
    SMatrix::<f64, 1, 8>::from_row_slice(&[
        0.0,
        -k.kp_c,
        s * k.kp_theta,
        s * k.kp_delta,
        0.0,
        -k.kv_c,
        s * k.kv_theta,
        s * k.kv_delta,
    ])
}

/// A = [[0, I], [−M0⁻¹(K0 + Kp), −M0⁻¹(D0 + Kv)]] with the internal PD law's gains where the
/// laws are internal. `None` when M0 is singular.
pub fn linearisation(model: &Model) -> Option<SMatrix<f64, 8, 8>> {
    let k = &model.params().control;
    let open = plant(model, model.coefficients(), k.airship_internal)?;
    Some(if k.crane_internal {
        open.a + open.b * pd_row(model)
    } else {
        open.a
    })
}

/// Eigenvalues of the linearisation, sorted by decreasing |Im| then real part.
pub fn eigenvalues(model: &Model) -> Option<Vec<Complex<f64>>> {
    let mut ev: Vec<Complex<f64>> = linearisation(model)?
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    sort_eigenvalues(&mut ev);
    Some(ev)
}

/// Sorts by decreasing |Im| then real part.
pub fn sort_eigenvalues(ev: &mut [Complex<f64>]) {
    ev.sort_by(|x, y| {
        (y.im.abs(), y.im)
            .partial_cmp(&(x.im.abs(), x.im))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
}
