//! The ground-station request handlers (bridge/src/gcs/service/): sequences of PARAM_SET,
//! PARAM_REQUEST_READ, PARAM_REQUEST_LIST, COMMAND_LONG, COMMAND_INT, SET_MESSAGE_INTERVAL and
//! REQUEST_MESSAGE (and raw datagrams) decoded from the input, fed to a live service object
//! (the crane's parameter table, one loopback endpoint, signing on or off) through
//! `Service::receive`, the path every received datagram takes. No run is going on (no FMU): a
//! parameter is a start value of the next run and a hoisting command is refused, as between
//! runs.
//!
//! Checked after every request: no handler panicked (the service catches panics and counts
//! them: the count stays 0); every value in force is one the table accepts, alone and together
//! (PARAM_SET never puts a refused value in force); every reply is a well-formed frame.
#![no_main]

use std::collections::BTreeSet;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::Duration;

use arbitrary::Arbitrary;
use crane_bridge::config::{Config, GcsEndpoint, Signing};
use crane_bridge::gcs::endpoint::Endpoint;
use crane_bridge::gcs::params::{self, Param, Target};
use crane_bridge::gcs::service::Service;
use crane_bridge::gcs::shared::Shared;
use crane_bridge::tokens::StatsRequest;
use crane_bridge::wire::signing::Signer;
use crane_bridge::wire::stats::Dropped;
use crane_fuzz::KEY;
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::ardupilotmega::{
    MavMessage, MavParamType, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
};
use mavlink::{calculate_crc, Message, MessageData};

#[derive(Arbitrary, Debug)]
struct Input {
    signed: bool,
    /// `gcs.airship_component`: the crane also answers for the airship's component 1.
    airship_component: bool,
    requests: Vec<Request>,
}

#[derive(Arbitrary, Debug)]
enum Name {
    /// The name of table entry (index mod the table's length).
    Table(u8),
    Text(String),
}

#[derive(Arbitrary, Debug)]
enum Cmd {
    /// One the crane handles (index into [`CMDS`]).
    Known(u8),
    Any(u16),
}

/// DO_WINCH, SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_PROTOCOL_VERSION,
/// REQUEST_AUTOPILOT_CAPABILITIES, COMPONENT_ARM_DISARM, PREFLIGHT_REBOOT_SHUTDOWN,
/// DO_SET_MODE, REQUEST_CAMERA_INFORMATION.
const CMDS: [u16; 10] = [42600, 511, 510, 512, 519, 520, 400, 246, 176, 521];

#[derive(Arbitrary, Debug)]
enum Request {
    ParamSet {
        name: Name,
        value: f32,
        typ: u8,
        target: Option<(u8, u8)>,
    },
    ParamRequestRead {
        name: Name,
        index: i16,
        target: Option<(u8, u8)>,
    },
    ParamRequestList {
        target: Option<(u8, u8)>,
    },
    CommandLong {
        cmd: Cmd,
        params: [f32; 7],
        target: Option<(u8, u8)>,
        confirmation: u8,
    },
    CommandInt {
        cmd: Cmd,
        params: [f32; 4],
        x: i32,
        y: i32,
        z: f32,
        frame: u8,
        target: Option<(u8, u8)>,
    },
    SetMessageInterval {
        message: u16,
        interval_us: f32,
    },
    RequestMessage {
        message: u16,
        p2: f32,
    },
    /// Bytes as a peer might send them (garbage, partial frames).
    Raw(Vec<u8>),
    /// The next frames unsigned (refused under signing but for the read-only ones), or
    /// signed at a timestamp this far back (a replay when older than the last).
    Signing {
        unsigned: bool,
        back: u16,
    },
}

/// The crane's table and the values in force before any change (the model's defaults).
fn table() -> (Vec<Param>, Vec<f64>) {
    let config = Config::default();
    let table = params::table(&config, crane_fuzz::crane_description()).expect("the crane's table");
    let values = table
        .iter()
        .map(|p| {
            p.default_value(&config)
                .unwrap_or_else(|| panic!("no model default of {}", p.name))
        })
        .collect();
    (table, values)
}

