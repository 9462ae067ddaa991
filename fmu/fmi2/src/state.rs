//! The serialised FMU state: an explicit, versioned, portable byte format.
//!
//! Layout (all integers and reals little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | the model's magic ([`crate::FmuModel::STATE_MAGIC`]) |
//! | 4 | format version (u32) |
//! | 4 + n | GUID length (u32) and its UTF-8 bytes |
//! | 4 | the model's payload layout ([`crate::FmuModel::STATE_LAYOUT`], u32; from format version 2 on: a version-1 frame holds layout 1) |
//! | 1 | instance phase (see `instance::Phase`); its high bit set for a Model Exchange instance (states written before Model Exchange existed have it clear: Co-Simulation) |
//! | 8 + m | payload length (u64) and the model's payload ([`crate::FmuModel::save`]) |
//! | 8 | FNV-1a 64 checksum of everything before it |
//!
//! Reading checks each field and the checksum before anything is restored, so a buffer from
//! another FMU or version, a truncated, corrupted or random one is refused, never trusted. A
//! state of an earlier release is read when the model lists that release's GUID
//! ([`crate::FmuModel::EARLIER_STATES`]) and knows its layout.

use crate::variables::fnv1a64;

pub const FORMAT_VERSION: u32 = 2;
const CHECKSUM_SEED: u64 = 0xcbf2_9ce4_8422_2325;

/// Who wrote a state: the model's magic and name (for the refusal's message), the FMU's GUID
/// and payload layout, and the earlier releases' GUIDs it still reads.
#[derive(Clone, Copy, Debug)]
pub struct Origin<'a> {
    pub magic: &'a [u8; 8],
    pub model: &'a str,
    pub guid: &'a str,
    pub layout: u32,
    pub earlier: &'a [&'a str],
}

/// A checked frame: the phase, the payload's layout and the payload.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame<'a> {
    pub phase: u8,
    pub layout: u32,
    pub payload: &'a [u8],
}

/// Frames a payload.
pub fn encode(origin: Origin, phase: u8, payload: &[u8]) -> Vec<u8> {
    let guid = origin.guid;
    let mut out = Vec::with_capacity(40 + guid.len() + payload.len());
    out.extend_from_slice(origin.magic);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(guid.len() as u32).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&origin.layout.to_le_bytes());
    out.push(phase);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    let sum = fnv1a64(&out, CHECKSUM_SEED);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// Checks the framing and returns the frame.
pub fn decode<'a>(origin: Origin, bytes: &'a [u8]) -> Result<Frame<'a>, String> {
    let guid = origin.guid;
    if bytes.len() < 8 + 4 + 4 + 1 + 8 + 8 {
        return Err(format!(
            "serialized state too short ({} bytes)",
            bytes.len()
        ));
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    let mut r = ByteReader::new(body);
    if r.take(8)? != origin.magic {
        return Err(format!(
            "not a serialized {} state (bad magic)",
            origin.model
        ));
    }
    let version = r.u32()?;
    if !(1..=FORMAT_VERSION).contains(&version) {
        return Err(format!(
            "serialized state format version {version}, this FMU reads versions 1 to {FORMAT_VERSION}"
        ));
    }
    let n = r.u32()? as usize;
    let their_guid = r.take(n)?;
    let earlier = origin.earlier.iter().any(|g| g.as_bytes() == their_guid);
    if their_guid != guid.as_bytes() && !earlier {
        let shown: String = String::from_utf8_lossy(their_guid)
            .chars()
            .take(40)
            .collect();
        return Err(format!(
            "serialized state is for GUID {shown}, this FMU is {guid}"
        ));
    }
    if u64::from_le_bytes(sum.try_into().unwrap()) != fnv1a64(body, CHECKSUM_SEED) {
        return Err("serialized state is corrupted (checksum mismatch)".into());
    }
    let layout = if version >= 2 { r.u32()? } else { 1 };
    if layout == 0 || layout > origin.layout {
        return Err(format!(
            "serialized state has payload layout {layout}, this FMU reads layouts 1 to {}",
            origin.layout
        ));
    }
    let phase = r.u8()?;
    let m = r.u64()?;
    let payload = r.take(usize::try_from(m).map_err(|_| "payload length overflows")?)?;
    r.finish()?;
    Ok(Frame {
        phase,
        layout,
        payload,
    })
}

/// Bounds-checked little-endian reads.
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> ByteReader<'a> {
    pub fn new(bytes: &'a [u8]) -> ByteReader<'a> {
        ByteReader { bytes, at: 0 }
    }

    pub fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| format!("serialized state truncated at byte {}", self.at))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    pub fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// Everything must have been read.
    pub fn finish(&self) -> Result<(), String> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(format!(
                "serialized state has {} unexpected trailing bytes",
                self.bytes.len() - self.at
            ))
        }
    }
}

