//! A running spatial simulation: the state, the drift-free clock of the planar model and the
//! held inputs, advanced by the planar model's Dormand–Prince 5th-order scheme at a fixed
//! internal step (docs/spatial.md §4). A fixed step keeps a rotated run's step sequence the
//! unrotated one's, so rotation invariance holds to rounding rather than to the tolerance.

use super::{SpatialInputs, SpatialModel, SpatialParams, State16};
use crate::dopri;
use crate::error::ModelError;
use crate::simulation::Clock;

/// The model with its state in time.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialSimulation {
    model: SpatialModel,
    y: State16,
    clock: Clock,
    inputs: SpatialInputs,
}

impl SpatialSimulation {
    /// At t = 0 in the parameters' initial state with zero inputs; refuses what
    /// [`SpatialModel::new`] refuses.
    pub fn new(params: SpatialParams) -> Result<SpatialSimulation, ModelError> {
        Ok(SpatialSimulation {
            model: SpatialModel::new(params)?,
            y: State16::from(params.initial),
            clock: Clock::default(),
            inputs: SpatialInputs::default(),
        })
    }

    pub fn model(&self) -> &SpatialModel {
        &self.model
    }

    pub fn state(&self) -> &State16 {
        &self.y
    }

    pub fn time(&self) -> f64 {
        self.clock.now()
    }

    /// Sets the held inputs; a non-finite one is refused.
    pub fn set_inputs(&mut self, inputs: SpatialInputs) -> Result<(), ModelError> {
        let all = [
            ("in.FA", inputs.fa[0]),
            ("in.FAy", inputs.fa[1]),
            ("in.FC", inputs.fc[0]),
            ("in.FCy", inputs.fc[1]),
            ("in.Fgust", inputs.fgust[0]),
            ("in.FgustY", inputs.fgust[1]),
        ];
        for (name, value) in all {
            if !value.is_finite() {
                return Err(ModelError::Input { name, value });
            }
        }
        self.inputs = inputs;
        Ok(())
    }

    /// Advances by h > 0 in ⌈h / step⌉ equal internal steps (one 10 ms step by default). A
    /// failed step leaves the simulation as it was.
    pub fn advance(&mut self, h: f64) -> Result<(), ModelError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ModelError::StepSize { h });
        }
        let n = (h / self.model.params().step).ceil().max(1.0);
        if n > self.model.params().base.solver.max_steps as f64 {
            return Err(ModelError::WorkCap {
                h,
                cap: self.model.params().base.solver.max_steps,
            });
        }
        let n = n as u64;
        let hs = h / n as f64;
        let mut y = self.y;
        let mut clock = self.clock;
        for _ in 0..n {
            y = self.step(clock.now(), &y, hs)?;
            clock.add(hs);
        }
        self.y = y;
        self.clock = clock;
        Ok(())
    }

    /// One Dormand–Prince step of size h (the 5th-order solution of the planar stepper's
    /// tableau, without its error estimate).
    fn step(&self, t: f64, y: &State16, h: f64) -> Result<State16, ModelError> {
        let f = |dt: f64, y: State16| -> Result<State16, ModelError> {
            if !y.iter().all(|v| v.is_finite()) {
                return Err(ModelError::NonFinite { t });
            }
            self.model.derivative(&self.inputs, t + dt, &y)
        };
        let k1 = f(0.0, *y)?;
        let (y_new, _) = dopri::step(y, &k1, h, f)?;
        if !y_new.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { t });
        }
        Ok(y_new)
    }
}
