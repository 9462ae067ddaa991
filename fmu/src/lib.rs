//! `CraneAirship.fmu`: the crane–airship model library (`crane_model`) as an FMU through the
//! generic FMI 2.0 layer (`fmi2`). What is here is only the crane's: its variable table
//! ([`variables`]) and the glue between the layer and the model (initialisation, stepping,
//! saving state). Built as a cdylib, this crate is `CraneAirship.so`, exporting the fmi2 C
//! functions.

mod unload;
mod variables;

use std::path::PathBuf;

use fmi2::state::ByteWriter;
use fmi2::{
    ByteReader, ContinuousState, EnumerationType, EventUpdate, FmuModel, StepError, Variable,
};
use handles::unload::Resident;
use model_description::DefaultExperiment;

use crane_model::cdpm::Geometry;
use crane_model::control::limits::Limited;
use crane_model::control::stabiliser::{Counts, Memory, Sample, Saved};
use crane_model::control::Law;
use crane_model::hoist::Command;
use crane_model::params::{
    param, real_param, Domain, Tunability, CONTROL_LAW, DEFAULT_TOLERANCE, MOTION, PARAMS,
    TOLERANCE,
};
use crane_model::spatial::sampler::Sampler;
use crane_model::spatial::SpatialSimulation;
use crane_model::{
    needs_crane, Clock, Direction, Enumerated, Inputs, ModelError, Motion, Outputs, Params,
    Simulation, State, Statistics, Tangent,
};

/// The FMU's model: the parameters as set, the held inputs, and once initialised the running
/// simulation with a cache of its outputs.
#[derive(Clone, Debug)]
pub struct Crane {
    params: Params,
    inputs: Inputs,
    start_time: f64,
    sim: Option<Simulation>,
    /// The running spatial simulation instead, with motion = spatial (docs/spatial.md §7).
    spatial: Option<SpatialSimulation>,
    outputs: Option<Outputs>,
    /// Whether `outputs` holds the crane's cables too.
    crane_ready: bool,
    /// Whether the master set `solver.tolerance` itself: then a tolerance given to
    /// fmi2SetupExperiment does not replace it (docs/fmu.md, Behaviour).
    tolerance_set: bool,
    /// Model Exchange: the discrete state held since the last event update (docs/fmu.md, Model
    /// Exchange); `None` before the first (and always in Co-Simulation).
    event: Option<HeldEvent>,
}

/// What a Model Exchange event update fixed until the next: the time at which the drive's piece
/// was taken, and the next time event reported to the master.
#[derive(Clone, Copy, Debug, PartialEq)]
struct HeldEvent {
    piece: f64,
    next: Option<f64>,
}

/// The continuous states, in the model's order y = (x_A, x_C, θ, δ, ẋ_A, ẋ_C, θ̇, δ̇): a
/// velocity is both a state and the derivative of its position; the accelerations depend on
/// every state and, through τ and l̈, on every input (the outputs' feedthrough).
const VELOCITIES: [&str; 4] = ["airship.v", "cuboid.v", "cable.omega", "cable.deltaDot"];
const EVERY_STATE_AND_INPUT: &[&str] = &[
    "airship.x",
    "cuboid.x",
    "cable.theta",
    "cable.delta",
    "airship.v",
    "cuboid.v",
    "cable.omega",
    "cable.deltaDot",
    "in.FA",
    "in.FC",
    "in.Fgust",
    "in.hoistRate",
];
const STATES: [ContinuousState; 8] = [
    state("airship.x", VELOCITIES[0], &[VELOCITIES[0]]),
    state("cuboid.x", VELOCITIES[1], &[VELOCITIES[1]]),
    state("cable.theta", VELOCITIES[2], &[VELOCITIES[2]]),
    state("cable.delta", VELOCITIES[3], &[VELOCITIES[3]]),
    state(VELOCITIES[0], "airship.a", EVERY_STATE_AND_INPUT),
    state(VELOCITIES[1], "cuboid.a", EVERY_STATE_AND_INPUT),
    state(VELOCITIES[2], "cable.alpha", EVERY_STATE_AND_INPUT),
    state(VELOCITIES[3], "cable.deltaDdot", EVERY_STATE_AND_INPUT),
];

const fn state(
    name: &'static str,
    derivative: &'static str,
    depends_on: &'static [&'static str],
) -> ContinuousState {
    ContinuousState {
        name,
        derivative,
        depends_on,
    }
}

/// The states' nominal magnitudes (fmi2GetNominalsOfContinuousStates), in state order: the
/// order of the paper's gust response (tests/data/default_reduced.csv, peaks |x_A| 1.28 m,
/// |x_C| 0.32 m, |θ| 0.041 rad, |δ| 4.0e-5 1/m, |ẋ_A| 0.46 m/s, |ẋ_C| 0.17 m/s, |θ̇| 0.021
/// rad/s, |δ̇| 2.5e-5 1/(m.s)), so that a master's absolute tolerance (its relative tolerance
/// times the nominal) resolves each state alike; δ is five orders below the others.
pub const NOMINALS: [f64; 8] = [1.0, 0.3, 0.05, 4e-5, 0.5, 0.2, 0.02, 2.5e-5];

/// How close (relative to max(|t|, 1)) a master's event time must be to a control instant or a
/// drive switch to count as that time event: fmpy's `isclose` (1e-9) decides when it stops there.
const EVENT_SLACK: f64 = 1e-9;

/// A crane geometry in the FMU's resources replaces the built-in G1 (docs/crane-equations.md §2).
pub const GEOMETRY_FILES: [&str; 2] = ["geometry.toml", "geometry.json"];

impl Crane {
    /// Applies a parameter change: checked against every domain at once, passed to the running
    /// simulation if there is one (tunables), or making it be rebuilt (fixed, before the end of
    /// initialisation).
    fn change(
        &mut self,
        edit: impl FnOnce(&mut Params),
        tunability: Tunability,
    ) -> Result<(), String> {
        let mut p = self.params;
        edit(&mut p);
        p.validate().map_err(|e| e.to_string())?;
        match (&mut self.sim, tunability) {
            (Some(sim), Tunability::Tunable) => sim.set_params(p).map_err(|e| e.to_string())?,
            _ => self.sim = None,
        }
        match (&mut self.spatial, tunability) {
            (Some(sim), Tunability::Tunable) => sim.set_params(p).map_err(|e| e.to_string())?,
            _ => self.spatial = None,
        }
        self.params = p;
        self.outputs = None;
        Ok(())
    }

    fn set_input(&mut self, edit: impl FnOnce(&mut Inputs)) -> Result<(), String> {
        let mut i = self.inputs;
        edit(&mut i);
        i.check().map_err(|e| e.to_string())?;
        if let Some(sim) = &mut self.sim {
            sim.set_inputs(i).map_err(|e| e.to_string())?;
        }
        if let Some(sim) = &mut self.spatial {
            sim.set_inputs(i.spatial()).map_err(|e| e.to_string())?;
        }
        self.inputs = i;
        self.outputs = None;
        Ok(())
    }

    fn spatial_motion(&self) -> bool {
        self.params.spatial.motion == Motion::Spatial
    }

