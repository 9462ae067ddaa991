//! Running statistics of a run (the `stats.*` outputs): extrema, the settling time of θ and the
//! crane cables' worst tension, kept by the [`Simulation`](crate::Simulation) as it steps, so
//! that a design study reads them once at the end of a run instead of sampling outputs at every
//! communication point (docs/performance.md, Design studies).
//!
//! What is observed, and when:
//!
//! - the state and the applied forces at the start of the run and at the end of every accepted
//!   internal step of the stepper (every advance ends on one): |θ|, |δ|, |x_A|, |x_C|, |F_A| and
//!   |F_C| as applied over the step that ends there (a sampled law's held F_C, the PD law's at the
//!   step's end state, or `in.FC`). Extrema are exact at these points; between them the
//!   trajectory is the stepper's interpolant, which the extrema do not look at (at the default
//!   tolerance steps are at most the communication step, so the points are at least as dense as
//!   the output grid);
//! - the settling time: the last instant at which |θ| was outside the band `stats.band`
//!   (|θ| > band), with θ between two observed points taken as linear, so an exit into the band
//!   is placed at the interpolated crossing; while |θ| is outside it is the time of the last
//!   observation; 0 if |θ| was never outside (after the start);
//! - the crane's tension distribution (≈ 5 µs, too costly for every step) at the first observed
//!   point at or after each instant k · [`TENSION_INTERVAL`] of simulated time (k = 0, 1, …): the
//!   minimum tension margin, the minimum cable tension, the worst status and whether any was not
//!   ok. A run whose horizon is a multiple of the interval is sampled at its end too.
//!
//! A new simulation starts them empty and observes its initial point; they are part of the FMU
//! state. The spatial simulation keeps the same statistics of the rotation-invariant magnitudes
//! ([`Magnitudes`], docs/spatial.md §8) at each of its fixed steps.

use super::actuation::{CraneLaw, Forces};
use super::cdpm::{CraneState, TensionStatus};
use super::dynamics::Model;
use super::params::ix;
use super::simulation::State;
use crate::Enumerated;

/// The interval of simulated time at which the crane's tension distribution is sampled, s.
pub const TENSION_INTERVAL: f64 = 0.05;

/// The default band of |θ| for the settling time: 0.5°, in rad.
pub const DEFAULT_BAND: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// One observed point of the run.
pub struct Point<'a> {
    pub t: f64,
    pub y: &'a State,
    /// ẏ at (t, y) (the cuboid's acceleration for the crane's cables).
    pub dy: &'a State,
    /// The forces applied over the step that ends here.
    pub forces: &'a Forces,
    /// The hanging length.
    pub l: f64,
    /// Where F_C came from, and a sampled law's predicted stroke use (its held sample's).
    pub crane: &'a CraneLaw,
    pub held_stroke_use: f64,
}

/// The statistics of the run so far.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Statistics {
    /// max |θ|, rad.
    pub theta_peak: f64,
    /// max |δ|, 1/m.
    pub delta_peak: f64,
    /// max |x_A|, m.
    pub xa_peak: f64,
    /// max |x_C|, m.
    pub xc_peak: f64,
    /// max |F_A|, N.
    pub fa_peak: f64,
    /// max |F_C| applied, N.
    pub fc_peak: f64,
    /// max of the predicted stroke use `ctrl.strokeUse` (0 while F_C is the input in.FC).
    pub stroke_use_peak: f64,
    /// The last instant |θ| was outside the band, s (0: never).
    pub settling_time: f64,
    /// The time and θ of the last observation (NaN before the first), for the crossing.
    pub last_time: f64,
    pub last_theta: f64,
    /// The minimum of `cdpm.minTensionMargin` over the tension samples, N (NaN: none finite).
    pub margin_min: f64,
    /// The minimum tension of the eight crane cables over the samples, N (NaN: none finite).
    pub tension_min: f64,
    /// The highest `cdpm.status` code sampled (0, ok, before any sample).
    pub status_worst: i32,
    /// Whether any sampled status was not ok.
    pub not_ok: bool,
    /// Tension samples taken.
    pub tension_samples: u64,
    /// The next instant of the tension grid, s.
    pub next_tension: f64,
}

impl Statistics {
    /// Empty statistics, the first tension sample due at the first observation at or after t.
    pub fn empty(t: f64) -> Statistics {
        Statistics {
            theta_peak: 0.0,
            delta_peak: 0.0,
            xa_peak: 0.0,
            xc_peak: 0.0,
            fa_peak: 0.0,
            fc_peak: 0.0,
            stroke_use_peak: 0.0,
            settling_time: 0.0,
            last_time: f64::NAN,
            last_theta: f64::NAN,
            margin_min: f64::NAN,
            tension_min: f64::NAN,
            status_worst: TensionStatus::Ok.code(),
            not_ok: false,
            tension_samples: 0,
            next_tension: t,
        }
    }

