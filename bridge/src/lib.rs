//! Hosting the CHAYA-SC crane–airship model: the paper's gust scenario ([`scenario`]), the
//! generic FMU host ([`fmu_host`]) and the MAVLink bridge to an autopilot simulation: its
//! configuration ([`config`]), the FMU side ([`plant`]), the messages' physics ([`sensors`], [`noise`],
//! [`thrust`], [`gust`]), the raw MAVLink layer ([`wire`]) under the autopilot links ([`link`]) and
//! the ground-station side ([`gcs`]), the run loop that drives a link ([`run`]), the stand-in autopilot ([`standin`]); what a loop is told
//! while it runs ([`tokens`]); files replaced whole or not at all ([`atomic`]).

pub mod atomic;
pub mod cli;
pub mod config;
pub mod fmu_host;
pub mod gcs;
pub mod gust;
pub mod link;
pub mod logging;
pub mod noise;
pub mod package;
pub mod plant;
pub mod run;
pub mod scenario;
pub mod sensors;
pub mod standin;
pub mod thrust;
pub mod tokens;
pub mod wire;
