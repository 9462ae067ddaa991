//! Hosting the CHAYA-SC crane–airship model: the paper's gust scenario ([`scenario`]), with the
//! FMU host and the MAVLink bridge to come.

pub mod fmu_host;
pub mod package;
pub mod scenario;