    /// Observes one point.
    pub fn observe(&mut self, model: &Model, point: &Point) {
        let &Point {
            t,
            y,
            dy,
            forces: f,
            l,
            ..
        } = point;
        let p = model.params();
        // As the ctrl.strokeUse output has it (Simulation::control_report).
        let stroke_use = match point.crane {
            _ if !p.control.crane_internal => 0.0,
            CraneLaw::Pd(limits) => limits.stroke_use(y[ix::XC], y[ix::VC]),
            CraneLaw::Held(_) => point.held_stroke_use,
        };
        self.record(
            p.stats_band,
            t,
            &Magnitudes {
                swing: y[ix::THETA],
                delta: y[ix::DELTA].abs(),
                xa: y[ix::XA].abs(),
                xc: y[ix::XC].abs(),
                fa: f.fa.abs(),
                fc: f.fc.abs(),
                stroke_use,
            },
        );
        if self.tension_due(t) {
            let cuboid_mass = p.cuboid_mass - p.cable_rho * (l - p.cable_length);
            let weight = (cuboid_mass + (p.load_mass + p.cable_rho * l)) * p.g;
            let c = p
                .crane
                .state(y[ix::XC], y[ix::VC], dy[ix::VC], f.fc, weight);
            self.add_tension(&c, t);
        }
    }

    /// Records one observed point's magnitudes: the extrema and the settling time of the swing
    /// (against `band`).
    pub fn record(&mut self, band: f64, t: f64, m: &Magnitudes) {
        self.theta_peak = self.theta_peak.max(m.swing.abs());
        self.delta_peak = self.delta_peak.max(m.delta);
        self.xa_peak = self.xa_peak.max(m.xa);
        self.xc_peak = self.xc_peak.max(m.xc);
        self.fa_peak = self.fa_peak.max(m.fa);
        self.fc_peak = self.fc_peak.max(m.fc);
        self.stroke_use_peak = self.stroke_use_peak.max(m.stroke_use);
        self.settle(band, t, m.swing);
    }

    /// Whether the crane's tension distribution is due at an observation at t: the first at or
    /// after the next grid instant, with a margin for the rounding of t (sums of steps): 1e-9 of
    /// the interval (5e-11 s) is far below any step and above the rounding of t up to about
    /// 2e5 s (ulp(t) < 5e-11 s; 55 h of simulated time).
    pub fn tension_due(&self, t: f64) -> bool {
        t >= self.next_tension - 1e-9 * TENSION_INTERVAL
    }

    /// Adds the crane's cables at t (as [`Outputs::with_crane`](crate::Outputs::with_crane)
    /// computes them) as a tension sample and moves the grid on past t.
    pub fn add_tension(&mut self, c: &CraneState, t: f64) {
        self.margin_min = nan_min(self.margin_min, c.margin);
        for tension in c.tension {
            self.tension_min = nan_min(self.tension_min, tension);
        }
        self.status_worst = self.status_worst.max(c.status.code());
        self.not_ok |= c.status != TensionStatus::Ok;
        self.tension_samples += 1;
        let k = (t / TENSION_INTERVAL + 1e-9).floor() + 1.0;
        self.next_tension = k * TENSION_INTERVAL;
    }

    fn settle(&mut self, band: f64, t: f64, theta: f64) {
        let before = self.last_theta;
        if theta.abs() > band {
            self.settling_time = t;
        } else if before.abs() > band {
            // Into the band since the last point: where the line between them crosses its edge.
            let edge = band.copysign(before);
            let s = ((before - edge) / (before - theta)).clamp(0.0, 1.0);
            self.settling_time = self.last_time + s * (t - self.last_time);
        }
        self.last_time = t;
        self.last_theta = theta;
    }
}

/// What one observed point contributes to the statistics. In the plane: θ and the absolute
/// values |δ|, |x_A|, |x_C|, |F_A|, |F_C|; in 3-D the rotation-invariant magnitudes that reduce
/// to them there: α = |s| (≥ 0) for the swing, |(δ1, δ2)|, |r_A|, |r_C| and the horizontal
/// forces' magnitudes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Magnitudes {
    /// The swing, signed in the plane (θ, for the settling time's interpolated crossing).
    pub swing: f64,
    pub delta: f64,
    pub xa: f64,
    pub xc: f64,
    pub fa: f64,
    pub fc: f64,
    pub stroke_use: f64,
}

impl Default for Statistics {
    fn default() -> Self {
        Statistics::empty(0.0)
    }
}

/// The smaller of a and b, NaN only when both are.
fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b < a {
        b
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_min_ignores_a_nan() {
        assert_eq!(nan_min(f64::NAN, 2.0), 2.0);
        assert_eq!(nan_min(1.0, f64::NAN), 1.0);
        assert_eq!(nan_min(3.0, 2.0), 2.0);
        assert!(nan_min(f64::NAN, f64::NAN).is_nan());
    }

    #[test]
    fn the_settling_time_is_the_interpolated_exit_from_the_band() {
        let mut s = Statistics::empty(0.0);
        s.settle(1.0, 0.0, 0.5);
        assert_eq!(s.settling_time, 0.0, "inside from the start");
        s.settle(1.0, 1.0, 3.0);
        assert_eq!(s.settling_time, 1.0, "outside: the last observation");
        s.settle(1.0, 2.0, 0.0);
        assert!((s.settling_time - (1.0 + 2.0 / 3.0)).abs() < 1e-15);
        s.settle(1.0, 3.0, -0.5);
        assert!((s.settling_time - (1.0 + 2.0 / 3.0)).abs() < 1e-15, "stays");
        s.settle(1.0, 4.0, -2.0);
        s.settle(1.0, 5.0, -0.5);
        // From −2 at 4 s to −0.5 at 5 s the edge −1 is crossed two thirds of the way.
        assert!((s.settling_time - (4.0 + 2.0 / 3.0)).abs() < 1e-15);
    }
}
