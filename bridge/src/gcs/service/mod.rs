//! The ground-station thread: reads every endpoint's datagrams at the raw level (CRC, then the
//! signing policy, then decoding) and hands each frame to its protocol: parameters
//! ([`parameters`]), commands ([`commands`]), MAVFTP, answered with a NAK ([`ftp`]), and what
//! the crane says unasked, heartbeat, status, STATUSTEXT and telemetry ([`status`]). It never touches the FMU: changes go to the
//! plant loop through [`Shared`].

mod commands;
mod ftp;
mod parameters;
mod status;
#[cfg(test)]
mod tests;

use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::os::fd::AsRawFd;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavComponent, MavMessage, MavSeverity, MavState};
use mavlink::Message;

use crate::config::Config;
use crate::tokens::StatsRequest;
use crate::wire::framer::{datagram_frames, RawFrame};
use crate::wire::sender::Sender;
use crate::wire::signing::{Signer, Verdict};
use crate::wire::stats::EndpointStats;

use super::endpoint::Endpoint;
use super::params::Param;
use super::shared::Shared;
use super::telemetry::Schedule;

/// Datagrams read from one endpoint before telemetry gets its turn: a flood cannot starve it.
const BURST: usize = 1024;

/// The airship's own component (only with `gcs.airship_component`).
const AIRSHIP: u8 = MavComponent::MAV_COMP_ID_AUTOPILOT1 as u8;

pub struct Service {
    config: Config,
    endpoints: Vec<Endpoint>,
    shared: Arc<Shared>,
    table: Arc<Vec<Param>>,
    signer: Option<Signer>,
    sender: Sender,
    schedule: Schedule,
    next_heartbeat: Instant,
    last_status: Option<MavState>,
    /// Parameters set by a ground station (or loaded from the file): the ones saved.
    changed: BTreeSet<usize>,
    /// Asks for the endpoints' counters in the log.
    stats_request: StatsRequest,
    /// The last hoisting command of each requester, to recognise its copies.
    acted: commands::ActedOn,
}

/// Who a frame is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Addressee {
    Crane,
    Airship,
}

impl Service {
    pub fn new(
        config: Config,
        endpoints: Vec<Endpoint>,
        shared: Arc<Shared>,
        table: Arc<Vec<Param>>,
        signer: Option<Signer>,
        changed: BTreeSet<usize>,
        stats_request: StatsRequest,
    ) -> Service {
        let schedule = Schedule::new(&config.gcs.rates);
        Service {
            sender: Sender::new(config.gcs.system_id),
            config,
            endpoints,
            shared,
            table,
            signer,
            schedule,
            next_heartbeat: Instant::now(),
            last_status: None,
            changed,
            stats_request,
            acted: commands::ActedOn::new(),
        }
    }

