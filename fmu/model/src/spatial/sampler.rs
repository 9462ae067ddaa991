//! The sampled laws in 3-D (docs/spatial.md §5, eq. 5.3): the per-axis LQR's demand is taken at
//! the instants t0 + k·ctrl.period, limited there (eq. 5.2), and the force held until the next
//! instant (zero-order hold), as the planar sampled laws do (docs/control.md §7).

use super::{ix, SpatialModel, State16};
use crate::control::limits::Limited2;
use crate::control::stabiliser::Counts;
use crate::error::ModelError;

/// What one update decided, held until the next.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample2 {
    /// The law's (F_Cx, F_Cy) before the limits, N.
    pub demand: [f64; 2],
    /// After the stroke guard and the force limit.
    pub limited: Limited2,
    /// The stopping point's stroke use at the instant (eq. 3.1 as a vector).
    pub stroke_use: f64,
}

/// The sampled law's state in time: the held sample and the grid of instants. The gains follow
/// from the parameters ([`SpatialModel::gains`]); the counters are the simulation's (they run on
/// across switches of the law, as the planar ones do).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sampler {
    pub sample: Sample2,
    /// The instant k = 0, s.
    pub origin: f64,
    /// k of the next instant.
    pub next: u64,
}

impl Sampler {
    /// A grid of instants starting at t (k = 0 is due at once).
    pub fn starting_at(t: f64) -> Sampler {
        Sampler {
            origin: t,
            ..Sampler::default()
        }
    }

    /// The next instant, for the control period `period`.
    pub fn next_instant(&self, period: f64) -> f64 {
        self.origin + self.next as f64 * period
    }

    /// Whether an update is due at t (within `slack` of its instant).
    pub fn is_due(&self, t: f64, period: f64, slack: f64) -> bool {
        t >= self.next_instant(period) - slack
    }

    /// The update at the next instant, from state y, counted in `counts` (updates, and how many
    /// the limits changed; `fallbacks` stays 0: no MPC in 3-D).
    pub fn update(
        &mut self,
        model: &SpatialModel,
        y: &State16,
        counts: &mut Counts,
    ) -> Result<(), ModelError> {
        let c = model.crane_demand(y).ok_or_else(|| ModelError::Control {
            reason: "no sampled law to update: F_C is the input".into(),
        })?;
        let stroke_use = model
            .limits()
            .stroke_use_2d([y[ix::XC], y[ix::YC]], [y[8 + ix::XC], y[8 + ix::YC]]);
        self.sample = Sample2 {
            demand: c.demand,
            limited: c.limited,
            stroke_use,
        };
        counts.updates += 1;
        counts.saturated += u64::from(c.limited.saturated);
        counts.guarded += u64::from(c.limited.guarded);
        self.next += 1;
        Ok(())
    }

    /// Checks a saved sampler (an FMU state): its numbers finite.
    pub fn check(&self) -> Result<(), ModelError> {
        let s = &self.sample;
        let numbers = [
            s.demand[0],
            s.demand[1],
            s.limited.force[0],
            s.limited.force[1],
            s.stroke_use,
            self.origin,
        ];
        if !numbers.iter().all(|v| v.is_finite()) {
            return Err(ModelError::Control {
                reason: format!("saved 3-D sampled-law state is not valid: {self:?}"),
            });
        }
        Ok(())
    }
}
