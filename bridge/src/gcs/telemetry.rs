//! The crane's telemetry: which FMU outputs it reads, and the messages it makes of them
//! (docs/gcs.md lists the names). Rates are wall-clock rates, per message, set by the config and
//! by SET_MESSAGE_INTERVAL.

use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavWinchStatusFlag, ATTITUDE_DATA, DEBUG_FLOAT_ARRAY_DATA,
    GLOBAL_POSITION_INT_DATA, LOCAL_POSITION_NED_DATA, NAMED_VALUE_FLOAT_DATA, WINCH_STATUS_DATA,
};

use mavlink::MessageData;

use crate::config::{GcsRates, Site};
use crate::sensors::STANDARD_GRAVITY;

use super::shared::Snapshot;
use super::winch::{self, WinchState};

/// The FMU variables read for telemetry, in [`Snapshot::values`] order: first the ones that
/// have a name of their own, then the winches.
pub const SIGNALS: [&str; 11] = [
    "cable.l",
    "cable.tension",
    "cable.theta",
    "cable.delta",
    "cuboid.x",
    "force.FC",
    "cable.tip",
    "cable.lDot",
    "cable.lDdot",
    // motion = spatial: the swing out of the plane and the cuboid across the axis (0 in the
    // planar model).
    "cable.phi",
    "cuboid.y",
];

/// Where the hoist's l, l̇, l̈ are in SIGNALS.
pub const DRIVE: [usize; 3] = [0, 7, 8];

/// The FMU's Enumeration output (`TensionStatus`) with the tension distribution's status.
pub const CDPM_STATUS: &str = "cdpm.status";

/// Number of winches of the crane.
pub const WINCHES: usize = 8;

/// The per-winch outputs, one DEBUG_FLOAT_ARRAY each: (array_id, name, output suffix).
pub const ARRAYS: [(u16, &str, &str); 3] = [
    (1, "WINCH_QD", "qDot"),
    (2, "WINCH_QDD", "qDdot"),
    (3, "WINCH_T", "tension"),
];

/// NAMED_VALUE_FLOAT names (at most 10 characters) of SIGNALS[2..].
pub const NAMED: [(&str, usize); 7] = [
    ("THETA", 2),
    ("DELTA", 3),
    ("CUBOID_X", 4),
    ("CRANE_FC", 5),
    ("CABLE_TIP", 6),
    ("PHI", 9),
    ("CUBOID_Y", 10),
];

/// Every FMU variable a snapshot reads, in order: SIGNALS, then the winch arrays.
pub fn variables() -> Vec<String> {
    let mut v: Vec<String> = SIGNALS.iter().map(|s| s.to_string()).collect();
    for (_, _, suffix) in ARRAYS {
        for k in 1..=WINCHES {
            v.push(format!("winch[{k}].{suffix}"));
        }
    }
    v
}

/// A telemetry message the crane streams.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    WinchStatus,
    NamedValues,
    DebugArrays,
    LocalPosition,
    GlobalPosition,
    Attitude,
}

impl Stream {
    pub const ALL: [Stream; 6] = [
        Stream::WinchStatus,
        Stream::NamedValues,
        Stream::DebugArrays,
        Stream::LocalPosition,
        Stream::GlobalPosition,
        Stream::Attitude,
    ];

    pub fn message_id(self) -> u32 {
        match self {
            Stream::WinchStatus => WINCH_STATUS_DATA::ID,
            Stream::NamedValues => NAMED_VALUE_FLOAT_DATA::ID,
            Stream::DebugArrays => DEBUG_FLOAT_ARRAY_DATA::ID,
            Stream::LocalPosition => LOCAL_POSITION_NED_DATA::ID,
            Stream::GlobalPosition => GLOBAL_POSITION_INT_DATA::ID,
            Stream::Attitude => ATTITUDE_DATA::ID,
        }
    }

    pub fn from_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    fn default_rate(self, r: &GcsRates) -> f64 {
        match self {
            Stream::WinchStatus => r.winch_status,
            Stream::NamedValues => r.named_values,
            Stream::DebugArrays => r.debug_arrays,
            _ => r.position,
        }
    }
}

/// When each stream is next due.
pub struct Schedule {
    /// (interval, next due); no interval: off.
    slots: Vec<(Option<Duration>, Instant)>,
    defaults: Vec<Option<Duration>>,
}

