//! One FMU instance: the FMI 2.0 state machines (Co-Simulation, §4.2.4; Model Exchange, §3.2.3), logging through the master's
//! callback, value dispatch through the variable table, and FMU states.

use std::collections::HashMap;
use std::ffi::{CStr, CString};
use std::path::PathBuf;

use model_description::Causality;

use crate::description::{model_guid, LOG_CATEGORIES};
use crate::state;
use crate::types::*;
use crate::variables::{BaseType, Value, Variable};
use crate::{FmuModel, StepError};

use handles::Registry;

/// Every live FMU state of this layer (of every instance and model), by handle. Its owner is
/// the instance whose `states` holds the snapshot under that handle; this registry makes the
/// handles and says whether one is live, so that another instance's state is told apart from a
/// freed one.
static STATES: Registry<()> = Registry::new(2);

/// Frees [`STATES`]'s memory if no state is live (see `functions::release_handles`).
pub(crate) fn release_states() -> bool {
    STATES.release()
}

/// The states of the FMI 2.0 state machines: those of Co-Simulation that a synchronous FMU can be
/// in (FMI 2.0.4 §4.2.4; no doStep runs asynchronously, so stepInProgress and stepCanceled never
/// occur) and those of Model Exchange (§3.2.3: eventMode, continuousTimeMode). Instantiated,
/// initializationMode, terminated, error and fatal are common; stepComplete and stepFailed are
/// Co-Simulation's, eventMode and continuousTimeMode Model Exchange's, so one mask of phases
/// says where a function may be called in either interface. The numbers are part of the
/// serialised FMU state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    Instantiated = 0,
    InitializationMode = 1,
    StepComplete = 2,
    /// fmi2DoStep returned fmi2Discard: the model is still at its last successful time.
    StepFailed = 3,
    Terminated = 4,
    Error = 5,
    Fatal = 6,
    /// Model Exchange: event mode (after initialisation, fmi2EnterEventMode).
    EventMode = 7,
    /// Model Exchange: continuous-time mode (fmi2EnterContinuousTimeMode).
    ContinuousTimeMode = 8,
}

/// The interface an instance was created for (fmi2Type).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    ModelExchange,
    CoSimulation,
}

