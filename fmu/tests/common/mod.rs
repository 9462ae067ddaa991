//! Helpers shared by the crane FMU's integration tests.

use crane_fmu::Crane;
use fmi2::FmuModel;

/// The value reference of the crane's variable `name`, from its table (the one source the C
/// API and the model description share).
pub fn vr(name: &str) -> u32 {
    Crane::table()
        .iter()
        .find(|v| v.name == name)
        .unwrap_or_else(|| panic!("{name}"))
        .value_reference
}
