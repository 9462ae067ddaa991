//! The CHAYA-SC crane–airship model ([`model`]), free of any FMI concern.

pub mod model;
