//! The sampled laws in time (docs/control.md §7): F_C is computed at the control instants
//! t_k = t_origin + k·ctrl.period from the state there and held until the next (zero-order
//! hold), after the stroke guard and the saturation of [`super::limits`]. The MPC falls back to
//! the scheduled LQR when its solver does not finish within its iteration bound (counted).

use std::sync::{Arc, Mutex};

use nalgebra::{DMatrix, DVector};

use super::design::{plant_at, weights, Schedule};
use super::limits::{Limited, Limits};
use super::mpc::{Mpc, MpcSettings};
use super::riccati;
use super::Law;
use crate::dynamics::Model;
use crate::error::ModelError;
use crate::params::{ix, Params};
use crate::simulation::State;

/// Designs kept process-wide for reuse ([`Stabiliser::design_for`]).
const RECENT_DESIGNS: usize = 4;

/// The last [`RECENT_DESIGNS`] law designs made in this process, for reuse by the next
/// instance with the same inputs.
static RECENT: Mutex<Vec<Arc<LawDesign>>> = Mutex::new(Vec::new());

/// Empties the cache of recent law designs and frees its memory. Safe at any time (the next
/// design is made again); a library that is unloaded calls it so that nothing it built stays
/// behind (the FMU: docs/reliability.md, Memory).
pub fn release_design_cache() {
    // A poisoned lock still guards a valid vector (a panic while it is held leaves at most
    // a shorter list), so it is emptied all the same.
    let mut recent = RECENT.lock().unwrap_or_else(|e| e.into_inner());
    // The designs, and the vector's own buffer: Vec::new() does not allocate.
    *recent = Vec::new();
}

/// Time constant of the disturbance estimate's low-pass filters (the force and its rate), s:
/// measured on the 45 gusts, 0.05 s beat 0.2 s (9.9° against 11.0° worst swing).
const ESTIMATE_TIME: f64 = 0.05;

/// What one control update decided, held until the next.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// The law's demand before the limits, N.
    pub demand: f64,
    /// After the stroke guard and the saturation.
    pub limited: Limited,
    /// The law that made it: `lqr_scheduled` when the MPC fell back.
    pub active: Law,
    /// Predicted stroke use: the MPC's largest |x_C| over its horizon, otherwise the stopping
    /// point's (eq. 3.1), over ctrl.xcMax.
    pub stroke_use: f64,
    /// Iterations of the MPC's solver (0 for the other laws).
    pub iterations: u32,
}

/// Control updates since the simulation started, and how many of them the limits changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub updates: u64,
    /// The force limit clipped the demand.
    pub saturated: u64,
    /// The stroke guard changed it.
    pub guarded: u64,
    /// The MPC did not solve; the scheduled LQR gave F_C.
    pub fallbacks: u64,
}

/// The designs of the sampled laws, made from the parameters at start-up or when one they
/// depend on changes.
#[derive(Debug, PartialEq)]
pub struct LawDesign {
    /// The parameters it depends on ([`design_inputs`]).
    inputs: Vec<f64>,
    law: Law,
    /// ctrl.period, s.
    period: f64,
    /// The LQR gains: one for `lqr`, over the hanging length for the others (the MPC's fallback).
    schedule: Schedule,
}

impl LawDesign {
    /// The LQR gain at hanging length l: the schedule's, as the sampled laws apply it.
    pub fn gain(&self, l: f64) -> super::design::Gain {
        self.schedule.gain(l)
    }
}

