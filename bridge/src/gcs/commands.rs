//! COMMAND_LONG and COMMAND_INT: read from the raw payload (the crate's typed message does not
//! parse when the command id is one the dialect does not know, and every command still gets its
//! one COMMAND_ACK), and what each means for the crane.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavResult, WinchActions, AUTOPILOT_VERSION_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    HEARTBEAT_DATA,
};
use mavlink::MessageData;

use crate::wire::framer::RawFrame;

use super::telemetry::{Stream, MAX_INTERVAL_US};
use super::winch::{num, Request};

// Ids and values from the generated dialect: the raw payload carries plain numbers, and a
// constant pattern is what `match` needs.
pub const COMMAND_INT: u32 = COMMAND_INT_DATA::ID;
pub const COMMAND_LONG: u32 = COMMAND_LONG_DATA::ID;

const MAV_CMD_DO_WINCH: u16 = MavCmd::MAV_CMD_DO_WINCH as u16;
const MAV_CMD_SET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL as u16;
const MAV_CMD_REQUEST_MESSAGE: u16 = MavCmd::MAV_CMD_REQUEST_MESSAGE as u16;
// Deprecated in the dialect (REQUEST_MESSAGE supersedes them), but ground stations still send
// them; PROTOCOL_VERSION is how they decide to speak MAVLink 2.
#[allow(deprecated)]
const MAV_CMD_GET_MESSAGE_INTERVAL: u16 = MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL as u16;
#[allow(deprecated)]
const MAV_CMD_REQUEST_PROTOCOL_VERSION: u16 = MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION as u16;
#[allow(deprecated)]
const MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: u16 =
    MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES as u16;
#[allow(deprecated)]
pub const PROTOCOL_VERSION_ID: u32 = mavlink::dialects::ardupilotmega::PROTOCOL_VERSION_DATA::ID;

pub const HEARTBEAT_ID: u32 = HEARTBEAT_DATA::ID;
pub const AUTOPILOT_VERSION_ID: u32 = AUTOPILOT_VERSION_DATA::ID;

/// WINCH_ACTIONS, as DO_WINCH's param2 (a float) carries them.
const WINCH_RELAXED: u32 = WinchActions::WINCH_RELAXED as u32;
const WINCH_RELATIVE_LENGTH_CONTROL: u32 = WinchActions::WINCH_RELATIVE_LENGTH_CONTROL as u32;
const WINCH_RATE_CONTROL: u32 = WinchActions::WINCH_RATE_CONTROL as u32;
const WINCH_LOCK: u32 = WinchActions::WINCH_LOCK as u32;
const WINCH_DELIVER: u32 = WinchActions::WINCH_DELIVER as u32;
const WINCH_HOLD: u32 = WinchActions::WINCH_HOLD as u32;
const WINCH_RETRACT: u32 = WinchActions::WINCH_RETRACT as u32;
const WINCH_LOAD_LINE: u32 = WinchActions::WINCH_LOAD_LINE as u32;
const WINCH_ABANDON_LINE: u32 = WinchActions::WINCH_ABANDON_LINE as u32;
const WINCH_LOAD_PAYLOAD: u32 = WinchActions::WINCH_LOAD_PAYLOAD as u32;

/// A command as sent, whatever its id.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    pub id: u16,
    /// param1…param4 (the ones every command here uses).
    pub params: [f32; 4],
    pub target_system: u8,
    pub target_component: u8,
}

/// The command in a COMMAND_LONG or COMMAND_INT frame (`None` for other messages).
pub fn parse(f: &RawFrame) -> Option<Command> {
    let id = f.message_id();
    if id != COMMAND_LONG && id != COMMAND_INT {
        return None;
    }
    // MAVLink 2 trims trailing zeros: pad back to the full length. Both messages put
    // param1…4 first, then (after 12 more bytes) command, target_system, target_component.
    let mut p = [0u8; 40];
    let payload = f.payload();
    let n = payload.len().min(p.len());
    p[..n].copy_from_slice(&payload[..n]);
    let float = |i: usize| f32::from_le_bytes([p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]]);
    Some(Command {
        id: u16::from_le_bytes([p[28], p[29]]),
        params: [float(0), float(1), float(2), float(3)],
        target_system: p[30],
        target_component: p[31],
    })
}

/// What a command asks the crane to do, once acknowledged.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    None,
    /// Refused (DENIED), and why, for a STATUSTEXT (at most 50 characters).
    Refuse(String),
    /// A hoisting action for the plant loop, which decides against the drive's state.
    Winch(Request),
    Send(u32),
    SetInterval(Stream, f32),
    ReportInterval(Stream),
}

