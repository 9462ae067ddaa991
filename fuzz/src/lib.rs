//! What the fuzz targets share: MAVLink frames built and signed as a ground station would, a
//! per-process scratch folder for the readers that take a path, and the crane's parameter table.
//! The targets are in `fuzz_targets/`; docs/reliability.md says how to run them.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{calculate_crc, MAVLinkV2MessageRaw, MavHeader, Message};

/// The signing key of the fuzz targets and their seeds.
pub const KEY: [u8; 32] = [0x5A; 32];

/// A minute in signing timestamp units (10 µs), as the bridge's signing module counts.
pub const MINUTE: u64 = 60 * 100_000;

/// The signing clock as the bridge reads it: 10 µs since 2015-01-01.
pub fn now_timestamp() -> u64 {
    let since_unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (since_unix.saturating_sub(1_420_070_400_000_000) / 10) as u64
}

/// A MAVLink 2 frame of `msg`, unsigned.
pub fn frame_v2(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    mavlink::write_v2_msg(&mut v, header, msg).expect("a Vec takes every frame");
    v
}

/// A MAVLink 1 frame of `msg`.
pub fn frame_v1(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    mavlink::write_v1_msg(&mut v, header, msg).expect("a Vec takes every frame");
    v
}

/// A MAVLink 2 frame of `msg` signed with `key` at timestamp `ts` on link `link` (the
/// signature the bridge checks, computed by the same crate primitive).
pub fn frame_signed(
    header: MavHeader,
    msg: &MavMessage,
    key: &[u8; 32],
    link: u8,
    ts: u64,
) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header, msg);
    let mut bytes = raw.raw_bytes().to_vec();
    bytes.truncate(bytes.len() - 13);
    sign(&mut bytes, key, link, ts);
    bytes
}

/// Appends link id, timestamp and signature to an unsigned MAVLink 2 frame whose
/// incompatibility flags already say "signed".
pub fn sign(frame: &mut Vec<u8>, key: &[u8; 32], link: u8, ts: u64) {
    frame.push(link);
    frame.extend_from_slice(&ts.to_le_bytes()[..6]);
    frame.extend_from_slice(&[0; 6]);
    let mut raw = MAVLinkV2MessageRaw::new();
    let n = frame.len();
    raw.as_mut_slice()[..n].copy_from_slice(frame);
    let mut signature = [0u8; 6];
    raw.calculate_signature(key, &mut signature);
    frame[n - 6..].copy_from_slice(&signature);
}

/// Rewrites, in place, the CRC (and for signed MAVLink 2 frames the signature, with [`KEY`]) of
/// every frame-shaped run of bytes in `data` whose message id the dialect knows: mutated
/// payloads then reach the decoders instead of stopping at the checksum.
pub fn fix_checksums(data: &mut [u8]) {
    let mut i = 0;
    while i < data.len() {
        let (header, signed) = match data[i] {
            0xFD if data.len() - i >= 10 => (10, data[i + 2] & 1 != 0),
            0xFE if data.len() - i >= 6 => (6, false),
            _ => {
                i += 1;
                continue;
            }
        };
        let b = &data[i..];
        let id = if header == 10 {
            u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16
        } else {
            u32::from(b[5])
        };
        let len = usize::from(b[1]);
        let total = header + len + 2 + if signed { 13 } else { 0 };
        if total > b.len() || MavMessage::default_message_from_id(id).is_none() {
            i += 1;
            continue;
        }
        let crc_at = header + len;
        let crc = calculate_crc(&b[1..crc_at], MavMessage::extra_crc(id));
        data[i + crc_at..i + crc_at + 2].copy_from_slice(&crc.to_le_bytes());
        if signed {
            let end = i + total;
            let mut raw = MAVLinkV2MessageRaw::new();
            raw.as_mut_slice()[..total].copy_from_slice(&data[i..end]);
            let mut signature = [0u8; 6];
            raw.calculate_signature(&KEY, &mut signature);
            data[end - 6..end].copy_from_slice(&signature);
        }
        i += total;
    }
}

/// This process's scratch folder (the readers under test take paths).
pub fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("crane-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("a scratch folder in the temp dir");
        d
    })
}

/// Writes `bytes` to `name` in the scratch folder; its path.
pub fn scratch_file(name: &str, bytes: &[u8]) -> PathBuf {
    let p = scratch().join(name);
    std::fs::write(&p, bytes).expect("the scratch folder takes the file");
    p
}

/// The crane FMU's description, as the packager writes it.
pub fn crane_description() -> &'static model_description::ModelDescription {
    static D: OnceLock<model_description::ModelDescription> = OnceLock::new();
    D.get_or_init(|| {
        fmi2::description::model_description::<crane_fmu::Crane>().expect("the crane's description")
    })
}
