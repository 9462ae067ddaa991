//! The parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET against the
//! table of [`crate::gcs::params`]; a change waits for the plant loop, then its PARAM_VALUE goes
//! to everyone, and the changed values are saved.

use std::net::SocketAddr;

use mavlink::dialects::ardupilotmega::{MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA};

use crate::gcs::params;
use crate::gcs::shared::Change;

use super::Service;

impl Service {
    /// The parameter protocol: the list, one value, a change.
    pub(super) fn parameter_message(&mut self, k: usize, from: SocketAddr, msg: &MavMessage) {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.table.len() {
                    let m = self.param_value(i);
                    self.reply(k, from, &m);
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|&i| i < self.table.len())
                } else {
                    let id = r.param_id.to_str().unwrap_or("");
                    self.table.iter().position(|p| p.name == id)
                };
                match i {
                    Some(i) => {
                        let m = self.param_value(i);
                        self.reply(k, from, &m);
                    }
                    None => log::debug!("PARAM_REQUEST_READ of an unknown parameter from {from}"),
                }
            }
            MavMessage::PARAM_SET(p) => {
                let id = p.param_id.to_str().unwrap_or("").to_string();
                self.param_set(k, from, &id, f64::from(p.param_value));
            }
            _ => {}
        }
    }

    fn param_value(&self, i: usize) -> MavMessage {
        let value = self.shared.lock().values[i];
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value as f32,
            param_count: self.table.len() as u16,
            param_index: i as u16,
            param_id: self.table[i].name.as_str().into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    fn param_set(&mut self, k: usize, from: SocketAddr, id: &str, v: f64) {
        let Some(i) = self.table.iter().position(|p| p.name == id) else {
            self.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("PARAM_SET: no parameter {id}"),
                Some((k, from)),
            );
            return;
        };
        let mut proposed = self.shared.lock().values.clone();
        if proposed[i] == v {
            // The value in force already (a retry whose echo was lost, a duplicated datagram):
            // nothing to apply, only the echo again. It still counts as set (and saved).
            log::debug!("parameter {id} = {v}: unchanged");
            if self.changed.insert(i) {
                self.save_params();
            }
            let m = self.param_value(i);
            self.echo(k, from, &m);
            return;
        }
        proposed[i] = v;
        let refusal = self.table[i]
            .refuse(v)
            .or_else(|| params::refuse_together(&self.table, &proposed));
        let refusal = match refusal {
            Some(why) => Some(why),
            None => self
                .shared
                .change(Change::Param(i, v))
                .err()
                .map(|r| r.to_string()),
        };
        if let Some(why) = refusal {
            log::warn!("refused PARAM_SET: {why}");
            self.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Refused {why}"),
                Some((k, from)),
            );
        } else {
            log::info!("parameter {id} = {v}");
            self.changed.insert(i);
            self.save_params();
        }
        let m = self.param_value(i);
        self.echo(k, from, &m);
    }

    /// The value in force, to everyone (the parameter protocol broadcasts changes) and to the
    /// sender if it is no peer.
    fn echo(&mut self, k: usize, from: SocketAddr, m: &MavMessage) {
        let bytes = self
            .sender
            .frame(self.config.gcs.component_id, m, self.signer.as_mut());
        for e in &mut self.endpoints {
            e.broadcast(&bytes);
        }
        if !self.endpoints[k].is_peer(from) {
            self.endpoints[k].send_to(from, &bytes);
        }
    }

    fn save_params(&self) {
        let file = &self.config.gcs.param_file;
        if file.is_empty() {
            return;
        }
        let values = self.shared.lock().values.clone();
        if let Err(e) = params::save(
            std::path::Path::new(file),
            &self.table,
            &values,
            &self.changed,
        ) {
            log::warn!("{file}: {e}");
        }
    }
}
