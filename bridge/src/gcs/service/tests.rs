//! The parameter protocol (parameters.rs) through `Service::receive`, the path every datagram
//! takes, with real sockets on loopback: a ground station that asks, and a second one that only
//! listens. No run is going on, so a change applies at once (a start value of the next run).
//! The values and the ranges are the crane's table; what each reply must say is written out here
//! from the MAVLink parameter protocol, not taken from the code under test.

use std::collections::BTreeSet;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavParamType, HEARTBEAT_DATA, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
    PARAM_SET_DATA, PARAM_VALUE_DATA,
};

use crate::config::{Config, GcsEndpoint};
use crate::gcs::endpoint::Endpoint;
use crate::gcs::params::{self, Param};
use crate::gcs::shared::Shared;
use crate::tokens::StatsRequest;
use crate::wire::framer::decode_datagram;
use crate::wire::sender::Sender;
use crate::wire::stats::Stats;

use super::Service;

/// A ground station's system and component ids (QGroundControl's).
const GS: (u8, u8) = (255, 190);

struct Rig {
    service: Service,
    shared: Arc<Shared>,
    table: Arc<Vec<Param>>,
    /// The station that asks.
    asker: UdpSocket,
    /// A station that only sent a heartbeat: a peer, which hears what is broadcast.
    listener: UdpSocket,
    frames: Sender,
}

fn socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").expect("a loopback socket");
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    s
}

/// The service with the crane's table at its defaults, one endpoint, no signing; the parameter
/// file `param_file` ("" for none).
fn rig(param_file: &str) -> Rig {
    let mut config = Config::default();
    config.gcs.param_file = param_file.to_string();
    let description = fmi2::description::model_description::<crane_fmu::Crane>().unwrap();
    let table = params::table(&config, &description).unwrap();
    let values = table
        .iter()
        .map(|p| p.default_value(&config).unwrap())
        .collect();
    let endpoint = Endpoint::bind(
        0,
        &GcsEndpoint {
            listen: "127.0.0.1:0".into(),
            send_to: vec![],
        },
    )
    .unwrap();
    let shared = Arc::new(Shared::new(values, None, Duration::ZERO));
    let table = Arc::new(table);
    let service = Service::new(
        config,
        vec![endpoint],
        shared.clone(),
        table.clone(),
        None,
        BTreeSet::new(),
        StatsRequest::default(),
    );
    let mut rig = Rig {
        service,
        shared,
        table,
        asker: socket(),
        listener: socket(),
        frames: Sender::new(GS.0),
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    let listener = rig.listener.local_addr().unwrap();
    rig.send_from(listener, &hb);
    rig.drain();
    rig
}

impl Rig {
    fn send_from(&mut self, from: SocketAddr, m: &MavMessage) {
        let bytes = self.frames.frame(GS.1, m, None);
        self.service.receive(0, from, &bytes);
    }

    fn send(&mut self, m: &MavMessage) {
        let from = self.asker.local_addr().unwrap();
        self.send_from(from, m);
    }

    /// Everything that arrived at a socket (the service sends before `receive` returns, so a
    /// short timeout only ends the read).
    fn received(s: &UdpSocket) -> Vec<MavMessage> {
        let mut out = Vec::new();
        let mut buf = [0u8; 2048];
        let end = Instant::now() + Duration::from_secs(2);
        while let Ok(n) = s.recv(&mut buf) {
            let mut stats = Stats::default();
            out.extend(
                decode_datagram(&buf[..n], &mut stats)
                    .into_iter()
                    .map(|(_, m)| m),
            );
            if Instant::now() > end {
                break;
            }
        }
        out
    }

    fn drain(&mut self) {
        Rig::received(&self.asker);
        Rig::received(&self.listener);
    }

    fn values(&self) -> Vec<f64> {
        self.shared.lock().values.clone()
    }

    /// A parameter with a finite real range, and a value inside it other than the default.
    fn tunable(&self) -> (usize, f64) {
        let values = self.values();
        let i = self
            .table
            .iter()
            .position(|p| !p.whole && p.min.is_finite() && p.max.is_finite() && p.min < p.max)
            .expect("a real parameter with a range");
        let p = &self.table[i];
        // A value f32 represents exactly, a quarter into the range and not the default.
        let mut v = f64::from((p.min + 0.25 * (p.max - p.min)) as f32);
        if v == values[i] {
            v = f64::from((p.min + 0.75 * (p.max - p.min)) as f32);
        }
        (i, v)
    }

    fn set(&mut self, name: &str, v: f64) {
        let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v as f32,
            target_system: 1,
            target_component: 0,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        self.send(&m);
    }
}

fn param_values(ms: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    ms.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

fn texts(ms: &[MavMessage]) -> Vec<String> {
    ms.iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap().to_string()),
            _ => None,
        })
        .collect()
}

fn read(index: i16, name: &str) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: 1,
        target_component: 0,
        param_id: name.into(),
    })
}

#[test]
fn the_list_is_every_parameter_once_in_order_with_its_value_in_force() {
    let mut r = rig("");
    r.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 0,
    }));
    let got = param_values(&Rig::received(&r.asker));
    let n = r.table.len();
    assert_eq!(got.len(), n);
    let values = r.values();
    for (i, p) in got.iter().enumerate() {
        assert_eq!(usize::from(p.param_index), i);
        assert_eq!(usize::from(p.param_count), n);
        assert_eq!(p.param_id.to_str().unwrap(), r.table[i].name);
        assert_eq!(p.param_value, values[i] as f32);
        assert_eq!(p.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    }
    // A list goes to the asker alone.
    assert!(param_values(&Rig::received(&r.listener)).is_empty());
}

