//! What the crane says unasked: its HEARTBEAT (and the airship component's), the state in it
//! announced by STATUSTEXT when it changes, the loop's notices, and the telemetry that is due.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavSeverity, MavState, MavType, HEARTBEAT_DATA,
    MINOR_MAVLINK_VERSION, STATUSTEXT_DATA,
};

use crate::gcs::shared::{Snapshot, State};
use crate::gcs::telemetry::{self, Stream};
use crate::gcs::winch::WinchState;

use super::{Service, AIRSHIP};

/// The component's state in a HEARTBEAT.
pub fn system_status(s: &State) -> MavState {
    let infeasible = s.snapshot.as_ref().is_some_and(|x| !x.tensions_feasible());
    if s.run_error.is_some() {
        MavState::MAV_STATE_EMERGENCY
    } else if s.failsafe.link_lost || s.failsafe.stale_thrust || infeasible {
        MavState::MAV_STATE_CRITICAL
    } else if s.stabiliser() {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    }
}

fn status_text(status: MavState, s: &State) -> String {
    let why = match status {
        MavState::MAV_STATE_EMERGENCY => "the run failed".to_string(),
        MavState::MAV_STATE_CRITICAL => {
            let mut w: Vec<String> = Vec::new();
            if s.failsafe.link_lost {
                w.push("autopilot link lost".into());
            }
            if s.failsafe.stale_thrust {
                w.push("thrust commands stale".into());
            }
            if let Some(x) = s.snapshot.as_ref().filter(|x| !x.tensions_feasible()) {
                w.push(format!("no feasible cable tensions ({})", x.cdpm_status));
            }
            w.join(", ")
        }
        MavState::MAV_STATE_ACTIVE => "stabiliser on".into(),
        _ => "stabiliser off".into(),
    };
    let name = format!("{status:?}");
    format!("Crane {}: {why}", name.trim_start_matches("MAV_STATE_"))
}

impl Service {
    /// The state in force, announced by STATUSTEXT when it changed: every heartbeat goes
    /// through here, so none shows a state the ground station was not told of.
    fn refresh_status(&mut self) -> MavState {
        let (status, text) = {
            let s = self.shared.lock();
            let status = system_status(&s);
            let text = (self.last_status != Some(status)).then(|| status_text(status, &s));
            (status, text)
        };
        if let Some(text) = text {
            if self.last_status.is_some() {
                let severity = match status {
                    MavState::MAV_STATE_EMERGENCY => MavSeverity::MAV_SEVERITY_EMERGENCY,
                    MavState::MAV_STATE_CRITICAL => MavSeverity::MAV_SEVERITY_CRITICAL,
                    _ => MavSeverity::MAV_SEVERITY_INFO,
                };
                log::info!("{text}");
                self.statustext(severity, &text, None);
            }
            self.last_status = Some(status);
            // The new state in a heartbeat at once.
            self.next_heartbeat = Instant::now();
        }
        status
    }

    pub(super) fn heartbeat_message(&mut self, component: u8) -> MavMessage {
        let status = self.refresh_status();
        let s = self.shared.lock();
        // Never SAFETY_ARMED: beside a real autopilot a ground station reads that bit of any
        // component of the system as "the vehicle is armed". The stabiliser's state is in
        // system_status, the hoist's mode (a WINCH_ACTIONS value) in custom_mode.
        let (mavtype, custom_mode) = if component == AIRSHIP {
            (MavType::MAV_TYPE_AIRSHIP, 0)
        } else {
            (MavType::MAV_TYPE_WINCH, s.winch_mode())
        };
        let base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode,
            system_status: status,
            mavlink_version: MINOR_MAVLINK_VERSION,
        })
    }

    /// Heartbeats of the crane (and the airship component) to everyone.
    pub(super) fn heartbeat(&mut self) {
        let mut components = vec![self.config.gcs.component_id];
        if self.config.gcs.airship_component {
            components.push(AIRSHIP);
        }
        for c in components {
            let m = self.heartbeat_message(c);
            self.broadcast(c, &m);
        }
    }

    /// A STATUSTEXT to one requester, or to everyone (`None`).
    pub(super) fn statustext(
        &mut self,
        severity: MavSeverity,
        text: &str,
        to: Option<(usize, SocketAddr)>,
    ) {
        // 50 characters per STATUSTEXT; longer texts are cut (the log has them whole).
        let mut cut = text.to_string();
        while cut.len() > 50 {
            cut.pop();
        }
        let m = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: cut.as_str().into(),
            id: 0,
            chunk_seq: 0,
        });
        match to {
            Some((k, addr)) => self.reply(k, addr, &m),
            None => self.broadcast(self.config.gcs.component_id, &m),
        }
    }

    pub(super) fn stream_messages(
        &self,
        s: Stream,
        snap: &Snapshot,
        winch: &WinchState,
    ) -> Vec<MavMessage> {
        match s {
            Stream::WinchStatus => vec![telemetry::winch_status(snap, winch)],
            Stream::NamedValues => telemetry::named_values(snap),
            Stream::DebugArrays => telemetry::debug_arrays(snap),
            other => vec![telemetry::position(other, &self.config.site, snap)],
        }
    }

    /// Heartbeat, status changes and notices, and the telemetry that is due.
    pub(super) fn tick(&mut self) {
        let now = Instant::now();
        let due = self.schedule.due(now);
        self.refresh_status();
        let (notices, snap, winch) = {
            let mut s = self.shared.lock();
            (
                std::mem::take(&mut s.notices),
                // Only when something is due: a copy of the crane's state.
                (!due.is_empty()).then(|| s.snapshot.clone()).flatten(),
                s.winch,
            )
        };
        for (severity, text) in notices {
            self.statustext(severity, &text, None);
        }
        if now >= self.next_heartbeat {
            // Moved on first: a failure while sending must not make every round a heartbeat.
            self.next_heartbeat = now + Duration::from_secs(1);
            self.heartbeat();
            // The failsafe of the tension distribution needs the crane's state even with every
            // telemetry stream off.
            self.shared.snapshot_wanted.store(true, Ordering::Release);
            if let Some(s) = self.signer.as_mut() {
                s.persist(false);
            }
        }
        if due.is_empty() {
            return;
        }
        // A fresh snapshot for the next round; this one sends what the loop last read.
        self.shared.snapshot_wanted.store(true, Ordering::Release);
        let Some(snap) = snap else { return };
        for s in due {
            // The airship's position comes from the airship component when there is one.
            let from = match s {
                Stream::LocalPosition | Stream::GlobalPosition | Stream::Attitude
                    if self.config.gcs.airship_component =>
                {
                    AIRSHIP
                }
                _ => self.config.gcs.component_id,
            };
            for m in self.stream_messages(s, &snap, &winch) {
                self.broadcast(from, &m);
            }
        }
    }
}