/// Every number a design depends on: the plant at any length, the weights, the limits, the
/// MPC's settings. Gusts, set points, the PD gains and the hoist's commands are not.
fn design_inputs(p: &Params) -> Vec<f64> {
    let c = &p.control;
    let mut v = vec![
        p.airship_mass,
        p.cuboid_mass,
        p.load_mass,
        p.load_radius,
        p.load_inertia(),
        p.cable_length,
        p.cable_rho,
        p.cable_e,
        p.cable_i,
        p.damping,
        p.g,
        f64::from(crate::Enumerated::code(p.cuboid_energy)),
        p.hoist.stored,
        p.hoist.l_min,
        c.kp_a,
        c.kv_a,
        c.r,
        c.period,
        c.fc_max,
        c.xc_max,
        f64::from(c.mpc_horizon),
        c.mpc_step,
    ];
    v.extend_from_slice(&c.q);
    v
}

/// The MPC at the schedule's grid point it was last built for. Its move is a function of the
/// model and the state alone (docs/control.md §6: no warm start), so it is a cache: a clone
/// starts without it and rebuilds it at its first sample.
struct Predictive {
    mpc: Mpc,
    /// The grid length the MPC's model is the linearisation at.
    at: f64,
}

/// The MPC cache, empty in a clone.
#[derive(Default)]
struct Cache(Option<Predictive>);

impl Clone for Cache {
    fn clone(&self) -> Cache {
        Cache(None)
    }
}

impl std::fmt::Debug for Cache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Cache(at {:?})", self.0.as_ref().map(|p| p.at))
    }
}

/// The last control instant as the disturbance estimator remembers it (part of the saved state:
/// the next estimate depends on it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Memory {
    /// k of the instant.
    pub k: u64,
    /// The state error there.
    pub e: [f64; 8],
    /// The force applied from it, N.
    pub force: f64,
    /// The filtered disturbance estimate there, N.
    pub estimate: f64,
    /// Its filtered rate, N/s.
    pub slope: f64,
}

/// The MPC's estimate of the force on the airship that its model does not explain (the gust):
/// the least-squares fit of the one-period prediction's residual onto the airship-force column,
/// low-pass filtered, and its rate (docs/control.md §6). The force is predicted to go on as a
/// ramp over the horizon: the MPC plans from the error to the trajectory the airship's own law
/// follows under it. Only the sampled states and the applied forces are used.
#[derive(Clone, Debug, Default)]
struct Estimator {
    /// The grid length its model is at, and the model: Ad, and the columns of F_C and of the
    /// airship force over one ctrl.period.
    model: Option<(f64, DMatrix<f64>, DMatrix<f64>)>,
    last: Option<Memory>,
}

impl Estimator {
    /// The estimate at instant k from the error e, with the model at grid length `at`.
    fn estimate(
        &mut self,
        model: &Model,
        at: f64,
        k: u64,
        e: &State,
    ) -> Result<(f64, f64), ModelError> {
        if self.model.as_ref().map(|m| m.0) != Some(at) {
            let pl = plant_at(model, at)?;
            let a = DMatrix::from_column_slice(8, 8, pl.a.as_slice());
            let kp_a = model.params().control.kp_a;
            // The airship's PD is the only stiffness on x_A: A's column x_A is −M0⁻¹ e₁ kp_a.
            let mut b = DMatrix::zeros(8, 2);
            for i in 4..8 {
                b[(i, 0)] = pl.b[i];
                b[(i, 1)] = -pl.a[(i, ix::XA)] / kp_a;
            }
            let (ad, bd) =
                riccati::try_zoh(&a, &b, model.params().control.period).map_err(|r| {
                    ModelError::Control {
                        reason: format!("no disturbance model at cable length {at} m: {r}"),
                    }
                })?;
            self.model = Some((at, ad, bd));
        }
        let e: [f64; 8] = (*e).into();
        let previous = self.last.filter(|r| r.k + 1 == k);
        let estimate = match (previous, self.model.as_ref()) {
            (Some(r), Some((_, ad, bd))) => {
                let x0 = DVector::from_row_slice(&r.e);
                let predicted = ad * x0 + bd.column(0) * r.force;
                let col = bd.column(1);
                let residual = DVector::from_row_slice(&e) - predicted;
                let raw = col.dot(&residual) / col.dot(&col);
                let period = model.params().control.period;
                let alpha = (period / ESTIMATE_TIME).min(1.0);
                let d = if raw.is_finite() {
                    r.estimate + alpha * (raw - r.estimate)
                } else {
                    r.estimate
                };
                let rate = (d - r.estimate) / period;
                (d, r.slope + alpha * (rate - r.slope))
            }
            _ => (0.0, 0.0),
        };
        Ok(estimate)
    }

