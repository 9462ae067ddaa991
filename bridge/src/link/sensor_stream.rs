//! Which sensor messages go out at a step: HIL_GPS, HIL_STATE_QUATERNION and ODOMETRY at their
//! rates on simulated time (SET_MESSAGE_INTERVAL changes them), then HIL_SENSOR every step.
//! HIL_SENSOR goes last: it is what PX4 (and the stand-in) answer, and the ground truth of the
//! same instant must be there before the answer is computed.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HIL_GPS_DATA,
    HIL_STATE_QUATERNION_DATA, ODOMETRY_DATA,
};
use mavlink::MessageData;

use crate::config::{Sensors, Site};
use crate::sensors::{hil_gps, hil_sensor, hil_state, odometry, AxisState};

use super::frames::Outbox;
use super::Stats;

/// A message sent every `interval` µs of simulated time.
#[derive(Clone, Copy, Debug)]
struct Rate {
    interval: Option<u64>,
    default: Option<u64>,
    next: u64,
}

impl Rate {
    fn hz(rate: f64) -> Rate {
        let interval = (rate > 0.0).then(|| (1e6 / rate).round().max(1.0) as u64);
        Rate {
            interval,
            default: interval,
            next: 0,
        }
    }

    fn due(&mut self, t_us: u64) -> bool {
        match self.interval {
            Some(i) if t_us >= self.next => {
                // On the grid k · interval; after a gap (a new interval), from now on.
                self.next += i;
                if self.next <= t_us {
                    self.next = t_us + i;
                }
                true
            }
            _ => false,
        }
    }
}

pub struct SensorStream {
    site: Site,
    sensors: Sensors,
    gps: Rate,
    state: Rate,
    odometry: Rate,
}

impl SensorStream {
    pub fn new(site: &Site, sensors: &Sensors) -> SensorStream {
        SensorStream {
            site: site.clone(),
            sensors: sensors.clone(),
            gps: Rate::hz(sensors.gps_rate),
            state: Rate::hz(sensors.state_rate),
            odometry: Rate::hz(sensors.odometry_rate),
        }
    }

    /// Queues the messages due at `t_us` (µs since the run started) for state `s`.
    pub fn push(
        &mut self,
        s: &AxisState,
        t_us: u64,
        time_usec: u64,
        out: &mut Outbox,
        stats: &mut Stats,
    ) {
        if self.gps.due(t_us) {
            let m = hil_gps(&self.site, &self.sensors, s, time_usec);
            out.push(&MavMessage::HIL_GPS(m), stats);
        }
        if self.state.due(t_us) {
            out.push(
                &MavMessage::HIL_STATE_QUATERNION(hil_state(&self.site, s, time_usec)),
                stats,
            );
        }
        if self.odometry.due(t_us) {
            out.push(
                &MavMessage::ODOMETRY(odometry(&self.site, s, time_usec)),
                stats,
            );
        }
        out.push(
            &MavMessage::HIL_SENSOR(hil_sensor(&self.site, s, time_usec)),
            stats,
        );
    }

    /// The answer to a command on the simulator link: SET_MESSAGE_INTERVAL for the streamed
    /// messages (param2: µs, 0 the default rate, −1 off) is accepted, anything else unsupported.
    pub fn command(&mut self, c: &COMMAND_LONG_DATA) -> COMMAND_ACK_DATA {
        let result = if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
            let rate = match c.param1 as u32 {
                HIL_STATE_QUATERNION_DATA::ID => Some(&mut self.state),
                HIL_GPS_DATA::ID => Some(&mut self.gps),
                ODOMETRY_DATA::ID => Some(&mut self.odometry),
                _ => None,
            };
            match (rate, c.param2) {
                (Some(r), -1.0) => {
                    r.interval = None;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(r), 0.0) => {
                    r.interval = r.default;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(r), p) if p.is_finite() && p >= 1.0 => {
                    r.interval = Some(p.round() as u64);
                    r.next = 0;
                    MavResult::MAV_RESULT_ACCEPTED
                }
                (Some(_), _) => MavResult::MAV_RESULT_DENIED,
                (None, _) => MavResult::MAV_RESULT_UNSUPPORTED,
            }
        } else {
            MavResult::MAV_RESULT_UNSUPPORTED
        };
        log::info!(
            "autopilot command {:?} ({}, {}): {:?}",
            c.command,
            c.param1,
            c.param2,
            result
        );
        COMMAND_ACK_DATA {
            command: c.command,
            result,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_run_on_simulated_time() {
        let mut r = Rate::hz(50.0);
        let sent: Vec<u64> = (0..26).map(|k| k * 4000).filter(|&t| r.due(t)).collect();
        assert_eq!(sent, [0, 20000, 40000, 60000, 80000, 100000]);
        let mut off = Rate::hz(0.0);
        assert!(!off.due(0));
    }

    #[test]
    fn set_message_interval_changes_the_rate_and_is_acknowledged() {
        let mut s = SensorStream::new(&Site::default(), &Sensors::default());
        let mut c = COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 115.0,
            param2: 4000.0,
            ..Default::default()
        };
        assert_eq!(s.command(&c).result, MavResult::MAV_RESULT_ACCEPTED);
        let sent = (0..5).filter(|k| s.state.due(k * 4000)).count();
        assert_eq!(sent, 5);
        c.param2 = -1.0;
        s.command(&c);
        assert!(!s.state.due(100_000));
        c.param1 = 30.0; // ATTITUDE: not a simulator stream
        assert_eq!(s.command(&c).result, MavResult::MAV_RESULT_UNSUPPORTED);
    }
}
