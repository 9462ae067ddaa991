//! The MAVLink side of the bridge: framing helpers and counters ([`frames`], [`stats`]), the
//! PX4 SITL lockstep server ([`lockstep`]), the wall-clock UDP mode ([`realtime`]) and the
//! weather endpoint ([`weather`]).

pub mod framer;
pub mod frames;
pub mod lockstep;
pub mod realtime;
pub mod sensor_stream;
pub mod stats;
pub mod weather;

pub use stats::Stats;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It ran for `sim.duration`.
    Completed,
    /// The autopilot disarmed (`sim.start = "armed"`).
    Disarmed,
    /// The autopilot link closed or failed first.
    Disconnected,
    /// SIGINT/SIGTERM.
    Stopped,
}