/// The longest interval a stream may have (SET_MESSAGE_INTERVAL asks in µs) ...
pub const MAX_INTERVAL_US: f32 = 1e8;
/// ... and the shortest: 1 kHz, the config's limit too (shorter would only busy the thread).
pub const MIN_INTERVAL_US: f32 = 1000.0;

fn interval(rate: f64) -> Option<Duration> {
    if rate > 0.0 {
        Duration::try_from_secs_f64(1.0 / rate).ok()
    } else {
        None
    }
}

impl Schedule {
    pub fn new(rates: &GcsRates) -> Schedule {
        let defaults: Vec<_> = Stream::ALL
            .iter()
            .map(|s| interval(s.default_rate(rates)))
            .collect();
        let now = Instant::now();
        Schedule {
            slots: defaults.iter().map(|&d| (d, now)).collect(),
            defaults,
        }
    }

    /// SET_MESSAGE_INTERVAL: µs > 0 (raised to [`MIN_INTERVAL_US`], at most
    /// [`MAX_INTERVAL_US`]), −1 off, 0 back to the default.
    pub fn set_interval(&mut self, s: Stream, interval_us: f32) {
        let i = s as usize;
        self.slots[i].0 = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            self.defaults[i]
        } else {
            let us = f64::from(interval_us.clamp(MIN_INTERVAL_US, MAX_INTERVAL_US));
            Duration::try_from_secs_f64(us * 1e-6).ok()
        };
        self.slots[i].1 = Instant::now();
    }

    /// The interval in µs as MESSAGE_INTERVAL reports it (−1: off).
    pub fn interval_us(&self, s: Stream) -> i32 {
        self.slots[s as usize]
            .0
            .map_or(-1, |d| d.as_micros().min(i32::MAX as u128) as i32)
    }

    /// The streams due now (each then moves on by its interval).
    pub fn due(&mut self, now: Instant) -> Vec<Stream> {
        let mut out = Vec::new();
        for (s, slot) in Stream::ALL.iter().zip(&mut self.slots) {
            if let (Some(d), due) = (slot.0, slot.1) {
                if now >= due {
                    out.push(*s);
                    // Behind by more than one interval (a stall): no burst to catch up.
                    let next = due.checked_add(d).unwrap_or(now);
                    slot.1 = if now > next {
                        now.checked_add(d).unwrap_or(now)
                    } else {
                        next
                    };
                }
            }
        }
        out
    }

    /// When the next stream is due, if any is on.
    pub fn next_due(&self) -> Option<Instant> {
        self.slots
            .iter()
            .filter(|(d, _)| d.is_some())
            .map(|(_, t)| *t)
            .min()
    }
}

fn time_ms(t: f64) -> u32 {
    (t * 1e3).round().clamp(0.0, u32::MAX as f64) as u32
}

fn time_us(t: f64) -> u64 {
    (t * 1e6).round().max(0.0) as u64
}

/// WINCH_STATUS of the hoist: the hanging length `cable.l`, its rate `cable.lDot` (positive:
/// paying out, MAVLink's "released"), the top tension in kg, unknown voltage/current/temperature;
/// HEALTHY while the tension distribution is feasible, and the drive's flags
/// ([`winch::flags`]).
pub fn winch_status(s: &Snapshot, w: &WinchState) -> MavMessage {
    let drive = s.drive();
    let mut status = winch::flags(w, &drive, &s.hoist);
    if s.tensions_feasible() {
        status |= MavWinchStatusFlag::MAV_WINCH_STATUS_HEALTHY;
    }
    MavMessage::WINCH_STATUS(WINCH_STATUS_DATA {
        time_usec: time_us(s.time),
        line_length: drive.l as f32,
        speed: drive.l_dot as f32,
        // In kilograms(-force): of standard gravity, whatever the model's g.
        tension: (s.values[1] / STANDARD_GRAVITY) as f32,
        voltage: f32::NAN,
        current: f32::NAN,
        status,
        temperature: i16::MAX,
    })
}

pub fn named_values(s: &Snapshot) -> Vec<MavMessage> {
    NAMED
        .iter()
        .map(|&(name, i)| {
            MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: time_ms(s.time),
                value: s.values[i] as f32,
                name: name.into(),
            })
        })
        .collect()
}

