//! The CHAYA-SC crane–airship model ([`model`], free of any FMI concern), the generic FMI 2.0
//! Co-Simulation layer ([`fmi2`]) and the model's FMU binding ([`crane`]). Built as a cdylib,
//! this crate is `CraneAirship.so`, exporting the fmi2 C functions.

pub mod crane;
pub mod fmi2;
pub mod model;