    /// The planar simulation, built from the parameters at the start time if it does not exist
    /// yet. With motion = spatial only Co-Simulation's stepping and outputs exist: what needs
    /// the planar simulation (Model Exchange, directional derivatives) is refused here.
    fn simulation(&mut self) -> Result<&mut Simulation, String> {
        if self.spatial_motion() {
            return Err(format!(
                "{MOTION} = spatial supports Co-Simulation stepping and outputs only: Model \
                 Exchange, directional derivatives and the hoist are planar in this release \
                 (docs/spatial.md §7)"
            ));
        }
        if self.sim.is_none() {
            let mut sim =
                Simulation::starting_at(self.params, self.start_time).map_err(|e| e.to_string())?;
            sim.set_inputs(self.inputs).map_err(|e| e.to_string())?;
            self.sim = Some(sim);
        }
        Ok(self.sim.as_mut().expect("built above"))
    }

    /// The spatial simulation (motion = spatial), built like [`Crane::simulation`].
    fn spatial_simulation(&mut self) -> Result<&mut SpatialSimulation, String> {
        if self.spatial.is_none() {
            let mut sim = SpatialSimulation::starting_at(self.params, self.start_time)
                .map_err(|e| e.to_string())?;
            sim.set_inputs(self.inputs.spatial())
                .map_err(|e| e.to_string())?;
            self.spatial = Some(sim);
        }
        Ok(self.spatial.as_mut().expect("built above"))
    }

    /// The outputs at the current time (valid after `prepare_outputs`).
    fn out(&self) -> Outputs {
        self.outputs.unwrap_or_default()
    }

    /// fmi2SetupExperiment's tolerance: it becomes `solver.tolerance` unless the master set that
    /// parameter itself; outside the parameter's range it is moved to the nearest bound (a
    /// tighter or looser request than the solver supports gets what it can). Returns what was
    /// done, for the log.
    fn apply_experiment_tolerance(&mut self, tolerance: f64) -> Result<String, String> {
        if self.tolerance_set {
            return Ok(format!(
                "experiment tolerance {tolerance:e} ignored: {TOLERANCE} = {:e} was set explicitly",
                self.params.solver.tolerance
            ));
        }
        let (row, real) = param(TOLERANCE)
            .zip(real_param(TOLERANCE))
            .ok_or_else(|| format!("{TOLERANCE} is not a real parameter"))?;
        let used = match real.domain {
            Domain::Range(lo, hi) => tolerance.clamp(lo, hi),
            _ => tolerance,
        };
        self.change(|p| (real.set)(p, used), row.tunability)?;
        Ok(if used == tolerance {
            format!("experiment tolerance {tolerance:e} used as {TOLERANCE}")
        } else {
            format!(
                "experiment tolerance {tolerance:e} is outside the range of {TOLERANCE}: \
                 {used:e} used"
            )
        })
    }
}

/// The model's enumerations (declared once, in crane_model::enumeration) as FMI types: a
/// compile-time constant, so nothing is built at run time and nothing is left at unload.
fn enumerations() -> &'static [EnumerationType] {
    const ALL: [crane_model::EnumInfo; N] = crane_model::enumeration::all();
    const N: usize = crane_model::enumeration::all().len();
    static TYPES: [EnumerationType; N] = {
        let mut t: [EnumerationType; N] = [("", "", &[]); N];
        let mut i = 0;
        while i < N {
            t[i] = (ALL[i].type_name, ALL[i].description, ALL[i].items);
            i += 1;
        }
        t
    };
    &TYPES
}