#[test]
fn a_read_by_index_or_by_name_answers_that_parameter_and_an_unknown_one_gets_no_answer() {
    let mut r = rig("");
    let n = r.table.len();
    let last = r.table[n - 1].name.clone();
    let values = r.values();
    // By index: the first and the last; the name is then ignored.
    for i in [0, n - 1] {
        r.send(&read(i as i16, "no such name"));
        let got = param_values(&Rig::received(&r.asker));
        assert_eq!(got.len(), 1, "index {i}");
        assert_eq!(usize::from(got[0].param_index), i);
        assert_eq!(got[0].param_value, values[i] as f32);
    }
    // By name (index −1).
    r.send(&read(-1, &last));
    let got = param_values(&Rig::received(&r.asker));
    assert_eq!(got.len(), 1);
    assert_eq!(usize::from(got[0].param_index), n - 1);
    assert_eq!(got[0].param_id.to_str().unwrap(), last);
    // One past the end, and an unknown name: no answer (the station times out and retries).
    r.send(&read(n as i16, &last));
    r.send(&read(-1, "NO_SUCH_PARAM"));
    assert!(param_values(&Rig::received(&r.asker)).is_empty());
    // Refused by the handler, not by a panic it happened to catch.
    assert_eq!(r.service.stats(0).internal_errors, 0);
}

#[test]
fn an_accepted_set_is_in_force_echoed_once_to_the_asker_and_broadcast_to_every_peer() {
    let mut r = rig("");
    let (i, v) = r.tunable();
    let name = r.table[i].name.clone();
    let before = r.values();
    r.set(&name, v);
    let mut want = before.clone();
    want[i] = v;
    assert_eq!(r.values(), want, "only {name} changed, to {v}");
    for (who, s) in [("asker", &r.asker), ("listener", &r.listener)] {
        let got = param_values(&Rig::received(s));
        assert_eq!(got.len(), 1, "{who}: one PARAM_VALUE");
        assert_eq!(got[0].param_id.to_str().unwrap(), name);
        assert_eq!(usize::from(got[0].param_index), i);
        assert_eq!(got[0].param_value, v as f32);
    }
}

#[test]
fn a_refused_set_changes_nothing_says_why_and_echoes_the_value_in_force() {
    let mut r = rig("");
    let (i, _) = r.tunable();
    let name = r.table[i].name.clone();
    let before = r.values();
    let too_big = r.table[i].max + (r.table[i].max - r.table[i].min);
    r.set(&name, too_big);
    assert_eq!(r.values(), before);
    let got = Rig::received(&r.asker);
    let echo = param_values(&got);
    assert_eq!(echo.len(), 1);
    assert_eq!(echo[0].param_value, before[i] as f32);
    let t = texts(&got);
    assert_eq!(t.len(), 1, "{t:?}");
    assert!(t[0].starts_with("Refused"), "{t:?}");
}

#[test]
fn a_set_of_an_unknown_name_is_a_warning_and_no_value() {
    let mut r = rig("");
    let before = r.values();
    r.set("NO_SUCH_PARAM", 1.0);
    assert_eq!(r.values(), before);
    let got = Rig::received(&r.asker);
    assert!(param_values(&got).is_empty());
    assert_eq!(texts(&got), ["PARAM_SET: no parameter NO_SUCH_PARAM"]);
}

#[test]
fn set_values_are_saved_and_a_repeated_set_is_echoed_without_a_second_change() {
    let dir = std::env::temp_dir().join(format!("crane-service-params-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("params.toml");
    let _ = std::fs::remove_file(&file);
    let mut r = rig(file.to_str().unwrap());
    let (i, v) = r.tunable();
    let name = r.table[i].name.clone();
    r.set(&name, v);
    r.drain();
    let saved = |r: &Rig| {
        let mut values = vec![f64::NAN; r.table.len()];
        let loaded = params::load(&file, &r.table, &mut values).unwrap();
        (loaded.indices, values)
    };
    let (indices, values) = saved(&r);
    assert_eq!(
        indices,
        BTreeSet::from([i]),
        "only the set parameter is saved"
    );
    assert_eq!(values[i], v);
    // The same value again (a retry whose echo was lost): echoed, nothing new applied.
    let before = r.values();
    r.set(&name, v);
    assert_eq!(r.values(), before);
    let echo = param_values(&Rig::received(&r.asker));
    assert_eq!(echo.len(), 1);
    assert_eq!(echo[0].param_value, v as f32);
    // A parameter set to the value it already has (its default; one an f32 carries exactly)
    // still counts as set, and is saved.
    let j = (0..r.table.len())
        .find(|&j| j != i && f64::from(before[j] as f32) == before[j])
        .expect("a default an f32 carries exactly");
    let other = r.table[j].name.clone();
    r.set(&other, before[j]);
    assert_eq!(r.values(), before);
    let (indices, values) = saved(&r);
    assert_eq!(indices, BTreeSet::from([i, j]));
    assert_eq!(values[j], before[j]);
    std::fs::remove_dir_all(&dir).unwrap();
}
