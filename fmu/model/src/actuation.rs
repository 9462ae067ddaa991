//! What pushes the system: the paper's PD stabiliser (eq. 28/29), a sampled law's held force
//! (docs/control.md) or external forces for the thrusters and the crane, and the Ricker gust plus an external gust force (docs/model-equations.md §5.4);
//! and the held inputs, the hoisting rate among them.

use std::f64::consts::PI;

use super::control::limits::Limits;
use super::dual::Scalar;
use super::params::{ix, Control, Gust};

/// Inputs set from outside the model and held constant between steps (zero-order hold).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// Thruster force, used when `Control::airship_internal` is false (`in.FA`).
    pub fa: f64,
    /// Crane force, used when `Control::crane_internal` is false (`in.FC`).
    pub fc: f64,
    /// External gust force, always added to the wavelet (`in.Fgust`).
    pub fgust: f64,
    /// Hoisting rate the drive follows when `hoist.internal` is false, m/s; positive pays out
    /// (lowers the load) (`in.hoistRate`, docs/hoisting.md §3).
    pub hoist_rate: f64,
    /// The y components of the three forces, used by motion = spatial as the x components are
    /// (`in.FAy`, `in.FCy`, `in.FgustY`); the planar model ignores them.
    pub fa_y: f64,
    pub fc_y: f64,
    pub fgust_y: f64,
}

impl Inputs {
    /// Every input must be finite; the error names the first that is not.
    pub fn check(&self) -> Result<(), super::error::ModelError> {
        for (name, value) in [
            ("in.FA", self.fa),
            ("in.FC", self.fc),
            ("in.Fgust", self.fgust),
            ("in.hoistRate", self.hoist_rate),
            ("in.FAy", self.fa_y),
            ("in.FCy", self.fc_y),
            ("in.FgustY", self.fgust_y),
        ] {
            if !value.is_finite() {
                return Err(super::error::ModelError::Input { name, value });
            }
        }
        Ok(())
    }

    /// The input of index `k` in the order of [`crate::outputs::INPUTS`] (in.FA, in.FC,
    /// in.Fgust, in.hoistRate, in.FAy, in.FCy, in.FgustY).
    pub fn slot(&mut self, k: usize) -> &mut f64 {
        match k {
            0 => &mut self.fa,
            1 => &mut self.fc,
            2 => &mut self.fgust,
            3 => &mut self.hoist_rate,
            4 => &mut self.fa_y,
            5 => &mut self.fc_y,
            _ => &mut self.fgust_y,
        }
    }

    /// The forces' inputs as the spatial model holds them, (x, y) each.
    pub fn spatial(&self) -> crate::spatial::SpatialInputs {
        crate::spatial::SpatialInputs {
            fa: [self.fa, self.fa_y],
            fc: [self.fc, self.fc_y],
            fgust: [self.fgust, self.fgust_y],
        }
    }
}

/// The three horizontal forces acting at one instant, N.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Forces {
    pub fa: f64,
    pub fc: f64,
    pub gust: f64,
}

/// F_gust(t) = A (1 − 2π²f²(t−t0)²) exp(−π²f²(t−t0)²).
pub fn ricker(gust: &Gust, t: f64) -> f64 {
    if gust.amplitude == 0.0 {
        return 0.0;
    }
    let a = (PI * gust.frequency * (t - gust.t0)).powi(2);
    gust.amplitude * (1.0 - 2.0 * a) * (-a).exp()
}

/// The paper's PD demand for F_C (eq. 29) at state y, before the limits.
pub fn pd_demand(control: &Control, y: &[f64]) -> f64 {
    pd_demand_t(control, y)
}

/// The PD demand generic over the scalar (docs/derivatives.md §1): linear in y.
pub(crate) fn pd_demand_t<T: Scalar>(control: &Control, y: &[T]) -> T {
    (y[ix::THETA] * control.kp_theta
        + y[ix::OMEGA] * control.kv_theta
        + y[ix::DELTA] * control.kp_delta
        + y[ix::DELTA_DOT] * control.kv_delta)
        * control.sign
        - (y[ix::XC] - control.xc_d) * control.kp_c
        - y[ix::VC] * control.kv_c
}

/// Where an internal crane force comes from: the PD law, continuous, through the limits; or a
/// sampled law's held value (docs/control.md §7).
#[derive(Clone, Copy, Debug)]
pub enum CraneLaw {
    Pd(Limits),
    Held(f64),
}

/// The forces at time t and state y (order of [`ix`]).
pub fn forces(
    control: &Control,
    gust: &Gust,
    inputs: &Inputs,
    crane: &CraneLaw,
    t: f64,
    y: &[f64],
) -> Forces {
    let [fa, fc, gust] = forces_t(
        control,
        gust,
        [inputs.fa, inputs.fc, inputs.fgust],
        crane,
        t,
        y,
    );
    Forces { fa, fc, gust }
}

/// (F_A, F_C, F_gust) generic over the scalar, from the inputs (in.FA, in.FC, in.Fgust)
/// (docs/derivatives.md §2): the PD laws are linear in y, the limits piecewise (the active
/// piece is differentiated), a held sample is a constant, and the wavelet is a function of
/// time alone.
pub(crate) fn forces_t<T: Scalar>(
    control: &Control,
    gust: &Gust,
    inputs: [T; 3],
    crane: &CraneLaw,
    t: f64,
    y: &[T],
) -> [T; 3] {
    let fa = if control.airship_internal {
        (y[ix::XA] - control.xa_d) * (-control.kp_a) - y[ix::VA] * control.kv_a
    } else {
        inputs[0]
    };
    let fc = match (control.crane_internal, crane) {
        (false, _) => inputs[1],
        (true, CraneLaw::Pd(limits)) => {
            limits
                .limit(pd_demand_t(control, y), y[ix::XC], y[ix::VC])
                .0
        }
        (true, CraneLaw::Held(f)) => T::cst(*f),
    };
    [fa, fc, inputs[2] + ricker(gust, t)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ricker_peak_and_minima_match_the_spec() {
        let g = Gust {
            amplitude: 200.0,
            frequency: 0.05,
            t0: 20.0,
        };
        assert_eq!(ricker(&g, 20.0), 200.0);
        // Minima −2e^{−3/2} A at t0 ± √1.5/(πf): −89.3 N at 12.2 s and 27.8 s (docs/model-equations.md §5.4).
        let dt = 1.5f64.sqrt() / (PI * 0.05);
        for t in [20.0 - dt, 20.0 + dt] {
            let f = ricker(&g, t);
            assert!((f + 2.0 * (-1.5f64).exp() * 200.0).abs() < 1e-12);
            assert!(ricker(&g, t + 1e-4) > f && ricker(&g, t - 1e-4) > f);
        }
        assert!((20.0 - dt - 12.2).abs() < 0.05 && (ricker(&g, 20.0 + dt) + 89.3).abs() < 0.05);
        let off = Gust {
            amplitude: 0.0,
            ..g
        };
        assert_eq!(ricker(&off, 20.0), 0.0);
    }

    #[test]
    fn ricker_has_zero_net_impulse() {
        let g = Gust {
            amplitude: 200.0,
            frequency: 0.05,
            t0: 0.0,
        };
        // Trapezoid over ±200 s (the tails are below 1e-300 there).
        let h = 1e-3;
        let n = 400_000;
        let sum: f64 = (0..=n)
            .map(|k| {
                let w = if k == 0 || k == n { 0.5 } else { 1.0 };
                w * ricker(&g, -200.0 + k as f64 * h)
            })
            .sum();
        assert!((sum * h).abs() < 1e-9, "impulse {}", sum * h);
    }
}
