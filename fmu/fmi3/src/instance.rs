//! One FMI 3.0 instance, Co-Simulation or Model Exchange: the state machines (CS: FMI 3.0 §4.2,
//! without event mode, intermediate update or early return; ME: §3.2), logging through `fmi3LogMessageCallback`, value
//! dispatch through the [`Layout`] of the model's table, and FMU states.

use std::collections::HashMap;
use std::ffi::{CStr, CString};
use std::path::PathBuf;

use model_description::Causality;

use fmi2::state;
use fmi2::variables::guid;
use fmi2::{FmuModel, StepError, Value, Variable};

use crate::layout::{Entry, Fmi3Type, Kind, Layout};
use crate::types::*;
use crate::Fmi3Model;

use handles::Registry;

/// Every live FMU state of this layer (of every instance and model), by handle. Its owner is
/// the instance whose `states` holds the snapshot under that handle; this registry makes the
/// handles and says whether one is live, so that another instance's state is told apart from a
/// freed one. Its tag differs from
/// the fmi2 layer's, so a state of one standard is refused by the other.
static STATES: Registry<()> = Registry::new(4);

/// Frees [`STATES`]'s memory if no state is live (see `functions::release_handles`).
pub(crate) fn release_states() -> bool {
    STATES.release()
}

/// The log categories every FMU of this layer declares and honours.
pub const LOG_CATEGORIES: [(&str, &str); 6] = [
    (
        "logEvents",
        "Mode changes, parameter changes and other events",
    ),
    ("logStatusWarning", "Messages with status fmi3Warning"),
    ("logStatusDiscard", "Messages with status fmi3Discard"),
    ("logStatusError", "Messages with status fmi3Error"),
    ("logStatusFatal", "Messages with status fmi3Fatal"),
    ("logAll", "Every message"),
];

/// The instantiationToken of model M: the fmi2 GUID's derivation (a hash of the table and the
/// model's identity) over the FMI 3 identity, so that it differs from the FMI 2 GUID and
/// changes exactly when the interface does.
pub fn instantiation_token<M: Fmi3Model>() -> String {
    let mut identity = format!(
        "{}|FMI 3.0|time={}",
        M::MODEL_NAME,
        M::time_value_reference()
    );
    // What Model Exchange declares beyond the table (as in the fmi2 GUID), and the derivatives.
    if M::MODEL_EXCHANGE {
        identity.push_str(&format!("|ME|{:?}|{}", M::STATES, M::EVENT_INDICATORS));
    }
    if M::PROVIDES_DIRECTIONAL_DERIVATIVE {
        identity.push_str("|derivatives");
    }
    guid(&identity, M::VERSION, M::table())
}

/// The states of the FMI 3.0 state machines this FMU can be in: Co-Simulation's (FMI 3.0 §4.2:
/// without event mode, configuration mode or intermediate update; StepDiscarded after a
/// discarded step, as in the Reference FMUs and the fmi2 layer's stepFailed) and Model
/// Exchange's (§3.2: EventMode, ContinuousTimeMode); the rest are common. The numbers are part
/// of the serialised FMU state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    Instantiated = 0,
    InitializationMode = 1,
    StepMode = 2,
    /// fmi3DoStep returned fmi3Discard: the model is still at lastSuccessfulTime.
    StepDiscarded = 3,
    Terminated = 4,
    Error = 5,
    Fatal = 6,
    /// Model Exchange (FMI 3.0 §3.2): event mode, after initialisation and fmi3EnterEventMode.
    EventMode = 7,
    /// Model Exchange: continuous-time mode (fmi3EnterContinuousTimeMode).
    ContinuousTimeMode = 8,
}

/// The interface an instance was created for (fmi3InstantiateModelExchange or
/// fmi3InstantiateCoSimulation); the fmi2 layer's type.
pub use fmi2::Interface;

/// The bit of a serialised state's phase byte that marks a Model Exchange state (the fmi2
/// layer's convention).
const ME_BIT: u8 = 0x80;

impl Phase {
    fn from_u8(v: u8) -> Option<Phase> {
        use Phase::*;
        [
            Instantiated,
            InitializationMode,
            StepMode,
            StepDiscarded,
            Terminated,
            Error,
            Fatal,
            EventMode,
            ContinuousTimeMode,
        ]
        .into_iter()
        .find(|p| *p as u8 == v)
    }

    const fn bit(self) -> u32 {
        1 << self as u32
    }
}

