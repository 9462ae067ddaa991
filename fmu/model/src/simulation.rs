//! A running simulation: the state, a drift-free clock, the held inputs, the hoist drive, and
//! the adaptive Runge–Kutta stepper that advances them over any interval h > 0 with bounded
//! work, stepping exactly onto every switching instant of the drive.

use nalgebra::SVector;

use super::actuation::{forces, pd_demand, CraneLaw, Forces, Inputs};
use super::coefficients::Coefficients;
use super::control::limits::Limits as CraneLimits;
use super::control::stabiliser::{Saved, Stabiliser};
use super::control::Law;
use super::dopri;
use super::dynamics::{Model, Vec4};
use super::error::ModelError;
use super::hoist::{Command, Drive, Limits, Segment};
use super::hoisting::Reeling;
use super::outputs::{ControlReport, Outputs};
use super::params::{ix, Params};
use super::statistics::{Point, Statistics};

/// y = (x_A, x_C, θ, δ, ẋ_A, ẋ_C, θ̇, δ̇).
pub type State = SVector<f64, 8>;

/// Simulation time as a compensated (Neumaier) sum, so that 10⁶ steps of 0.01 s end at exactly
/// the double nearest to 10⁴ s, whatever the sequence of step sizes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Clock {
    hi: f64,
    lo: f64,
}

impl Clock {
    /// A clock reading `t`, or resuming from a saved (hi, lo) pair.
    pub fn from_parts(hi: f64, lo: f64) -> Clock {
        Clock { hi, lo }
    }

    pub fn parts(&self) -> (f64, f64) {
        (self.hi, self.lo)
    }

    pub fn now(&self) -> f64 {
        self.hi + self.lo
    }

    pub fn add(&mut self, h: f64) {
        let s = self.hi + h;
        self.lo += if self.hi.abs() >= h.abs() {
            (self.hi - s) + h
        } else {
            (h - s) + self.hi
        };
        self.hi = s;
    }
}

/// Absolute tolerance of each state component per unit of relative tolerance: the scale below
/// which a component counts as zero. δ and δ̇ are 10⁴ times smaller than the rest (docs/model-equations.md §7),
/// so their scale is too; the reference data were made with the same ratios (§5.5).
const ABS_SCALE: [f64; 8] = [1e-2, 1e-2, 1e-2, 1e-6, 1e-2, 1e-2, 1e-2, 1e-6];

/// The first internal step a new simulation tries, s; the controller adapts it at once.
const FIRST_STEP: f64 = 1e-3;

/// RMS of the local error scaled by rtol·(scale + max(|y|, |y_new|)) (Hairer et al. II.4
/// (4.11)); a non-finite trial counts as a failed step.
fn error_norm(err: &State, y: &State, y_new: &State, rtol: f64) -> f64 {
    let mut sum = 0.0;
    for i in 0..8 {
        let sc = rtol * (ABS_SCALE[i] + y[i].abs().max(y_new[i].abs()));
        sum += (err[i] / sc).powi(2);
    }
    let norm = (sum / 8.0).sqrt();
    if norm.is_finite() {
        norm
    } else {
        f64::INFINITY
    }
}

/// The factor for the next step from the error norm of this one: 0.9·norm^(−1/5) within [0.2, 5].
fn step_factor(norm: f64) -> f64 {
    if norm == 0.0 {
        5.0
    } else {
        (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0)
    }
}

/// The drive's limits from the parameters (docs/hoisting.md §3).
fn limits(p: &Params) -> Limits {
    Limits {
        l_min: p.hoist.l_min,
        l_max: p.hoist.l_max(p.cable_length),
        v_max: p.hoist.v_max,
        a_max: p.hoist.a_max,
    }
}

/// What the drive follows: the target (internal) or the rate input.
fn command(p: &Params, inputs: &Inputs) -> Command {
    if p.hoist.internal {
        match p.hoist.speed {
            None => Command::Target(p.hoist_target()),
            Some(speed) => Command::TargetAt(p.hoist_target(), speed),
        }
    } else {
        Command::Rate(inputs.hoist_rate)
    }
}

/// A drive refusal as a model error.
fn hoist_error(reason: String) -> ModelError {
    ModelError::Hoist { reason }
}

