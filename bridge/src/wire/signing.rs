//! MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html): the secret key and link
//! id of the ground-station link, timestamps (10 µs since 2015-01-01) that only move forward,
//! also across restarts, and the check of incoming signatures with replay protection per
//! stream (link id, system, component). The SHA-256 signature itself is the crate's.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use mavlink::MAVLinkV2MessageRaw;

use super::framer::RawFrame;
use crate::config::Signing;

/// What the signature of an incoming frame says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with the key, newer than anything seen on its stream.
    Good,
    /// No signature (or MAVLink 1).
    Unsigned,
    /// A signature that does not match the key.
    BadSignature,
    /// A valid signature with a timestamp not after its stream's last one (or a new stream more
    /// than a minute behind the clock).
    Replayed,
}

/// A minute in signing timestamp units (10 µs).
const MINUTE: u64 = 60 * 100_000;

/// After a restart timestamps resume this far beyond the last saved one: saves happen once a
/// second, so a crash between two saves cannot reuse a timestamp.
const RESTART_MARGIN: u64 = 2 * 100_000;

pub struct Signer {
    key: [u8; 32],
    link_id: u8,
    /// The next outgoing timestamp.
    timestamp: u64,
    file: PathBuf,
    saved_at: Instant,
    /// The timestamp last written to the file.
    saved: u64,
    streams: HashMap<(u8, u8, u8), u64>,
}

fn now_timestamp() -> u64 {
    let since_unix = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (since_unix.saturating_sub(1_420_070_400_000_000) / 10) as u64
}

/// A key file: 32 raw bytes, or 64 hex digits (with optional surrounding white space).
pub fn read_key(path: &Path) -> Result<[u8; 32], String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Ok(k) = <[u8; 32]>::try_from(bytes.as_slice()) {
        return Ok(k);
    }
    let text = String::from_utf8_lossy(&bytes);
    let hex = text.trim();
    if hex.len() == 64 && hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        let mut k = [0u8; 32];
        for (i, byte) in k.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex digits");
        }
        return Ok(k);
    }
    Err(format!(
        "{}: a signing key must be 32 bytes, or 64 hex digits (this file has {} bytes)",
        path.display(),
        bytes.len()
    ))
}

impl Signer {
    /// The signer of the config, `None` without a key file.
    pub fn from_config(c: &Signing) -> Result<Option<Signer>, String> {
        if c.key_file.is_empty() {
            return Ok(None);
        }
        let key = read_key(Path::new(&c.key_file))?;
        let file = if c.timestamp_file.is_empty() {
            PathBuf::from(format!("{}.timestamp", c.key_file))
        } else {
            PathBuf::from(&c.timestamp_file)
        };
        let saved = match std::fs::read_to_string(&file) {
            // A signing timestamp has 48 bits (MAVLink 2 signing); anything larger is a damaged
            // file, and would overflow the restart margin below.
            Ok(t) => t
                .trim()
                .parse::<u64>()
                .ok()
                .filter(|&v| v < 1 << 48)
                .ok_or_else(|| {
                    format!(
                        "{}: not a signing timestamp (a whole number below 2^48)",
                        file.display()
                    )
                })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
            Err(e) => return Err(format!("{}: {e}", file.display())),
        };
        let mut s = Signer {
            key,
            link_id: c.link_id,
            timestamp: now_timestamp().max(saved.saturating_add(RESTART_MARGIN)),
            file,
            saved_at: Instant::now(),
            saved: 0,
            streams: HashMap::new(),
        };
        s.save()?;
        s.saved = s.timestamp;
        Ok(Some(s))
    }

    /// The next outgoing timestamp (for tests and logs).
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Writes the last timestamp used: once a second, or sooner when it moved on by half the
    /// restart margin since the last save (more than 100,000 frames a second), or when
    /// `force`d.
    pub fn persist(&mut self, force: bool) {
        let ahead = self.timestamp.saturating_sub(self.saved) > RESTART_MARGIN / 2;
        if force || ahead || self.saved_at.elapsed().as_secs_f64() >= 1.0 {
            if let Err(e) = self.save() {
                log::warn!("signing timestamp: {e}");
            }
            // Also after a failure: the next attempt comes a second or a margin later, not at
            // every frame.
            self.saved = self.timestamp;
            self.saved_at = Instant::now();
        }
    }

