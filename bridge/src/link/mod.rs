//! The autopilot's side of the bridge: what a link to an autopilot is to the run loop
//! ([`Links`], [`Link`]), and its two kinds, the PX4 SITL lockstep server ([`lockstep`]) and
//! the wall-clock UDP mode ([`realtime`]); the sensor messages both send ([`sensor_stream`]) and
//! the weather endpoint ([`weather`]). All on the raw MAVLink layer of [`crate::wire`]; the loop
//! that drives a link is [`crate::run`].

pub mod lockstep;
pub mod realtime;
pub mod sensor_stream;
pub mod weather;

use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::config::{Config, Start};
use crate::gust::{sample, Sample};
use crate::sensors::AxisState;
use crate::tokens::StopToken;
use crate::wire::Stats;

use sensor_stream::SensorStream;

/// What a mode fixes about its runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Terms {
    /// Simulated seconds per step (the FMU's communication step).
    pub period: f64,
    /// Steps of one run.
    pub run_steps: u64,
    /// When a run starts.
    pub start: Start,
    /// Gust samples apply when they arrive (wall-clock pace), not at their `time_usec` on the
    /// simulated clock (lockstep, so that a run does not depend on when a datagram came).
    pub gusts_on_arrival: bool,
    /// The mode has one link and one run (real time); else links come and go (lockstep).
    pub single_run: bool,
}

impl Terms {
    /// µs of the link's clock at its step `k` (k · period: no accumulated rounding; exact for
    /// the whole-µs lockstep step over any link's life).
    pub fn time_us(&self, k: u64) -> u64 {
        (k as f64 * self.period * 1e6).round() as u64
    }
}

/// Where a mode's links come from: the lockstep server's connections, or the one real-time
/// socket.
pub trait Links {
    type Link: Link;

    fn terms(&self) -> Terms;

    /// A link, if one is ready (waits a few ms at most). An error is one of the new link's
    /// socket: the bridge cannot serve it.
    fn accept(&mut self) -> std::io::Result<Option<Self::Link>>;
}

/// The link is gone (closed by the autopilot, or failed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Closed;

/// One step of the link as the loop hands it over: the state whose sensor messages go out now.
pub struct LinkStep<'a> {
    /// µs since the link's start, and the messages' `time_usec`.
    pub time_us: u64,
    pub time_usec: u64,
    pub state: &'a AxisState,
    /// The config in force: the run's (with the ground station's values), else the link's.
    pub config: &'a Config,
    /// Whether a run is in progress (else the plant rests).
    pub running: bool,
}

/// What the autopilot's messages mean beyond the thrust, for the loop to pass on.
#[derive(Debug, Default)]
pub struct Events {
    /// Gust samples from the autopilot's own messages (`weather.from_autopilot`), stamped on
    /// the link's clock.
    pub samples: Vec<Sample>,
    /// The autopilot link lost (true) or back (false).
    pub link_lost: Option<bool>,
    /// The thrust commands went stale (true) or came back (false).
    pub stale_thrust: Option<bool>,
}

/// Where a link reports: the counters, and what the autopilot's messages mean beyond the thrust.
pub struct Io<'a> {
    pub stats: &'a mut Stats,
    pub events: &'a mut Events,
}

/// One link to an autopilot, as the run loop drives it: step by step, sensors out, thrust in.
pub trait Link {
    /// One try at opening the link (lockstep: a read for the autopilot's HEARTBEAT); true once
    /// it is open.
    fn open(&mut self, io: &mut Io) -> Result<bool, Closed>;

    /// Waits for step `k`'s time on the wall clock, if the mode paces; returns early on `stop`.
    fn pace(&mut self, k: u64, stop: &StopToken);

    /// Sends the sensor messages of `step` and takes what the autopilot sent for it.
    fn exchange(&mut self, step: &LinkStep, io: &mut Io) -> Result<(), Closed>;

    /// Whether the autopilot says it is armed; `None` while it has not said (or never does).
    fn armed(&self) -> Option<bool>;

    /// The thruster force (F_Ax, F_Ay) for the run's next step under `config` (the run's), N;
    /// `t`: the run's simulated time, for the log.
    fn force(&mut self, config: &Config, t: f64, io: &mut Io) -> [f64; 2];

    /// After the plant stepped.
    fn stepped(&mut self, _stats: &mut Stats) {}

    /// The pace picks up from the next step (an FMU's instantiation is no lost time to catch
    /// up on).
    fn reanchor(&mut self) {}
}

/// A message from the autopilot that is not its thrust: a command is answered (the answer is
/// returned, to be queued), a gust sample goes to `events` when `weather.from_autopilot`.
pub fn other_message(
    msg: &MavMessage,
    config: &Config,
    sensors: &mut SensorStream,
    events: &mut Events,
) -> Option<MavMessage> {
    match msg {
        MavMessage::COMMAND_LONG(c) => Some(MavMessage::COMMAND_ACK(sensors.command(c))),
        MavMessage::WIND_COV(_) | MavMessage::WIND(_) if config.weather.from_autopilot => {
            events.samples.extend(sample(&config.site, msg));
            None
        }
        _ => None,
    }
}

/// Sleeps until `due`, in slices, so that a stop is seen during a slow pace.
pub fn sleep_until(due: Instant, stop: &StopToken) {
    while let Some(wait) = due.checked_duration_since(Instant::now()) {
        if stop.is_stopped() {
            return;
        }
        std::thread::sleep(wait.min(Duration::from_millis(50)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_link_clock_is_k_periods_in_whole_microseconds() {
        let lockstep = Terms {
            period: 0.004,
            run_steps: 25_000,
            start: Start::Connect,
            gusts_on_arrival: false,
            single_run: false,
        };
        // The lockstep step is whole µs: k · 4000 exactly, far beyond any run (2^36 steps: 8.7
        // years of a link).
        for k in [0, 1, 3, 25_000, 1 << 20, 1_000_000_007, 1 << 36] {
            assert_eq!(lockstep.time_us(k), k * 4000, "k = {k}");
        }
        // A real-time period need not be: rounded once, at k, not summed.
        let realtime = Terms {
            period: 1.0 / 30.0,
            ..lockstep
        };
        assert_eq!(realtime.time_us(3), 100_000);
        assert_eq!(realtime.time_us(3_000), 100_000_000);
    }

    #[test]
    fn commands_are_answered_and_wind_is_a_sample_only_when_the_autopilot_is_its_source() {
        use mavlink::dialects::ardupilotmega::{MavCmd, COMMAND_LONG_DATA, WIND_COV_DATA};
        let mut config = Config::default();
        let mut sensors = SensorStream::new(&config.site, &config.sensors, config.sim.step);
        let mut events = Events::default();
        let command = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 115.0,
            param2: 10_000.0,
            ..Default::default()
        });
        let Some(MavMessage::COMMAND_ACK(ack)) =
            other_message(&command, &config, &mut sensors, &mut events)
        else {
            panic!("a command gets its answer");
        };
        assert_eq!(ack.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
        let wind = MavMessage::WIND_COV(WIND_COV_DATA {
            time_usec: 7,
            wind_x: 3.0,
            ..Default::default()
        });
        config.weather.from_autopilot = false;
        assert!(other_message(&wind, &config, &mut sensors, &mut events).is_none());
        assert!(events.samples.is_empty());
        config.weather.from_autopilot = true;
        assert!(other_message(&wind, &config, &mut sensors, &mut events).is_none());
        let want = sample(&config.site, &wind).unwrap();
        assert_eq!(events.samples, vec![want]);
        assert_eq!(want.time_usec, 7);
    }
}