impl FmuModel for Crane {
    const MODEL_NAME: &'static str = "CraneAirship";
    const STATE_MAGIC: [u8; 8] = *b"CRANEFMU";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");
    const DESCRIPTION: &'static str = "CHAYA-SC airship on-board crane: planar airship, crane cuboid, \
        heavy flexible cable and load with the PD stabiliser and a Ricker gust (Guesmi, Azouz and Neji, \
        Design of an Airship On-Board Crane, Aerospace 2023)";
    const AUTHOR: &'static str = "CHAYA-SC simulation team";
    /// 8: the spatial simulation's sampled law (whether it has one; its held sample, counters and
    /// instants), after its statistics. 7: the spatial simulation's run statistics (all of them, in the planar order) in place of
    /// its swing peak. 6: motion = spatial: the y inputs and the spatial simulation (clock and 16
    /// states), after everything else; the rows from `motion` on. 5: Model Exchange's held event (the drive piece's time and the next time event reported),
    /// after everything else. 4: the run statistics (stats.band, and the statistics after the sampled law's state).
    /// 3: the stabilisers (their parameters, from ctrl.law on, and the sampled law's held
    /// sample, counters and instants). 2: the hoist (its parameters, whether hoist.target and
    /// hoist.speed were set, the rate input, the drive's origin and command). 1: the release
    /// before hoisting.
    const STATE_LAYOUT: u32 = 8;
    /// The release before hoisting (layout 1): its states load, with the hoist at rest at
    /// cable.length (fmu/tests/data/state_layout1.bin, fmu/tests/fmu_state.rs). The release
    /// before Model Exchange (layout 4; its GUID was the table's alone): its Co-Simulation
    /// states load, with no held event. The release before the spatial model (layout 5): its
    /// states load, planar. The release before the 3-D statistics (layout 6): its spatial
    /// states load with the statistics other than stats.swingPeak started anew at the restored
    /// instant.
    const EARLIER_STATES: &'static [&'static str] = &[
        "{1f885eb0-49fa-7cff-f69b-dda3b5888edc}",
        "{dd127fa1-a3ef-d671-5073-72b9b4904e66}",
        "{7d10c67d-3016-4dea-133e-f3b65c6c8134}",
        "{40b13538-f575-8eff-2941-1556e0dfeb10}",
    ];
    const LICENSE: &'static str = "MIT OR Apache-2.0";

    fn table() -> &'static [Variable<Crane>] {
        variables::table()
    }

    fn enumerations() -> &'static [EnumerationType] {
        enumerations()
    }

    fn default_experiment() -> DefaultExperiment {
        // The paper's scenario.
        DefaultExperiment {
            start_time: Some(0.0),
            stop_time: Some(100.0),
            // The solver's default (docs/solver.md): what the reference data are met with.
            tolerance: Some(DEFAULT_TOLERANCE),
            step_size: Some(0.01),
        }
    }

    fn instantiate(resources: Option<PathBuf>) -> Result<Crane, String> {
        let mut params = Params::default();
        if let Some(dir) = resources {
            if let Some(file) = GEOMETRY_FILES
                .iter()
                .map(|f| dir.join(f))
                .find(|p| p.is_file())
            {
                params.crane.geometry = Geometry::read(&file)?;
            }
        }
        Ok(Crane {
            params,
            inputs: Inputs::default(),
            start_time: 0.0,
            sim: None,
            spatial: None,
            outputs: None,
            crane_ready: false,
            tolerance_set: false,
            event: None,
        })
    }

    fn setup_experiment(
        &mut self,
        start_time: f64,
        tolerance: Option<f64>,
    ) -> Result<Option<String>, String> {
        let note = tolerance
            .map(|t| self.apply_experiment_tolerance(t))
            .transpose()?;
        self.start_time = start_time;
        self.sim = None;
        self.spatial = None;
        self.outputs = None;
        Ok(note)
    }

    /// The master set `solver.tolerance` itself (before or after fmi2SetupExperiment): its
    /// value then wins over the experiment's tolerance.
    fn variable_set(&mut self, name: &str) {
        if name == TOLERANCE {
            self.tolerance_set = true;
        }
    }

    fn exit_initialization(&mut self) -> Result<(), String> {
        self.prepare_outputs("")
    }

    /// The planar outputs at the first read after a change; the crane's cables (≈ 5 µs) only
    /// when one of their outputs is read.
    fn prepare_outputs(&mut self, name: &str) -> Result<(), String> {
        if self.spatial_motion() {
            if self.outputs.is_none() {
                let o = self.spatial_simulation()?.outputs();
                self.outputs = Some(o.map_err(|e| e.to_string())?);
                self.crane_ready = false;
            }
            if !self.crane_ready && needs_crane(name) {
                if let Some(o) = self.outputs.as_mut() {
                    *o = o.with_crane(&self.params);
                    self.crane_ready = true;
                }
            }
            return Ok(());
        }
        if self.outputs.is_none() {
            let event = self.event;
            let sim = self.simulation()?;
            let o = match event {
                // Model Exchange: on the piece the derivatives use.
                Some(e) => sim.planar_outputs_held(e.piece),
                None => sim.planar_outputs(),
            }
            .map_err(|e| e.to_string())?;
            self.outputs = Some(o);
            self.crane_ready = false;
        }
        if !self.crane_ready && needs_crane(name) {
            // The simulation exists: the planar outputs above came from it.
            if let (Some(sim), Some(o)) = (self.sim.as_ref(), self.outputs.as_mut()) {
                *o = o.with_crane(sim.model().params());
                self.crane_ready = true;
            }
        }
        Ok(())
    }

    fn time(&self) -> f64 {
        match (&self.sim, &self.spatial) {
            (Some(s), _) => s.time(),
            (_, Some(s)) => s.time(),
            _ => self.start_time,
        }
    }

    fn do_step(&mut self, h: f64) -> Result<(), StepError> {
        let done = if self.spatial_motion() {
            self.spatial_simulation()?.advance(h)
        } else {
            self.simulation()?.advance(h)
        };
        done.map_err(|e| match e {
            // The work cap refuses the step before it changes anything (docs/solver.md): a
            // smaller step may succeed from the same point.
            ModelError::WorkCap { .. } => StepError::Discard(e.to_string()),
            _ => StepError::Error(e.to_string()),
        })?;
        self.outputs = None;
        Ok(())
    }

    const MODEL_EXCHANGE: bool = true;
    const STATES: &'static [ContinuousState] = &STATES;

    fn set_time(&mut self, t: f64) -> Result<(), String> {
        self.simulation()?.set_time(t).map_err(|e| e.to_string())?;
        self.outputs = None;
        Ok(())
    }

    fn continuous_states(&mut self, x: &mut [f64]) -> Result<(), String> {
        x.copy_from_slice(self.simulation()?.state().as_slice());
        Ok(())
    }

    fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), String> {
        self.simulation()?
            .set_state(State::from_column_slice(x))
            .map_err(|e| e.to_string())?;
        self.outputs = None;
        Ok(())
    }

    fn derivatives(&mut self, dx: &mut [f64]) -> Result<(), String> {
        let event = self.event;
        let sim = self.simulation()?;
        let piece = event.map_or(sim.time(), |e| e.piece);
        let (dy, _) = sim.derivative_held(piece).map_err(|e| e.to_string())?;
        dx.copy_from_slice(dy.as_slice());
        Ok(())
    }

    fn nominals(&self, out: &mut [f64]) {
        out.copy_from_slice(&NOMINALS);
    }

    /// The drive's piece in force now and a sampled law's sample if an instant is due; the next
    /// time event (docs/fmu.md, Model Exchange). The states do not jump.
    fn event_update(&mut self) -> Result<EventUpdate, String> {
        let sim = self.simulation()?;
        let slack = EVENT_SLACK * sim.time().abs().max(1.0);
        let (piece, next) = sim.event_update(slack).map_err(|e| e.to_string())?;
        self.event = Some(HeldEvent { piece, next });
        self.outputs = None;
        Ok(EventUpdate {
            next_time_event: next,
            ..EventUpdate::default()
        })
    }

    /// The run statistics observe the accepted point. An event is asked for only when the time
    /// event the master knows is no longer the next one (a hoisting rate or a tunable parameter
    /// set since re-planned the drive).
    fn completed_integrator_step(&mut self) -> Result<(bool, bool), String> {
        let event = self.event;
        let sim = self.simulation()?;
        let piece = event.map_or(sim.time(), |e| e.piece);
        sim.observe_accepted(piece);
        let stale = event.is_some_and(|e| sim.next_time_event(e.piece) != e.next);
        self.outputs = None;
        Ok((stale, false))
    }

    const PROVIDES_DIRECTIONAL_DERIVATIVE: bool = true;

    /// Exact directional derivatives by forward-mode AD of the model's right-hand side
    /// (docs/derivatives.md), at the current time, states and inputs; in Model Exchange on the
    /// drive's piece the derivatives use. The layer has checked the value references' roles.
    fn directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        out: &mut [f64],
    ) -> Result<(), String> {
        let roles = roles();
        let role = |vr: u32| {
            roles
                .get(vr as usize)
                .copied()
                .flatten()
                .ok_or_else(|| format!("no Real variable has value reference {vr}"))
        };
        let mut d = Direction::default();
        for (&vr, &s) in knowns.iter().zip(seed) {
            match role(vr)? {
                (_, Role::State(k)) => d.y[k] += s,
                (_, Role::Input(Some(component))) => *component(&mut d) += s,
                // in.hoistRate: a command the drive follows with bounded acceleration, no
                // instantaneous effect on ẏ or on any smooth output (docs/derivatives.md).
                (_, Role::Input(None)) => {}
                (name, _) => return Err(format!("{name} (vr {vr}) is not a state or an input")),
            }
        }
        // Every unknown is checked before any work.
        for &vr in unknowns {
            if let (name, Role::Refused(why)) = role(vr)? {
                return Err(format!("no directional derivative of {name}: {why}"));
            }
        }
        let event = self.event;
        let sim = self.simulation()?;
        let tangent = match event {
            Some(e) => sim.tangent_held(e.piece, &d),
            None => sim.tangent(&d),
        }
        .map_err(|e| e.to_string())?;
        for (o, &vr) in out.iter_mut().zip(unknowns) {
            *o = match role(vr)?.1 {
                Role::State(k) => d.y[k],
                Role::Derivative(k) => tangent.dy[k],
                Role::Output(of) => of(&tangent),
                Role::Constant | Role::Input(_) | Role::Refused(_) => 0.0,
            };
        }
        Ok(())
    }

    fn save(&self, out: &mut Vec<u8>) {
        let p = &self.params;
        // Every parameter of the table, in its order, as a number (an integer, 0/1 or an
        // enumeration code for the others).
        for row in PARAMS {
            out.put_f64(row.get_number(p));
        }
        // All eight drum radii: a geometry file may give them unequal (cdpm.drumRadius is one).
        for r in p.crane.geometry.drum_radius {
            out.put_f64(r);
        }
        out.put_u8(p.load_inertia.is_some() as u8);
        out.put_f64(p.load_inertia.unwrap_or(0.0));
        // Whether hoist.target and hoist.speed were set (else they follow cable.length and
        // hoist.vMax).
        out.put_u8(p.hoist.target.is_some() as u8);
        out.put_u8(p.hoist.speed.is_some() as u8);
        for v in [
            self.inputs.fa,
            self.inputs.fc,
            self.inputs.fgust,
            self.inputs.hoist_rate,
            self.start_time,
        ] {
            out.put_f64(v);
        }
        out.put_u8(self.tolerance_set as u8);
        match &self.sim {
            None => out.put_u8(0),
            Some(sim) => {
                out.put_u8(1);
                write_clock_and_state(sim.clock(), sim.state().iter(), out);
                out.put_f64(sim.next_step());
                // The drive: where its command was issued, and the command (the profile
                // follows from them exactly).
                let (t, l, v, cmd) = sim.drive().origin();
                for x in [t, l, v] {
                    out.put_f64(x);
                }
                let (kind, value, speed) = match cmd {
                    Command::Target(x) => (0, x, 0.0),
                    Command::Rate(r) => (1, r, 0.0),
                    Command::TargetAt(x, speed) => (2, x, speed),
                };
                out.put_u8(kind);
                out.put_f64(value);
                out.put_f64(speed);
                // The sampled law: what it holds and when it samples next (its design follows
                // from the parameters).
                let st = sim.stabiliser().saved();
                let x = &st.sample;
                for v in [x.demand, x.limited.force, x.stroke_use, st.origin] {
                    out.put_f64(v);
                }
                for b in [x.limited.guarded, x.limited.saturated] {
                    out.put_u8(b as u8);
                }
                out.put_u8(x.active.code() as u8);
                out.put_f64(f64::from(x.iterations));
                let c = &st.counts;
                for n in [st.next, c.updates, c.saturated, c.guarded, c.fallbacks] {
                    out.put_f64(n as f64);
                }
                // The MPC's disturbance estimator: its last instant, if any.
                out.put_u8(st.memory.is_some() as u8);
                let m = st.memory.unwrap_or(Memory {
                    k: 0,
                    e: [0.0; 8],
                    force: 0.0,
                    estimate: 0.0,
                    slope: 0.0,
                });
                out.put_f64(m.k as f64);
                for v in m.e.iter().chain(&[m.force, m.estimate, m.slope]) {
                    out.put_f64(*v);
                }
                write_statistics(sim.statistics(), out);
            }
        }
        write_event(self.event, out);
        write_spatial(&self.inputs, self.spatial.as_ref(), out);
    }

    fn load(&mut self, layout: u32, r: &mut ByteReader) -> Result<(), String> {
        // Layout 1 knew neither the hoist's parameters (the rows from cable.stored on, appended
        // to the table) nor its flags, rate input and drive: those keep their defaults, the
        // hoist at rest at cable.length. Layout 2 knew no stabiliser (the rows from ctrl.law on):
        // the PD law, as it was then. Layout 3 knew no run statistics (stats.band, the last
        // row): they start empty at the restored time.
        let hoisting = layout >= 2;
        let stabilisers = layout >= 3;
        let statistics = layout >= 4;
        let model_exchange = layout >= 5;
        let spatial = layout >= 6;
        let first_new = |name: &str| {
            PARAMS
                .iter()
                .position(|row| row.name == name)
                .unwrap_or(PARAMS.len())
        };
        let rows = match layout {
            1 => first_new("cable.stored"),
            2 => first_new(CONTROL_LAW),
            3 => first_new(STATS_BAND),
            4 | 5 => first_new(MOTION),
            _ => PARAMS.len(),
        };
        // The geometry's points come from this instance's resources, the rest from the state.
        let mut p = Params {
            crane: self.params.crane,
            ..Params::default()
        };
        for row in &PARAMS[..rows] {
            row.set_number(&mut p, r.f64()?)
                .map_err(|e| format!("serialized state: {e}"))?;
        }
        for k in 0..8 {
            p.crane.geometry.drum_radius[k] = r.f64()?;
        }
        let has_inertia = r.u8()?;
        let inertia = r.f64()?;
        p.load_inertia = match has_inertia {
            0 => None,
            1 => Some(inertia),
            b => return Err(format!("serialized state: bad load.I flag {b}")),
        };
        let flags = [
            (&mut p.hoist.target, "hoist.target"),
            (&mut p.hoist.speed, "hoist.speed"),
        ];
        for (flag, name) in flags.into_iter().filter(|_| hoisting) {
            match r.u8()? {
                0 => *flag = None,
                1 => {}
                b => return Err(format!("serialized state: bad {name} flag {b}")),
            }
        }
        p.validate().map_err(|e| format!("serialized state: {e}"))?;
        let mut inputs = Inputs {
            fa: r.f64()?,
            fc: r.f64()?,
            fgust: r.f64()?,
            hoist_rate: if hoisting { r.f64()? } else { 0.0 },
            ..Inputs::default()
        };
        let start_time = r.f64()?;
        if !start_time.is_finite() {
            return Err("serialized state: start time is not finite".into());
        }
        let tolerance_set = match r.u8()? {
            0 => false,
            1 => true,
            b => return Err(format!("serialized state: bad Boolean {b}")),
        };
        let sim = match r.u8()? {
            0 => None,
            1 => {
                let (hi, lo) = (r.f64()?, r.f64()?);
                // The compensation term is a rounding error of the sum, never larger than it.
                if !(hi.is_finite() && lo.is_finite() && lo.abs() <= 1e-12 * hi.abs().max(1.0)) {
                    return Err(format!(
                        "serialized state: clock parts {hi}, {lo} are inconsistent"
                    ));
                }
                let clock = Clock::from_parts(hi, lo);
                let mut y = State::zeros();
                for k in 0..8 {
                    y[k] = r.f64()?;
                }
                let step = r.f64()?;
                let mut sim = Simulation::starting_at(p, clock.now())
                    .map_err(|e| format!("serialized state: {e}"))?;
                sim.set_inputs(inputs)
                    .map_err(|e| format!("serialized state: {e}"))?;
                sim.restore(clock, y, step)
                    .map_err(|e| format!("serialized state: {e}"))?;
                if hoisting {
                    let (t, l, v) = (r.f64()?, r.f64()?, r.f64()?);
                    let cmd = match (r.u8()?, r.f64()?, r.f64()?) {
                        (0, x, _) => Command::Target(x),
                        (1, x, _) => Command::Rate(x),
                        (2, x, speed) => Command::TargetAt(x, speed),
                        (b, ..) => return Err(format!("serialized state: bad hoist command {b}")),
                    };
                    sim.restore_drive((t, l, v, cmd))
                        .map_err(|e| format!("serialized state: {e}"))?;
                }
                if stabilisers {
                    let saved = read_stabiliser(r)?;
                    sim.restore_stabiliser(saved)
                        .map_err(|e| format!("serialized state: {e}"))?;
                }
                sim.restore_statistics(if statistics {
                    read_statistics(r)?
                } else {
                    Statistics::empty(clock.now())
                });
                Some(sim)
            }
            b => return Err(format!("serialized state: bad simulation flag {b}")),
        };
        inputs
            .check()
            .map_err(|e| format!("serialized state: {e}"))?;
        let event = if model_exchange { read_event(r)? } else { None };
        let spatial_sim = if spatial {
            read_spatial(r, layout, &p, &mut inputs)?
        } else {
            None
        };
        let planar = p.spatial.motion == Motion::Planar;
        if (planar && spatial_sim.is_some()) || (!planar && sim.is_some()) {
            return Err("serialized state: its simulation is not of its motion".into());
        }
        *self = Crane {
            params: p,
            inputs,
            start_time,
            sim,
            spatial: spatial_sim,
            outputs: None,
            crane_ready: false,
            tolerance_set,
            event,
        };
        Ok(())
    }
}