    /// Remembers instant k.
    fn remember(&mut self, r: Memory) {
        self.last = Some(r);
    }
}

/// The sampled law's state: design, held sample, instants and counters.
#[derive(Clone, Debug, Default)]
pub struct Stabiliser {
    design: Option<Arc<LawDesign>>,
    predictive: Cache,
    estimator: Estimator,
    sample: Sample,
    counts: Counts,
    /// t_origin: the instant k = 0.
    origin: f64,
    /// k of the next control instant.
    next: u64,
}

impl PartialEq for Stabiliser {
    /// Equal when they hold the same sample, counters and instants: the design follows from the
    /// parameters, and the MPC is a cache.
    fn eq(&self, other: &Self) -> bool {
        self.saved() == other.saved()
    }
}

/// The part of the stabiliser's state that does not follow from the parameters: what a failed
/// advance restores, and what an FMU state saves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Saved {
    pub sample: Sample,
    pub counts: Counts,
    /// The instant k = 0, s.
    pub origin: f64,
    /// k of the next control instant.
    pub next: u64,
    /// The MPC's disturbance estimator's last instant.
    pub memory: Option<Memory>,
}

impl Stabiliser {
    /// The stabiliser for the parameters at time t0; designs when the law needs one.
    pub fn new(model: &Model, t0: f64) -> Result<Stabiliser, ModelError> {
        let design = Stabiliser::default().design_for(model)?;
        Ok(Stabiliser {
            design,
            origin: t0,
            ..Stabiliser::default()
        })
    }

    /// Whether the crane force comes from a sampled law.
    pub fn is_active(p: &Params) -> bool {
        p.control.crane_internal && p.control.law.is_sampled()
    }

    /// The design the model's parameters need: the current one when nothing it depends on
    /// changed, a new one otherwise, none for the PD law. Changes nothing.
    pub fn design_for(&self, model: &Model) -> Result<Option<Arc<LawDesign>>, ModelError> {
        let p = model.params();
        let law = p.control.law;
        if !law.is_sampled() {
            return Ok(None);
        }
        let inputs = design_inputs(p);
        if let Some(d) = self
            .design
            .as_ref()
            .filter(|d| d.inputs == inputs && d.law == law)
        {
            return Ok(Some(d.clone()));
        }
        // A study runs many cases with one design: the last few are kept process-wide (RECENT).
        let cached = |recent: &Vec<Arc<LawDesign>>| {
            recent
                .iter()
                .find(|d| d.inputs == inputs && d.law == law)
                .cloned()
        };
        if let Some(d) = RECENT.lock().ok().and_then(|r| cached(&r)) {
            return Ok(Some(d));
        }
        let schedule = match law {
            Law::Lqr => Schedule::fixed(model, p.cable_length)?,
            _ => Schedule::over(model, p.hoist.l_min, p.hoist.l_max(p.cable_length))?,
        };
        let design = Arc::new(LawDesign {
            inputs: inputs.clone(),
            law,
            period: p.control.period,
            schedule,
        });
        if let Ok(mut recent) = RECENT.lock() {
            if recent.len() == RECENT_DESIGNS {
                recent.remove(0);
            }
            recent.push(design.clone());
        }
        Ok(Some(design))
    }