/// One polynomial piece of the drive within one control period, the coefficients when they do
/// not change on it, and where F_C comes from on it.
struct Piece {
    segment: Segment,
    /// At rest the hanging length is constant: the coefficients are computed once per piece.
    fixed: Option<Coefficients>,
    crane: CraneLaw,
}

impl Piece {
    fn new(model: &Model, segment: Segment, crane: CraneLaw) -> Piece {
        let fixed = segment.is_rest().then(|| model.coefficients_at(segment.l));
        Piece {
            segment,
            fixed,
            crane,
        }
    }

    /// The coefficients at l: a hoisting piece recomputes them in every right-hand side
    /// (docs/hoisting.md §4), from l's closed forms.
    fn coefficients(&self, model: &Model, l: f64) -> Coefficients {
        self.fixed.unwrap_or_else(|| model.coefficients_at(l))
    }
}

/// The hoist's state on one polynomial piece at time t.
fn reeling(seg: &Segment, t: f64) -> Reeling {
    let (l, l_dot, l_ddot) = seg.at(t);
    Reeling { l, l_dot, l_ddot }
}

/// The model with its state in time.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    model: Model,
    y: State,
    clock: Clock,
    inputs: Inputs,
    /// The hoist drive: l(t), l̇(t), l̈(t) as exact piecewise polynomials.
    drive: Drive,
    /// The sampled crane law's state (docs/control.md §7).
    stabiliser: Stabiliser,
    /// The step-size controller's next internal step, s (solver state).
    step: f64,
    stats: SolverStats,
    /// The run's statistics (statistics.rs): observed at the start and every accepted step.
    statistics: Statistics,
}

/// The stepper's progress through one advance: the state, the controller's step, the work.
struct Run {
    y: State,
    step: f64,
    stats: SolverStats,
    /// Internal steps taken in this advance, against the work cap.
    taken: u64,
    statistics: Statistics,
}

/// Work done by the stepper since the simulation was created (for benchmarks and diagnostics;
/// it never affects the trajectory).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolverStats {
    pub accepted: u64,
    pub rejected: u64,
    pub evaluations: u64,
}

impl Simulation {
    /// A simulation at t = 0 in the parameters' initial state, with zero inputs.
    pub fn new(params: Params) -> Result<Simulation, ModelError> {
        Simulation::starting_at(params, 0.0)
    }

    /// A simulation at time t0 in the parameters' initial state, with zero inputs; the hoist
    /// hangs at `cable.length` and starts following its command at t0.
    pub fn starting_at(params: Params, t0: f64) -> Result<Simulation, ModelError> {
        if !t0.is_finite() {
            return Err(ModelError::NonFinite { t: t0 });
        }
        if params.spatial.motion != crate::params::Motion::Planar {
            return Err(ModelError::Parameter {
                name: crate::params::MOTION,
                value: 2.0,
                reason: "this is the planar simulation: motion = spatial runs in \
                         crane_model::spatial::SpatialSimulation"
                    .into(),
            });
        }
        let model = Model::new(params)?;
        let inputs = Inputs::default();
        let mut drive =
            Drive::at_rest(t0, params.cable_length, limits(&params)).map_err(hoist_error)?;
        drive
            .command(t0, command(&params, &inputs))
            .map_err(hoist_error)?;
        let stabiliser = Stabiliser::new(&model, t0)?;
        let mut sim = Simulation {
            y: State::from(params.initial),
            model,
            clock: Clock::from_parts(t0, 0.0),
            inputs,
            drive,
            stabiliser,
            step: FIRST_STEP,
            stats: SolverStats::default(),
            statistics: Statistics::empty(t0),
        };
        sim.sample_if_due()?;
        sim.observe_start();
        Ok(sim)
    }

    /// The run statistics observe the initial point (a state the model cannot evaluate is left
    /// to the first step to refuse).
    fn observe_start(&mut self) {
        let t = self.time();
        if let Ok((dy, _)) = self.derivative(t, &self.y) {
            let mut s = self.statistics;
            let segment = self.drive.segment_at(t);
            self.observe(&mut s, &self.crane_law(), &segment, t, &self.y, &dy);
            self.statistics = s;
        }
    }

