//! The rotation-invariant feedback quantities of docs/spatial.md §5: the swing vector s, the
//! deflection vector d_h and their exact time derivatives. θ, φ are not the components of a
//! horizontal vector (a rotation about Z mixes them nonlinearly); s and d_h are, so a law of them
//! with the same gains per axis turns with the gust.

use super::State16;
use crate::dual::{Dual, Scalar};

/// Below this chord angle α the two ratios are evaluated by their series: the closed forms
/// divide by sin α (f) or cancel to α³ (g); the series' first neglected terms are ≈ 1e-17 here.
const SERIES_BELOW: f64 = 1e-2;

/// f(α) = α / sin α, given sin α (the chord's |h|: no sine to evaluate again).
fn alpha_over_sin(alpha: f64, sin: f64) -> f64 {
    if alpha < SERIES_BELOW {
        let a2 = alpha * alpha;
        1.0 + a2 * (1.0 / 6.0 + a2 * (7.0 / 360.0 + a2 * (31.0 / 15120.0)))
    } else {
        alpha / sin
    }
}

/// g(α) = f'(α) / sin α = (sin α − α cos α) / sin³ α: ṡ's term along h, given sin α and cos α
/// (|h| and −a_z).
fn g(alpha: f64, sin: f64, cos: f64) -> f64 {
    if alpha < SERIES_BELOW {
        let a2 = alpha * alpha;
        1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (2.0 / 63.0 + a2 * (4.0 / 675.0)))
    } else {
        (sin - alpha * cos) / (sin * sin * sin)
    }
}

/// α, the chord's angle from the downward vertical, at swing angles θ, φ: the magnitude |s| of
/// the swing vector (|s| = α / sin α · |a_h| and |a_h| = sin α). In the plane it is |θ|.
pub fn chord_angle(theta: f64, phi: f64) -> f64 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    let (hx, hy) = (st * cp, sp);
    (hx * hx + hy * hy).sqrt().atan2(ct * cp)
}

/// s, ṡ, d_h, ḋ_h at one state, (x, y) each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Swing {
    pub s: [f64; 2],
    pub s_dot: [f64; 2],
    pub d_h: [f64; 2],
    pub d_h_dot: [f64; 2],
    /// α, the chord's angle from the downward vertical, rad.
    pub alpha: f64,
}

impl Swing {
    /// From y = (X, Ẋ): one pass of a dual number whose tangent is (θ̇, φ̇, δ̇1, δ̇2) gives the
    /// rates of the chord and of d_h exactly.
    pub fn of(y: &State16) -> Swing {
        type D = Dual<1>;
        let q: [D; 4] = std::array::from_fn(|k| D::new(y[4 + k], [y[12 + k]]));
        let [th, ph, d1, d2] = q;
        let (st, ct) = th.sin_cos();
        let (sp, cp) = ph.sin_cos();
        // a = (st cp, sp, −ct cp); h its horizontal part, c = cos α = −a_z.
        let h = [st * cp, sp];
        let c = ct * cp;
        let rho = (h[0].re * h[0].re + h[1].re * h[1].re).sqrt();
        let alpha = rho.atan2(c.re);
        // a is a unit vector, so |h| = sin α and −a_z = cos α (to rounding): the ratios need
        // no trigonometry beyond the chord's own.
        let f = alpha_over_sin(alpha, rho);
        let hh = h[0].re * h[0].eps[0] + h[1].re * h[1].eps[0];
        let k = g(alpha, rho, c.re) * hh / c.re;
        let s = [f * h[0].re, f * h[1].re];
        let s_dot = [f * h[0].eps[0] + k * h[0].re, f * h[1].eps[0] + k * h[1].re];
        // d = δ1 b1 + δ2 b2 with b1 = (ct, 0, st), b2 = (−st sp, cp, ct sp).
        let dv = [d1 * ct - d2 * st * sp, d2 * cp, d1 * st + d2 * ct * sp];
        // R d = d c + n × d + n (n·d)/(1 + c), n = a × (0, 0, −1) = (−a_y, a_x, 0): the rotation
        // by α about n/|n| that takes a to the downward vertical (Rodrigues, with sin α = |n|).
        let nd = dv[1] * h[0] - dv[0] * h[1];
        let m = nd / (c + 1.0);
        let dh = [
            dv[0] * c + dv[2] * h[0] - m * h[1],
            dv[1] * c + dv[2] * h[1] + m * h[0],
        ];
        Swing {
            s,
            s_dot,
            d_h: [dh[0].re, dh[1].re],
            d_h_dot: [dh[0].eps[0], dh[1].eps[0]],
            alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_meet_the_closed_forms_at_the_switch() {
        let a = SERIES_BELOW;
        let (s, c) = a.sin_cos();
        // Just above the switch the closed forms; the series there agree to their truncation
        // (f) and to the closed form's cancellation error ≈ ε/α² ≈ 2e-12 (g).
        let f_series = 1.0 + a * a / 6.0 + 7.0 * a.powi(4) / 360.0 + 31.0 * a.powi(6) / 15120.0;
        assert!((f_series - a / s).abs() <= 1e-15);
        let g_series = 1.0 / 3.0 + 2.0 * a * a / 15.0 + 2.0 * a.powi(4) / 63.0;
        assert!((g_series - (s - a * c) / (s * s * s)).abs() <= 1e-11);
    }

    #[test]
    fn in_the_plane_s_is_theta_and_d_h_is_delta1() {
        let mut y = State16::zeros();
        y[4] = 0.3;
        y[6] = 2e-3;
        y[12] = -0.2;
        y[14] = 1e-3;
        let sw = Swing::of(&y);
        assert!((sw.s[0] - 0.3).abs() <= 1e-15 && sw.s[1] == 0.0);
        assert!((sw.s_dot[0] + 0.2).abs() <= 1e-15 && sw.s_dot[1] == 0.0);
        assert!((sw.d_h[0] - 2e-3).abs() <= 1e-18 && sw.d_h[1] == 0.0);
        assert!((sw.d_h_dot[0] - 1e-3).abs() <= 1e-18 && sw.d_h_dot[1] == 0.0);
    }

    #[test]
    fn rates_are_the_derivatives_along_the_motion() {
        // Central differences of s and d_h along y(t) = y0 + t ẏ0 (the angles and deflections
        // move at their rates): the rates agree to the difference's O(h²) ≈ 1e-10.
        let mut y = State16::zeros();
        let q = [0.2, -0.35, 1.5e-3, -0.8e-3];
        let r = [0.3, 0.25, -2e-3, 1e-3];
        for k in 0..4 {
            y[4 + k] = q[k];
            y[12 + k] = r[k];
        }
        let at = |t: f64| {
            let mut z = y;
            for k in 0..4 {
                z[4 + k] = q[k] + t * r[k];
            }
            Swing::of(&z)
        };
        let h = 1e-5;
        let (p, m, sw) = (at(h), at(-h), at(0.0));
        for i in 0..2 {
            assert!(((p.s[i] - m.s[i]) / (2.0 * h) - sw.s_dot[i]).abs() <= 1e-9);
            assert!(((p.d_h[i] - m.d_h[i]) / (2.0 * h) - sw.d_h_dot[i]).abs() <= 1e-12);
        }
        // |s| = α and |d_h| = |d| (R is a rotation and d ⊥ a, so R d is horizontal).
        assert!((sw.s[0].hypot(sw.s[1]) - sw.alpha).abs() <= 1e-15);
        assert!((sw.d_h[0].hypot(sw.d_h[1]) - q[2].hypot(q[3])).abs() <= 1e-17);
    }
}