/// What a Real variable is to a directional derivative (docs/fmu.md, Directional derivatives).
#[derive(Clone, Copy)]
enum Role {
    /// State k: a known (a component of the direction) or an unknown (the direction's own
    /// component); the velocities are also the positions' derivatives, the same number.
    State(usize),
    /// The derivative of state k that is not a state (the accelerations): ẏ's tangent.
    Derivative(usize),
    /// An input: its component of the direction, or none (in.hoistRate).
    Input(Option<fn(&mut Direction) -> &mut f64>),
    /// A smooth output: its tangent.
    Output(fn(&Tangent) -> f64),
    /// A function of time alone (the drive's polynomial piece; l̈ of in.hoistRate is a step).
    Constant,
    /// Not differentiable, with the reason.
    Refused(&'static str),
}

/// Every Real variable's name and [`Role`], indexed by value reference (the table's are dense:
/// fmu/value_references.txt), built once from the table.
fn roles() -> &'static [Option<(&'static str, Role)>] {
    ROLES.get()
}

/// Built from the variable table at the first directional derivative; freed with it at unload
/// (crate::unload).
static ROLES: Resident<Vec<Option<(&'static str, Role)>>> = Resident::new(|| {
    let mut roles = Vec::new();
    let output = |of: fn(&Tangent) -> f64| Role::Output(of);
    Crane::table()
        .iter()
        .filter(|v| matches!(v.value, fmi2::Value::Real { .. }))
        .map(|v| {
            let name = v.name;
            let role = if let Some(k) = STATES.iter().position(|s| s.name == name) {
                Role::State(k)
            } else if let Some(k) = STATES.iter().position(|s| s.derivative == name) {
                Role::Derivative(k)
            } else {
                match name {
                    "in.FA" => Role::Input(Some(|d| &mut d.fa)),
                    "in.FC" => Role::Input(Some(|d| &mut d.fc)),
                    "in.Fgust" => Role::Input(Some(|d| &mut d.fgust)),
                    "in.hoistRate" => Role::Input(None),
                    "force.FA" => output(|t| t.forces.fa),
                    "force.FC" => output(|t| t.forces.fc),
                    "force.gust" => output(|t| t.forces.gust),
                    "energy.T" => output(|t| t.kinetic),
                    "energy.V" => output(|t| t.potential),
                    "momentum.pA" => output(|t| t.p_a),
                    "momentum.pC" => output(|t| t.p_c),
                    "load.x" => output(|t| t.load_x),
                    "load.z" => output(|t| t.load_z),
                    "cable.tip" => output(|t| t.tip),
                    "cable.tension" => output(|t| t.cable_tension),
                    "hoist.force" => output(|t| t.hoist_force),
                    "hoist.power" => output(|t| t.hoist_power),
                    "cable.l" | "cable.lDot" | "cable.lDdot" | "cuboid.mass" => Role::Constant,
                    _ if name.starts_with("winch[") || name.starts_with("cdpm.") => Role::Refused(
                        "the crane's tension distribution is an optimisation with \
                                 active-set switches, not a smooth function of the states",
                    ),
                    _ => Role::Refused(
                        "it is not a function of the current states and inputs (a \
                             parameter, a held sample, a counter or a run statistic)",
                    ),
                }
            };
            (v.value_reference as usize, (name, role))
        })
        .for_each(|(vr, entry)| {
            if roles.len() <= vr {
                roles.resize(vr + 1, None);
            }
            roles[vr] = Some(entry);
        });
    roles
});