    /// Serves until the bridge shuts down; then a last heartbeat and the counters.
    pub fn run(mut self) -> Vec<EndpointStats> {
        let mut buf = vec![0u8; 65536];
        // State changes of the loop (failsafes, the FMU's status) are looked at this often.
        let check = Duration::from_millis(50);
        let mut next_check = Instant::now();
        while !self.shared.shutdown.load(Ordering::Acquire) {
            let now = Instant::now();
            let next = self
                .schedule
                .next_due()
                .map_or(self.next_heartbeat, |t| t.min(self.next_heartbeat))
                .min(next_check);
            // Blocking, not spinning: ground stations block on their sockets too, and a
            // blocked pair hands over fastest here (docs/gcs.md, the gcs bench).
            for k in self.ready(next.saturating_duration_since(now)) {
                self.drain(k, &mut buf);
            }
            // Only when something is due: right after a reply the thread goes back to waiting,
            // so the scheduler runs the woken ground station at once.
            if Instant::now() < next {
                continue;
            }
            next_check = Instant::now() + check;
            // A bug here must not silence the crane: it is logged, and the thread goes on.
            if catch_unwind(AssertUnwindSafe(|| self.tick())).is_err() {
                log::error!("ground-station thread: a heartbeat or telemetry round failed");
            }
            if self.stats_request.take() {
                for e in &self.endpoints {
                    log::info!("ground-station endpoint {}: {:?}", e.stats.listen, e.stats);
                }
            }
        }
        self.heartbeat();
        let text = match &self.shared.lock().run_error {
            Some(e) => format!("Crane bridge stopped: {e}"),
            None => "Crane bridge stopped".into(),
        };
        self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &text, None);
        if let Some(s) = self.signer.as_mut() {
            s.persist(true);
        }
        self.endpoints.into_iter().map(|e| e.stats).collect()
    }

    /// The endpoints with datagrams waiting, after at most `wait`.
    fn ready(&self, wait: Duration) -> Vec<usize> {
        let mut fds: Vec<libc::pollfd> = self
            .endpoints
            .iter()
            .map(|e| libc::pollfd {
                fd: e.socket.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        // Rounded up: a wait below 1 ms must not become a busy poll.
        let ms = wait.as_micros().div_ceil(1000).min(1000) as libc::c_int;
        // SAFETY: `fds` is a valid array of `fds.len()` pollfd structures.
        let n = unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, ms) };
        if n <= 0 {
            return Vec::new();
        }
        (0..fds.len()).filter(|&k| fds[k].revents != 0).collect()
    }

    fn drain(&mut self, k: usize, buf: &mut [u8]) {
        for _ in 0..BURST {
            let (n, from) = match self.endpoints[k].socket.recv_from(buf) {
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    log::debug!("ground-station endpoint: receive: {e}");
                    return;
                }
            };
            self.receive(k, from, &buf[..n]);
        }
    }

    /// One datagram that endpoint `k` received from `from`: its frames, each through the
    /// signing policy to its protocol. Public (hidden) for the fuzz target of the request
    /// handlers, which drives a live service with it instead of through a socket.
    #[doc(hidden)]
    pub fn receive(&mut self, k: usize, from: SocketAddr, datagram: &[u8]) {
        let st = &mut self.endpoints[k].stats;
        st.datagrams += 1;
        st.bytes += datagram.len() as u64;
        let frames = datagram_frames(datagram, &mut st.dropped);
        if frames.is_empty() {
            st.dropped.bad_datagrams += 1;
        }
        for f in frames {
            self.endpoints[k].stats.frames += 1;
            if catch_unwind(AssertUnwindSafe(|| self.frame(k, from, &f))).is_err() {
                self.endpoints[k].stats.internal_errors += 1;
                log::error!("ground-station thread: a frame from {from} could not be handled");
            }
        }
    }

    /// The counters of endpoint `k` (hidden: for the fuzz target, which checks them).
    #[doc(hidden)]
    pub fn stats(&self, k: usize) -> &EndpointStats {
        &self.endpoints[k].stats
    }

    /// One frame with a valid CRC: the signing policy, then the content.
    fn frame(&mut self, k: usize, from: SocketAddr, f: &RawFrame) {
        let name =
            MavMessage::default_message_from_id(f.message_id()).map_or("?", |m| m.message_name());
        // With a key, only correctly signed frames make their sender a peer (unsigned
        // read-only ones from many ports must not push the ground stations off the list).
        let mut trusted = true;
        if let Some(signer) = self.signer.as_mut() {
            let refused = &mut self.endpoints[k].stats.refused;
            let verdict = signer.check(f);
            trusted = verdict == Verdict::Good;
            match verdict {
                Verdict::Good => {}
                Verdict::Unsigned
                    if self
                        .config
                        .gcs
                        .signing
                        .accept_unsigned
                        .iter()
                        .any(|m| m == name) => {}
                Verdict::Unsigned => {
                    refused.unsigned += 1;
                    log::debug!("refused an unsigned {name} from {from}");
                    return;
                }
                Verdict::BadSignature => {
                    refused.bad_signature += 1;
                    log::debug!("refused a {name} with a bad signature from {from}");
                    return;
                }
                Verdict::Replayed => {
                    refused.replayed += 1;
                    log::debug!("refused a replayed {name} from {from}");
                    return;
                }
            }
        }
        let h = f.header();
        let requester = (h.system_id as u8, h.component_id);
        if let Some(c) = super::commands::parse(f) {
            self.accepted(k, from, name, trusted);
            match self.addressee(c.target_system, c.target_component) {
                Some(who) => self.command(k, from, requester, who, &c, f),
                None => self.endpoints[k].stats.not_for_us += 1,
            }
            return;
        }
        let msg = match f.decode() {
            Ok(m) => m,
            Err(e) => {
                self.endpoints[k].stats.dropped.unparseable += 1;
                log::debug!("a {name} from {from} did not decode: {e}");
                return;
            }
        };
        self.accepted(k, from, name, trusted);
        let target = (msg.target_system_id(), msg.target_component_id());
        let crane = match target {
            (Some(s), Some(c)) => self.addressee(s, c) == Some(Addressee::Crane),
            _ => false,
        };
        if target.0.is_some() && !crane {
            self.endpoints[k].stats.not_for_us += 1;
            return;
        }
        match &msg {
            MavMessage::FILE_TRANSFER_PROTOCOL(req) => self.file_transfer(k, from, requester, req),
            _ => self.parameter_message(k, from, &msg),
        }
    }

    /// A frame passed the policy and was read: counted, and its sender (if `trusted`) a peer.
    fn accepted(&mut self, k: usize, from: SocketAddr, name: &'static str, trusted: bool) {
        let e = &mut self.endpoints[k];
        *e.stats.messages_in.entry(name).or_default() += 1;
        if trusted {
            e.touch(from);
        }
    }

    /// Whether a frame addressed to (system, component) is the crane's or the airship's.
    /// Commands to component 0 are the crane's alone, so each gets exactly one COMMAND_ACK.
    fn addressee(&self, system: u8, component: u8) -> Option<Addressee> {
        let g = &self.config.gcs;
        if system != 0 && system != g.system_id {
            return None;
        }
        if component == 0 || component == g.component_id {
            Some(Addressee::Crane)
        } else if g.airship_component && component == AIRSHIP {
            Some(Addressee::Airship)
        } else {
            None
        }
    }

    fn broadcast(&mut self, component: u8, m: &MavMessage) {
        let bytes = self.sender.frame(component, m, self.signer.as_mut());
        for e in &mut self.endpoints {
            e.broadcast(&bytes);
        }
    }

    fn reply(&mut self, k: usize, to: SocketAddr, m: &MavMessage) {
        let bytes = self
            .sender
            .frame(self.config.gcs.component_id, m, self.signer.as_mut());
        self.endpoints[k].send_to(to, &bytes);
    }
}