impl Phase {
    fn from_u8(v: u8) -> Option<Phase> {
        use Phase::*;
        [
            Instantiated,
            InitializationMode,
            StepComplete,
            StepFailed,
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

/// Sets of phases in which a function may be called (FMI 2.0.4 §4.2.4, table of the CS state
/// machine; §3.2.3, table of the ME state machine: its own phases are EventMode and
/// ContinuousTimeMode, so a mask serves both interfaces; the functions of one interface only are
/// also refused in the other by [`Instance::check_interface`]). In stepFailed, after a discarded step, the master may read values and statuses
/// (fmi2LastSuccessfulTime), get, set and serialise FMU states, terminate, reset or free the
/// instance, and set the debug logging; fmi2DoStep, the setters and the initialisation calls are
/// refused.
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

    pub const SET_DEBUG_LOGGING: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const FREE_INSTANCE: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
        Fatal,
    ]);
    pub const SETUP_EXPERIMENT: u32 = mask(&[Instantiated]);
    pub const ENTER_INITIALIZATION: u32 = mask(&[Instantiated]);
    pub const EXIT_INITIALIZATION: u32 = mask(&[InitializationMode]);
    pub const TERMINATE: u32 = mask(&[StepComplete, StepFailed, EventMode, ContinuousTimeMode]);
    pub const RESET: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const GET: u32 = mask(&[
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    /// Which variables may be set where is [`crate::Variable::settable`]'s (continuous-time
    /// mode: inputs only; event mode and stepComplete: inputs and tunable parameters).
    pub const SET: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepComplete,
        EventMode,
        ContinuousTimeMode,
    ]);
    pub const FMU_STATE: u32 = mask(&[
        Instantiated,
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    pub const DIRECTIONAL_DERIVATIVE: u32 = mask(&[
        InitializationMode,
        StepComplete,
        StepFailed,
        EventMode,
        ContinuousTimeMode,
        Terminated,
        Error,
    ]);
    // Model Exchange only (FMI 2.0.4 §3.2.3).
    pub const ENTER_EVENT_MODE: u32 = mask(&[EventMode, ContinuousTimeMode]);
    pub const NEW_DISCRETE_STATES: u32 = mask(&[EventMode]);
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
    pub const SET_INPUT_DERIVATIVES: u32 = mask(&[Instantiated, InitializationMode, StepComplete]);
    pub const GET_OUTPUT_DERIVATIVES: u32 = mask(&[StepComplete, StepFailed, Terminated, Error]);
    pub const DO_STEP: u32 = mask(&[StepComplete]);
    /// stepInProgress only, which a synchronous FMU never is in.
    pub const CANCEL_STEP: u32 = 0;
    pub const GET_STATUS: u32 = mask(&[StepComplete, StepFailed, Terminated]);
}

/// Why a call failed.
#[derive(Debug)]
pub enum Failure {
    /// A bad argument or a call in the wrong state: nothing changed, the instance stays usable.
    Refused(String),
    /// The model failed (a step, the initialisation): the instance enters the error state, from
    /// which the master may restore an FMU state, reset or free it.
    Failed(String),
}

pub type Outcome = Result<fmi2Status, Failure>;

fn refused<T>(msg: impl Into<String>) -> Result<T, Failure> {
    Err(Failure::Refused(msg.into()))
}

/// A saved FMU state: the phase (which also tells the interface, but for the common phases) and
/// the interface it was taken in.
#[derive(Clone)]
pub struct Snapshot<M> {
    phase: Phase,
    interface: Interface,
    model: M,
}

/// The serialised phase byte: the phase's number, with this bit set for Model Exchange (states
/// serialised before Model Exchange existed have it clear: Co-Simulation).
const ME_BIT: u8 = 0x80;

/// An FMU instance. A master names it by a handle of the C API's registry
/// (`functions::INSTANCES`), never by its address.
pub struct Instance<M: FmuModel> {
    name: CString,
    callbacks: Option<fmi2CallbackFunctions>,
    logging_on: bool,
    /// Enabled flags in the order of [`LOG_CATEGORIES`].
    categories: [bool; LOG_CATEGORIES.len()],
    pub(crate) phase: Phase,
    interface: Interface,
    resources: Option<PathBuf>,
    guid: String,
    by_vr: HashMap<(BaseType, u32), usize>,
    /// Every FMU state handed out and not yet freed, by its raw handle in `STATES`.
    states: HashMap<usize, Snapshot<M>>,
    model: M,
}

// SAFETY: the only fields that are not Send are the master's callback pointers (the logger and
// componentEnvironment), which are only called, never dereferenced here. FMI lets a master call
// an instance from a thread other than the one that created it (one call at a time, which the
// C API's per-instance lock enforces); then the logger is called from that thread, as the
// master arranged.
unsafe impl<M: FmuModel> Send for Instance<M> {}

impl<M: FmuModel> Drop for Instance<M> {
    /// Freeing an instance frees its FMU states: their handles die with it.
    fn drop(&mut self) {
        for h in self.states.keys() {
            STATES.remove(*h);
        }
    }
}

/// Sends a message to a master's logger (`%` escaped as `%%`: masters run printf on it).
pub(crate) fn log_to(
    callbacks: Option<&fmi2CallbackFunctions>,
    name: &CStr,
    status: fmi2Status,
    category: &str,
    message: &str,
) {
    let Some(cb) = callbacks else { return };
    let Some(logger) = cb.logger else { return };
    let text = CString::new(message.replace('\0', " ").replace('%', "%%")).unwrap_or_default();
    let cat = CString::new(category).unwrap_or_default();
    // SAFETY: the logger is the master's callback; every string is a valid C string that
    // outlives the call, and the format contains no conversion specifications.
    unsafe {
        logger(
            cb.component_environment,
            name.as_ptr(),
            status,
            cat.as_ptr(),
            text.as_ptr(),
        );
    }
}

/// Turns an FMI resource location (a file URI) into a path: `file:///a/b`, `file:/a/b`,
/// `file://localhost/a/b`, with percent-encoding.
pub fn file_uri_to_path(uri: &str) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let path = if let Some(r) = rest.strip_prefix("//") {
        let slash = r.find('/')?;
        let host = &r[..slash];
        if !(host.is_empty() || host == "localhost") {
            return None;
        }
        &r[slash..]
    } else {
        rest
    };
    if !path.starts_with('/') {
        return None;
    }
    let bytes = path.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    use std::os::unix::ffi::OsStringExt;
    Some(PathBuf::from(std::ffi::OsString::from_vec(out)))
}

impl<M: FmuModel> Instance<M> {
    /// A new Co-Simulation instance, or the reason there cannot be one.
    pub fn new(
        name: &str,
        guid: &str,
        resource_location: Option<&str>,
        callbacks: Option<fmi2CallbackFunctions>,
        logging_on: bool,
    ) -> Result<Box<Instance<M>>, String> {
        Instance::with_interface(
            Interface::CoSimulation,
            name,
            guid,
            resource_location,
            callbacks,
            logging_on,
        )
    }