/// The bytes [`write_event`] writes (layout 5).
#[cfg(test)]
const EVENT_BYTES: usize = 2 * (1 + 8);

/// Layout 6: the y inputs, then the spatial simulation if one runs (its clock, y and, from
/// layout 7, its run statistics; its model follows from the parameters).
fn write_spatial(inputs: &Inputs, sim: Option<&SpatialSimulation>, out: &mut Vec<u8>) {
    for v in [inputs.fa_y, inputs.fc_y, inputs.fgust_y] {
        out.put_f64(v);
    }
    match sim {
        None => out.put_u8(0),
        Some(sim) => {
            out.put_u8(1);
            write_clock_and_state(sim.clock(), sim.state().iter(), out);
            write_statistics(sim.statistics(), out);
            write_sampler(sim.sampler(), sim.counts(), out);
        }
    }
}

/// The 3-D control counters and sampled law (layout 8): the counters (they run on across
/// switches of the law), then a flag and the sampler's held sample and instants.
fn write_sampler(sampler: Option<&Sampler>, counts: Counts, out: &mut Vec<u8>) {
    for n in [counts.updates, counts.saturated, counts.guarded] {
        out.put_f64(n as f64);
    }
    let Some(s) = sampler else {
        out.put_u8(0);
        return;
    };
    out.put_u8(1);
    let x = &s.sample;
    for v in x.demand.iter().chain(&x.limited.force) {
        out.put_f64(*v);
    }
    out.put_f64(x.stroke_use);
    out.put_f64(s.origin);
    for b in [x.limited.guarded, x.limited.saturated] {
        out.put_u8(b as u8);
    }
    out.put_f64(s.next as f64);
}

fn read_sampler(r: &mut ByteReader) -> Result<(Option<Sampler>, Counts), String> {
    let counts = Counts {
        updates: count(r.f64()?, "ctrl.updates")?,
        saturated: count(r.f64()?, "ctrl.saturations")?,
        guarded: count(r.f64()?, "ctrl.guardings")?,
        fallbacks: 0,
    };
    match r.u8()? {
        0 => return Ok((None, counts)),
        1 => {}
        b => return Err(format!("serialized state: bad sampled-law flag {b}")),
    }
    let mut s = Sampler::default();
    let x = &mut s.sample;
    for v in x.demand.iter_mut().chain(x.limited.force.iter_mut()) {
        *v = r.f64()?;
    }
    x.stroke_use = r.f64()?;
    s.origin = r.f64()?;
    x.limited.guarded = flag(r.u8()?, "ctrl.guarded")?;
    x.limited.saturated = flag(r.u8()?, "ctrl.saturated")?;
    s.next = count(r.f64()?, "control instant")?;
    Ok((Some(s), counts))
}

