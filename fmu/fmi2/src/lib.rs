//! A thin, generic FMI 2.0 Co-Simulation layer, in the spirit of the Reference FMUs' shared
//! `fmi2Functions.c`: a model provides its variable table and its equations through
//! [`FmuModel`]; this layer provides everything FMI — the C ABI ([`functions`], exported for one
//! model by [`export_fmi2!`]), the state machine and logging ([`instance`]), FMU-state
//! serialisation ([`state`]) and the `modelDescription.xml` ([`description`]). It names no
//! model: the crane's FMU (`fmu/`) and a toy oscillator (`fmu/oscillator/`) both build on it.

pub mod description;
mod export;
pub mod functions;
pub mod instance;
pub mod state;
pub mod types;
pub mod variables;

use std::path::PathBuf;

use model_description::DefaultExperiment;

pub use state::ByteReader;
pub use variables::{Value, Variable};

/// An enumeration type: name, description and items (name, value, description).
pub type EnumerationType = (
    &'static str,
    &'static str,
    &'static [(&'static str, i32, &'static str)],
);

/// Why a step was not completed.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// The step was not taken, but a smaller one may be (e.g. a work cap): `fmi2Discard`. The
    /// model must be left consistent at [`FmuModel::time`], which the layer reports as
    /// `fmi2LastSuccessfulTime` and from which the master may retry after `fmi2SetFMUstate`.
    Discard(String),
    /// The model failed (a blow-up, a singular system): `fmi2Error`.
    Error(String),
}

impl From<String> for StepError {
    fn from(message: String) -> StepError {
        StepError::Error(message)
    }
}

/// What a model provides to be exported as an FMU.
pub trait FmuModel: Clone + Send + Sized + 'static {
    /// modelName and modelIdentifier (the binary's name).
    const MODEL_NAME: &'static str;
    /// The first 8 bytes of every serialised FMU state of this model, so that a buffer of
    /// another model is refused by name.
    const STATE_MAGIC: [u8; 8];
    const VERSION: &'static str;
    const DESCRIPTION: &'static str;
    const AUTHOR: &'static str;
    const LICENSE: &'static str;

    /// The variable table, built once.
    fn table() -> &'static [Variable<Self>];
    /// The enumeration types the table's Enumeration variables declare.
    fn enumerations() -> &'static [EnumerationType];
    fn default_experiment() -> DefaultExperiment;

    /// A model with every variable at its start value; `resources` is the FMU's resources folder.
    fn instantiate(resources: Option<PathBuf>) -> Result<Self, String>;
    /// fmi2SetupExperiment: the start time, and the master's relative tolerance if it gave one
    /// (finite and positive: the layer refuses any other). A model with a solver decides how to
    /// use it; `Ok(Some(note))` says what it did, for the log.
    fn setup_experiment(
        &mut self,
        start_time: f64,
        tolerance: Option<f64>,
    ) -> Result<Option<String>, String>;
    /// fmi2ExitInitializationMode: the parameters are final; check them and start.
    fn exit_initialization(&mut self) -> Result<(), String>;
    /// Called before the output `name` is read, so that it reflects the latest inputs (a model
    /// may compute only what that output needs).
    fn prepare_outputs(&mut self, name: &str) -> Result<(), String>;
    /// The model's time, s.
    fn time(&self) -> f64;
    /// Advances by h from `time()`.
    fn do_step(&mut self, h: f64) -> Result<(), StepError>;
    /// Called after fmi2Set* has written the variable `name`, on the copy of the model the call
    /// works on (so it is kept only if every value of the call is accepted): a model can tell a
    /// value the master chose from a default, e.g. a tolerance fmi2SetupExperiment would set.
    fn variable_set(&mut self, _name: &str) {}
    /// The layout of what [`FmuModel::save`] writes: raised whenever it changes, so that
    /// [`FmuModel::load`] can still read the layouts of earlier releases.
    const STATE_LAYOUT: u32 = 1;
    /// The GUIDs of earlier releases whose serialized states this one still reads (their
    /// layout is in the frame); a state of any other GUID is refused.
    const EARLIER_STATES: &'static [&'static str] = &[];
    /// Appends everything needed to continue bit-identically (time, state, parameters, inputs,
    /// solver state) in a portable byte format, of layout [`FmuModel::STATE_LAYOUT`].
    fn save(&self, out: &mut Vec<u8>);
    /// Restores what [`FmuModel::save`] wrote in `layout` (this release's or an earlier one's);
    /// refuses anything inconsistent.
    fn load(&mut self, layout: u32, input: &mut ByteReader) -> Result<(), String>;
}