    /// A new instance for `interface`, or the reason there cannot be one (Model Exchange for a
    /// model without it).
    pub fn with_interface(
        interface: Interface,
        name: &str,
        guid: &str,
        resource_location: Option<&str>,
        callbacks: Option<fmi2CallbackFunctions>,
        logging_on: bool,
    ) -> Result<Box<Instance<M>>, String> {
        if interface == Interface::ModelExchange && !M::MODEL_EXCHANGE {
            return Err("this FMU supports Co-Simulation only (fmuType = fmi2CoSimulation)".into());
        }
        let ours = model_guid::<M>();
        if guid != ours {
            return Err(format!("GUID {guid} does not match this FMU's {ours}"));
        }
        let resources = resource_location.and_then(file_uri_to_path);
        let model = M::instantiate(resources.clone())?;
        let by_vr = M::table()
            .iter()
            .enumerate()
            .map(|(i, v)| ((v.value.base_type(), v.value_reference), i))
            .collect();
        Ok(Box::new(Instance {
            name: CString::new(name.replace('\0', "")).unwrap_or_default(),
            callbacks,
            logging_on,
            categories: [true; LOG_CATEGORIES.len()],
            phase: Phase::Instantiated,
            interface,
            resources,
            guid: ours,
            by_vr,
            states: HashMap::new(),
            model,
        }))
    }

    /// The instance name (for the C API's messages when the instance itself is busy).
    pub(crate) fn name(&self) -> &CStr {
        &self.name
    }

    /// The master's callbacks.
    pub(crate) fn callbacks(&self) -> Option<fmi2CallbackFunctions> {
        self.callbacks
    }

    /// The number of live FMU states of this instance.
    pub fn state_count(&self) -> usize {
        self.states.len()
    }

    /// Sends a message to the master's logger if its category is enabled; discards, errors and
    /// fatal errors are always sent, since each explains a status the master must act on. `%`
    /// is escaped as `%%`: masters run printf on the message.
    pub fn log(&self, status: fmi2Status, category: &str, message: &str) {
        if self.callbacks.is_none_or(|c| c.logger.is_none()) {
            return;
        }
        let enabled = match status {
            fmi2Status::fmi2Discard | fmi2Status::fmi2Error | fmi2Status::fmi2Fatal => true,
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
            self.callbacks.as_ref(),
            &self.name,
            status,
            category,
            message,
        );
    }