pub fn debug_arrays(s: &Snapshot) -> Vec<MavMessage> {
    ARRAYS
        .iter()
        .enumerate()
        .map(|(k, &(array_id, name, _))| {
            let mut data = [0f32; 58];
            let at = SIGNALS.len() + k * WINCHES;
            for (d, v) in data.iter_mut().zip(&s.values[at..at + WINCHES]) {
                *d = *v as f32;
            }
            MavMessage::DEBUG_FLOAT_ARRAY(DEBUG_FLOAT_ARRAY_DATA {
                time_usec: time_us(s.time),
                array_id,
                name: name.into(),
                data,
            })
        })
        .collect()
}

/// The airship's position for maps: level flight at the site's altitude, heading fixed.
pub fn position(stream: Stream, site: &Site, s: &Snapshot) -> MavMessage {
    let (north, east) = site.ned(s.airship.x, s.airship.y);
    let (vn, ve) = site.ned(s.airship.v, s.airship.vy);
    let t = time_ms(s.time);
    match stream {
        Stream::LocalPosition => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t,
            x: north as f32,
            y: east as f32,
            z: 0.0,
            vx: vn as f32,
            vy: ve as f32,
            vz: 0.0,
        }),
        Stream::GlobalPosition => {
            let (lat, lon) = site.geodetic(north, east);
            let heading = site.heading.rem_euclid(360.0);
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: t,
                lat: (lat * 1e7).round() as i32,
                lon: (lon * 1e7).round() as i32,
                alt: (site.altitude * 1e3).round() as i32,
                relative_alt: 0,
                vx: (vn * 100.0).round() as i16,
                vy: (ve * 100.0).round() as i16,
                vz: 0,
                hdg: (heading * 100.0).round() as u16,
            })
        }
        _ => MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll: 0.0,
            pitch: 0.0,
            yaw: site.heading.to_radians() as f32,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_their_fields_and_winch_tension_is_in_kilograms() {
        for (name, _) in NAMED {
            assert!(name.len() <= 10);
        }
        for (_, name, _) in ARRAYS {
            assert!(name.len() <= 10);
        }
        assert_eq!(variables().len(), SIGNALS.len() + 3 * WINCHES);
        let mut s = Snapshot {
            time: 0.0,
            airship: crate::sensors::AxisState::at_rest(9.81),
            values: vec![0.0; variables().len()],
            cdpm_status: 0,
            hoist: crane_model::hoist::Limits {
                l_min: 2.0,
                l_max: 25.0,
                v_max: 0.5,
                a_max: 0.25,
            },
        };
        s.values[1] = 9.80665 * 45.0;
        (s.values[0], s.values[7], s.values[8]) = (16.0, -0.25, 0.0);
        match winch_status(&s, &WinchState::default()) {
            MavMessage::WINCH_STATUS(w) => {
                assert!((w.tension - 45.0).abs() < 1e-4);
                assert_eq!((w.line_length, w.speed), (16.0, -0.25));
                assert_eq!(
                    w.status,
                    MavWinchStatusFlag::MAV_WINCH_STATUS_CLUTCH_ENGAGED
                        | MavWinchStatusFlag::MAV_WINCH_STATUS_MOVING
                        | MavWinchStatusFlag::MAV_WINCH_STATUS_HEALTHY
                );
            }
            m => panic!("{m:?}"),
        }
    }

    #[test]
    fn intervals_follow_set_message_interval() {
        let mut sch = Schedule::new(&GcsRates::default());
        assert_eq!(sch.interval_us(Stream::WinchStatus), 100_000);
        sch.set_interval(Stream::WinchStatus, -1.0);
        assert_eq!(sch.interval_us(Stream::WinchStatus), -1);
        sch.set_interval(Stream::WinchStatus, 20_000.0);
        assert_eq!(sch.interval_us(Stream::WinchStatus), 20_000);
        sch.set_interval(Stream::WinchStatus, 1.0);
        assert_eq!(sch.interval_us(Stream::WinchStatus), 1000, "1 kHz at most");
        sch.set_interval(Stream::WinchStatus, 0.0);
        assert_eq!(sch.interval_us(Stream::WinchStatus), 100_000);
        let now = Instant::now();
        // The airship's position streams are off by default (beside an autopilot they are its).
        assert_eq!(sch.interval_us(Stream::GlobalPosition), -1);
        assert_eq!(
            sch.due(now + Duration::from_millis(1)),
            [
                Stream::WinchStatus,
                Stream::NamedValues,
                Stream::DebugArrays
            ]
        );
        assert!(sch.due(now + Duration::from_millis(2)).is_empty());
    }
}
