//! A running spatial simulation: the state, the drift-free clock of the planar model and the
//! held inputs, advanced by the planar model's Dormand–Prince 5th-order scheme at a fixed
//! internal step (docs/spatial.md §4). A fixed step keeps a rotated run's step sequence the
//! unrotated one's, so rotation invariance holds to rounding rather than to the tolerance.

use super::{initial_state, ix, SpatialInputs, SpatialModel, State16, Vec8};
use crate::actuation::Forces;
use crate::control::Law;
use crate::dopri;
use crate::error::ModelError;
use crate::hoisting::Reeling;
use crate::outputs::{ControlReport, Lateral, Outputs};
use crate::params::{Params, Tunability, PARAMS};
use crate::simulation::Clock;
use crate::statistics::Statistics;

/// The model with its state in time.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialSimulation {
    model: SpatialModel,
    y: State16,
    clock: Clock,
    inputs: SpatialInputs,
    /// The run statistic `stats.swingPeak`: max α (the swing magnitude |s|, rad) at the start
    /// and after every internal step.
    swing_peak: f64,
}

impl SpatialSimulation {
    /// At t = 0 in the parameters' initial state with zero inputs; refuses what
    /// [`SpatialModel::new`] refuses.
    pub fn new(params: Params) -> Result<SpatialSimulation, ModelError> {
        SpatialSimulation::starting_at(params, 0.0)
    }

    /// At t0 (a master may start anywhere; the gust's t0 is absolute time) in the parameters'
    /// initial state with zero inputs.
    pub fn starting_at(params: Params, t0: f64) -> Result<SpatialSimulation, ModelError> {
        if !t0.is_finite() {
            return Err(ModelError::NonFinite { t: t0 });
        }
        let y = initial_state(&params);
        Ok(SpatialSimulation {
            model: SpatialModel::new(params)?,
            y,
            clock: Clock::from_parts(t0, 0.0),
            inputs: SpatialInputs::default(),
            swing_peak: swing_angle(&y),
        })
    }

    /// Replaces the parameters mid-run: only the tunable ones may differ (gains, set points, the
    /// gust and its direction); the state and the clock go on.
    pub fn set_params(&mut self, params: Params) -> Result<(), ModelError> {
        let old = self.model.params();
        if let Some(row) = PARAMS.iter().find(|row| {
            row.tunability == Tunability::Fixed
                && row.get_number(old).to_bits() != row.get_number(&params).to_bits()
        }) {
            return Err(ModelError::Parameter {
                name: row.name,
                value: row.get_number(&params),
                reason: "is fixed: it cannot change after initialisation".into(),
            });
        }
        // The fixed parameters hold y(0) and M's coefficients: the new set is as valid as the
        // old, and M at the running state is unchanged.
        self.model = SpatialModel::new(params)?;
        Ok(())
    }

    pub fn clock(&self) -> Clock {
        self.clock
    }

    pub fn inputs(&self) -> SpatialInputs {
        self.inputs
    }

    /// The run statistic max α so far, rad.
    pub fn swing_peak(&self) -> f64 {
        self.swing_peak
    }