    pub fn log_event(&self, message: &str) {
        self.log(fmi2Status::fmi2OK, "logEvents", message);
    }

    /// The interface this instance was created for.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// The phase of the state machine.
    pub fn phase(&self) -> Phase {
        self.phase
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
    pub fn finish(&mut self, function: &str, outcome: Outcome) -> fmi2Status {
        match outcome {
            Ok(status) => status,
            Err(Failure::Refused(msg)) => {
                self.log(
                    fmi2Status::fmi2Error,
                    "logStatusError",
                    &format!("{function}: {msg}"),
                );
                fmi2Status::fmi2Error
            }
            Err(Failure::Failed(msg)) => {
                self.phase = Phase::Error;
                self.log(
                    fmi2Status::fmi2Error,
                    "logStatusError",
                    &format!("{function}: {msg}"),
                );
                fmi2Status::fmi2Error
            }
        }
    }

    /// A panic was caught at the boundary: the instance is unusable but can still be freed.
    pub fn fatal(&mut self, function: &str, what: &str) -> fmi2Status {
        self.phase = Phase::Fatal;
        self.log(
            fmi2Status::fmi2Fatal,
            "logStatusFatal",
            &format!("{function}: internal error: {what}"),
        );
        fmi2Status::fmi2Fatal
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
        Ok(fmi2Status::fmi2OK)
    }

    pub fn setup_experiment(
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
        let note = self
            .model
            .setup_experiment(start, tolerance)
            .map_err(Failure::Refused)?;
        if let Some(note) = note {
            self.log_event(&note);
        }
        Ok(fmi2Status::fmi2OK)
    }

    pub fn enter_initialization(&mut self) -> Outcome {
        self.phase = Phase::InitializationMode;
        self.log_event("entered initialization mode");
        Ok(fmi2Status::fmi2OK)
    }

    pub fn exit_initialization(&mut self) -> Outcome {
        self.model.exit_initialization().map_err(Failure::Failed)?;
        // FMI 2.0.4 §3.2.3: Model Exchange leaves initialisation into event mode, where the
        // master runs the first event iteration.
        self.phase = match self.interface {
            Interface::CoSimulation => Phase::StepComplete,
            Interface::ModelExchange => Phase::EventMode,
        };
        self.log_event("initialization done");
        Ok(fmi2Status::fmi2OK)
    }

    pub fn terminate(&mut self) -> Outcome {
        self.phase = Phase::Terminated;
        Ok(fmi2Status::fmi2OK)
    }

    pub fn reset(&mut self) -> Outcome {
        self.model = M::instantiate(self.resources.clone()).map_err(Failure::Failed)?;
        self.phase = Phase::Instantiated;
        self.log_event("reset to the instantiated state");
        Ok(fmi2Status::fmi2OK)
    }

    fn variable(&self, base: BaseType, vr: u32) -> Result<&'static Variable<M>, Failure> {
        match self.by_vr.get(&(base, vr)) {
            Some(&i) => Ok(&M::table()[i]),
            None => refused(format!("no {base:?} variable has value reference {vr}")),
        }
    }

    /// Reads values of one base type.
    pub fn get<T>(
        &mut self,
        base: BaseType,
        vrs: &[u32],
        out: &mut [T],
        read: impl Fn(&Value<M>, &M) -> T,
    ) -> Outcome {
        for (vr, slot) in vrs.iter().zip(out.iter_mut()) {
            let v = self.variable(base, *vr)?;
            // Outputs are computed only when one is asked for, so parameters stay readable
            // even where the outputs cannot be computed (e.g. a singular initial state).
            if v.causality == Causality::Output {
                self.model
                    .prepare_outputs(v.name)
                    .map_err(Failure::Refused)?;
            }
            *slot = read(&v.value, &self.model);
        }
        Ok(fmi2Status::fmi2OK)
    }

