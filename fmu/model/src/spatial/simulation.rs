//! A running spatial simulation: the state, the drift-free clock of the planar model and the
//! held inputs, advanced by the planar model's Dormand–Prince 5th-order scheme at a fixed
//! internal step (docs/spatial.md §4). A fixed step keeps a rotated run's step sequence the
//! unrotated one's, so rotation invariance holds to rounding rather than to the tolerance.

use super::sampler::Sampler;
use super::{initial_state, ix, SpatialInputs, SpatialModel, State16, Vec8};
use crate::actuation::Forces;
use crate::control::stabiliser::Counts;
use crate::control::Law;
use crate::dopri;
use crate::enumeration::Enumerated;
use crate::error::ModelError;
use crate::hoisting::Reeling;
use crate::outputs::{ControlReport, Lateral, Outputs};
use crate::params::{Params, Tunability, PARAMS};
use crate::simulation::Clock;
use crate::statistics::{Magnitudes, Statistics};

/// The model with its state in time.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialSimulation {
    model: SpatialModel,
    y: State16,
    clock: Clock,
    inputs: SpatialInputs,
    /// The run statistics, observed at the start and after every internal step (docs/spatial.md
    /// §8): the rotation-invariant magnitudes; `theta_peak` is `stats.swingPeak`, max α.
    stats: Statistics,
    /// The sampled law's held force and instants (`None`: the PD law or F_C from the input).
    sampler: Option<Sampler>,
    /// The sampled laws' updates since the start, across switches of the law (`ctrl.updates`,
    /// `ctrl.saturations`, `ctrl.guardings`; reported under every law, as in the plane).
    counts: Counts,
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
        let mut sim = SpatialSimulation {
            model: SpatialModel::new(params)?,
            y,
            clock: Clock::from_parts(t0, 0.0),
            inputs: SpatialInputs::default(),
            stats: Statistics::empty(t0),
            sampler: None,
            counts: Counts::default(),
        };
        // A sampled law takes its first sample at t0, so that the outputs at t0 report the F_C
        // the first advance holds.
        if sim.model.gains().is_some() {
            let mut sampler = Sampler::starting_at(t0);
            sampler.update(&sim.model, &y, &mut sim.counts)?;
            sim.sampler = Some(sampler);
        }
        let mut stats = sim.stats;
        sim.observe(&mut stats, t0, &y)?;
        sim.stats = stats;
        Ok(sim)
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
        let model = self.model.retuned(params)?;
        // A switch into a sampled law, or between two, starts a new grid of instants now with
        // a sample now (as the planar stabiliser does); a retune within one keeps the held force
        // until its next instant, which uses the new gains. The counters run on.
        let mut counts = self.counts;
        let sampler = match self.sampler {
            _ if model.gains().is_none() => None,
            Some(s) if old.control.law == params.control.law => Some(s),
            _ => {
                let mut s = Sampler::starting_at(self.time());
                s.update(&model, &self.y, &mut counts)?;
                Some(s)
            }
        };
        self.model = model;
        self.sampler = sampler;
        self.counts = counts;
        Ok(())
    }

    /// The sampled law's state (`None`: the PD law, or F_C from the input).
    pub fn sampler(&self) -> Option<&Sampler> {
        self.sampler.as_ref()
    }

    /// The sampled laws' counters since the start.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Puts back a saved sampled-law state and the counters (an FMU state being restored):
    /// refused unless a saved sampler comes with parameters that sample (and none without), the
    /// sampler is finite and the counts are consistent (no more limited updates than updates,
    /// no MPC fallback).
    pub fn restore_sampler(
        &mut self,
        saved: Option<Sampler>,
        counts: Counts,
    ) -> Result<(), ModelError> {
        if counts.saturated > counts.updates
            || counts.guarded > counts.updates
            || counts.fallbacks != 0
        {
            return Err(ModelError::Control {
                reason: format!("saved 3-D control counters are not consistent: {counts:?}"),
            });
        }
        let p = self.model.params();
        match (saved, self.sampler.is_some()) {
            (Some(s), true) => {
                s.check()?;
                self.sampler = Some(s);
            }
            (None, false) => {}
            (saved, samples) => {
                return Err(ModelError::Control {
                    reason: format!(
                        "a saved state {} a sampled law's, but ctrl.law = {} with \
                         ctrl.craneInternal = {} {} sample",
                        if saved.is_some() { "has" } else { "lacks" },
                        p.control.law.name(),
                        p.control.crane_internal,
                        if samples { "does" } else { "does not" },
                    ),
                })
            }
        }
        self.counts = counts;
        Ok(())
    }

    /// F_C as the sampled law holds it now.
    fn held(sampler: &Option<Sampler>) -> Option<[f64; 2]> {
        sampler.map(|s| s.sample.limited.force)
    }

    pub fn clock(&self) -> Clock {
        self.clock
    }

    pub fn inputs(&self) -> SpatialInputs {
        self.inputs
    }

    /// The run statistics so far.
    pub fn statistics(&self) -> &Statistics {
        &self.stats
    }

    /// Puts back a saved clock, state and run statistics (an FMU state being restored).
    pub fn restore(
        &mut self,
        clock: Clock,
        y: State16,
        stats: Statistics,
    ) -> Result<(), ModelError> {
        if !clock.now().is_finite() || !y.iter().all(|v| v.is_finite()) {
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
        self.stats = stats;
        Ok(())
    }

    /// The outputs now (docs/spatial.md §7): the planar names carry the x components, θ and
    /// δ1, [`Lateral`] the y components, φ and δ2; the crane's cables with
    /// [`Outputs::with_crane`]; the run statistics are the 3-D magnitudes (docs/spatial.md §8).
    /// What the 3-D model does not compute yet is NaN: the hoisting cable's tension and the
    /// hoist's force and power (its length is fixed).
    pub fn outputs(&self) -> Result<Outputs, ModelError> {
        let (t, y) = (self.clock.now(), &self.y);
        let m = &self.model;
        let p = m.params();
        let held = Self::held(&self.sampler);
        let f = m.forces_holding(&self.inputs, held, t, y);
        let dy = m.derivative_holding(&self.inputs, held, t, y)?;
        let x = Vec8::from_fn(|i, _| y[i]);
        let v = Vec8::from_fn(|i, _| y[8 + i]);
        let momenta = m.momenta(&x, &v);
        let load = m.load_position(&x);
        let planar = [ix::XA, ix::XC, ix::THETA, ix::D1];
        let lateral = [ix::YA, ix::YC, ix::PHI, ix::D2];
        let pick =
            |idx: [usize; 4]| -> [f64; 8] { std::array::from_fn(|k| y[idx[k % 4] + 8 * (k / 4)]) };
        let acc = |idx: [usize; 4]| -> [f64; 4] { std::array::from_fn(|k| dy[8 + idx[k]]) };
        let l = p.cable_length;
        let (control, demand_y) = self.control_report();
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
            control,
            stats: self.stats,
            lateral: Lateral {
                y: pick(lateral),
                acc: acc(lateral),
                load_y: load[1],
                fa: f.fa[1],
                fc: f.fc[1],
                gust: f.gust[1],
                p_a: momenta[ix::YA],
                p_c: momenta[ix::YC],
                swing_peak: self.stats.theta_peak,
                demand: demand_y,
            },
        })
    }

    /// What the crane's law is doing now, and its demand's y component: a sampled law's held
    /// sample, the PD law's demand and limits at the current state, or nothing but the
    /// counters when F_C is the input.
    fn control_report(&self) -> (ControlReport, f64) {
        let counts = self.counts;
        if let Some(s) = self.sampler {
            let x = &s.sample;
            let report = ControlReport {
                active: Some(self.model.params().control.law),
                demand: x.demand[0],
                saturated: x.limited.saturated,
                guarded: x.limited.guarded,
                stroke_use: x.stroke_use,
                counts,
                iterations: 0,
            };
            return (report, x.demand[1]);
        }
        let y = &self.y;
        match self.model.crane_demand(y) {
            Some(c) => {
                let report = ControlReport {
                    active: Some(Law::Pd),
                    demand: c.demand[0],
                    saturated: c.limited.saturated,
                    guarded: c.limited.guarded,
                    stroke_use: self
                        .model
                        .limits()
                        .stroke_use_2d([y[ix::XC], y[ix::YC]], [y[8 + ix::XC], y[8 + ix::YC]]),
                    counts,
                    ..ControlReport::default()
                };
                (report, c.demand[1])
            }
            None => (
                ControlReport {
                    counts,
                    ..ControlReport::default()
                },
                0.0,
            ),
        }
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

    /// Starts the run statistics anew at the current point, keeping an earlier swing peak ≥ 0
    /// (an FMU state that saved only that).
    pub fn restart_statistics(&mut self, swing_peak: f64) -> Result<(), ModelError> {
        if !(swing_peak.is_finite() && swing_peak >= 0.0) {
            return Err(ModelError::NonFinite { t: self.time() });
        }
        let mut stats = Statistics::empty(self.time());
        self.observe(&mut stats, self.time(), &self.y)?;
        stats.theta_peak = stats.theta_peak.max(swing_peak);
        self.stats = stats;
        Ok(())
    }

    /// Advances by h > 0 in ⌈h / step − 1e-6⌉ equal internal steps (one 10 ms step by default). A
    /// failed step leaves the simulation as it was.
    pub fn advance(&mut self, h: f64) -> Result<(), ModelError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ModelError::StepSize { h });
        }
        // A master's h is a difference of times: 0.01 may arrive as 0.010000000000001563, which
        // must stay one step of 10 ms, not become two of 5 ms. 1e-6 of a step (10 ns) is above
        // the rounding of a time difference up to t ≈ 4e7 s (ulp(t) < 1e-8 s) and far below
        // any fraction of a step a master means.
        let n = (h / self.model.params().spatial.step - 1e-6)
            .ceil()
            .max(1.0);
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
        let mut stats = self.stats;
        let mut sampler = self.sampler;
        let mut counts = self.counts;
        let period = self.model.params().control.period;
        // The work cap counts every piece integrated: a sampled law's instants inside the fixed
        // steps add pieces (at ctrl.period = 1e-4 s a hundred per 10 ms step).
        let cap = self.model.params().solver.max_steps;
        let mut pieces = 0u64;
        for _ in 0..n {
            let t0 = clock.now();
            let slack = instant_slack(t0);
            let mut done = 0.0;
            // A sampled law's instants cut the step (F_C jumps there): sample, then integrate
            // to the next instant or the step's end.
            while done < hs {
                let t = t0 + done;
                if let Some(s) = sampler.as_mut().filter(|s| s.is_due(t, period, slack)) {
                    s.update(&self.model, &y, &mut counts)?;
                }
                let end = sampler
                    .map(|s| s.next_instant(period) - t0)
                    .filter(|&ts| ts < hs - slack && ts - done > slack)
                    .unwrap_or(hs);
                pieces += 1;
                if pieces > cap {
                    return Err(ModelError::WorkCap { h, cap });
                }
                y = self.step(t, &y, end - done, Self::held(&sampler))?;
                done = end;
            }
            clock.add(hs);
            self.observe_holding(&mut stats, clock.now(), &y, &sampler)?;
        }
        // An advance that ends on an instant samples there, so that the outputs report the F_C
        // held from it.
        let t1 = clock.now();
        if let Some(s) = sampler
            .as_mut()
            .filter(|s| s.is_due(t1, period, instant_slack(t1)))
        {
            s.update(&self.model, &y, &mut counts)?;
        }
        self.y = y;
        self.clock = clock;
        self.stats = stats;
        self.sampler = sampler;
        self.counts = counts;
        Ok(())
    }

    /// Observes the point (t, y) into `stats` (docs/spatial.md §8): the swing α, |(δ1, δ2)|,
    /// |r_A|, |r_C|, the magnitudes of F_A and F_C applied at y, the stroke use of the stop
    /// along the velocity, and every 0.05 s the 3-D crane's tension distribution.
    fn observe(&self, stats: &mut Statistics, t: f64, y: &State16) -> Result<(), ModelError> {
        self.observe_holding(stats, t, y, &self.sampler)
    }

    /// [`Self::observe`] with the sampled law's state `sampler` (the held F_C and, as the
    /// planar statistics take it, the stroke use of its last sample).
    fn observe_holding(
        &self,
        stats: &mut Statistics,
        t: f64,
        y: &State16,
        sampler: &Option<Sampler>,
    ) -> Result<(), ModelError> {
        let m = &self.model;
        let p = m.params();
        let held = Self::held(sampler);
        let f = m.forces_holding(&self.inputs, held, t, y);
        let pair = |i: usize, j: usize| [y[i], y[j]];
        let (r_c, v_c) = (pair(ix::XC, ix::YC), pair(8 + ix::XC, 8 + ix::YC));
        let norm = |v: [f64; 2]| v[0].hypot(v[1]);
        let stroke_use = match sampler {
            Some(s) => s.sample.stroke_use,
            None if p.control.crane_internal => m.limits().stroke_use_2d(r_c, v_c),
            None => 0.0,
        };
        stats.record(
            p.stats_band,
            t,
            &Magnitudes {
                swing: swing_angle(y),
                delta: norm(pair(ix::D1, ix::D2)),
                xa: norm(pair(ix::XA, ix::YA)),
                xc: norm(r_c),
                fa: norm(f.fa),
                fc: norm(f.fc),
                stroke_use,
            },
        );
        if stats.tension_due(t) {
            let dy = m.derivative_holding(&self.inputs, held, t, y)?;
            let a_c = [dy[8 + ix::XC], dy[8 + ix::YC]];
            let c = p.crane.state_at(r_c, v_c, a_c, f.fc, p.crane_weight());
            stats.add_tension(&c, t);
        }
        Ok(())
    }

    /// One Dormand–Prince step of size h (the 5th-order solution of the planar stepper's
    /// tableau, without its error estimate), with F_C = `held` where a sampled law holds it.
    fn step(
        &self,
        t: f64,
        y: &State16,
        h: f64,
        held: Option<[f64; 2]>,
    ) -> Result<State16, ModelError> {
        let f = |dt: f64, y: State16| -> Result<State16, ModelError> {
            if !y.iter().all(|v| v.is_finite()) {
                return Err(ModelError::NonFinite { t });
            }
            self.model
                .derivative_holding(&self.inputs, held, t + dt, &y)
        };
        let k1 = f(0.0, *y)?;
        let (y_new, _) = dopri::step(y, &k1, h, f)?;
        if !y_new.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { t });
        }
        Ok(y_new)
    }
}

/// How close to a control instant a time counts as on it (at t): an instant closer to a step's
/// ends than this is taken at the end, the clock's rounding, not a piece to integrate.
fn instant_slack(t: f64) -> f64 {
    1e-13 * t.abs().max(1.0)
}

/// α at a state y (docs/spatial.md §5).
fn swing_angle(y: &State16) -> f64 {
    super::swing::chord_angle(y[ix::THETA], y[ix::PHI])
}