/// A MAVLink 2 frame with this payload as given (untrimmed), signed when `sign` says with
/// which link and timestamp.
fn frame(seq: u8, id: u32, payload: &[u8], sign: Option<u64>) -> Vec<u8> {
    let mut b = vec![
        0xFD,
        payload.len() as u8,
        u8::from(sign.is_some()),
        0,
        seq,
        255,
        190,
        id as u8,
        (id >> 8) as u8,
        (id >> 16) as u8,
    ];
    b.extend_from_slice(payload);
    let crc = calculate_crc(&b[1..], MavMessage::extra_crc(id));
    b.extend_from_slice(&crc.to_le_bytes());
    if let Some(ts) = sign {
        crane_fuzz::sign(&mut b, &KEY, 0, ts);
    }
    b
}

fn typed(seq: u8, m: &MavMessage, sign: Option<u64>) -> Vec<u8> {
    let mut payload = [0u8; 255];
    let n = m.ser(mavlink::MavlinkVersion::V2, &mut payload);
    frame(seq, m.message_id(), &payload[..n], sign)
}

fn command_long(
    seq: u8,
    id: u16,
    p: [f32; 7],
    target: (u8, u8),
    conf: u8,
    sign: Option<u64>,
) -> Vec<u8> {
    let mut payload: Vec<u8> = p.iter().flat_map(|x| x.to_le_bytes()).collect();
    payload.extend_from_slice(&id.to_le_bytes());
    payload.extend_from_slice(&[target.0, target.1, conf]);
    frame(
        seq,
        mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA::ID,
        &payload,
        sign,
    )
}

fn cmd_id(c: &Cmd) -> u16 {
    match c {
        Cmd::Known(k) => CMDS[usize::from(*k) % CMDS.len()],
        Cmd::Any(id) => *id,
    }
}

fn name_of(n: &Name, table: &[Param]) -> String {
    match n {
        Name::Table(i) => table[usize::from(*i) % table.len()]
            .name
            .as_str()
            .to_string(),
        Name::Text(t) => t.chars().take(16).collect(),
    }
}