    /// Writes values of one base type, all or none: a refused value leaves every variable as
    /// it was.
    pub fn set<T: Copy + std::fmt::Debug>(
        &mut self,
        base: BaseType,
        vrs: &[u32],
        values: &[T],
        write: impl Fn(&Value<M>, &mut M, T) -> Option<Result<(), String>>,
    ) -> Outcome {
        let initialised = matches!(
            self.phase,
            Phase::StepComplete | Phase::EventMode | Phase::ContinuousTimeMode
        );
        let continuous_time = self.phase == Phase::ContinuousTimeMode;
        let mut model = self.model.clone();
        for (vr, value) in vrs.iter().zip(values) {
            let v = self.variable(base, *vr)?;
            // FMI 2.0.4 §3.2.3: in continuous-time mode only inputs (continuous ones: the only
            // ones these tables have) may be set; tunable parameters wait for event mode.
            let in_time = !(continuous_time && v.causality != Causality::Input);
            if !(in_time && v.settable(initialised)) {
                let why = match v.causality {
                    Causality::Parameter if continuous_time => {
                        "a parameter can change in event mode, not in continuous-time mode"
                    }
                    Causality::Parameter => "a fixed parameter cannot change after initialization",
                    _ => "only parameters and inputs can be set",
                };
                return refused(format!("cannot set {} (vr {vr}): {why}", v.name));
            }
            match write(&v.value, &mut model, *value) {
                Some(Ok(())) => model.variable_set(v.name),
                Some(Err(e)) => return refused(format!("{} = {value:?} refused: {e}", v.name)),
                None => return refused(format!("{} cannot be set", v.name)),
            }
        }
        self.model = model;
        Ok(fmi2Status::fmi2OK)
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Outcome {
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
        match self.model.do_step(h) {
            Ok(()) => Ok(fmi2Status::fmi2OK),
            // FMI 2.0.4 §4.2.4: a discarded step leads to stepFailed, from which the master may
            // read values, ask fmi2LastSuccessfulTime, restore a state, terminate, reset or free.
            Err(StepError::Discard(msg)) => {
                self.phase = Phase::StepFailed;
                self.log(
                    fmi2Status::fmi2Discard,
                    "logStatusDiscard",
                    &format!(
                        "fmi2DoStep: {msg}; the FMU stays at t = {} (fmi2LastSuccessfulTime)",
                        self.model.time()
                    ),
                );
                Ok(fmi2Status::fmi2Discard)
            }
            Err(StepError::Error(msg)) => Err(Failure::Failed(msg)),
        }
    }

    pub fn time(&self) -> f64 {
        self.model.time()
    }

    // ----- Model Exchange (FMI 2.0.4 §3.2).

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
        Ok(fmi2Status::fmi2OK)
    }

    pub fn enter_continuous_time_mode(&mut self) -> Outcome {
        self.phase = Phase::ContinuousTimeMode;
        Ok(fmi2Status::fmi2OK)
    }

    /// fmi2NewDiscreteStates: one update is final (newDiscreteStatesNeeded = false).
    pub fn new_discrete_states(&mut self, info: &mut fmi2EventInfo) -> Outcome {
        let u = self.model.event_update().map_err(Failure::Failed)?;
        if let Some(t) = u.next_time_event {
            if !t.is_finite() {
                return Err(Failure::Failed(format!(
                    "the model reported a next time event at {t}"
                )));
            }
        }
        let b = |x: bool| if x { FMI2_TRUE } else { FMI2_FALSE };
        *info = fmi2EventInfo {
            new_discrete_states_needed: FMI2_FALSE,
            terminate_simulation: b(u.terminate),
            nominals_of_continuous_states_changed: b(u.nominals_changed),
            values_of_continuous_states_changed: b(u.values_changed),
            next_event_time_defined: b(u.next_time_event.is_some()),
            next_event_time: u.next_time_event.unwrap_or(0.0),
        };
        if let Some(t) = u.next_time_event {
            self.log_event(&format!(
                "event update at t = {}: next time event at t = {t}",
                self.model.time()
            ));
        }
        Ok(fmi2Status::fmi2OK)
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
        Ok(fmi2Status::fmi2OK)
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
        Ok(fmi2Status::fmi2OK)
    }

