//! What the bridge counts: steps, simulated and wall time, messages in and out by type, frames
//! it could not use, lockstep timeouts, overruns and stale commands; and per ground-station
//! endpoint, what it received, refused and sent.

use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

#[derive(Clone, Debug, Default, Serialize)]
pub struct Stats {
    /// Runs started (one per autopilot connection in lockstep).
    pub runs: u64,
    pub steps: u64,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    /// Simulated over wall-clock time of the steps.
    pub real_time_factor: f64,
    /// Wall time inside the FMU (set inputs, doStep, get outputs), s.
    pub fmu_seconds: f64,
    /// Wall time in MAVLink encoding, writing and waiting for replies, s.
    pub io_seconds: f64,
    pub messages_in: BTreeMap<&'static str, u64>,
    pub messages_out: BTreeMap<&'static str, u64>,
    /// Input that was not a usable frame.
    #[serde(flatten)]
    pub dropped: Dropped,
    /// Lockstep replies that did not come within `sim.lockstep_timeout`.
    pub lockstep_timeouts: u64,
    /// Real-time steps that finished after their deadline.
    pub overruns: u64,
    /// Real time: the longest from a step's scheduled start to its end, s (an overrun: more
    /// than the period); 0 in lockstep, which has no deadline.
    pub worst_step: f64,
    /// Times the real-time thrust command went stale (thrust set to zero).
    pub stale_commands: u64,
    /// Steps run with zero thrust because the autopilot was disarmed.
    pub disarmed_steps: u64,
    /// Steps before the first HIL_ACTUATOR_CONTROLS (zero thrust, real-time pace).
    pub startup_steps: u64,
    /// Lockstep steps between runs, the plant resting (`sim.start = "armed"`, or after a run).
    pub rest_steps: u64,
    /// The ground-station endpoints' counters (filled in at the end).
    pub gcs: Vec<EndpointStats>,
}

/// Frames refused by the signing policy, by reason.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Refused {
    /// Unsigned where a signature is required.
    pub unsigned: u64,
    /// Signed, but not with the key.
    pub bad_signature: u64,
    /// Correctly signed, but not newer than the stream's last frame.
    pub replayed: u64,
}

/// One ground-station endpoint's counters.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EndpointStats {
    pub listen: String,
    pub datagrams: u64,
    pub bytes: u64,
    /// Frames with a valid CRC.
    pub frames: u64,
    #[serde(flatten)]
    pub dropped: Dropped,
    pub refused: Refused,
    /// Accepted frames addressed to another system or component.
    pub not_for_us: u64,
    /// Copies of a hoisting command already acted on (a duplicated datagram, or a
    /// retransmission with a higher `confirmation`): ACKed again, not applied.
    pub duplicate_commands: u64,
    pub messages_in: BTreeMap<&'static str, u64>,
    pub frames_out: u64,
    pub send_errors: u64,
    /// Frames whose handling failed inside the bridge (a bug; logged, the thread goes on).
    pub internal_errors: u64,
}

/// Input dropped by the frame reader, by reason.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Dropped {
    /// Bytes that were not part of any frame (garbage, truncated frames, dropped candidates).
    pub skipped_bytes: u64,
    /// Frame candidates whose CRC did not match.
    pub bad_crc: u64,
    /// Frame candidates with a message id the dialect does not know.
    pub unknown_ids: u64,
    /// CRC-valid frames whose content did not decode (unknown enum values, ...).
    pub unparseable: u64,
    /// Datagrams without one MAVLink frame.
    pub bad_datagrams: u64,
}

impl fmt::Display for Dropped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} bytes skipped, {} bad CRC, {} unknown ids, {} unparseable frames, {} bad datagrams",
            self.skipped_bytes,
            self.bad_crc,
            self.unknown_ids,
            self.unparseable,
            self.bad_datagrams
        )
    }
}

impl Stats {
    pub fn received(&mut self, name: &'static str) {
        *self.messages_in.entry(name).or_default() += 1;
    }

    pub fn sent(&mut self, name: &'static str) {
        *self.messages_out.entry(name).or_default() += 1;
    }

    /// Counts a run's wall time and the part of it spent in the FMU (the rest is MAVLink
    /// encoding, writing and waiting), and updates the real-time factor.
    pub fn add_run_time(&mut self, wall: f64, fmu: f64) {
        self.wall_seconds += wall;
        self.fmu_seconds += fmu;
        self.io_seconds += (wall - fmu).max(0.0);
        self.finish();
    }

    /// Updates the derived figure after steps were counted.
    pub fn finish(&mut self) {
        self.real_time_factor = if self.wall_seconds > 0.0 {
            self.sim_seconds / self.wall_seconds
        } else {
            0.0
        };
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "runs {}, steps {}, simulated {:.3} s in {:.3} s wall (real-time factor {:.1})",
            self.runs, self.steps, self.sim_seconds, self.wall_seconds, self.real_time_factor
        )?;
        if self.steps > 0 {
            let per = |s: f64| s / self.steps as f64 * 1e6;
            writeln!(
                f,
                "per step: FMU {:.2} µs, MAVLink I/O {:.2} µs",
                per(self.fmu_seconds),
                per(self.io_seconds)
            )?;
        }
        writeln!(
            f,
            "dropped: {}; lockstep timeouts {}, overruns {} (worst step {:.3} ms), stale commands {}, disarmed steps {}, startup steps {}, rest steps {}",
            self.dropped,
            self.lockstep_timeouts,
            self.overruns,
            self.worst_step * 1e3,
            self.stale_commands,
            self.disarmed_steps,
            self.startup_steps,
            self.rest_steps
        )?;
        for (dir, map) in [("in", &self.messages_in), ("out", &self.messages_out)] {
            let list: Vec<String> = map.iter().map(|(k, v)| format!("{k} {v}")).collect();
            writeln!(f, "messages {dir}: {}", list.join(", "))?;
        }
        for e in &self.gcs {
            writeln!(
                f,
                "ground-station endpoint {}: {} datagrams, {} frames, {} out; dropped: {}; refused: {} unsigned, {} bad signature, {} replayed; {} for others",
                e.listen,
                e.datagrams,
                e.frames,
                e.frames_out,
                e.dropped,
                e.refused.unsigned,
                e.refused.bad_signature,
                e.refused.replayed,
                e.not_for_us
            )?;
        }
        Ok(())
    }
}