    /// The run statistics observe (t, y), ẏ = dy, F_C from `crane` on the drive's `segment`.
    fn observe(
        &self,
        statistics: &mut Statistics,
        crane: &CraneLaw,
        segment: &Segment,
        t: f64,
        y: &State,
        dy: &State,
    ) {
        let forces = self.forces_with(crane, t, y);
        let point = Point {
            t,
            y,
            dy,
            forces: &forces,
            l: reeling(segment, t).l,
            crane,
            held_stroke_use: self.stabiliser.sample().stroke_use,
        };
        statistics.observe(&self.model, &point);
    }

    /// The run's statistics so far.
    pub fn statistics(&self) -> &Statistics {
        &self.statistics
    }

    /// Restores saved statistics (FMU state).
    pub fn restore_statistics(&mut self, statistics: Statistics) {
        self.statistics = statistics;
    }

    /// Takes a sampled law's update now if one is due (at the start, and when a switch into a
    /// sampled law starts a new grid of instants), so that the outputs now report the F_C the
    /// next advance holds.
    fn sample_if_due(&mut self) -> Result<(), ModelError> {
        let t = self.time();
        if Stabiliser::is_active(self.model.params()) && self.stabiliser.is_due(t, 0.0) {
            let l = self.reeling().l;
            self.stabiliser.update(&self.model, &self.y, l)?;
        }
        Ok(())
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn params(&self) -> &Params {
        self.model.params()
    }

    /// Replaces the parameters, keeping time, state and inputs (for tunable changes between
    /// steps). Refused parameters leave the simulation as it was.
    /// A new hoist target or mode takes effect now, from the current l and l̇.
    /// A sampled law is redesigned when a parameter its design depends on changed.
    pub fn set_params(&mut self, params: Params) -> Result<(), ModelError> {
        let model = Model::new(params)?;
        let drive = self.redirected(&params, &self.inputs)?;
        let design = self.stabiliser.design_for(&model)?;
        let old = *self.model.params();
        self.model = model;
        self.drive = drive;
        self.stabiliser.adopt(design, &old, &params, self.time());
        // With its design in place, a sampled law's update cannot fail (the MPC falls back).
        self.sample_if_due()
    }

    /// The sampled crane law's state.
    pub fn stabiliser(&self) -> &Stabiliser {
        &self.stabiliser
    }

    /// Restores a saved sampled-law state (FMU state).
    pub fn restore_stabiliser(&mut self, saved: Saved) -> Result<(), ModelError> {
        self.stabiliser.restore(saved)
    }

    /// Where F_C comes from now: the held sample of a sampled law, else the PD law.
    pub(crate) fn crane_law(&self) -> CraneLaw {
        if Stabiliser::is_active(self.model.params()) {
            CraneLaw::Held(self.stabiliser.sample().limited.force)
        } else {
            CraneLaw::Pd(CraneLimits::new(&self.model))
        }
    }

    /// The drive after the parameters or inputs given, from now on.
    fn redirected(&self, params: &Params, inputs: &Inputs) -> Result<Drive, ModelError> {
        let t = self.time();
        let mut drive = self.drive;
        if limits(params) != drive.limits() {
            let (l, v, _) = drive.at(t);
            drive = Drive::from_origin(t, l, v, drive.command_now(), limits(params))
                .map_err(hoist_error)?;
        }
        drive
            .command(t, command(params, inputs))
            .map_err(hoist_error)?;
        Ok(drive)
    }

    /// The hoist drive.
    pub fn drive(&self) -> &Drive {
        &self.drive
    }

    /// Restores a saved drive (FMU state): its origin and command, checked against the limits.
    pub fn restore_drive(&mut self, origin: (f64, f64, f64, Command)) -> Result<(), ModelError> {
        let (t, l, v, cmd) = origin;
        self.drive =
            Drive::from_origin(t, l, v, cmd, limits(self.model.params())).map_err(hoist_error)?;
        Ok(())
    }

    /// (l, l̇, l̈) now (just after a switch at a switching instant).
    pub fn reeling(&self) -> Reeling {
        reeling(&self.drive.segment_at(self.time()), self.time())
    }

    pub fn time(&self) -> f64 {
        self.clock.now()
    }

    pub fn clock(&self) -> Clock {
        self.clock
    }

    pub fn state(&self) -> &State {
        &self.y
    }

    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// The step-size controller's next internal step, s.
    pub fn next_step(&self) -> f64 {
        self.step
    }

    /// Restores a saved time, state and controller step (FMU state, restarts). All must be
    /// finite and the step positive.
    pub fn restore(&mut self, clock: Clock, y: State, step: f64) -> Result<(), ModelError> {
        if !clock.now().is_finite() || !y.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { t: clock.now() });
        }
        if !(step.is_finite() && step > 0.0) {
            return Err(ModelError::StepSize { h: step });
        }
        self.clock = clock;
        self.y = y;
        self.step = step;
        Ok(())
    }

    pub fn inputs(&self) -> Inputs {
        self.inputs
    }

    /// Sets the held inputs; a non-finite one is refused and nothing changes. A new hoisting
    /// rate takes effect now when the drive follows the rate.
    pub fn set_inputs(&mut self, inputs: Inputs) -> Result<(), ModelError> {
        inputs.check()?;
        self.drive = self.redirected(self.model.params(), &inputs)?;
        self.inputs = inputs;
        Ok(())
    }

    /// The forces acting at time t in state y, F_C from `crane`.
    fn forces_with(&self, crane: &CraneLaw, t: f64, y: &State) -> Forces {
        let p = self.model.params();
        forces(&p.control, &p.gust, &self.inputs, crane, t, y.as_slice())
    }

    /// The forces acting at time t in state y (a sampled law's F_C as held now).
    pub fn forces_at(&self, t: f64, y: &State) -> Forces {
        self.forces_with(&self.crane_law(), t, y)
    }

    /// ẏ = f(t, y), and the forces used for it, with the drive's piece in force at t (and a
    /// sampled law's F_C as held now).
    pub fn derivative(&self, t: f64, y: &State) -> Result<(State, Forces), ModelError> {
        let piece = Piece::new(&self.model, self.drive.segment_at(t), self.crane_law());
        self.derivative_on(&piece, t, y)
    }

    /// ẏ = f(t, y) on one polynomial piece of the drive: the stepper keeps the piece for a whole
    /// interval between switching instants, so no stage ever sees the l̈ of the next one.
    fn derivative_on(
        &self,
        piece: &Piece,
        t: f64,
        y: &State,
    ) -> Result<(State, Forces), ModelError> {
        let f = self.forces_with(&piece.crane, t, y);
        let x = Vec4::new(y[0], y[1], y[2], y[3]);
        let v = Vec4::new(y[4], y[5], y[6], y[7]);
        let tau = Vec4::new(f.fa + f.gust, f.fc, 0.0, 0.0);
        let reel = reeling(&piece.segment, t);
        let c = piece.coefficients(&self.model, reel.l);
        let a = self
            .model
            .accelerations_reeling(&c, &reel, &x, &v, &tau)
            .ok_or(ModelError::MassMatrix {
                t,
                theta: y[2],
                delta: y[3],
            })?;
        Ok((
            State::from([v[0], v[1], v[2], v[3], a[0], a[1], a[2], a[3]]),
            f,
        ))
    }

    /// Advances time and state by h with the adaptive Dormand–Prince 5(4) pair (Hairer, Nørsett
    /// and Wanner, Solving ODEs I, §II.5, with the step-size control of §II.4), the last internal
    /// step clipped to land exactly on t + h. The interval is cut at the drive's switching
    /// instants, where l̈ jumps: each piece is integrated on its own polynomial and ends exactly
    /// on its switch (docs/hoisting.md §3). The controller's proposed step is carried from one
    /// piece and one advance to the next. A sampled crane law also cuts it at its control
    /// instants, where it takes a new sample of the state and holds F_C until the next
    /// (docs/control.md §7). On any error the simulation is left exactly as it was.
    pub fn advance(&mut self, h: f64) -> Result<(), ModelError> {
        let saved = self.stabiliser.saved();
        let result = self.advance_pieces(h);
        if result.is_err() {
            // What it saved is finite: it was the stabiliser's own.
            let _ = self.stabiliser.restore(saved);
        }
        result
    }

    fn advance_pieces(&mut self, h: f64) -> Result<(), ModelError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ModelError::StepSize { h });
        }
        let solver = self.model.params().solver;
        let cap = solver.max_steps;
        // h / maxStep is a lower bound on the steps needed: refuse at once what cannot fit.
        if h / solver.max_step > cap as f64 {
            return Err(ModelError::WorkCap { h, cap });
        }
        let t0 = self.time();
        let mut run = Run {
            y: self.y,
            step: self.step.min(solver.max_step),
            stats: self.stats,
            taken: 0,
            statistics: self.statistics,
        };
        // Offsets of the pieces' ends from t0. A switch closer to a piece's ends than the
        // stepper's smallest step is not cut there: the drive itself is exact in time, and
        // integrating 1e-13 s on the neighbouring polynomial changes nothing measurable.
        let min_piece = 1e-13 * t0.abs().max(1.0);
        let sampled = Stabiliser::is_active(self.model.params());
        let mut start = 0.0;
        while start < h {
            let t = t0 + start;
            let segment = self.drive.segment_at(t);
            if sampled && self.stabiliser.is_due(t, min_piece) {
                let l = reeling(&segment, t).l;
                self.stabiliser.update(&self.model, &run.y, l)?;
            }
            let sample = sampled.then(|| self.stabiliser.next_instant());
            let end = [self.drive.next_switch_after(t), sample]
                .into_iter()
                .flatten()
                .filter(|&ts| ts - t0 < h - min_piece && ts - t > min_piece)
                .map(|ts| ts - t0)
                .fold(h, f64::min);
            let piece = Piece::new(&self.model, segment, self.crane_law());
            self.integrate(&piece, t, end - start, &mut run)?;
            start = end;
        }
        // An advance that ends on a control instant takes its sample there, so that the outputs
        // at an instant report the F_C held from it (as at a drive's switch, docs/control.md §7).
        let t1 = t0 + h;
        if sampled && self.stabiliser.is_due(t1, min_piece) {
            let l = reeling(&self.drive.segment_at(t1), t1).l;
            self.stabiliser.update(&self.model, &run.y, l)?;
        }
        self.y = run.y;
        self.step = run.step;
        self.stats = run.stats;
        self.statistics = run.statistics;
        self.clock.add(h);
        Ok(())
    }

    /// Integrates one piece of length h from time t0, adapting the step, the last internal step
    /// clipped to land exactly on its end.
    fn integrate(&self, piece: &Piece, t0: f64, h: f64, run: &mut Run) -> Result<(), ModelError> {
        let solver = self.model.params().solver;
        let cap = solver.max_steps;
        let mut y = run.y;
        let mut step = run.step;
        let mut k1 = self.derivative_on(piece, t0, &y)?.0;
        let mut done = 0.0;
        let mut stats = run.stats;
        stats.evaluations += 1;
        while done < h {
            run.taken += 1;
            if run.taken > cap {
                return Err(ModelError::WorkCap { h, cap });
            }
            let remaining = h - done;
            let last = step >= remaining * (1.0 - 1e-12);
            let hs = if last { remaining } else { step };
            let t = t0 + done;
            if hs <= 1e-14 * t.abs().max(1.0) {
                return Err(ModelError::StepUnderflow { t, step: hs });
            }
            let (y_new, k7, err) = self.dopri_step(piece, t, &y, &k1, hs)?;
            stats.evaluations += 6;
            let norm = error_norm(&err, &y, &y_new, solver.tolerance);
            if norm <= 1.0 {
                stats.accepted += 1;
                done = if last { h } else { done + hs };
                y = y_new;
                // A decaying state reaches subnormal numbers after some thousand seconds at
                // rest, and subnormal arithmetic is ~20× slower (measured: 11 µs instead of
                // 0.5 µs per 10 ms step). Below 2.2e-308 a component is zero in any case.
                for v in y.iter_mut() {
                    if v.is_subnormal() {
                        *v = 0.0;
                    }
                }
                k1 = k7;
                let (crane, segment) = (&piece.crane, &piece.segment);
                self.observe(&mut run.statistics, crane, segment, t0 + done, &y, &k1);
                let proposal = (hs * step_factor(norm)).min(solver.max_step);
                // A step clipped to the end says nothing about the step the dynamics allow.
                step = if last { step.max(proposal) } else { proposal };
            } else {
                stats.rejected += 1;
                step = hs * step_factor(norm).min(1.0);
            }
        }
        *run = Run {
            y,
            step,
            stats,
            taken: run.taken,
            statistics: run.statistics,
        };
        Ok(())
    }

    /// One Dormand–Prince step of size h from (t, y) with k1 = f(t, y): the 5th-order solution,
    /// f at its end (FSAL: the next step's k1) and the local error estimate.
    fn dopri_step(
        &self,
        piece: &Piece,
        t: f64,
        y: &State,
        k1: &State,
        h: f64,
    ) -> Result<(State, State, State), ModelError> {
        let f = |dt: f64, y: State| -> Result<State, ModelError> {
            if !y.iter().all(|v| v.is_finite()) {
                return Err(ModelError::NonFinite { t });
            }
            Ok(self.derivative_on(piece, t + dt, &y)?.0)
        };
        let (y_new, k) = dopri::step(y, k1, h, &f)?;
        let k7 = f(h, y_new)?;
        let err = dopri::error(&k, &k7, h);
        Ok((y_new, k7, err))
    }

    /// Every output at the current time.
    pub fn outputs(&self) -> Result<Outputs, ModelError> {
        Ok(self.planar_outputs()?.with_crane(self.model.params()))
    }

    /// The outputs without the crane's cables (see [`Outputs::with_crane`]).
    pub fn planar_outputs(&self) -> Result<Outputs, ModelError> {
        let t = self.time();
        let (dy, forces) = self.derivative(t, &self.y)?;
        let mut o = Outputs::new(&self.model, t, &self.y, &dy, &forces, &self.reeling());
        o.control = self.control_report();
        o.stats = self.statistics;
        // In the plane the swing magnitude is |θ|.
        o.lateral.swing_peak = self.statistics.theta_peak;
        Ok(o)
    }

    /// What the crane's law is doing now: a sampled law's held sample, or the PD law's demand
    /// and limits at the current state.
    fn control_report(&self) -> ControlReport {
        let p = self.model.params();
        let counts = self.stabiliser.counts();
        if !p.control.crane_internal {
            return ControlReport {
                counts,
                ..ControlReport::default()
            };
        }
        if Stabiliser::is_active(p) {
            let s = self.stabiliser.sample();
            return ControlReport {
                active: Some(s.active),
                demand: s.demand,
                saturated: s.limited.saturated,
                guarded: s.limited.guarded,
                stroke_use: s.stroke_use,
                counts,
                iterations: s.iterations,
            };
        }
        let limits = CraneLimits::new(&self.model);
        let (x, v) = (self.y[ix::XC], self.y[ix::VC]);
        let demand = pd_demand(&p.control, self.y.as_slice());
        let limited = limits.apply(demand, x, v);
        ControlReport {
            active: Some(Law::Pd),
            demand,
            saturated: limited.saturated,
            guarded: limited.guarded,
            stroke_use: limits.stroke_use(x, v),
            counts,
            iterations: 0,
        }
    }
}