    pub fn continuous_states(&mut self, x: &mut [f64]) -> Outcome {
        Self::check_n(x.len(), M::STATES.len(), "continuous states")?;
        self.model.continuous_states(x).map_err(Failure::Refused)?;
        Ok(fmi2Status::fmi2OK)
    }

    pub fn derivatives(&mut self, dx: &mut [f64]) -> Outcome {
        Self::check_n(dx.len(), M::STATES.len(), "continuous states")?;
        self.model.derivatives(dx).map_err(Failure::Refused)?;
        Ok(fmi2Status::fmi2OK)
    }

    pub fn nominals(&mut self, out: &mut [f64]) -> Outcome {
        Self::check_n(out.len(), M::STATES.len(), "continuous states")?;
        self.model.nominals(out);
        Ok(fmi2Status::fmi2OK)
    }

    pub fn event_indicators(&mut self, out: &mut [f64]) -> Outcome {
        Self::check_n(out.len(), M::EVENT_INDICATORS, "event indicators")?;
        self.model.event_indicators(out).map_err(Failure::Refused)?;
        Ok(fmi2Status::fmi2OK)
    }

    /// Whether the variable is a continuous state of the model.
    fn is_state(v: &Variable<M>) -> bool {
        M::STATES.iter().any(|s| s.name == v.name)
    }

    /// fmi2GetDirectionalDerivative: the value references are checked here (FMI 2.0.4 §3.2.2,
    /// §2.2.8): each unknown a Real output or state derivative, or in initialization mode an
    /// initial unknown (also a calculated parameter); each known a Real state or input. Then the
    /// model computes (or refuses: the default).
    pub fn directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        out: &mut [f64],
    ) -> Outcome {
        let init = self.phase == Phase::InitializationMode;
        for &vr in unknowns {
            let v = self.variable(BaseType::Real, vr)?;
            let derivative = M::STATES.iter().any(|s| s.derivative == v.name);
            let ok = v.causality == Causality::Output
                || derivative
                || (init && v.causality == Causality::CalculatedParameter);
            if !ok {
                return refused(format!(
                    "unknown {} (vr {vr}) is not an output or a state derivative{}",
                    v.name,
                    if init { " or an initial unknown" } else { "" }
                ));
            }
        }
        for &vr in knowns {
            let v = self.variable(BaseType::Real, vr)?;
            if !(v.causality == Causality::Input || Self::is_state(v)) {
                return refused(format!(
                    "known {} (vr {vr}) is not an input or a continuous state",
                    v.name
                ));
            }
        }
        if let Some(x) = seed.iter().find(|x| !x.is_finite()) {
            return refused(format!("seed value {x} is not finite"));
        }
        self.model
            .directional_derivative(unknowns, knowns, seed, out)
            .map_err(Failure::Refused)?;
        Ok(fmi2Status::fmi2OK)
    }

    fn snapshot(&self) -> Snapshot<M> {
        Snapshot {
            phase: self.phase,
            interface: self.interface,
            model: self.model.clone(),
        }
    }