/// The answer to a command and what follows it. `crane`: addressed to the crane (not to the
/// airship component, which only answers for its identity).
pub fn decide(c: &Command, crane: bool) -> (MavResult, Action) {
    use MavResult::*;
    let message = |id: f32| -> Option<u32> {
        (id.is_finite() && id >= 0.0 && id.fract() == 0.0).then_some(id as u32)
    };
    let identity = |id: u32| {
        matches!(
            id,
            HEARTBEAT_ID | AUTOPILOT_VERSION_ID | PROTOCOL_VERSION_ID
        )
    };
    match c.id {
        MAV_CMD_DO_WINCH if crane => match winch(c.params) {
            Ok(r) => (MAV_RESULT_ACCEPTED, Action::Winch(r)),
            Err(why) => (MAV_RESULT_DENIED, Action::Refuse(why)),
        },
        MAV_CMD_REQUEST_MESSAGE => match message(c.params[0]) {
            Some(id) if identity(id) => (MAV_RESULT_ACCEPTED, Action::Send(id)),
            Some(id) if crane && Stream::from_id(id).is_some() => {
                (MAV_RESULT_ACCEPTED, Action::Send(id))
            }
            _ => (MAV_RESULT_UNSUPPORTED, Action::None),
        },
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES if c.params[0] == 1.0 => {
            (MAV_RESULT_ACCEPTED, Action::Send(AUTOPILOT_VERSION_ID))
        }
        MAV_CMD_REQUEST_PROTOCOL_VERSION if c.params[0] == 1.0 => {
            (MAV_RESULT_ACCEPTED, Action::Send(PROTOCOL_VERSION_ID))
        }
        MAV_CMD_SET_MESSAGE_INTERVAL if crane => {
            match message(c.params[0]).and_then(Stream::from_id) {
                // −1 off, 0 the default, else µs (above 1 kHz raised to it).
                Some(s)
                    if c.params[1] == -1.0 || (0.0..=MAX_INTERVAL_US).contains(&c.params[1]) =>
                {
                    (MAV_RESULT_ACCEPTED, Action::SetInterval(s, c.params[1]))
                }
                Some(_) => (MAV_RESULT_DENIED, Action::None),
                None => (MAV_RESULT_UNSUPPORTED, Action::None),
            }
        }
        MAV_CMD_GET_MESSAGE_INTERVAL if crane => {
            match message(c.params[0]).and_then(Stream::from_id) {
                Some(s) => (MAV_RESULT_ACCEPTED, Action::ReportInterval(s)),
                None => (MAV_RESULT_UNSUPPORTED, Action::None),
            }
        }
        _ => (MAV_RESULT_UNSUPPORTED, Action::None),
    }
}