fn read_spatial(
    r: &mut ByteReader,
    layout: u32,
    p: &Params,
    inputs: &mut Inputs,
) -> Result<Option<SpatialSimulation>, String> {
    inputs.fa_y = r.f64()?;
    inputs.fc_y = r.f64()?;
    inputs.fgust_y = r.f64()?;
    inputs
        .check()
        .map_err(|e| format!("serialized state: {e}"))?;
    match r.u8()? {
        0 => Ok(None),
        1 => {
            let clock = read_clock(r)?;
            let mut y = crane_model::spatial::State16::zeros();
            for v in y.iter_mut() {
                *v = r.f64()?;
            }
            let mut sim = SpatialSimulation::starting_at(*p, clock.now())
                .map_err(|e| format!("serialized state: {e}"))?;
            sim.set_inputs(inputs.spatial())
                .map_err(|e| format!("serialized state: {e}"))?;
            if layout >= 7 {
                let stats = read_statistics(r)?;
                sim.restore(clock, y, stats)
                    .map_err(|e| format!("serialized state: {e}"))?;
                // Layouts 6 and 7 had no sampled law in 3-D (only the PD law ran there).
                if layout >= 8 {
                    let (saved, counts) = read_sampler(r)?;
                    sim.restore_sampler(saved, counts)
                        .map_err(|e| format!("serialized state: {e}"))?;
                }
            } else {
                // Layout 6 saved the swing peak alone: the rest starts anew.
                let swing_peak = r.f64()?;
                let stats = *sim.statistics();
                sim.restore(clock, y, stats)
                    .and_then(|()| sim.restart_statistics(swing_peak))
                    .map_err(|e| format!("serialized state: {e}"))?;
            }
            Ok(Some(sim))
        }
        b => Err(format!("serialized state: bad spatial simulation flag {b}")),
    }
}

/// A running simulation's clock (its two parts) and state vector, as both motions save them.
fn write_clock_and_state<'a>(clock: Clock, y: impl Iterator<Item = &'a f64>, out: &mut Vec<u8>) {
    let (hi, lo) = clock.parts();
    out.put_f64(hi);
    out.put_f64(lo);
    for v in y {
        out.put_f64(*v);
    }
}

/// A clock's two parts, checked as the planar simulation's are.
fn read_clock(r: &mut ByteReader) -> Result<Clock, String> {
    let (hi, lo) = (r.f64()?, r.f64()?);
    if !(hi.is_finite() && lo.is_finite() && lo.abs() <= 1e-12 * hi.abs().max(1.0)) {
        return Err(format!(
            "serialized state: clock parts {hi}, {lo} are inconsistent"
        ));
    }
    Ok(Clock::from_parts(hi, lo))
}

/// Model Exchange's held event (layout 5): a flag and the piece's time, a flag and the next time
/// event (0.0 where a flag is clear).
fn write_event(event: Option<HeldEvent>, out: &mut Vec<u8>) {
    out.put_u8(event.is_some() as u8);
    out.put_f64(event.map_or(0.0, |e| e.piece));
    let next = event.and_then(|e| e.next);
    out.put_u8(next.is_some() as u8);
    out.put_f64(next.unwrap_or(0.0));
}

fn read_event(r: &mut ByteReader) -> Result<Option<HeldEvent>, String> {
    let mut flag_and_time = |name: &str| -> Result<Option<f64>, String> {
        let (flag, t) = (r.u8()?, r.f64()?);
        match flag {
            0 => Ok(None),
            1 if t.is_finite() => Ok(Some(t)),
            _ => Err(format!("serialized state: bad {name} ({flag}, {t})")),
        }
    };
    let piece = flag_and_time("event time")?;
    let next = flag_and_time("next time event")?;
    match piece {
        Some(piece) => Ok(Some(HeldEvent { piece, next })),
        None if next.is_none() => Ok(None),
        None => Err("serialized state: a next time event without an event".into()),
    }
}

/// A saved Boolean: 0 or 1.
fn flag(b: u8, name: &str) -> Result<bool, String> {
    match b {
        0 => Ok(false),
        1 => Ok(true),
        b => Err(format!("serialized state: bad {name} flag {b}")),
    }
}

/// A saved counter: a whole number below 2^53, saved as a double.
fn count(v: f64, name: &str) -> Result<u64, String> {
    if v.fract() == 0.0 && (0.0..9.0e15).contains(&v) {
        Ok(v as u64)
    } else {
        Err(format!("serialized state: bad {name} {v}"))
    }
}

/// The sampled law's saved part (layout 3), in the order `save` writes it.
fn read_stabiliser(r: &mut ByteReader) -> Result<Saved, String> {
    let (demand, force, stroke_use, origin) = (r.f64()?, r.f64()?, r.f64()?, r.f64()?);
    let guarded = flag(r.u8()?, "ctrl.guarded")?;
    let saturated = flag(r.u8()?, "ctrl.saturated")?;
    let code = r.u8()?;
    let active = Law::from_code(i32::from(code))
        .ok_or_else(|| format!("serialized state: bad ctrl.active code {code}"))?;
    let iterations = count(r.f64()?, "ctrl.mpcIterations")?;
    let next = count(r.f64()?, "control instant")?;
    let counts = Counts {
        updates: count(r.f64()?, "ctrl.updates")?,
        saturated: count(r.f64()?, "ctrl.saturations")?,
        guarded: count(r.f64()?, "ctrl.guardings")?,
        fallbacks: count(r.f64()?, "ctrl.fallbacks")?,
    };
    let has_memory = flag(r.u8()?, "estimator")?;
    let k = count(r.f64()?, "estimator instant")?;
    let mut e = [0.0; 8];
    for v in e.iter_mut() {
        *v = r.f64()?;
    }
    let (applied, estimate, slope) = (r.f64()?, r.f64()?, r.f64()?);
    let memory = has_memory.then_some(Memory {
        k,
        e,
        force: applied,
        estimate,
        slope,
    });
    Ok(Saved {
        memory,
        sample: Sample {
            demand,
            limited: Limited {
                force,
                guarded,
                saturated,
            },
            active,
            stroke_use,
            iterations: u32::try_from(iterations).unwrap_or(u32::MAX),
        },
        counts,
        origin,
        next,
    })
}

/// The parameter layout 4 added (the last row of the table).
const STATS_BAND: &str = "stats.band";

/// The run statistics (layout 4), in the order [`read_statistics`] reads them.
fn write_statistics(s: &Statistics, out: &mut Vec<u8>) {
    for v in [
        s.theta_peak,
        s.delta_peak,
        s.xa_peak,
        s.xc_peak,
        s.fa_peak,
        s.fc_peak,
        s.stroke_use_peak,
        s.settling_time,
        s.last_time,
        s.last_theta,
        s.margin_min,
        s.tension_min,
        f64::from(s.status_worst),
        s.tension_samples as f64,
        s.next_tension,
    ] {
        out.put_f64(v);
    }
    out.put_u8(s.not_ok as u8);
}