    /// Replaced whole ([`crate::atomic`]): a crash at any moment leaves a timestamp file that
    /// parses, the last one saved or this one.
    fn save(&self) -> Result<(), String> {
        crate::atomic::write(&self.file, format!("{}\n", self.timestamp).as_bytes())
            .map_err(|e| format!("{}: {e}", self.file.display()))
    }

    /// The signature of a whole signed frame (its last 6 bytes are not part of it).
    fn signature(&self, frame: &[u8]) -> [u8; 6] {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.as_mut_slice()[..frame.len()].copy_from_slice(frame);
        let mut signature = [0u8; 6];
        raw.calculate_signature(&self.key, &mut signature);
        signature
    }

    /// Appends link id, timestamp and signature to an unsigned MAVLink 2 frame whose
    /// incompatibility flags already say "signed" (the CRC covers them).
    pub fn sign(&mut self, frame: &mut Vec<u8>) {
        self.timestamp = self.timestamp.max(now_timestamp());
        frame.push(self.link_id);
        frame.extend_from_slice(&self.timestamp.to_le_bytes()[..6]);
        frame.extend_from_slice(&[0; 6]);
        let signature = self.signature(frame);
        let n = frame.len();
        frame[n - 6..].copy_from_slice(&signature);
        self.timestamp += 1;
        if self.timestamp.saturating_sub(self.saved) > RESTART_MARGIN / 2 {
            self.persist(false);
        }
    }

    /// Checks an incoming frame's signature and, if good, moves its stream's timestamp on.
    pub fn check(&mut self, f: &RawFrame) -> Verdict {
        if !f.is_signed() {
            return Verdict::Unsigned;
        }
        let b = &f.bytes;
        let n = b.len();
        // Header, CRC and signature at least (the frame reader guarantees more).
        if n < 10 + 2 + 13 {
            return Verdict::BadSignature;
        }
        let link = b[n - 13];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&b[n - 12..n - 6]);
        let ts = u64::from_le_bytes(ts);
        if self.signature(b) != b[n - 6..] {
            return Verdict::BadSignature;
        }
        let stream = (link, b[5], b[6]);
        let fresh = match self.streams.get(&stream) {
            Some(&last) => ts > last,
            None => ts + MINUTE >= self.timestamp.max(now_timestamp()),
        };
        if !fresh {
            return Verdict::Replayed;
        }
        self.streams.insert(stream, ts);
        // The signing spec: our own timestamp never falls behind a good one we received; but
        // a peer whose clock is more than a minute ahead does not drag ours along.
        if ts < now_timestamp() + MINUTE {
            self.timestamp = self.timestamp.max(ts + 1);
        }
        Verdict::Good
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
    use mavlink::MavHeader;

