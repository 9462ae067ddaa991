//! The command protocol: COMMAND_LONG and COMMAND_INT (read by [`crate::gcs::commands`]),
//! answered with COMMAND_ACK and the messages asked for.

use std::net::SocketAddr;

#[allow(deprecated)]
use mavlink::dialects::ardupilotmega::PROTOCOL_VERSION_DATA;
use mavlink::dialects::ardupilotmega::{
    MavMessage, MavProtocolCapability, MavResult, MavSeverity, AUTOPILOT_VERSION_DATA,
    MESSAGE_INTERVAL_DATA,
};

use crate::gcs::commands::{self, Action, AUTOPILOT_VERSION_ID, HEARTBEAT_ID, PROTOCOL_VERSION_ID};
use crate::gcs::shared::{Change, Done, Refusal};
use crate::gcs::telemetry::Stream;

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

impl Service {
    pub(super) fn command(
        &mut self,
        k: usize,
        from: SocketAddr,
        requester: (u8, u8),
        who: Addressee,
        c: &commands::Command,
    ) {
        let (mut result, action) = commands::decide(c, who == Addressee::Crane);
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