    /// Follows new parameters at time t with the design [`Stabiliser::design_for`] made for
    /// them. A switch into a sampled law, or between two, starts a new grid of instants at t.
    pub fn adopt(&mut self, design: Option<Arc<LawDesign>>, old: &Params, new: &Params, t: f64) {
        let same = match (&self.design, &design) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        if !same {
            // The MPC is rebuilt at its next sample from the new design.
            self.predictive = Cache(None);
        }
        if let Some(d) = design {
            self.design = Some(d);
        }
        if Stabiliser::is_active(new)
            && (!Stabiliser::is_active(old) || old.control.law != new.control.law)
        {
            self.origin = t;
            self.next = 0;
            // The estimator's last instant belongs to the old grid.
            self.estimator.last = None;
        }
    }

    /// The instant of control update k.
    fn instant(&self, k: u64) -> f64 {
        let period = self.design.as_ref().map_or(f64::INFINITY, |d| d.period);
        self.origin + k as f64 * period
    }

    /// The next control instant (∞ without a sampled law).
    pub fn next_instant(&self) -> f64 {
        self.instant(self.next)
    }

    /// Whether an update is due at t (within `slack` of its instant).
    pub fn is_due(&self, t: f64, slack: f64) -> bool {
        t >= self.next_instant() - slack
    }

    /// The held sample.
    pub fn sample(&self) -> &Sample {
        &self.sample
    }

    pub fn counts(&self) -> Counts {
        self.counts
    }

    pub fn saved(&self) -> Saved {
        Saved {
            sample: self.sample,
            counts: self.counts,
            origin: self.origin,
            next: self.next,
            memory: self.estimator.last,
        }
    }

    /// Restores a saved state; refuses one that is not finite.
    pub fn restore(&mut self, s: Saved) -> Result<(), ModelError> {
        let x = &s.sample;
        let mut numbers = vec![x.demand, x.limited.force, x.stroke_use, s.origin];
        if let Some(m) = &s.memory {
            numbers.extend_from_slice(&m.e);
            numbers.extend_from_slice(&[m.force, m.estimate, m.slope]);
        }
        if !numbers.iter().all(|v| v.is_finite()) {
            return Err(ModelError::Control {
                reason: format!("saved stabiliser state is not finite: {numbers:?}"),
            });
        }
        self.sample = s.sample;
        self.counts = s.counts;
        self.origin = s.origin;
        self.next = s.next;
        self.estimator.last = s.memory;
        Ok(())
    }

    /// The control update at instant `next`, from state y at hanging length l (eq. 7.1).
    pub fn update(&mut self, model: &Model, y: &State, l: f64) -> Result<(), ModelError> {
        let p = model.params();
        let c = &p.control;
        let design = self.design.clone().ok_or_else(|| ModelError::Control {
            reason: "no design for a sampled law".into(),
        })?;
        let mut e = *y;
        e[ix::XA] -= c.xa_d;
        e[ix::XC] -= c.xc_d;
        let limits = Limits::new(model);
        let lqr = |e: &State| -(design.schedule.gain(l) * e)[0];
        let raw = e;
        let (mut estimate, mut slope) = (0.0, 0.0);
        if c.law == Law::Mpc {
            let lengths = design.schedule.lengths();
            let at = lengths[nearest(lengths, l)];
            (estimate, slope) = self.estimator.estimate(model, at, self.next, &e)?;
            // Under a force F + Ḟ t the airship's law holds it on x_A = (F + Ḟ t)/kp_a −
            // kv_a Ḟ/kp_a², ẋ_A = Ḟ/kp_a, with the crane and the load at rest: the weighted
            // states are zero there, so the MPC plans from the error to that trajectory.
            e[ix::XA] -= estimate / c.kp_a - c.kv_a * slope / (c.kp_a * c.kp_a);
            e[ix::VA] -= slope / c.kp_a;
        }
        let (demand, active, predicted, iterations) = match c.law {
            Law::Mpc => match self.predict(model, &design, &e, l) {
                Ok(step) => (
                    step.u,
                    Law::Mpc,
                    step.predicted_stroke / model.stroke(),
                    step.iterations,
                ),
                Err(_) => {
                    self.counts.fallbacks += 1;
                    (lqr(&e), Law::LqrScheduled, f64::NAN, 0)
                }
            },
            law => (lqr(&e), law, f64::NAN, 0),
        };
        let limited = limits.apply(demand, y[ix::XC], y[ix::VC]);
        if c.law == Law::Mpc {
            self.estimator.remember(Memory {
                k: self.next,
                e: raw.into(),
                force: limited.force,
                estimate,
                slope,
            });
        }
        let stroke_use = if predicted.is_finite() {
            predicted
        } else {
            limits.stroke_use(y[ix::XC], y[ix::VC])
        };
        self.sample = Sample {
            demand,
            limited,
            active,
            stroke_use,
            iterations,
        };
        self.counts.updates += 1;
        self.counts.saturated += u64::from(limited.saturated);
        self.counts.guarded += u64::from(limited.guarded);
        self.next += 1;
        Ok(())
    }