/// Little-endian writes, the counterpart of [`ByteReader`].
pub trait ByteWriter {
    fn put_u8(&mut self, v: u8);
    fn put_u64(&mut self, v: u64);
    fn put_f64(&mut self, v: f64);
}

impl ByteWriter for Vec<u8> {
    fn put_u8(&mut self, v: u8) {
        self.push(v);
    }
    fn put_u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn put_f64(&mut self, v: f64) {
        self.put_u64(v.to_bits());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn origin(guid: &str) -> Origin<'_> {
        Origin {
            magic: b"TESTSTAT",
            model: "Test",
            guid,
            layout: 3,
            earlier: &["{old}"],
        }
    }

    #[test]
    fn frames_round_trip_and_damage_is_refused() {
        let payload = [1u8, 2, 3, 4, 5];
        let bytes = encode(origin("{g}"), 3, &payload);
        let frame = Frame {
            phase: 3,
            layout: 3,
            payload: &payload[..],
        };
        assert_eq!(decode(origin("{g}"), &bytes).unwrap(), frame);
        assert!(decode(origin("{other}"), &bytes)
            .unwrap_err()
            .contains("GUID"));
        for cut in 0..bytes.len() {
            assert!(
                decode(origin("{g}"), &bytes[..cut]).is_err(),
                "truncated at {cut}"
            );
        }
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x40;
            assert!(decode(origin("{g}"), &b).is_err(), "flipped byte {i}");
        }
        let mut v = bytes.clone();
        v[8] = 3;
        assert!(decode(origin("{g}"), &v).is_err());
    }

    /// A version-1 frame (no layout field) of an earlier release listed by the model is read as
    /// layout 1; an unlisted GUID, a newer layout and layout 0 are refused.
    #[test]
    fn earlier_releases_and_layouts() {
        let payload = [9u8; 4];
        let old = |guid: &str, version: u32| {
            let mut out = b"TESTSTAT".to_vec();
            out.extend_from_slice(&version.to_le_bytes());
            out.extend_from_slice(&(guid.len() as u32).to_le_bytes());
            out.extend_from_slice(guid.as_bytes());
            out.push(3);
            out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
            out.extend_from_slice(&payload);
            let sum = fnv1a64(&out, CHECKSUM_SEED);
            out.extend_from_slice(&sum.to_le_bytes());
            out
        };
        let v1 = old("{old}", 1);
        let frame = decode(origin("{g}"), &v1).unwrap();
        assert_eq!(
            (frame.phase, frame.layout, frame.payload),
            (3, 1, &payload[..])
        );
        assert!(decode(origin("{g}"), &old("{other}", 1))
            .unwrap_err()
            .contains("GUID"));
        let newer = Origin {
            layout: 4,
            ..origin("{g}")
        };
        let bytes = encode(newer, 3, &payload);
        assert!(decode(origin("{g}"), &bytes)
            .unwrap_err()
            .contains("layout 4"));
        let zero = Origin {
            layout: 0,
            ..origin("{g}")
        };
        assert!(decode(origin("{g}"), &encode(zero, 3, &payload)).is_err());
    }

    /// A version-1 frame with an empty GUID and an empty payload is the shortest there is, 33
    /// bytes: it is read; one byte less is refused as too short before any field is read.
    #[test]
    fn the_shortest_frame_is_read_and_one_byte_less_is_too_short() {
        let mut out = b"TESTSTAT".to_vec();
        out.extend_from_slice(&1u32.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.push(2);
        out.extend_from_slice(&0u64.to_le_bytes());
        let sum = fnv1a64(&out, CHECKSUM_SEED);
        out.extend_from_slice(&sum.to_le_bytes());
        assert_eq!(out.len(), 33);
        let frame = decode(origin(""), &out).unwrap();
        assert_eq!((frame.phase, frame.layout, frame.payload), (2, 1, &[][..]));
        for n in 0..out.len() {
            let e = decode(origin(""), &out[..n]).unwrap_err();
            assert!(e.contains("too short"), "{n} bytes: {e}");
        }
    }

    /// Bytes between the payload and the checksum, with the checksum made to match, are
    /// refused: the payload length says where the frame ends.
    #[test]
    fn bytes_after_the_payload_are_refused() {
        let payload = [7u8; 6];
        let bytes = encode(origin("{g}"), 3, &payload);
        let mut body = bytes[..bytes.len() - 8].to_vec();
        body.extend_from_slice(&[0xAA, 0xBB]);
        let sum = fnv1a64(&body, CHECKSUM_SEED);
        body.extend_from_slice(&sum.to_le_bytes());
        let e = decode(origin("{g}"), &body).unwrap_err();
        assert!(e.contains("2 unexpected trailing bytes"), "{e}");
        let mut r = ByteReader::new(&payload);
        r.take(5).unwrap();
        assert!(r.finish().unwrap_err().contains("1 unexpected"));
        r.take(1).unwrap();
        assert!(r.finish().is_ok());
    }
}