fn read_statistics(r: &mut ByteReader) -> Result<Statistics, String> {
    let mut v = [0.0; 15];
    for x in &mut v {
        *x = r.f64()?;
    }
    let [theta_peak, delta_peak, xa_peak, xc_peak, fa_peak, fc_peak, stroke_use_peak, settling_time, last_time, last_theta, margin_min, tension_min, status, samples, next_tension] =
        v;
    let bad = |name: &str, x: f64| Err(format!("serialized state: bad statistics {name} {x}"));
    for (name, x) in [
        ("peak", theta_peak),
        ("peak", delta_peak),
        ("peak", xa_peak),
        ("peak", xc_peak),
        ("peak", fa_peak),
        ("peak", fc_peak),
        ("peak", stroke_use_peak),
    ] {
        if !(x.is_finite() && x >= 0.0) {
            return bad(name, x);
        }
    }
    // NaN before the first observation or sample; never infinite.
    for (name, x) in [
        ("settling time", settling_time),
        ("next tension sample", next_tension),
    ] {
        if !x.is_finite() {
            return bad(name, x);
        }
    }
    for (name, x) in [
        ("last time", last_time),
        ("last theta", last_theta),
        ("margin", margin_min),
        ("tension", tension_min),
    ] {
        if x.is_infinite() {
            return bad(name, x);
        }
    }
    let (lo, hi) = crane_model::cdpm::TensionStatus::INFO.code_range();
    if !(status.fract() == 0.0 && (f64::from(lo)..=f64::from(hi)).contains(&status)) {
        return bad("status", status);
    }
    if !(samples.fract() == 0.0 && (0.0..9.0e15).contains(&samples)) {
        return bad("samples", samples);
    }
    let not_ok = match r.u8()? {
        0 => false,
        1 => true,
        b => return Err(format!("serialized state: bad statistics flag {b}")),
    };
    Ok(Statistics {
        theta_peak,
        delta_peak,
        xa_peak,
        xc_peak,
        fa_peak,
        fc_peak,
        stroke_use_peak,
        settling_time,
        last_time,
        last_theta,
        margin_min,
        tension_min,
        status_worst: status as i32,
        not_ok,
        tension_samples: samples as u64,
        next_tension,
    })
}

fmi2::export_fmi2!(Crane);
fmi3::export_fmi3!(Crane, register = include_str!("../value_references.txt"));

#[cfg(test)]
mod tests {
    use super::*;

    /// The XML's enumeration types are the model's declarations.
    #[test]
    fn enumeration_types_are_the_models() {
        let types = enumerations();
        assert_eq!(types.len(), 6);
        for (t, e) in types.iter().zip(crane_model::enumeration::all()) {
            assert_eq!((t.0, t.2), (e.type_name, e.items));
        }
    }