/// Model Exchange (FMI 2.0.4 §3; docs/fmu.md, Model Exchange): the master owns time and state
/// and integrates; the simulation evaluates ẏ at the point the master sets, with its discrete
/// state held between events. That discrete state is the drive's polynomial piece (the one in
/// force at the last event, `piece`: l̈ jumps at the drive's switching instants) and a sampled
/// law's held F_C; both change only at an event update, at the time events
/// [`Simulation::next_time_event`] reports. Nothing here is used by [`Simulation::advance`].
impl Simulation {
    /// Sets the time (the master's): the clock restarts at t (no compensation term).
    pub fn set_time(&mut self, t: f64) -> Result<(), ModelError> {
        if !t.is_finite() {
            return Err(ModelError::NonFinite { t });
        }
        self.clock = Clock::from_parts(t, 0.0);
        Ok(())
    }

    /// Sets the state (the master's); a non-finite one is refused and nothing changes.
    pub fn set_state(&mut self, y: State) -> Result<(), ModelError> {
        if !y.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { t: self.time() });
        }
        self.y = y;
        Ok(())
    }

    /// The drive's piece held since the event at `piece` (its right-continuous piece there).
    fn held_piece(&self, piece: f64) -> Piece {
        Piece::new(&self.model, self.drive.segment_at(piece), self.crane_law())
    }

    /// The hoist's state now on the drive's piece held since the event at `piece`.
    pub fn reeling_held(&self, piece: f64) -> Reeling {
        reeling(&self.held_piece(piece).segment, self.time())
    }

    /// ẏ = f(t, y) at the current time and state on the drive's piece held since the event at
    /// `piece`, a sampled law's F_C as held; and the forces used for it.
    pub fn derivative_held(&self, piece: f64) -> Result<(State, Forces), ModelError> {
        self.derivative_on(&self.held_piece(piece), self.time(), &self.y)
    }

    /// [`Simulation::planar_outputs`] on the drive's piece held since the event at `piece`, so
    /// that the accelerations read are the derivatives fmi2GetDerivatives gives.
    pub fn planar_outputs_held(&self, piece: f64) -> Result<Outputs, ModelError> {
        let t = self.time();
        let held = self.held_piece(piece);
        let (dy, forces) = self.derivative_on(&held, t, &self.y)?;
        let reel = reeling(&held.segment, t);
        let mut o = Outputs::new(&self.model, t, &self.y, &dy, &forces, &reel);
        o.control = self.control_report();
        o.stats = self.statistics;
        // In the plane the swing magnitude is |θ|.
        o.lateral.swing_peak = self.statistics.theta_peak;
        Ok(o)
    }

    /// The first time event after the event at `piece`: the drive's next switching instant or a
    /// sampled law's next control instant, whichever comes first.
    pub fn next_time_event(&self, piece: f64) -> Option<f64> {
        let sample =
            Stabiliser::is_active(self.model.params()).then(|| self.stabiliser.next_instant());
        [self.drive.next_switch_after(piece), sample]
            .into_iter()
            .flatten()
            .reduce(f64::min)
    }

    /// The event update at the current time t: a sampled law takes its sample of the state if
    /// an instant is due within `slack` of t, and the drive's piece is the one in force at t (at
    /// a switching instant within `slack` after t, the one starting there, so that a master
    /// landing a rounding error short of the switch does not get it again). Returns the time the
    /// piece is taken at (the new `piece`) and the next time event.
    pub fn event_update(&mut self, slack: f64) -> Result<(f64, Option<f64>), ModelError> {
        let t = self.time();
        let piece = match self.drive.next_switch_after(t) {
            Some(s) if s - t <= slack => s,
            _ => t,
        };
        if Stabiliser::is_active(self.model.params()) && self.stabiliser.is_due(t, slack) {
            let l = reeling(&self.drive.segment_at(piece), t).l;
            let saved = self.stabiliser.saved();
            if let Err(e) = self.stabiliser.update(&self.model, &self.y, l) {
                // What it saved is finite: it was the stabiliser's own.
                let _ = self.stabiliser.restore(saved);
                return Err(e);
            }
        }
        Ok((piece, self.next_time_event(piece)))
    }

    /// The run statistics observe the current point (an accepted step of the master's
    /// integrator), ẏ on the drive's piece held since the event at `piece`. A point the model
    /// cannot evaluate is not observed.
    pub fn observe_accepted(&mut self, piece: f64) {
        let t = self.time();
        let held = self.held_piece(piece);
        if let Ok((dy, _)) = self.derivative_on(&held, t, &self.y) {
            let mut s = self.statistics;
            self.observe(&mut s, &held.crane, &held.segment, t, &self.y, &dy);
            self.statistics = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_has_no_drift_over_a_million_steps() {
        let mut c = Clock::default();
        for _ in 0..1_000_000 {
            c.add(0.01);
        }
        assert_eq!(c.now(), 10_000.0);
        // Naive summation drifts by about 1.6e-7 s here; the compensated sum does not.
        let naive = (0..1_000_000).fold(0.0f64, |t, _| t + 0.01);
        assert!((naive - 10_000.0).abs() > 1e-8);
    }

    #[test]
    fn a_decaying_state_is_flushed_to_zero_not_subnormal() {
        let mut p = Params::default();
        p.gust.amplitude = 0.0;
        p.initial = [1e-300, 0.0, 1e-305, 1e-307, 0.0, 0.0, 0.0, 0.0];
        let mut sim = Simulation::new(p).unwrap();
        for _ in 0..1000 {
            sim.advance(0.01).unwrap();
            assert!(
                sim.state().iter().all(|v| !v.is_subnormal()),
                "{:?}",
                sim.state()
            );
        }
    }

    #[test]
    fn clock_is_exact_for_mixed_steps() {
        let mut c = Clock::default();
        let steps = [1e-4, 0.01, 0.3, 2.5e-3, 1.0 / 3.0];
        for _ in 0..200_000 {
            for h in steps {
                c.add(h);
            }
        }
        let exact = 200_000.0 * steps.iter().sum::<f64>();
        assert!((c.now() - exact).abs() <= 2.0 * f64::EPSILON * exact);
    }
}
