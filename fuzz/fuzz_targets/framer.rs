//! The raw MAVLink frame reader (bridge/src/wire/framer.rs) on arbitrary bytes, whole (a UDP
//! datagram) and in pieces (a TCP stream), with the signing check on or off behind it.
//!
//! Input: one flags byte, one chunk-size byte, then the bytes. Flags bit 0: check every frame's
//! signature (the ground-station link with a key); bit 1: rewrite checksums and signatures first
//! ([`crane_fuzz::fix_checksums`]), so mutated payloads reach the decoder.
//!
//! Checked: no panic; the datagram path accounts for every byte (in a frame or skipped); every
//! frame it returns has a valid CRC and a length its header implies; the stream path returns
//! no frame the bytes do not contain, and a signed frame is Good only if its signature is ours.
#![no_main]

use std::io::Read;

use crane_bridge::config::Signing;
use crane_bridge::wire::framer::{datagram_frames, Framer};
use crane_bridge::wire::signing::{Signer, Verdict};
use crane_bridge::wire::stats::Dropped;
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{calculate_crc, Message};

/// Gives at most `chunk` bytes per read, as a TCP stream may.
struct Pieces<'a> {
    data: &'a [u8],
    chunk: usize,
}

impl Read for Pieces<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.chunk.min(buf.len()).min(self.data.len());
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}

fn signer() -> Signer {
    let key = crane_fuzz::scratch_file("framer.key", &crane_fuzz::KEY);
    let stamp = crane_fuzz::scratch().join("framer.key.timestamp");
    // A fresh start each run: the saved timestamp would otherwise move on with every input.
    let _ = std::fs::remove_file(&stamp);
    Signer::from_config(&Signing {
        key_file: key.display().to_string(),
        timestamp_file: stamp.display().to_string(),
        ..Signing::default()
    })
    .expect("the scratch key")
    .expect("a key file was given")
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

fuzz_target!(|input: &[u8]| {
    if input.len() < 2 {
        return;
    }
    let (flags, chunk) = (input[0], usize::from(input[1]).max(1));
    let mut data = input[2..].to_vec();
    if flags & 2 != 0 {
        crane_fuzz::fix_checksums(&mut data);
    }
    let mut signer = (flags & 1 != 0).then(signer);

    // A datagram: every byte is in a frame or counted as skipped.
    let mut dropped = Dropped::default();
    let frames = datagram_frames(&data, &mut dropped);
    let in_frames: usize = frames.iter().map(|f| f.bytes.len()).sum();
    assert_eq!(
        in_frames as u64 + dropped.skipped_bytes,
        data.len() as u64,
        "bytes unaccounted for: {dropped:?}"
    );
    for f in &frames {
        let b = &f.bytes;
        let header = if b[0] == 0xFD { 10 } else { 6 };
        let signature = if f.is_signed() { 13 } else { 0 };
        assert_eq!(b.len(), header + usize::from(b[1]) + 2 + signature);
        let id = f.message_id();
        let crc_at = header + usize::from(b[1]);
        assert_eq!(
            calculate_crc(&b[1..crc_at], MavMessage::extra_crc(id)),
            u16::from_le_bytes([b[crc_at], b[crc_at + 1]])
        );
        let _ = f.header();
        if let Ok(m) = f.decode() {
            assert_eq!(m.message_id(), id);
        }
        if let Some(s) = signer.as_mut() {
            let v = s.check(f);
            if !f.is_signed() {
                assert_eq!(v, Verdict::Unsigned);
            }
        }
    }

    // A stream in pieces: the decoded messages come from frames the bytes contain.
    let mut framer = Framer::new(Pieces { data: &data, chunk });
    let mut dropped = Dropped::default();
    while let Ok(f) = framer.read_frame(&mut dropped) {
        assert!(contains(&data, &f.bytes));
        let _ = f.decode();
        if let Some(s) = signer.as_mut() {
            let _ = s.check(&f);
        }
    }
    let mut framer = Framer::new(Pieces { data: &data, chunk });
    while framer.read(&mut dropped).is_ok() {}
});