    /// The key of one of this instance's live states; anything else is refused with what it
    /// is (only integers are compared: a state handle is never dereferenced).
    fn own_state(&self, state: fmi2FMUstate) -> Result<usize, Failure> {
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

    /// A new state of this instance, its handle as the master's fmi2FMUstate.
    fn new_state(&mut self, snap: Snapshot<M>) -> Result<fmi2FMUstate, Failure> {
        let h = STATES
            .insert(())
            .ok_or_else(|| Failure::Refused("too many live FMU states in this process".into()))?;
        self.states.insert(h.raw(), snap);
        Ok(h.as_ptr())
    }

    /// fmi2GetFMUstate: a new state, or the master's own one overwritten.
    pub fn get_state(&mut self, slot: &mut fmi2FMUstate) -> Outcome {
        let snap = self.snapshot();
        if let Some(old) = self.states.get_mut(&slot.addr()) {
            *old = snap;
        } else {
            *slot = self.new_state(snap)?;
        }
        Ok(fmi2Status::fmi2OK)
    }

    pub fn set_state(&mut self, state: fmi2FMUstate) -> Outcome {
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
        Ok(fmi2Status::fmi2OK)
    }

    pub fn free_state(&mut self, slot: &mut fmi2FMUstate) -> Outcome {
        if slot.is_null() {
            return Ok(fmi2Status::fmi2OK);
        }
        let h = self.own_state(*slot)?;
        self.states.remove(&h);
        STATES.remove(h);
        *slot = std::ptr::null_mut();
        Ok(fmi2Status::fmi2OK)
    }

    /// What marks this instance's serialised states.
    fn origin(&self) -> state::Origin<'_> {
        state::Origin {
            magic: &M::STATE_MAGIC,
            model: M::MODEL_NAME,
            guid: &self.guid,
            layout: M::STATE_LAYOUT,
            earlier: M::EARLIER_STATES,
        }
    }

    /// The serialised bytes of a state.
    pub fn serialize(&self, state: fmi2FMUstate) -> Result<Vec<u8>, Failure> {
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

    pub fn deserialize(&mut self, bytes: &[u8], slot: &mut fmi2FMUstate) -> Outcome {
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
                Phase::StepComplete | Phase::StepFailed => interface == Interface::CoSimulation,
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
                "the serialized state was taken in {interface:?}; this instance was created for {:?}",
                self.interface
            ));
        }
        let mut model = self.model.clone();
        let mut reader = state::ByteReader::new(frame.payload);
        model
            .load(frame.layout, &mut reader)
            .map_err(Failure::Refused)?;
        reader.finish().map_err(Failure::Refused)?;
        *slot = self.new_state(Snapshot {
            phase,
            interface,
            model,
        })?;
        Ok(fmi2Status::fmi2OK)
    }
}

#[cfg(test)]
mod tests {
    use super::{file_uri_to_path, release_states, STATES};
    use std::path::PathBuf;

    /// The unload's check (`functions::release_handles`): the state registry is released only
    /// when no state is live, and a handle made before the release is not live after it. (The
    /// only test of this crate's lib that makes FMU states: none runs beside it.)
    #[test]
    fn the_state_registry_is_released_only_when_no_state_is_live() {
        let h = STATES.insert(()).unwrap();
        assert!(!release_states(), "a state is live");
        assert!(STATES.contains(h.raw()), "and stays live");
        STATES.remove(h.raw());
        assert!(release_states());
        assert!(!STATES.contains(h.raw()));
    }

    #[test]
    fn resource_locations_are_file_uris() {
        let p = |s: &str| file_uri_to_path(s);
        assert_eq!(
            p("file:///tmp/fmu/resources"),
            Some(PathBuf::from("/tmp/fmu/resources"))
        );
        assert_eq!(
            p("file:/tmp/fmu/resources/"),
            Some(PathBuf::from("/tmp/fmu/resources/"))
        );
        assert_eq!(
            p("file://localhost/a%20b/c%25d"),
            Some(PathBuf::from("/a b/c%d"))
        );
        assert_eq!(p("file://otherhost/x"), None);
        assert_eq!(p("http://x/y"), None);
        assert_eq!(p("file:relative/path"), None);
        assert_eq!(p("file:///bad%2"), None);
        assert_eq!(p("file:///bad%zz"), None);
    }
}
