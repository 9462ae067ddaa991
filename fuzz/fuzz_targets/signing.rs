//! The signature check with its replay state (bridge/src/wire/signing.rs): a sequence of
//! frames, signed with the key or another one, at timestamps around the clock, on several
//! streams (link id, system, component), some mutated after signing, checked by one signer
//! started from a fuzzed timestamp file.
//!
//! Checked against a model of the MAVLink signing rules written here: a frame signed with
//! another key or altered is never Good; on a known stream only a strictly newer timestamp is
//! Good (no replay ever passes); a new stream is Good within a minute behind the clock (not
//! asserted within a second of that edge: the clock moves while the check runs).
#![no_main]

use std::collections::HashMap;

use arbitrary::Arbitrary;
use crane_bridge::config::Signing;
use crane_bridge::wire::framer::RawFrame;
use crane_bridge::wire::signing::{Signer, Verdict};
use crane_fuzz::{frame_signed, now_timestamp, KEY, MINUTE};
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA, PARAM_REQUEST_READ_DATA};
use mavlink::MavHeader;

#[derive(Arbitrary, Debug)]
struct Input {
    /// The timestamp file's text at start (a restart).
    timestamp_file: Option<String>,
    link_id: u8,
    frames: Vec<Frame>,
}

#[derive(Arbitrary, Debug)]
struct Frame {
    link: u8,
    system: u8,
    component: u8,
    /// The signing timestamp, relative to the clock, in units of 10 ms.
    offset: i32,
    other_key: bool,
    /// Flip the bits of one byte (index, bits) after signing.
    flip: Option<(u16, u8)>,
    request: bool,
    /// Raw bytes instead (a frame as a peer might send it, CRC and all unchecked).
    raw: Option<Vec<u8>>,
}

fuzz_target!(|input: Input| {
    let key = crane_fuzz::scratch_file("signing.key", &KEY);
    let stamp = crane_fuzz::scratch().join("signing.key.timestamp");
    match &input.timestamp_file {
        Some(t) => std::fs::write(&stamp, t).expect("the scratch folder"),
        None => {
            let _ = std::fs::remove_file(&stamp);
        }
    }
    let config = Signing {
        key_file: key.display().to_string(),
        timestamp_file: stamp.display().to_string(),
        link_id: input.link_id,
        ..Signing::default()
    };
    let Ok(Some(mut signer)) = Signer::from_config(&config) else {
        return;
    };
    // A fuzzed file may start the signer far ahead; the model below needs its start.
    let mut last: HashMap<(u8, u8, u8), u64> = HashMap::new();
    for f in input.frames.iter().take(64) {
        if let Some(raw) = &f.raw {
            // Through the frame reader, as every frame the bridge checks comes (a RawFrame is
            // the reader's: a CRC-valid frame of a known id).
            let mut dropped = Default::default();
            for f in crane_bridge::wire::framer::datagram_frames(raw, &mut dropped) {
                let _ = signer.check(&f);
            }
            continue;
        }
        let now = now_timestamp();
        let ts = (now as i64 + i64::from(f.offset) * 1000).clamp(0, (1 << 48) - 1) as u64;
        let header = MavHeader {
            system_id: u32::from(f.system),
            component_id: f.component,
            sequence: 0,
        };
        let msg = if f.request {
            MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: 1,
                target_component: 169,
                param_id: "CTRL_KP_THETA".into(),
            })
        } else {
            MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
        };
        let key = if f.other_key { [0xA5; 32] } else { KEY };
        let mut bytes = frame_signed(header, &msg, &key, f.link, ts);
        let mut altered = false;
        if let Some((at, bits)) = f.flip {
            let at = usize::from(at) % bytes.len();
            // The signature covers everything but itself and the first byte... which is the
            // magic: leave the magic, so the frame stays a signed MAVLink 2 frame.
            if at > 2 && bits != 0 {
                bytes[at] ^= bits;
                altered = true;
            }
        }
        let before = signer.timestamp().max(now_timestamp());
        let stream = (f.link, f.system, f.component);
        let v = signer.check(&RawFrame { bytes });
        if f.other_key || altered {
            assert_ne!(v, Verdict::Good, "a frame not signed with the key passed");
            continue;
        }
        match last.get(&stream) {
            Some(&l) => {
                let want = if ts > l {
                    Verdict::Good
                } else {
                    Verdict::Replayed
                };
                assert_eq!(v, want, "stream {stream:?}: last {l}, this {ts}");
            }
            None => {
                let edge = (ts + MINUTE).abs_diff(before);
                if edge > 100_000 {
                    let want = if ts + MINUTE >= before {
                        Verdict::Good
                    } else {
                        Verdict::Replayed
                    };
                    assert_eq!(v, want, "new stream {stream:?} at {ts}, clock {before}");
                }
            }
        }
        if v == Verdict::Good {
            if let Some(&l) = last.get(&stream) {
                assert!(ts > l, "a replay passed");
            }
            last.insert(stream, ts);
        }
    }
});