    /// Puts back a saved clock, state and swing peak (an FMU state being restored).
    pub fn restore(&mut self, clock: Clock, y: State16, swing_peak: f64) -> Result<(), ModelError> {
        if !clock.now().is_finite() || !y.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { t: clock.now() });
        }
        if !(swing_peak.is_finite() && swing_peak >= 0.0) {
            return Err(ModelError::NonFinite { t: clock.now() });
        }
        let x = Vec8::from_fn(|i, _| y[i]);
        if self.model.mass_matrix(&x).cholesky().is_none() {
            return Err(ModelError::MassMatrix {
                t: clock.now(),
                theta: x[ix::THETA],
                delta: x[ix::D1].hypot(x[ix::D2]),
            });
        }
        self.clock = clock;
        self.y = y;
        self.swing_peak = swing_peak;
        Ok(())
    }

    /// The outputs now (docs/spatial.md §7): the planar names carry the x components, θ and
    /// δ1, [`Lateral`] the y components, φ and δ2; the crane's cables with
    /// [`Outputs::with_crane`]. What the 3-D model does not compute yet is NaN: the hoisting
    /// cable's tension and the hoist's force and power (its length is fixed), and the planar run
    /// statistics (`stats.swingPeak` is the 3-D one).
    pub fn outputs(&self) -> Result<Outputs, ModelError> {
        let (t, y) = (self.clock.now(), &self.y);
        let m = &self.model;
        let p = m.params();
        let f = m.forces(&self.inputs, t, y);
        let dy = m.derivative(&self.inputs, t, y)?;
        let x = Vec8::from_fn(|i, _| y[i]);
        let v = Vec8::from_fn(|i, _| y[8 + i]);
        let momenta = m.momenta(&x, &v);
        let load = m.load_position(&x);
        let planar = [ix::XA, ix::XC, ix::THETA, ix::D1];
        let lateral = [ix::YA, ix::YC, ix::PHI, ix::D2];
        let pick =
            |idx: [usize; 4]| -> [f64; 8] { std::array::from_fn(|k| y[idx[k % 4] + 8 * (k / 4)]) };
        let acc = |idx: [usize; 4]| -> [f64; 4] { std::array::from_fn(|k| dy[8 + idx[k]]) };
        let mut stats = Statistics::empty(t);
        for v in [
            &mut stats.theta_peak,
            &mut stats.delta_peak,
            &mut stats.xa_peak,
            &mut stats.xc_peak,
            &mut stats.fa_peak,
            &mut stats.fc_peak,
            &mut stats.stroke_use_peak,
            &mut stats.settling_time,
        ] {
            *v = f64::NAN;
        }
        let l = p.cable_length;
        Ok(Outputs {
            time: t,
            y: pick(planar),
            acc: acc(planar),
            forces: Forces {
                fa: f.fa[0],
                fc: f.fc[0],
                gust: f.gust[0],
            },
            kinetic: m.kinetic(&x, &v),
            potential: m.potential(&x),
            p_a: momenta[ix::XA],
            p_c: momenta[ix::XC],
            load_x: load[0],
            load_z: load[2],
            tip: l * l * y[ix::D1],
            cable_tension: f64::NAN,
            reel: Reeling {
                l,
                l_dot: 0.0,
                l_ddot: 0.0,
            },
            cuboid_mass: p.cuboid_mass,
            hoist_force: f64::NAN,
            hoist_power: f64::NAN,
            crane: Default::default(),
            control: if p.control.crane_internal {
                ControlReport {
                    active: Some(Law::Pd),
                    // The 3-D law has no limits yet: the demand is the force.
                    demand: f.fc[0],
                    ..ControlReport::default()
                }
            } else {
                ControlReport::default()
            },
            stats,
            lateral: Lateral {
                y: pick(lateral),
                acc: acc(lateral),
                load_y: load[1],
                fa: f.fa[1],
                fc: f.fc[1],
                gust: f.gust[1],
                p_a: momenta[ix::YA],
                p_c: momenta[ix::YC],
                swing_peak: self.swing_peak,
            },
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
        let n = (h / self.model.params().spatial.step).ceil().max(1.0);
        if n > self.model.params().solver.max_steps as f64 {
            return Err(ModelError::WorkCap {
                h,
                cap: self.model.params().solver.max_steps,
            });
        }
        let n = n as u64;
        let hs = h / n as f64;
        let mut y = self.y;
        let mut clock = self.clock;
        let mut peak = self.swing_peak;
        for _ in 0..n {
            y = self.step(clock.now(), &y, hs)?;
            clock.add(hs);
            peak = peak.max(swing_angle(&y));
        }
        self.y = y;
        self.clock = clock;
        self.swing_peak = peak;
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

/// α at a state y (docs/spatial.md §5).
fn swing_angle(y: &State16) -> f64 {
    super::swing::chord_angle(y[ix::THETA], y[ix::PHI])
}