    /// Whether solver.tolerance was set explicitly survives a saved state, so a restored
    /// instance still refuses the experiment's tolerance.
    #[test]
    fn the_explicit_tolerance_flag_is_part_of_the_state() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params.solver.tolerance = 1e-8;
        a.variable_set(TOLERANCE);
        let mut bytes = Vec::new();
        a.save(&mut bytes);
        let mut b = Crane::instantiate(None).unwrap();
        b.load(Crane::STATE_LAYOUT, &mut ByteReader::new(&bytes))
            .unwrap();
        let note = b.setup_experiment(0.0, Some(1e-6)).unwrap().unwrap();
        assert!(note.contains("ignored"), "{note}");
        assert_eq!(b.params.solver.tolerance, 1e-8);
        let mut c = Crane::instantiate(None).unwrap();
        c.setup_experiment(0.0, Some(1e-6)).unwrap();
        assert_eq!(c.params.solver.tolerance, 1e-6);
        c.setup_experiment(0.0, Some(1.0)).unwrap();
        assert_eq!(
            c.params.solver.tolerance, 1e-3,
            "moved to the range's bound"
        );
    }

    /// A layout-3 payload (no stats.band row, no statistics) loads with the statistics empty
    /// at the restored time and the band at its default; the run goes on as before.
    /// A planar instance's state as layout 5 wrote it: layout 6 without the rows from `motion`
    /// on and without the spatial section at the end (the y inputs and a 0 flag).
    fn layout_5(c: &Crane) -> Vec<u8> {
        let mut bytes = Vec::new();
        c.save(&mut bytes);
        assert!(c.spatial.is_none());
        let first = PARAMS.iter().position(|r| r.name == MOTION).unwrap();
        let tail = 3 * 8 + 1;
        [
            &bytes[..8 * first],
            &bytes[8 * PARAMS.len()..bytes.len() - tail],
        ]
        .concat()
    }

    /// A layout-5 state (the release before the spatial model) loads planar, and the run goes
    /// on bit for bit.
    #[test]
    fn a_layout_5_state_loads_planar() {
        let mut a = Crane::instantiate(None).unwrap();
        a.exit_initialization().unwrap();
        for _ in 0..2500 {
            a.do_step(0.01).unwrap();
        }
        let old = layout_5(&a);
        let mut b = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&old);
        b.load(5, &mut r).unwrap();
        r.finish().unwrap();
        assert_eq!(b.params, a.params);
        for _ in 0..100 {
            a.do_step(0.01).unwrap();
            b.do_step(0.01).unwrap();
        }
        assert_eq!(
            b.sim.as_ref().unwrap().state(),
            a.sim.as_ref().unwrap().state()
        );
    }

    /// a's saved payload, and a new instance that has loaded it whole.
    fn saved_and_loaded(a: &Crane) -> (Vec<u8>, Crane) {
        let mut bytes = Vec::new();
        a.save(&mut bytes);
        let mut b = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&bytes);
        b.load(Crane::STATE_LAYOUT, &mut r).unwrap();
        r.finish().unwrap();
        (bytes, b)
    }

    /// With motion = spatial the state holds the spatial simulation: a restored copy goes on
    /// bit for bit, and a payload whose simulation is not of its motion is refused.
    #[test]
    fn a_spatial_state_round_trips() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params = crane_model::spatial::defaults();
        a.params.spatial.gust_direction = 0.7;
        a.inputs.fgust_y = 3.0;
        a.exit_initialization().unwrap();
        for _ in 0..2500 {
            a.do_step(0.01).unwrap();
        }
        let (mut bytes, mut b) = saved_and_loaded(&a);
        assert_eq!((b.params, b.inputs), (a.params, a.inputs));
        for _ in 0..100 {
            a.do_step(0.01).unwrap();
            b.do_step(0.01).unwrap();
        }
        let (sa, sb) = (a.spatial.as_ref().unwrap(), b.spatial.as_ref().unwrap());
        assert_eq!((sb.state(), sb.time()), (sa.state(), sa.time()));
        assert_eq!(sb.statistics(), sa.statistics());
        assert!(sa.statistics().tension_samples > 500);
        assert!(sa.state()[1] != 0.0, "the gust moved the airship in y");
        // The motion row (its offset in the payload) set back to planar.
        let row = PARAMS.iter().position(|r| r.name == MOTION).unwrap();
        bytes[8 * row..8 * row + 8].copy_from_slice(&1.0f64.to_le_bytes());
        let err = b
            .load(Crane::STATE_LAYOUT, &mut ByteReader::new(&bytes))
            .unwrap_err();
        assert!(err.contains("motion"), "{err}");
    }

    /// A spatial state with a sampled law saves what it holds (layout 8): restored between two
    /// instants (ctrl.period = 0.05 s, saved 0.02 s after one), the copy holds the same force
    /// to the next instant and goes on bit for bit. A state whose sampled-law flag does not
    /// match its parameters' ctrl.law is refused.
    #[test]
    fn a_spatial_state_with_a_sampled_law_round_trips() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params = crane_model::spatial::defaults();
        a.params.spatial.gust_direction = 0.7;
        a.params.control.law = crane_model::control::Law::Lqr;
        a.params.control.period = 0.05;
        a.exit_initialization().unwrap();
        for _ in 0..2502 {
            a.do_step(0.01).unwrap();
        }
        let (bytes, mut b) = saved_and_loaded(&a);
        let (sa, sb) = (a.spatial.as_ref().unwrap(), b.spatial.as_ref().unwrap());
        assert_eq!(sb.sampler(), sa.sampler());
        let held = sa.sampler().unwrap();
        assert_eq!((held.next, sa.counts().updates), (501, 501));
        assert_eq!(sb.counts(), sa.counts());
        assert!(held.sample.limited.force[1] != 0.0, "a force in y is held");
        for _ in 0..100 {
            a.do_step(0.01).unwrap();
            b.do_step(0.01).unwrap();
        }
        let (sa, sb) = (a.spatial.as_ref().unwrap(), b.spatial.as_ref().unwrap());
        assert_eq!((sb.state(), sb.time()), (sa.state(), sa.time()));
        assert_eq!(sb.sampler(), sa.sampler());
        // The same payload under the PD law: a sampled-law state it cannot hold.
        let row = PARAMS.iter().position(|r| r.name == CONTROL_LAW).unwrap();
        let mut pd = bytes.clone();
        pd[8 * row..8 * row + 8].copy_from_slice(&1.0f64.to_le_bytes());
        let err = b
            .load(Crane::STATE_LAYOUT, &mut ByteReader::new(&pd))
            .unwrap_err();
        assert!(err.contains("sampled law") && err.contains("pd"), "{err}");
    }

    /// A spatial state of layout 6 (the swing peak alone where layout 7 saves the statistics)
    /// loads: the state goes on bit for bit, the swing peak is kept, and the other statistics
    /// start at the restored point.
    #[test]
    fn a_layout_6_spatial_state_loads_with_its_swing_peak() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params = crane_model::spatial::defaults();
        a.params.spatial.gust_direction = 0.7;
        a.exit_initialization().unwrap();
        for _ in 0..2500 {
            a.do_step(0.01).unwrap();
        }
        let mut bytes = Vec::new();
        a.save(&mut bytes);
        let sa = a.spatial.as_ref().unwrap();
        let peak = sa.statistics().theta_peak;
        // Layout 8 ends with the control counters and the sampled-law flag (0: the PD law),
        // after the statistics.
        let layout8 = 3 * 8 + 1;
        assert_eq!(bytes.last(), Some(&0));
        let stats = 15 * 8 + 1;
        let cut = bytes.len() - layout8 - stats;
        let old = [&bytes[..cut], &peak.to_le_bytes()].concat();
        // Without them it is a layout-7 payload, which loads with its statistics.
        let mut d = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&bytes[..bytes.len() - layout8]);
        d.load(7, &mut r).unwrap();
        r.finish().unwrap();
        assert_eq!(d.spatial.as_ref().unwrap().statistics(), sa.statistics());
        let mut b = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&old);
        b.load(6, &mut r).unwrap();
        r.finish().unwrap();
        let sb = b.spatial.as_ref().unwrap();
        assert_eq!((sb.state(), sb.time()), (sa.state(), sa.time()));
        let s = sb.statistics();
        assert_eq!(s.theta_peak, peak);
        assert_eq!((s.tension_samples, s.last_time), (1, sa.time()));
        assert!(s.xa_peak > 0.0 && s.xa_peak < sa.statistics().xa_peak);
        // As layout 7 the short payload is refused.
        let mut c = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&old);
        assert!(c.load(7, &mut r).and_then(|()| r.finish()).is_err());
    }

    #[test]
    fn a_layout_3_state_loads_with_empty_statistics() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params.stats_band = 0.02;
        a.exit_initialization().unwrap();
        for _ in 0..2500 {
            a.do_step(0.01).unwrap();
        }
        let mut bytes = layout_5(&a);
        // Layout 4 = layout 5 without Model Exchange's held event at the end.
        bytes.truncate(bytes.len() - EVENT_BYTES);
        // Layout 3 = layout 4 without the last parameter row and the statistics at the end.
        let first_spatial = PARAMS.iter().position(|r| r.name == MOTION).unwrap();
        let band = 8 * (first_spatial - 1);
        assert_eq!(PARAMS[first_spatial - 1].name, STATS_BAND);
        assert_eq!(bytes[band..band + 8], 0.02f64.to_le_bytes());
        let mut old = [&bytes[..band], &bytes[band + 8..bytes.len() - (15 * 8 + 1)]].concat();
        let mut b = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&old);
        b.load(3, &mut r).unwrap();
        r.finish().unwrap();
        let (sa, sb) = (a.sim.as_ref().unwrap(), b.sim.as_ref().unwrap());
        assert_eq!(sb.state(), sa.state());
        // (NaN fields: compared as text.)
        let empty = Statistics::empty(25.0);
        assert_eq!(format!("{:?}", sb.statistics()), format!("{empty:?}"));
        assert_eq!(b.params.stats_band, crane_model::statistics::DEFAULT_BAND);
        assert!(sa.statistics().theta_peak > 0.0);
        // The same bytes as layout 4 are short: refused.
        let mut c = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&old);
        assert!(c.load(4, &mut r).and_then(|()| r.finish()).is_err());
        // A layout-4 state whose statistics are damaged is refused.
        old = bytes.clone();
        let peak = bytes.len() - (15 * 8 + 1);
        old[peak..peak + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let mut r = ByteReader::new(&old);
        let e = c.load(4, &mut r).unwrap_err();
        assert!(e.contains("statistics"), "{e}");
    }

    #[test]
    fn saved_state_keeps_unequal_drum_radii_and_the_method() {
        let mut a = Crane::instantiate(None).unwrap();
        a.params.crane.geometry.drum_radius = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
        a.params.crane.method = crane_model::cdpm::Method::MinimumNorm;
        a.params.control.sign = -1.0;
        a.params.solver.max_steps = 12345;
        a.params.control.crane_internal = false;
        a.exit_initialization().unwrap();
        a.do_step(0.5).unwrap();
        let mut bytes = Vec::new();
        a.save(&mut bytes);
        let mut b = Crane::instantiate(None).unwrap();
        let mut r = ByteReader::new(&bytes);
        b.load(Crane::STATE_LAYOUT, &mut r).unwrap();
        r.finish().unwrap();
        assert_eq!(b.params, a.params);
        assert_eq!(
            b.sim.as_ref().unwrap().state(),
            a.sim.as_ref().unwrap().state()
        );
        // Truncated at every byte: refused, never a panic.
        for cut in 0..bytes.len() {
            let mut c = Crane::instantiate(None).unwrap();
            let mut r = ByteReader::new(&bytes[..cut]);
            assert!(
                c.load(Crane::STATE_LAYOUT, &mut r)
                    .and_then(|()| r.finish())
                    .is_err(),
                "cut at {cut}"
            );
        }
    }
}