/// The hoisting action of DO_WINCH's param1…4 (instance, action, length, rate; MAVLink's signs:
/// positive releases line), or why it is refused. Only the parameters an action uses are looked
/// at (HOLD, RETRACT, DELIVER and LOCK use none but the instance).
fn winch(p: [f32; 4]) -> Result<Request, String> {
    let [instance, action, length, rate] = p.map(f64::from);
    // Instance 1 (MAVProxy and MAVSDK count from 1) or 0: the crane has one hoist.
    if instance != 0.0 && instance != 1.0 {
        return Err(format!(
            "Winch instance {} denied: one winch, 0 or 1",
            num(instance)
        ));
    }
    let finite = |name: &str, x: f64| {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("Winch {name} {x} denied: not a number"))
        }
    };
    let code = (action.is_finite() && action >= 0.0 && action.fract() == 0.0 && action < 1e9)
        .then_some(action as u32);
    let line = |name: &str| format!("Winch {name} denied: line fixed to its load");
    match code {
        Some(WINCH_RELATIVE_LENGTH_CONTROL) => Ok(Request::RelativeLength {
            delta: finite("length", length)?,
            rate: finite("rate", rate)?,
        }),
        Some(WINCH_RATE_CONTROL) => Ok(Request::Rate(finite("rate", rate)?)),
        Some(WINCH_HOLD) => Ok(Request::Hold),
        Some(WINCH_RETRACT) => Ok(Request::Retract),
        Some(WINCH_DELIVER) => Ok(Request::Deliver),
        Some(WINCH_LOCK) => Ok(Request::Lock),
        // A freewheeling drum lets the load fall: the crane never relaxes.
        Some(WINCH_RELAXED) => Err("Winch RELAXED denied: freewheeling drops the load".into()),
        // The line is fixed to the drum and the load: nothing to load or abandon.
        Some(WINCH_LOAD_LINE) => Err(line("LOAD_LINE")),
        Some(WINCH_ABANDON_LINE) => Err(line("ABANDON_LINE")),
        Some(WINCH_LOAD_PAYLOAD) => Err(line("LOAD_PAYLOAD")),
        _ => Err(format!(
            "Winch action {} denied: no WINCH_ACTIONS",
            num(action)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavComponent, MavMessage, WINCH_STATUS_DATA};
    use mavlink::MavHeader;

    fn long(cmd: MavCmd, p: [f32; 4]) -> RawFrame {
        let mut bytes = Vec::new();
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            command: cmd,
            target_system: 1,
            target_component: MavComponent::MAV_COMP_ID_WINCH as u8,
            ..Default::default()
        });
        mavlink::write_v2_msg(&mut bytes, MavHeader::default(), &msg).unwrap();
        RawFrame { bytes }
    }

    #[test]
    fn do_winch_asks_the_loop_for_hoisting_and_refuses_what_the_crane_cannot_do() {
        let d = |p| decide(&parse(&long(MavCmd::MAV_CMD_DO_WINCH, p)).unwrap(), true);
        use MavResult::*;
        let winch = |r| (MAV_RESULT_ACCEPTED, Action::Winch(r));
        assert_eq!(
            d([1.0, 1.0, 2.0, 0.25]),
            winch(Request::RelativeLength {
                delta: 2.0,
                rate: 0.25
            })
        );
        assert_eq!(d([0.0, 2.0, 0.0, -0.5]), winch(Request::Rate(-0.5)));
        // Actions that use no length or rate ignore what is there, NaN included.
        assert_eq!(d([1.0, 5.0, f32::NAN, 7.0]), winch(Request::Hold));
        assert_eq!(d([1.0, 6.0, 0.0, 0.0]), winch(Request::Retract));
        assert_eq!(d([1.0, 4.0, 0.0, 0.0]), winch(Request::Deliver));
        assert_eq!(d([1.0, 3.0, 0.0, 0.0]), winch(Request::Lock));
        let denied = |p, text: &str| {
            let (result, action) = d(p);
            assert_eq!(result, MAV_RESULT_DENIED, "{p:?}");
            match action {
                Action::Refuse(why) => {
                    assert!(why.contains(text), "{why}");
                    assert!(why.len() <= 50, "{why}");
                }
                a => panic!("{a:?}"),
            }
        };
        denied([1.0, 0.0, 0.0, 0.0], "RELAXED denied: freewheeling");
        denied([1.0, 7.0, 0.0, 0.0], "LOAD_LINE denied");
        denied([1.0, 8.0, 0.0, 0.0], "ABANDON_LINE denied");
        denied([1.0, 9.0, 0.0, 0.0], "LOAD_PAYLOAD denied");
        denied([1.0, 1.0, f32::NAN, 0.0], "length NaN");
        denied([1.0, 2.0, 0.0, f32::INFINITY], "rate inf");
        denied([1.0, 2.5, 0.0, 0.0], "action 2.5");
        denied([1.0, 10.0, 0.0, 0.0], "action 10");
        denied([1.0, f32::NAN, 0.0, 0.0], "action");
        denied([1.0, -1.0, 0.0, 0.0], "action -1");
        denied([2.0, 5.0, 0.0, 0.0], "instance 2");
        denied([f32::NAN, 5.0, 0.0, 0.0], "instance");
    }

    #[test]
    fn message_intervals_beyond_the_longest_or_not_finite_are_denied() {
        let d = |p| {
            decide(
                &parse(&long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p)).unwrap(),
                true,
            )
        };
        use MavResult::*;
        let winch = WINCH_STATUS_DATA::ID as f32;
        assert_eq!(d([winch, 20_000.0, 0.0, 0.0]).0, MAV_RESULT_ACCEPTED);
        assert_eq!(d([winch, -1.0, 0.0, 0.0]).0, MAV_RESULT_ACCEPTED);
        for bad in [1e30, 1e25, f32::NAN, f32::INFINITY, -2.0, -0.5] {
            assert_eq!(d([winch, bad, 0.0, 0.0]).0, MAV_RESULT_DENIED, "{bad}");
        }
        assert_eq!(d([12345.0, 1000.0, 0.0, 0.0]).0, MAV_RESULT_UNSUPPORTED);
    }

    #[test]
    fn an_unknown_command_id_is_read_from_the_raw_payload() {
        let mut f = long(MavCmd::MAV_CMD_DO_WINCH, [0.0; 4]);
        // Patch the command id to one no dialect has, and fix the CRC.
        let at = 10 + 28;
        f.bytes[at..at + 2].copy_from_slice(&31_999u16.to_le_bytes());
        let end = f.bytes.len() - 2;
        let crc = mavlink::calculate_crc(&f.bytes[1..end], COMMAND_LONG_DATA::EXTRA_CRC);
        f.bytes[end..].copy_from_slice(&crc.to_le_bytes());
        assert!(f.decode().is_err(), "the typed message does not parse");
        let c = parse(&f).unwrap();
        assert_eq!(
            (c.id, c.target_system, c.target_component),
            (31_999, 1, MavComponent::MAV_COMP_ID_WINCH as u8)
        );
        assert_eq!(decide(&c, true).0, MavResult::MAV_RESULT_UNSUPPORTED);
    }
}
