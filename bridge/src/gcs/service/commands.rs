//! The command protocol: COMMAND_LONG and COMMAND_INT (read by [`crate::gcs::commands`]),
//! answered with COMMAND_ACK and the messages asked for.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

#[allow(deprecated)]
use mavlink::dialects::ardupilotmega::PROTOCOL_VERSION_DATA;
use mavlink::dialects::ardupilotmega::{
    MavMessage, MavProtocolCapability, MavResult, MavSeverity, AUTOPILOT_VERSION_DATA,
    MESSAGE_INTERVAL_DATA,
};

use crate::gcs::commands::{self, Action, AUTOPILOT_VERSION_ID, HEARTBEAT_ID, PROTOCOL_VERSION_ID};
use crate::gcs::shared::{Change, Done, Refusal};
use crate::gcs::telemetry::Stream;
use crate::wire::framer::RawFrame;

use super::{Addressee, Service, AIRSHIP};

fn version_number() -> u32 {
    let v = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xFF;
    let mut parts = env!("CARGO_PKG_VERSION").split('.');
    let (a, b, c) = (
        v(parts.next().unwrap_or("0")),
        v(parts.next().unwrap_or("0")),
        v(parts.next().unwrap_or("0")),
    );
    // FIRMWARE_VERSION_TYPE_OFFICIAL in the low byte.
    a << 24 | b << 16 | c << 8 | 0xFF
}

/// How long after a hoisting command a copy of it counts as a retransmission: ground stations
/// retry a command whose ACK they miss within a few seconds (MAVSDK: 3 tries 0.5 s apart;
/// QGroundControl: a few seconds), while an operator repeating the same command on purpose
/// does so after it has been acknowledged, with `confirmation` 0 and a new sequence number.
const RETRANSMISSION_WINDOW: Duration = Duration::from_secs(10);

/// The last hoisting command of one requester that the crane applied, to recognise its copies.
#[derive(Clone, Debug)]
pub(super) struct Acted {
    /// COMMAND_LONG or COMMAND_INT, and its payload padded to full length, `confirmation`
    /// zeroed.
    message_id: u32,
    payload: Vec<u8>,
    sequence: u8,
    confirmation: u8,
    result: MavResult,
    at: Instant,
}

/// The payload of a command frame, padded (MAVLink 2 trims trailing zeros), with COMMAND_LONG's
/// `confirmation` (byte 32) apart: (payload with it zeroed, confirmation).
fn command_key(f: &RawFrame) -> (Vec<u8>, u8) {
    let full = if f.message_id() == commands::COMMAND_LONG {
        33
    } else {
        35
    };
    let mut p = f.payload().to_vec();
    p.resize(full.max(p.len()), 0);
    let mut confirmation = 0;
    if f.message_id() == commands::COMMAND_LONG {
        confirmation = p[32];
        p[32] = 0;
    }
    (p, confirmation)
}

/// Whether `f` is a copy of the command `last` the crane acted on: the same command and
/// parameters, within [`RETRANSMISSION_WINDOW`], and either the same frame again (a datagram
/// the network duplicated: same sequence number and confirmation) or a retransmission
/// (COMMAND_LONG's `confirmation` counts them: higher than the one acted on). A hoisting
/// command is not idempotent (RELATIVE_LENGTH_CONTROL moves the target by a length from where
/// the drive is now): applied twice it would move the load twice.
pub(super) fn is_copy(last: &Acted, f: &RawFrame, now: Instant) -> bool {
    let (payload, confirmation) = command_key(f);
    last.message_id == f.message_id()
        && last.payload == payload
        && now.saturating_duration_since(last.at) < RETRANSMISSION_WINDOW
        && ((f.header().sequence == last.sequence && confirmation == last.confirmation)
            || confirmation > last.confirmation)
}

/// The hoisting commands acted on, by requester (system, component).
pub(super) type ActedOn = HashMap<(u8, u8), Acted>;