/// Sets of states in which a function may be called (FMI 3.0 §4.2, the Co-Simulation state
/// machine without event mode). A call in any other state is refused with fmi3Error and a log
/// message, and changes nothing. In StepDiscarded, after a discarded step, the master may read
/// values, get, set and serialise FMU states, terminate, reset or free the instance; fmi3DoStep
/// and the setters are refused (restoring a state returns to its mode).
pub mod allowed {
    use super::Phase::*;

    const fn mask(phases: &[super::Phase]) -> u32 {
        let mut m = 0;
        let mut i = 0;
        while i < phases.len() {
            m |= phases[i].bit();
            i += 1;
        }
        m
    }

    /// Every state but Fatal.
    pub const ANY: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepMode,
        StepDiscarded,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const SET_DEBUG_LOGGING: u32 = ANY;
    pub const FREE_INSTANCE: u32 = ANY | mask(&[Fatal]);
    pub const ENTER_INITIALIZATION: u32 = mask(&[Instantiated]);
    pub const EXIT_INITIALIZATION: u32 = mask(&[InitializationMode]);
    pub const TERMINATE: u32 = mask(&[StepMode, StepDiscarded, EventMode, ContinuousTimeMode]);
    pub const RESET: u32 = ANY;
    pub const GET: u32 = mask(&[
        InitializationMode,
        StepMode,
        StepDiscarded,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    /// In ContinuousTimeMode only inputs (checked in [`super::Instance::set`]).
    pub const SET: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepMode,
        EventMode,
        ContinuousTimeMode,
    ]);
    pub const FMU_STATE: u32 = ANY;
    pub const DO_STEP: u32 = mask(&[StepMode]);
    pub const DERIVATIVES: u32 = mask(&[
        InitializationMode,
        StepMode,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    // Model Exchange only (FMI 3.0 §3.2); the instance's interface is checked too.
    pub const ENTER_EVENT_MODE: u32 = mask(&[ContinuousTimeMode]);
    pub const UPDATE_DISCRETE_STATES: u32 = mask(&[EventMode]);
    pub const ENTER_CONTINUOUS_TIME_MODE: u32 = mask(&[EventMode]);
    pub const COMPLETED_INTEGRATOR_STEP: u32 = mask(&[ContinuousTimeMode]);
    pub const SET_TIME: u32 = mask(&[EventMode, ContinuousTimeMode]);
    pub const SET_CONTINUOUS_STATES: u32 = mask(&[ContinuousTimeMode]);
    pub const GET_DERIVATIVES: u32 = mask(&[
        InitializationMode,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const GET_EVENT_INDICATORS: u32 = GET_DERIVATIVES;
    pub const GET_CONTINUOUS_STATES: u32 = GET_DERIVATIVES;
    pub const GET_NOMINALS: u32 = mask(&[
        Instantiated,
        InitializationMode,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const GET_NUMBER_OF: u32 = ANY;
    pub const GET_OUTPUT_DERIVATIVES: u32 = mask(&[StepMode, StepDiscarded, Terminated, Error]);
    pub const DEPENDENCIES: u32 = ANY;
}

/// Why a call failed.
#[derive(Debug)]
pub enum Failure {
    /// A bad argument or a call in the wrong state: nothing changed, the instance stays usable.
    Refused(String),
    /// The model failed (a step, the initialisation): the instance enters the error state.
    Failed(String),
}

pub type Outcome = Result<fmi3Status, Failure>;

pub fn refused<T>(msg: impl Into<String>) -> Result<T, Failure> {
    Err(Failure::Refused(msg.into()))
}

/// A saved FMU state.
#[derive(Clone)]
pub struct Snapshot<M> {
    phase: Phase,
    interface: Interface,
    model: M,
}

/// What fmi3DoStep reports besides its status.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    pub last_successful_time: f64,
}

/// An FMU instance. A master names it by a handle of the C API's registry
/// (`functions::INSTANCES`), never by its address.
pub struct Instance<M: Fmi3Model> {
    name: String,
    environment: fmi3InstanceEnvironment,
    logger: fmi3LogMessageCallback,
    logging_on: bool,
    /// Enabled flags in the order of [`LOG_CATEGORIES`].
    categories: [bool; LOG_CATEGORIES.len()],
    pub(crate) phase: Phase,
    interface: Interface,
    resources: Option<PathBuf>,
    token: String,
    layout: Layout,
    /// Every FMU state handed out and not yet freed, by its raw handle in `STATES`.
    states: HashMap<usize, Snapshot<M>>,
    model: M,
}

// SAFETY: the only fields that are not Send are the master's logger and instanceEnvironment
// pointers, which are only passed to the logger, never dereferenced here. FMI lets a master call
// an instance from a thread other than the one that created it (one call at a time, which the
// C API's per-instance lock enforces); then the logger is called from that thread, as the
// master arranged.
unsafe impl<M: Fmi3Model> Send for Instance<M> {}

impl<M: Fmi3Model> Drop for Instance<M> {
    /// Freeing an instance frees its FMU states: their handles die with it.
    fn drop(&mut self) {
        for h in self.states.keys() {
            STATES.remove(*h);
        }
    }
}

/// Sends a message, prefixed with the instance name, to a master's logger (FMI 3 messages are
/// plain text, not printf formats).
pub(crate) fn log_to(
    logger: fmi3LogMessageCallback,
    environment: fmi3InstanceEnvironment,
    name: &str,
    status: fmi3Status,
    category: &str,
    message: &str,
) {
    let Some(logger) = logger else { return };
    let text = CString::new(format!("{name}: {message}").replace('\0', " ")).unwrap_or_default();
    let cat = CString::new(category).unwrap_or_default();
    // SAFETY: the logger is the master's callback; both strings are valid C strings that
    // outlive the call.
    unsafe { logger(environment, status, cat.as_ptr(), text.as_ptr()) };
}

/// The entries of a call's value references, all of type `ty`; the number of values they move
/// must be `n_values`.
fn entries<'a>(
    layout: &'a Layout,
    ty: Fmi3Type,
    vrs: &[u32],
    n_values: usize,
) -> Result<Vec<&'a Entry>, Failure> {
    let mut out = Vec::with_capacity(vrs.len());
    let mut total = 0usize;
    for &vr in vrs {
        match layout.get(vr) {
            Some(e) if e.ty == ty => {
                total += e.len();
                out.push(e);
            }
            Some(e) => {
                return refused(format!(
                    "value reference {vr} is {} of type {:?}, not {ty:?}",
                    e.name, e.ty
                ))
            }
            None => return refused(format!("no variable has value reference {vr}")),
        }
    }
    if total != n_values {
        return refused(format!(
            "nValues = {n_values}, but the value references name {total} values"
        ));
    }
    Ok(out)
}

impl<M: Fmi3Model> Instance<M> {
    /// A new instance, or the reason there cannot be one.
    pub fn new(
        name: &str,
        token: &str,
        resource_path: Option<&str>,
        environment: fmi3InstanceEnvironment,
        logger: fmi3LogMessageCallback,
        logging_on: bool,
        interface: Interface,
    ) -> Result<Box<Instance<M>>, String> {
        let ours = instantiation_token::<M>();
        if token != ours {
            return Err(format!(
                "instantiationToken {token} does not match this FMU's {ours}"
            ));
        }
        // FMI 3: a path (with a trailing separator), not a URI.
        let resources = resource_path.filter(|p| !p.is_empty()).map(PathBuf::from);
        let layout = Layout::of::<M>()?;
        let model = M::instantiate(resources.clone())?;
        Ok(Box::new(Instance {
            name: name.to_string(),
            environment,
            logger,
            logging_on,
            categories: [true; LOG_CATEGORIES.len()],
            phase: Phase::Instantiated,
            interface,
            resources,
            token: ours,
            layout,
            states: HashMap::new(),
            model,
        }))
    }

    /// The instance name (for the C API's messages when the instance itself is busy).
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    /// The master's logger and its environment.
    pub(crate) fn logger(&self) -> (fmi3LogMessageCallback, fmi3InstanceEnvironment) {
        (self.logger, self.environment)
    }

    /// The number of live FMU states of this instance.
    pub fn state_count(&self) -> usize {
        self.states.len()
    }

    /// Sends a message to the master's logger if its category is enabled; discards, errors and
    /// fatal errors are always sent, since each explains a status the master must act on.
    pub fn log(&self, status: fmi3Status, category: &str, message: &str) {
        if self.logger.is_none() {
            return;
        }
        let enabled = match status {
            fmi3Status::fmi3Discard | fmi3Status::fmi3Error | fmi3Status::fmi3Fatal => true,
            _ => {
                let on = |c: &str| {
                    LOG_CATEGORIES
                        .iter()
                        .position(|(n, _)| *n == c)
                        .is_some_and(|i| self.categories[i])
                };
                self.logging_on && (on(category) || on("logAll"))
            }
        };
        if !enabled {
            return;
        }
        log_to(
            self.logger,
            self.environment,
            &self.name,
            status,
            category,
            message,
        );
    }

    pub fn log_event(&self, message: &str) {
        self.log(fmi3Status::fmi3OK, "logEvents", message);
    }

    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// Checks that a function of one interface only is called on an instance of that interface.
    pub fn check_interface(&self, function: &str, interface: Interface) -> Result<(), Failure> {
        if self.interface == interface {
            Ok(())
        } else {
            refused(format!(
                "{function} is a {interface:?} function; this instance was created for {:?}",
                self.interface
            ))
        }
    }

    /// Checks that a function may be called now.
    pub fn check_phase(&self, function: &str, mask: u32) -> Result<(), Failure> {
        if mask & self.phase.bit() != 0 {
            Ok(())
        } else {
            refused(format!(
                "{function} may not be called in state {:?}",
                self.phase
            ))
        }
    }

    /// Applies the outcome of a call: logs a failure and moves to the error state where due.
    pub fn finish(&mut self, function: &str, outcome: Outcome) -> fmi3Status {
        match outcome {
            Ok(status) => status,
            Err(Failure::Refused(msg)) => {
                self.log(
                    fmi3Status::fmi3Error,
                    "logStatusError",
                    &format!("{function}: {msg}"),
                );
                fmi3Status::fmi3Error
            }
            Err(Failure::Failed(msg)) => {
                self.phase = Phase::Error;
                self.log(
                    fmi3Status::fmi3Error,
                    "logStatusError",
                    &format!("{function}: {msg}"),
                );
                fmi3Status::fmi3Error
            }
        }
    }

    /// A panic was caught at the boundary: the instance is unusable but can still be freed.
    pub fn fatal(&mut self, function: &str, what: &str) -> fmi3Status {
        self.phase = Phase::Fatal;
        self.log(
            fmi3Status::fmi3Fatal,
            "logStatusFatal",
            &format!("{function}: internal error: {what}"),
        );
        fmi3Status::fmi3Fatal
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[&CStr]) -> Outcome {
        let mut flags = [categories.is_empty(); LOG_CATEGORIES.len()];
        for c in categories {
            let name = c.to_string_lossy();
            match LOG_CATEGORIES.iter().position(|(n, _)| *n == name) {
                Some(i) => flags[i] = true,
                None => return refused(format!("unknown log category '{name}'")),
            }
        }
        self.logging_on = on;
        self.categories = flags;
        Ok(fmi3Status::fmi3OK)
    }

    /// fmi3EnterInitializationMode: the experiment (FMI 2's fmi2SetupExperiment) and the mode.
    pub fn enter_initialization(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Outcome {
        if !start.is_finite() {
            return refused(format!("startTime = {start} is not finite"));
        }
        if let Some(stop) = stop {
            if !(stop.is_finite() && stop >= start) {
                return refused(format!("stopTime = {stop} is before startTime = {start}"));
            }
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return refused(format!("tolerance = {tol} must be a finite number > 0"));
            }
        }
        // On a copy: a refused experiment leaves the instance as it was.
        let mut model = self.model.clone();
        let note = model
            .setup_experiment(start, tolerance)
            .map_err(Failure::Refused)?;
        self.model = model;
        if let Some(note) = note {
            self.log_event(&note);
        }
        self.phase = Phase::InitializationMode;
        self.log_event("entered initialization mode");
        Ok(fmi3Status::fmi3OK)
    }

    pub fn exit_initialization(&mut self) -> Outcome {
        self.model.exit_initialization().map_err(Failure::Failed)?;
        // No event mode: Co-Simulation goes straight to Step Mode (FMI 3.0 §4.2); Model
        // Exchange to Event Mode, where the master runs the first event iteration (§3.2).
        self.phase = match self.interface {
            Interface::CoSimulation => Phase::StepMode,
            Interface::ModelExchange => Phase::EventMode,
        };
        self.log_event(&format!("initialization done, in {:?}", self.phase));
        Ok(fmi3Status::fmi3OK)
    }

    pub fn terminate(&mut self) -> Outcome {
        self.phase = Phase::Terminated;
        Ok(fmi3Status::fmi3OK)
    }

    pub fn reset(&mut self) -> Outcome {
        self.model = M::instantiate(self.resources.clone()).map_err(Failure::Failed)?;
        self.phase = Phase::Instantiated;
        self.log_event("reset to the instantiated state");
        Ok(fmi3Status::fmi3OK)
    }

    /// Reads the values of variables of one type (arrays element by element, in order).
    pub fn get<T: Copy>(
        &mut self,
        ty: Fmi3Type,
        vrs: &[u32],
        out: &mut [T],
        time: impl Fn(f64) -> T,
        read: impl Fn(&Value<M>, &M) -> Result<T, String>,
    ) -> Outcome {
        let table = M::table();
        // Borrowed field by field: the layout is read while the model computes its outputs.
        let model = &mut self.model;
        let mut k = 0;
        for e in entries(&self.layout, ty, vrs, out.len())? {
            if e.kind == Kind::Time {
                out[k] = time(model.time());
                k += 1;
                continue;
            }
            for &r in e.rows() {
                let v = &table[r];
                // Outputs are computed only when one is asked for, so parameters stay readable
                // even where the outputs cannot be computed (e.g. a singular initial state).
                if v.causality == Causality::Output {
                    model.prepare_outputs(v.name).map_err(Failure::Refused)?;
                }
                out[k] = read(&v.value, model)
                    .map_err(|e| Failure::Refused(format!("{}: {e}", v.name)))?;
                k += 1;
            }
        }
        Ok(fmi3Status::fmi3OK)
    }

    /// Writes the values of variables of one type, all or none: a refused value leaves every
    /// variable as it was.
    pub fn set<T: Copy + std::fmt::Debug>(
        &mut self,
        ty: Fmi3Type,
        vrs: &[u32],
        values: &[T],
        write: impl Fn(&Value<M>, &mut M, T) -> Option<Result<(), String>>,
    ) -> Outcome {
        let table: &[Variable<M>] = M::table();
        let initialised = matches!(
            self.phase,
            Phase::StepMode | Phase::EventMode | Phase::ContinuousTimeMode
        );
        let continuous_time = self.phase == Phase::ContinuousTimeMode;
        let entries = entries(&self.layout, ty, vrs, values.len())?;
        let mut model = self.model.clone();
        let mut k = 0;
        for e in entries {
            if e.kind == Kind::Time {
                return refused("time is the independent variable: it cannot be set");
            }
            for &r in e.rows() {
                let v = &table[r];
                let value = values[k];
                k += 1;
                // FMI 3.0 §3.2: in continuous-time mode only (continuous) inputs may be set;
                // tunable parameters wait for event mode.
                let in_time = !(continuous_time && v.causality != Causality::Input);
                if !(in_time && v.settable(initialised)) {
                    let why = match v.causality {
                        Causality::Parameter if continuous_time => {
                            "a parameter can change in event mode, not in continuous-time mode"
                        }
                        Causality::Parameter => {
                            "a fixed parameter cannot change after initialization"
                        }
                        _ => "only parameters and inputs can be set",
                    };
                    return refused(format!(
                        "cannot set {} (vr {}): {why}",
                        v.name, e.value_reference
                    ));
                }
                match write(&v.value, &mut model, value) {
                    Some(Ok(())) => model.variable_set(v.name),
                    Some(Err(err)) => {
                        return refused(format!("{} = {value:?} refused: {err}", v.name))
                    }
                    None => return refused(format!("{} cannot be set", v.name)),
                }
            }
        }
        self.model = model;
        Ok(fmi3Status::fmi3OK)
    }

    /// The table rows of the Float64 variables of `vrs`, an array expanded to its elements;
    /// `time` is refused (it is the independent variable, neither a known nor an unknown of
    /// ModelStructure).
    fn float64_rows(&self, vrs: &[u32], what: &str) -> Result<Vec<usize>, Failure> {
        let mut rows = Vec::new();
        for &vr in vrs {
            match self.layout.get(vr) {
                Some(e) if e.kind == Kind::Time => {
                    return refused(format!(
                        "{what}: time (vr {vr}) is the independent variable: it is neither a \
                         known nor an unknown of a directional derivative"
                    ))
                }
                Some(e) if e.ty == Fmi3Type::Float64 => rows.extend_from_slice(e.rows()),
                Some(e) => {
                    return refused(format!("{what}: {} (vr {vr}) is not a Float64", e.name))
                }
                None => return refused(format!("{what}: no variable has value reference {vr}")),
            }
        }
        Ok(rows)
    }

    /// fmi3GetDirectionalDerivative (`adjoint` false) or fmi3GetAdjointDerivative (FMI 3.0
    /// §2.2.11): the value references are checked here, like the fmi2 layer's (each unknown a
    /// Float64 output or state derivative, or in initialization mode an initial unknown, a
    /// calculated parameter too; each known a Float64 continuous state or input), then
    /// [`fmi2::FmuModel::directional_derivative`] computes with the table's scalar VRs. The
    /// adjoint seedᵀ·J is one directional derivative per known (a unit seed gives J's column):
    /// exact, from the same method.
    pub fn derivative(
        &mut self,
        adjoint: bool,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> Outcome {
        let table: &'static [Variable<M>] = M::table();
        let u = self.float64_rows(unknowns, "unknowns")?;
        let k = self.float64_rows(knowns, "knowns")?;
        let init = self.phase == Phase::InitializationMode;
        for &r in &u {
            let v = &table[r];
            let derivative = M::STATES.iter().any(|s| s.derivative == v.name);
            let ok = v.causality == Causality::Output
                || derivative
                || (init && v.causality == Causality::CalculatedParameter);
            if !ok {
                return refused(format!(
                    "unknown {} (vr {}) is not an output or a state derivative{}",
                    v.name,
                    self.layout.entry_of_row(r).value_reference,
                    if init { " or an initial unknown" } else { "" }
                ));
            }
        }
        for &r in &k {
            let v = &table[r];
            if !(v.causality == Causality::Input || M::STATES.iter().any(|s| s.name == v.name)) {
                return refused(format!(
                    "known {} (vr {}) is not an input or a continuous state",
                    v.name,
                    self.layout.entry_of_row(r).value_reference
                ));
            }
        }
        let (n_seed, n_sens) = if adjoint {
            (u.len(), k.len())
        } else {
            (k.len(), u.len())
        };
        if seed.len() != n_seed || sensitivity.len() != n_sens {
            return refused(format!(
                "nSeed = {} and nSensitivity = {}, but the value references name {n_seed} and \
                 {n_sens} values",
                seed.len(),
                sensitivity.len()
            ));
        }
        if let Some(x) = seed.iter().find(|x| !x.is_finite()) {
            return refused(format!("seed value {x} is not finite"));
        }
        let uv: Vec<u32> = u.iter().map(|&r| table[r].value_reference).collect();
        let kv: Vec<u32> = k.iter().map(|&r| table[r].value_reference).collect();
        if !adjoint {
            FmuModel::directional_derivative(&mut self.model, &uv, &kv, seed, sensitivity)
                .map_err(Failure::Refused)?;
            return Ok(fmi3Status::fmi3OK);
        }
        // seedᵀ·J, column by column into a buffer: the master's array is written only when
        // every column was computed.
        let mut column = vec![0.0; uv.len()];
        let mut result = vec![0.0; kv.len()];
        for (j, known) in kv.iter().enumerate() {
            FmuModel::directional_derivative(
                &mut self.model,
                &uv,
                std::slice::from_ref(known),
                &[1.0],
                &mut column,
            )
            .map_err(Failure::Refused)?;
            result[j] = seed.iter().zip(&column).map(|(s, c)| s * c).sum();
        }
        sensitivity.copy_from_slice(&result);
        Ok(fmi3Status::fmi3OK)
    }

    /// fmi3DoStep: the FMU never returns early; on a discard it stays where it was, at
    /// `last_successful_time`, in StepDiscarded.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(fmi3Status, StepReport), Failure> {
        if !(h.is_finite() && h > 0.0) {
            return refused(format!(
                "communicationStepSize = {h} must be a finite number > 0"
            ));
        }
        let now = self.model.time();
        // Masters' rounding noise (0.009999999999999787 for 0.01) is accepted, not a gap.
        if !t.is_finite() || (t - now).abs() > 1e-9 * now.abs().max(1.0) {
            return refused(format!(
                "currentCommunicationPoint = {t} does not match the FMU's time {now}"
            ));
        }
        let status = match self.model.do_step(h) {
            Ok(()) => fmi3Status::fmi3OK,
            // The model stays consistent at its last successful time: the master may read it,
            // restore a state (and retry in smaller steps), terminate or reset.
            Err(StepError::Discard(msg)) => {
                self.phase = Phase::StepDiscarded;
                self.log(
                    fmi3Status::fmi3Discard,
                    "logStatusDiscard",
                    &format!(
                        "fmi3DoStep: {msg}; the FMU stays at t = {} (lastSuccessfulTime)",
                        self.model.time()
                    ),
                );
                fmi3Status::fmi3Discard
            }
            Err(StepError::Error(msg)) => return Err(Failure::Failed(msg)),
        };
        Ok((
            status,
            StepReport {
                last_successful_time: self.model.time(),
            },
        ))
    }

    pub fn time(&self) -> f64 {
        self.model.time()
    }

    // ----- Model Exchange (FMI 3.0 §3.2), through FmuModel's ME methods.

    /// Checks the length n a master gave for an array of `what` against the model's `expected`.
    fn check_n(n: usize, expected: usize, what: &str) -> Result<(), Failure> {
        if n == expected {
            Ok(())
        } else {
            refused(format!("n = {n}, but this FMU has {expected} {what}"))
        }
    }

    pub fn enter_event_mode(&mut self) -> Outcome {
        self.phase = Phase::EventMode;
        self.log_event(&format!("event mode at t = {}", self.model.time()));
        Ok(fmi3Status::fmi3OK)
    }

    pub fn enter_continuous_time_mode(&mut self) -> Outcome {
        self.phase = Phase::ContinuousTimeMode;
        Ok(fmi3Status::fmi3OK)
    }

    /// fmi3UpdateDiscreteStates: one update is final (discreteStatesNeedUpdate = false).
    pub fn update_discrete_states(&mut self) -> Result<fmi2::EventUpdate, Failure> {
        let u = self.model.event_update().map_err(Failure::Failed)?;
        if let Some(t) = u.next_time_event {
            if !t.is_finite() {
                return Err(Failure::Failed(format!(
                    "the model reported a next time event at {t}"
                )));
            }
            self.log_event(&format!(
                "event update at t = {}: next time event at t = {t}",
                self.model.time()
            ));
        }
        Ok(u)
    }

    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool), Failure> {
        self.model
            .completed_integrator_step()
            .map_err(Failure::Refused)
    }

    pub fn set_time(&mut self, t: f64) -> Outcome {
        if !t.is_finite() {
            return refused(format!("time = {t} is not finite"));
        }
        self.model.set_time(t).map_err(Failure::Refused)?;
        Ok(fmi3Status::fmi3OK)
    }

    pub fn set_continuous_states(&mut self, x: &[f64]) -> Outcome {
        Self::check_n(x.len(), M::STATES.len(), "continuous states")?;
        if let Some((k, v)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return refused(format!(
                "state {} ({}) = {v} is not finite",
                k + 1,
                M::STATES[k].name
            ));
        }
        self.model
            .set_continuous_states(x)
            .map_err(Failure::Refused)?;
        Ok(fmi3Status::fmi3OK)
    }

    pub fn continuous_states(&mut self, x: &mut [f64]) -> Outcome {
        Self::check_n(x.len(), M::STATES.len(), "continuous states")?;
        self.model.continuous_states(x).map_err(Failure::Refused)?;
        Ok(fmi3Status::fmi3OK)
    }

    pub fn derivatives(&mut self, dx: &mut [f64]) -> Outcome {
        Self::check_n(dx.len(), M::STATES.len(), "continuous states")?;
        self.model.derivatives(dx).map_err(Failure::Refused)?;
        Ok(fmi3Status::fmi3OK)
    }

    pub fn nominals(&mut self, out: &mut [f64]) -> Outcome {
        Self::check_n(out.len(), M::STATES.len(), "continuous states")?;
        self.model.nominals(out);
        Ok(fmi3Status::fmi3OK)
    }

    pub fn event_indicators(&mut self, out: &mut [f64]) -> Outcome {
        Self::check_n(out.len(), M::EVENT_INDICATORS, "event indicators")?;
        self.model.event_indicators(out).map_err(Failure::Refused)?;
        Ok(fmi3Status::fmi3OK)
    }

    /// The key of one of this instance's live states; anything else is refused with what it
    /// is (only integers are compared: a state handle is never dereferenced).
    fn own_state(&self, state: fmi3FMUState) -> Result<usize, Failure> {
        let h = state.addr();
        if self.states.contains_key(&h) {
            return Ok(h);
        }
        refused(if state.is_null() {
            "the FMU state is a null pointer (not created by this instance)"
        } else if STATES.contains(h) {
            "the FMU state was not created by this instance: it is another instance's"
        } else {
            "the FMU state was not created by this instance, or was freed (a freed state, a \
             state of a freed instance, or not an FMU state)"
        })
    }

    /// A new state of this instance, its handle as the master's fmi3FMUState.
    fn new_state(&mut self, snap: Snapshot<M>) -> Result<fmi3FMUState, Failure> {
        let h = STATES
            .insert(())
            .ok_or_else(|| Failure::Refused("too many live FMU states in this process".into()))?;
        self.states.insert(h.raw(), snap);
        Ok(h.as_ptr())
    }

    /// fmi3GetFMUState: a new state, or the master's own one overwritten.
    pub fn get_state(&mut self, slot: &mut fmi3FMUState) -> Outcome {
        let snap = Snapshot {
            phase: self.phase,
            interface: self.interface,
            model: self.model.clone(),
        };
        if let Some(old) = self.states.get_mut(&slot.addr()) {
            *old = snap;
        } else if slot.is_null() {
            *slot = self.new_state(snap)?;
        } else {
            return refused(
                "*FMUState is neither NULL nor a live state of this instance (freed, or foreign)",
            );
        }
        Ok(fmi3Status::fmi3OK)
    }

    pub fn set_state(&mut self, state: fmi3FMUState) -> Outcome {
        let h = self.own_state(state)?;
        let snap = self.states[&h].clone();
        if snap.interface != self.interface {
            return refused(format!(
                "the FMU state was taken in {:?}; this instance was created for {:?}",
                snap.interface, self.interface
            ));
        }
        self.phase = snap.phase;
        self.model = snap.model;
        self.log_event(&format!("FMU state restored at t = {}", self.model.time()));
        Ok(fmi3Status::fmi3OK)
    }

    pub fn free_state(&mut self, slot: &mut fmi3FMUState) -> Outcome {
        if slot.is_null() {
            return Ok(fmi3Status::fmi3OK);
        }
        let h = self.own_state(*slot)?;
        self.states.remove(&h);
        STATES.remove(h);
        *slot = std::ptr::null_mut();
        Ok(fmi3Status::fmi3OK)
    }

    /// What marks this instance's serialised states: the fmi2 frame with the FMI 3
    /// instantiationToken in the GUID's place, so an FMI 2 state (or an FMI 3 state of another
    /// interface) is refused by name; no earlier release wrote FMI 3 states.
    fn origin(&self) -> state::Origin<'_> {
        state::Origin {
            magic: &M::STATE_MAGIC,
            model: M::MODEL_NAME,
            guid: &self.token,
            layout: M::STATE_LAYOUT,
            earlier: &[],
        }
    }

    /// The serialised bytes of a state.
    pub fn serialize(&self, state: fmi3FMUState) -> Result<Vec<u8>, Failure> {
        let snap = &self.states[&self.own_state(state)?];
        let mut payload = Vec::new();
        snap.model.save(&mut payload);
        let me = match snap.interface {
            Interface::ModelExchange => ME_BIT,
            Interface::CoSimulation => 0,
        };
        Ok(state::encode(
            self.origin(),
            snap.phase as u8 | me,
            &payload,
        ))
    }

    pub fn deserialize(&mut self, bytes: &[u8], slot: &mut fmi3FMUState) -> Outcome {
        if !slot.is_null() && !self.states.contains_key(&slot.addr()) {
            return refused(
                "*FMUState is neither NULL nor a live state of this instance (freed, or foreign)",
            );
        }
        let frame = state::decode(self.origin(), bytes).map_err(Failure::Refused)?;
        let byte = frame.phase;
        let interface = if byte & ME_BIT != 0 {
            Interface::ModelExchange
        } else {
            Interface::CoSimulation
        };
        // A phase of the other interface's own is as invalid as an unknown number.
        let phase = Phase::from_u8(byte & !ME_BIT)
            .filter(|p| *p != Phase::Fatal)
            .filter(|p| match p {
                Phase::StepMode | Phase::StepDiscarded => interface == Interface::CoSimulation,
                Phase::EventMode | Phase::ContinuousTimeMode => {
                    interface == Interface::ModelExchange
                }
                _ => true,
            })
            .ok_or_else(|| {
                Failure::Refused(format!("serialized state has an invalid phase {byte}"))
            })?;
        if interface != self.interface {
            return refused(format!(
                "the serialized state was taken in {interface:?}; this instance was created \
                 for {:?}",
                self.interface
            ));
        }
        let mut model = self.model.clone();
        let mut reader = state::ByteReader::new(frame.payload);
        model
            .load(frame.layout, &mut reader)
            .map_err(Failure::Refused)?;
        reader.finish().map_err(Failure::Refused)?;
        let snap = Snapshot {
            phase,
            interface,
            model,
        };
        match self.states.get_mut(&slot.addr()) {
            // One of ours and live (checked above).
            Some(old) => *old = snap,
            None => *slot = self.new_state(snap)?,
        }
        Ok(fmi3Status::fmi3OK)
    }
}