    /// The MPC's move at the grid length nearest to l, rebuilt when that length changes.
    fn predict(
        &mut self,
        model: &Model,
        design: &LawDesign,
        e: &State,
        l: f64,
    ) -> Result<super::mpc::MpcStep, String> {
        let lengths = design.schedule.lengths();
        let at = lengths[nearest(lengths, l)];
        if self.predictive.0.as_ref().map(|m| m.at) != Some(at) {
            let (ad, bd, pt) = predictive_model(model, at).map_err(|e| e.to_string())?;
            match self.predictive.0.as_mut() {
                Some(m) => {
                    m.mpc
                        .update_model(&ad, &bd, &pt)
                        .map_err(|e| e.to_string())?;
                    m.at = at;
                }
                None => {
                    let c = &model.params().control;
                    let (q, _) = weights(model);
                    let tp = c.mpc_step;
                    let mpc = Mpc::new(
                        &ad,
                        &bd,
                        &(q * tp),
                        c.r * tp,
                        &pt,
                        c.fc_max,
                        model.stroke(),
                        MpcSettings {
                            horizon: c.mpc_horizon as usize,
                            step: tp,
                            ..MpcSettings::default()
                        },
                    )
                    .map_err(|e| e.to_string())?;
                    self.predictive = Cache(Some(Predictive { mpc, at }));
                }
            }
        }
        let x: [f64; 8] = (*e).into();
        let m = self.predictive.0.as_mut().ok_or("no MPC")?;
        m.mpc.solve(&x).map_err(|e| e.to_string())
    }
}

/// Index of the grid length nearest to l.
fn nearest(lengths: &[f64], l: f64) -> usize {
    let mut best = 0;
    for (i, &x) in lengths.iter().enumerate() {
        if (x - l).abs() < (lengths[best] - l).abs() {
            best = i;
        }
    }
    best
}

/// Ad, Bd and the terminal weight P of the MPC's prediction model.
type Prediction = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// The MPC's prediction model at length l: the zero-order-hold discretisation at the prediction
/// step Tp, and the terminal weight from the discrete Riccati equation with Q·Tp, R·Tp (§6).
fn predictive_model(model: &Model, l: f64) -> Result<Prediction, ModelError> {
    let pl = plant_at(model, l)?;
    let tp = model.params().control.mpc_step;
    let a = DMatrix::from_column_slice(8, 8, pl.a.as_slice());
    let b = DMatrix::from_column_slice(8, 1, pl.b.as_slice());
    let (ad, bd) = riccati::zoh(&a, &b, tp);
    let (q, r) = weights(model);
    let p = riccati::dare(&ad, &bd, &(q * tp), &(r * tp)).map_err(|e| ModelError::Control {
        reason: format!("no MPC terminal weight at cable length {l} m: {e}"),
    })?;
    Ok((ad, bd, p))
}