    fn signed_frame(s: &mut Signer) -> RawFrame {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(
            MavHeader::default(),
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        let mut bytes = raw.raw_bytes().to_vec();
        bytes.truncate(bytes.len() - 13);
        s.sign(&mut bytes);
        RawFrame { bytes }
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("crane-signing-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn config(dir: &Path, key: &[u8]) -> Signing {
        let key_file = dir.join("key");
        std::fs::write(&key_file, key).unwrap();
        Signing {
            key_file: key_file.display().to_string(),
            ..Signing::default()
        }
    }

    /// A timestamp file holding more than 48 bits (found reading the `signing` fuzz target: it
    /// overflowed the restart margin) is refused with the file's name, and the file is kept.
    #[test]
    fn a_timestamp_file_beyond_48_bits_is_refused() {
        let dir = scratch("huge");
        let c = config(&dir, &[7; 32]);
        let ts = dir.join("key.timestamp");
        std::fs::write(&ts, u64::MAX.to_string()).unwrap();
        let e = Signer::from_config(&c).err().expect("refused");
        assert!(e.contains("key.timestamp") && e.contains("2^48"), "{e}");
        assert_eq!(std::fs::read_to_string(&ts).unwrap(), u64::MAX.to_string());
        std::fs::write(&ts, ((1u64 << 48) - 1).to_string()).unwrap();
        assert!(Signer::from_config(&c).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn own_signatures_verify_once_and_replays_and_other_keys_are_refused() {
        let dir = scratch("verify");
        let mut a = Signer::from_config(&config(&dir, &[7; 32]))
            .unwrap()
            .unwrap();
        let mut b = Signer::from_config(&config(&dir, &[7; 32]))
            .unwrap()
            .unwrap();
        let f = signed_frame(&mut a);
        assert_eq!(b.check(&f), Verdict::Good);
        assert_eq!(b.check(&f), Verdict::Replayed);
        let hex: String = (0..32).map(|_| "08").collect();
        let mut other = Signer::from_config(&config(&dir, hex.as_bytes()))
            .unwrap()
            .unwrap();
        assert_eq!(other.key, [8; 32]);
        assert_eq!(other.check(&signed_frame(&mut a)), Verdict::BadSignature);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The acceptance rules of the MAVLink signing spec as implemented: a stream is (link id,
    /// system, component); a stream never seen is accepted only within a minute behind the clock
    /// (older is a replay); each stream's timestamps must increase; and a good frame moves our
    /// own timestamp past its own unless it is more than a minute ahead of the clock.
    #[test]
    fn new_streams_far_behind_the_clock_are_replays_and_streams_are_per_link() {
        let dir = scratch("streams");
        let sender = Signer::from_config(&config(&dir, &[3; 32]))
            .unwrap()
            .unwrap();
        let sender_for_bytes = || {
            Signer::from_config(&config(&dir, &[3; 32]))
                .unwrap()
                .unwrap()
        };
        let mut receiver = Signer::from_config(&config(&dir, &[3; 32]))
            .unwrap()
            .unwrap();
        let now = now_timestamp();
        // A frame signed with the key at any timestamp (`sign` never goes behind the clock).
        let at = |ts: u64, link: u8| {
            let mut bytes = signed_frame(&mut sender_for_bytes()).bytes;
            bytes.truncate(bytes.len() - 13);
            bytes.push(link);
            bytes.extend_from_slice(&ts.to_le_bytes()[..6]);
            bytes.extend_from_slice(&[0; 6]);
            let signature = sender.signature(&bytes);
            let n = bytes.len();
            bytes[n - 6..].copy_from_slice(&signature);
            RawFrame { bytes }
        };
        // A new stream 2 minutes behind: a replay; 30 s behind: good.
        let old = at(now - 2 * MINUTE, 0);
        assert_eq!(receiver.check(&old), Verdict::Replayed);
        let recent = at(now - MINUTE / 2, 0);
        assert_eq!(receiver.check(&recent), Verdict::Good);
        // The same timestamp on another link id is another stream: good once, then a replay.
        let other_link = at(now - MINUTE / 2, 1);
        assert_eq!(receiver.check(&other_link), Verdict::Good);
        assert_eq!(receiver.check(&other_link), Verdict::Replayed);
        // On a known stream, only newer timestamps pass, however recent.
        assert_eq!(
            receiver.check(&at(now - MINUTE / 2 - 1, 0)),
            Verdict::Replayed
        );
        assert_eq!(receiver.check(&at(now - MINUTE / 4, 0)), Verdict::Good);
        // A good frame 10 s ahead drags our timestamp past it; one an hour ahead does not.
        let ahead = now + MINUTE / 6;
        assert_eq!(receiver.check(&at(ahead, 2)), Verdict::Good);
        assert!(receiver.timestamp() > ahead);
        let far = now + 60 * MINUTE;
        assert_eq!(receiver.check(&at(far, 3)), Verdict::Good);
        assert!(
            receiver.timestamp() < far,
            "a peer's clock far ahead dragged ours along"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn timestamps_move_forward_across_restarts_even_when_the_clock_does_not() {
        let dir = scratch("restart");
        let c = config(&dir, &[1; 32]);
        let far = now_timestamp() + 1_000_000_000;
        std::fs::write(format!("{}.timestamp", c.key_file), format!("{far}\n")).unwrap();
        let mut s = Signer::from_config(&c).unwrap().unwrap();
        assert!(s.timestamp() > far);
        let _ = signed_frame(&mut s);
        let used = s.timestamp();
        s.persist(true);
        drop(s);
        let s = Signer::from_config(&c).unwrap().unwrap();
        assert!(s.timestamp() > used);
        std::fs::write(&c.key_file, b"short").unwrap();
        assert!(Signer::from_config(&c).err().unwrap().contains("32 bytes"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