fuzz_target!(|input: Input| {
    let (table, values) = table();
    let mut config = Config::default();
    config.gcs.airship_component = input.airship_component;
    let signer = input.signed.then(|| {
        let key = crane_fuzz::scratch_file("gcs.key", &KEY);
        let stamp = crane_fuzz::scratch().join("gcs.key.timestamp");
        let _ = std::fs::remove_file(&stamp);
        Signer::from_config(&Signing {
            key_file: key.display().to_string(),
            timestamp_file: stamp.display().to_string(),
            ..Signing::default()
        })
        .expect("the scratch key")
        .expect("a key file was given")
    });
    let endpoint = Endpoint::bind(
        0,
        &GcsEndpoint {
            listen: "127.0.0.1:0".into(),
            send_to: vec![],
        },
    )
    .expect("a loopback endpoint");
    let stabiliser = table
        .iter()
        .position(|p| p.target == Target::Fmu(crane_bridge::gcs::STABILISER));
    let shared = Arc::new(Shared::new(values, stabiliser, Duration::ZERO));
    let table = Arc::new(table);
    let mut service = Service::new(
        config.clone(),
        vec![endpoint],
        shared.clone(),
        table.clone(),
        signer,
        BTreeSet::new(),
        StatsRequest::default(),
    );
    // The ground station: a socket the replies go to, read after each request.
    let gs = UdpSocket::bind("127.0.0.1:0").expect("a loopback socket");
    gs.set_nonblocking(true).expect("non-blocking");
    let from: SocketAddr = gs.local_addr().expect("its address");

    let mut ts = crane_fuzz::now_timestamp();
    let mut sign: Option<u64> = input.signed.then_some(ts);
    let crane = (config.gcs.system_id, config.gcs.component_id);
    let mut buf = [0u8; 2048];
    for (seq, r) in input.requests.iter().take(32).enumerate() {
        let seq = seq as u8;
        if input.signed && !matches!(r, Request::Signing { .. }) {
            if let Some(t) = sign.as_mut() {
                ts += 1;
                *t = (*t).max(ts);
            }
        }
        let datagram = match r {
            Request::ParamSet {
                name,
                value,
                typ,
                target,
            } => {
                let t = target.unwrap_or(crane);
                let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
                    param_value: *value,
                    target_system: t.0,
                    target_component: t.1,
                    param_id: name_of(name, &table).as_str().into(),
                    param_type: if typ % 2 == 0 {
                        MavParamType::MAV_PARAM_TYPE_REAL32
                    } else {
                        MavParamType::MAV_PARAM_TYPE_INT32
                    },
                });
                typed(seq, &m, sign)
            }
            Request::ParamRequestRead {
                name,
                index,
                target,
            } => {
                let t = target.unwrap_or(crane);
                let m = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: *index,
                    target_system: t.0,
                    target_component: t.1,
                    param_id: name_of(name, &table).as_str().into(),
                });
                typed(seq, &m, sign)
            }
            Request::ParamRequestList { target } => {
                let t = target.unwrap_or(crane);
                let m = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                    target_system: t.0,
                    target_component: t.1,
                });
                typed(seq, &m, sign)
            }
            Request::CommandLong {
                cmd,
                params,
                target,
                confirmation,
            } => command_long(
                seq,
                cmd_id(cmd),
                *params,
                target.unwrap_or(crane),
                *confirmation,
                sign,
            ),
            Request::CommandInt {
                cmd,
                params,
                x,
                y,
                z,
                frame: f,
                target,
            } => {
                let t = target.unwrap_or(crane);
                let mut payload: Vec<u8> = params.iter().flat_map(|x| x.to_le_bytes()).collect();
                payload.extend_from_slice(&x.to_le_bytes());
                payload.extend_from_slice(&y.to_le_bytes());
                payload.extend_from_slice(&z.to_le_bytes());
                payload.extend_from_slice(&cmd_id(cmd).to_le_bytes());
                payload.extend_from_slice(&[t.0, t.1, *f, 0, 0]);
                frame(
                    seq,
                    mavlink::dialects::ardupilotmega::COMMAND_INT_DATA::ID,
                    &payload,
                    sign,
                )
            }
            Request::SetMessageInterval {
                message,
                interval_us,
            } => {
                let p = [f32::from(*message), *interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
                command_long(seq, 511, p, crane, 0, sign)
            }
            Request::RequestMessage { message, p2 } => {
                let p = [f32::from(*message), *p2, 0.0, 0.0, 0.0, 0.0, 0.0];
                command_long(seq, 512, p, crane, 0, sign)
            }
            Request::Raw(bytes) => bytes.clone(),
            Request::Signing { unsigned, back } => {
                if input.signed {
                    sign = if *unsigned {
                        None
                    } else {
                        Some(ts.saturating_sub(u64::from(*back)))
                    };
                }
                continue;
            }
        };
        service.receive(0, from, &datagram);
        assert_eq!(service.stats(0).internal_errors, 0, "a handler panicked");
        let values = shared.lock().values.clone();
        for (p, &v) in table.iter().zip(&values) {
            assert!(
                p.refuse(v).is_none(),
                "{} = {v} in force: {:?}",
                p.name,
                p.refuse(v)
            );
        }
        assert!(params::refuse_together(&table, &values).is_none());
        while let Ok(n) = gs.recv(&mut buf) {
            let mut dropped = Dropped::default();
            let frames = crane_bridge::wire::framer::datagram_frames(&buf[..n], &mut dropped);
            assert_eq!(frames.len(), 1, "a reply is one frame");
            assert_eq!(dropped.skipped_bytes, 0);
            // A COMMAND_ACK of a command id the dialect does not know carries that id (the
            // MAVLink rule: every command gets its ACK): rust-mavlink's typed decoder refuses
            // it, so only the other replies must decode.
            if frames[0].message_id() != 77 {
                frames[0].decode().expect("a reply decodes");
            }
        }
    }
});