impl Service {
    pub(super) fn command(
        &mut self,
        k: usize,
        from: SocketAddr,
        requester: (u8, u8),
        who: Addressee,
        c: &commands::Command,
        f: &RawFrame,
    ) {
        let (mut result, action) = commands::decide(c, who == Addressee::Crane);
        if matches!(action, Action::Winch(_)) {
            if let Some(last) = self.acted.get(&requester) {
                if is_copy(last, f, Instant::now()) {
                    // Answered as the first time, not applied again.
                    self.endpoints[k].stats.duplicate_commands += 1;
                    log::info!(
                        "DO_WINCH from {from}: a copy of the command acted on (confirmation {}): ACK again, not applied",
                        command_key(f).1
                    );
                    let ack = self.sender.ack(
                        self.config.gcs.component_id,
                        c.id,
                        last.result,
                        requester,
                        self.signer.as_mut(),
                    );
                    self.endpoints[k].send_to(from, &ack);
                    return;
                }
            }
        }
        let component = match who {
            Addressee::Crane => self.config.gcs.component_id,
            Addressee::Airship => AIRSHIP,
        };
        let mut follow: Vec<MavMessage> = Vec::new();
        match action.clone() {
            Action::None => {}
            Action::Refuse(why) => {
                log::info!("DO_WINCH from {from}: {why}");
                self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &why, Some((k, from)));
            }
            Action::Winch(request) => {
                // The STATUSTEXTs before the ACK: a client that waits for the ACK has them.
                match self.shared.change(Change::Winch(request)) {
                    Ok(Done::Winch { notes, .. }) => {
                        log::info!("winch {request:?} from {from}");
                        for n in notes {
                            log::info!("{n}");
                            self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &n, Some((k, from)));
                        }
                    }
                    Ok(Done::Param) => {}
                    Err(refusal) => {
                        result = match refusal {
                            Refusal::Denied(_) => MavResult::MAV_RESULT_DENIED,
                            Refusal::NotRunning => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                            Refusal::Failed(_) => MavResult::MAV_RESULT_FAILED,
                        };
                        let text = match &refusal {
                            Refusal::Failed(e) => format!("Winch not applied: {e}"),
                            r => r.to_string(),
                        };
                        log::warn!("winch {request:?} from {from}: {text}");
                        self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &text, Some((k, from)));
                    }
                }
            }
            Action::Send(id) => {
                follow = self.message(id, component);
                if follow.is_empty() {
                    // A telemetry message before the first run: nothing to send yet.
                    result = MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
            }
            Action::SetInterval(s, us) => self.schedule.set_interval(s, us),
            Action::ReportInterval(s) => {
                follow = vec![MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                    interval_us: self.schedule.interval_us(s),
                    message_id: s.message_id() as u16,
                })]
            }
        }
        if result == MavResult::MAV_RESULT_UNSUPPORTED {
            log::debug!("unsupported command {} from {from}", c.id);
        }
        // Only what was applied: a copy of a refused command is decided again (and refused
        // again, or applied if the drive now allows it: it was not applied before).
        if matches!(action, Action::Winch(_)) && result == MavResult::MAV_RESULT_ACCEPTED {
            let (payload, confirmation) = command_key(f);
            self.acted.insert(
                requester,
                Acted {
                    message_id: f.message_id(),
                    payload,
                    sequence: f.header().sequence,
                    confirmation,
                    result,
                    at: Instant::now(),
                },
            );
        }
        let ack = self
            .sender
            .ack(component, c.id, result, requester, self.signer.as_mut());
        self.endpoints[k].send_to(from, &ack);
        for m in follow {
            let bytes = self.sender.frame(component, &m, self.signer.as_mut());
            self.endpoints[k].send_to(from, &bytes);
        }
        if matches!(action, Action::Winch(_)) {
            // The heartbeat shows the new mode at once.
            self.heartbeat();
        }
    }

    /// The message(s) asked for by REQUEST_MESSAGE (all of a stream: NAMED_VALUE_FLOAT and
    /// DEBUG_FLOAT_ARRAY are several); none when there is no data for them yet.
    /// PROTOCOL_VERSION is deprecated in the dialect, but ground stations still ask for it to
    /// decide to speak MAVLink 2.
    #[allow(deprecated)]
    fn message(&mut self, id: u32, component: u8) -> Vec<MavMessage> {
        match id {
            HEARTBEAT_ID => vec![self.heartbeat_message(component)],
            AUTOPILOT_VERSION_ID => vec![MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                flight_sw_version: version_number(),
                uid: u64::from(self.config.gcs.system_id) << 8 | u64::from(component),
                ..Default::default()
            })],
            PROTOCOL_VERSION_ID => vec![MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
                version: 200,
                min_version: 100,
                max_version: 200,
                spec_version_hash: [0; 8],
                library_version_hash: [0; 8],
            })],
            _ => {
                let (snap, winch) = {
                    let s = self.shared.lock();
                    (s.snapshot.clone(), s.winch)
                };
                match (Stream::from_id(id), snap) {
                    (Some(s), Some(snap)) => self.stream_messages(s, &snap, &winch),
                    _ => Vec::new(),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavCmd, COMMAND_LONG_DATA};
    use mavlink::MavHeader;

    fn winch(sequence: u8, confirmation: u8, delta: f32) -> RawFrame {
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_WINCH,
            param1: 1.0,
            param2: 1.0, // RELATIVE_LENGTH_CONTROL
            param3: delta,
            param4: 0.25,
            target_system: 1,
            target_component: 169,
            confirmation,
            ..Default::default()
        });
        let mut bytes = Vec::new();
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence,
        };
        mavlink::write_v2_msg(&mut bytes, h, &msg).unwrap();
        RawFrame { bytes }
    }

    fn acted(f: &RawFrame, at: Instant) -> Acted {
        let (payload, confirmation) = command_key(f);
        Acted {
            message_id: f.message_id(),
            payload,
            sequence: f.header().sequence,
            confirmation,
            result: MavResult::MAV_RESULT_ACCEPTED,
            at,
        }
    }

    #[test]
    fn a_duplicated_frame_and_a_retransmission_are_copies_a_new_command_is_not() {
        let now = Instant::now();
        let first = winch(7, 0, 0.5);
        let last = acted(&first, now);
        // The network duplicated the datagram: the same frame.
        assert!(is_copy(&last, &first, now));
        // The ground station missed the ACK and sent it again (confirmation 1, next sequence).
        assert!(is_copy(&last, &winch(8, 1, 0.5), now));
        // The operator sends the same command again: confirmation 0, a new sequence number.
        assert!(!is_copy(&last, &winch(9, 0, 0.5), now));
        // Another length: another command, whatever its confirmation.
        assert!(!is_copy(&last, &winch(8, 1, 0.75), now));
        // A retransmission of the retransmission acted on needs a higher confirmation still.
        let second = acted(&winch(8, 1, 0.5), now);
        assert!(!is_copy(&second, &winch(9, 1, 0.5), now));
        assert!(is_copy(&second, &winch(9, 2, 0.5), now));
        // Long after, not a retransmission any more.
        let later = now + RETRANSMISSION_WINDOW + Duration::from_millis(1);
        assert!(!is_copy(&last, &winch(8, 1, 0.5), later));
    }
}
