//! The ground-station side of the bridge: the crane as MAVLink component 169 (MAV_COMP_ID_WINCH)
//! of the airship's system, seen, tuned and commanded from QGroundControl, MAVProxy or MAVSDK
//! (docs/gcs.md). A thread of its own ([`service`]) owns the UDP endpoints, the signing and the
//! microservices; the plant loop meets it between two steps through a [`Crane`] handle, which
//! applies the changes asked for and hands over the crane's state for telemetry.

pub mod commands;
pub mod endpoint;
pub mod params;
pub mod service;
pub mod shared;
pub mod telemetry;
pub mod winch;

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::config::Config;
use crate::fmu_host::HostError;
use crate::plant::Plant;
use crate::tokens::StatsRequest;

use crate::wire::signing;
use crate::wire::stats::EndpointStats;
use endpoint::Endpoint;
use params::{Param, Target};
use shared::{Change, Done, Refusal, Shared, Snapshot, State};

/// The FMU's switch of the crane's force law: the stabiliser (off: no crane force, since
/// `in.FC` stays 0), the ground-station parameter `CTRL_CRANE_ON`.
pub const STABILISER: &str = "ctrl.craneInternal";

/// Why the ground-station side did not start; each kind has its own exit code in
/// `crane-bridge`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartError {
    /// A file the configuration names: `gcs.param_file`, the signing key, its timestamp file.
    Config(String),
    /// The FMU lacks a variable the ground-station side sets or reads, or declares it unusably.
    Fmu(String),
    /// An endpoint's socket could not be bound, or the thread not started.
    System(String),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Config(e) | StartError::Fmu(e) | StartError::System(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for StartError {}

/// The running ground-station side.
pub struct Gcs {
    crane: Crane,
    addresses: Vec<std::net::SocketAddr>,
    thread: JoinHandle<Vec<EndpointStats>>,
}

impl Gcs {
    /// Binds the endpoints and starts the thread; `None` when `gcs.enabled` is off. The
    /// parameter values start as `started` (an instance initialised under this config, as a
    /// run's would be) reports them, then the saved ones; the variables telemetry reads are
    /// checked on it too, so that an FMU without them fails here, not at a run's start.
    /// `stats_request` asks the thread for the endpoints' counters in the log.
    pub fn start(
        config: &Config,
        started: &mut Plant,
        stats_request: StatsRequest,
    ) -> Result<Option<Gcs>, StartError> {
        if !config.gcs.enabled {
            return Ok(None);
        }
        let fmu =
            |e: String| StartError::Fmu(format!("the FMU's variables for ground stations: {e}"));
        let table = params::table(config, started.description()).map_err(fmu)?;
        let mut values = initial_values(config, started, &table).map_err(fmu)?;
        Crane::telemetry_refs(started).map_err(|e| fmu(e.to_string()))?;
        Crane::hoist_limits(started).map_err(|e| fmu(e.to_string()))?;
        for var in [winch::INTERNAL, winch::TARGET, winch::SPEED, winch::RATE] {
            started
                .get_by_name(var)
                .map_err(|e| fmu(format!("the hoist: {e}")))?;
        }
        let stabiliser = table
            .iter()
            .position(|p| p.target == Target::Fmu(STABILISER));
        let mut changed = std::collections::BTreeSet::new();
        if !config.gcs.param_file.is_empty() {
            let path = std::path::Path::new(&config.gcs.param_file);
            let loaded = params::load(path, &table, &mut values).map_err(StartError::Config)?;
            for problem in &loaded.problems {
                log::warn!("{problem}");
            }
            changed = loaded.indices;
        }
        let signer =
            signing::Signer::from_config(&config.gcs.signing).map_err(StartError::Config)?;
        if signer.is_none() {
            log::warn!(
                "ground-station link NOT signed (no gcs.signing.key_file): anyone who reaches the endpoint can set parameters and command the crane"
            );
        }
        let endpoints = config
            .gcs
            .endpoints
            .iter()
            .enumerate()
            .map(|(k, e)| Endpoint::bind(k, e))
            .collect::<Result<Vec<_>, _>>()
            .map_err(StartError::System)?;
        for e in &endpoints {
            log::info!(
                "crane is MAVLink {}/{} on udp {}",
                config.gcs.system_id,
                config.gcs.component_id,
                e.stats.listen
            );
        }
        let addresses = endpoints
            .iter()
            .filter_map(|e| e.socket.local_addr().ok())
            .collect();
        // In real time the loop takes a change at its next step: up to one period away.
        let period = match config.mode {
            crate::config::Mode::Realtime => 1.5 / config.realtime.rate,
            crate::config::Mode::Lockstep => 0.0,
        };
        let apply_wait = std::time::Duration::try_from_secs_f64(period).unwrap_or_default();
        let shared = Arc::new(Shared::new(values, stabiliser, apply_wait));
        let table = Arc::new(table);
        let service = service::Service::new(
            config.clone(),
            endpoints,
            shared.clone(),
            table.clone(),
            signer,
            changed,
            stats_request,
        );
        let thread = std::thread::Builder::new()
            .name("gcs".into())
            .spawn(move || service.run())
            .map_err(|e| StartError::System(format!("ground-station thread: {e}")))?;
        Ok(Some(Gcs {
            crane: Crane {
                link: Some((shared, table)),
            },
            addresses,
            thread,
        }))
    }

    /// Where the endpoints listen.
    pub fn endpoints(&self) -> &[std::net::SocketAddr] {
        &self.addresses
    }

    /// The plant loop's handle.
    pub fn crane(&self) -> Crane {
        self.crane.clone()
    }

    /// Stops the thread after a last heartbeat (EMERGENCY with the FMU's error, if any) and
    /// returns the endpoints' counters.
    pub fn finish(self, run_error: Option<String>) -> Vec<EndpointStats> {
        if let Some((shared, _)) = &self.crane.link {
            shared.lock().run_error = run_error;
            shared.shutdown.store(true, Ordering::Release);
        }
        self.thread.join().unwrap_or_else(|_| {
            log::error!("the ground-station thread failed; its counters are lost");
            Vec::new()
        })
    }
}

/// The values in force under `config`, read back from an instance started under it.
fn initial_values(config: &Config, plant: &mut Plant, table: &[Param]) -> Result<Vec<f64>, String> {
    let err = |e: HostError| e.to_string();
    let mut values = Vec::with_capacity(table.len());
    for p in table {
        values.push(match p.target {
            Target::Fmu(var) => plant.get_by_name(var).map_err(err)?,
            Target::Bridge(f) => f.get(config),
        });
    }
    Ok(values)
}

/// The plant loop's side of the ground-station link (does nothing when there is none).
#[derive(Clone, Default)]
pub struct Crane {
    link: Option<(Arc<Shared>, Arc<Vec<Param>>)>,
}

/// Value references a run's snapshots read, and the run's hoist limits.
pub struct Tap {
    reals: Vec<u32>,
    status: Option<u32>,
    buf: Vec<f64>,
    hoist: crane_model::hoist::Limits,
}

impl Crane {
    /// Before a run's instance starts: the values in force go into its config. Changes from
    /// here on wait for the loop (which takes them at its first step).
    pub fn prepare(&self, config: &mut Config) {
        if let Some((shared, table)) = &self.link {
            shared.set_running(true);
            shared.overlay(table, config);
        }
    }

    /// The values in force as start values of `config`, without starting a run (the resting
    /// plant between runs).
    pub fn overlay(&self, config: &mut Config) {
        if let Some((shared, table)) = &self.link {
            shared.overlay(table, config);
        }
    }

    /// After the instance started: what the snapshots read, and the hoist's limits.
    pub fn attach(&self, plant: &mut Plant) -> Result<Tap, HostError> {
        if self.link.is_none() {
            return Ok(Tap {
                reals: vec![],
                status: None,
                buf: vec![],
                hoist: winch::limits([0.0; 5]),
            });
        }
        let (reals, status) = Crane::telemetry_refs(plant)?;
        Ok(Tap {
            buf: vec![0.0; reals.len()],
            reals,
            status: Some(status),
            hoist: Crane::hoist_limits(plant)?,
        })
    }

    /// The hoist's limits (fixed parameters: once per run).
    fn hoist_limits(plant: &mut Plant) -> Result<crane_model::hoist::Limits, HostError> {
        let mut v = [0.0; 5];
        for (x, var) in v.iter_mut().zip(winch::LIMITS) {
            *x = plant.get_by_name(var)?;
        }
        Ok(winch::limits(v))
    }

    /// A hoisting action, decided against the drive's state now and set on the FMU.
    fn hoist(
        plant: &mut Plant,
        tap: &Tap,
        config: &Config,
        request: winch::Request,
    ) -> Result<Done, Refusal> {
        let failed = |e: HostError| Refusal::Failed(e.to_string());
        let mut v = [0.0; 3];
        for (x, var) in v.iter_mut().zip(winch::STATE) {
            *x = plant.get_by_name(var).map_err(failed)?;
        }
        let now = winch::Now {
            l: v[0],
            l_dot: v[1],
            l_ddot: v[2],
        };
        let plan = winch::plan(request, &now, &tap.hoist, config.gcs.deliver_length)
            .map_err(Refusal::Denied)?;
        let settings: &[(&str, f64)] = match plan.setting {
            winch::Setting::Target { target, speed } => &[
                (winch::SPEED, speed),
                (winch::TARGET, target),
                (winch::INTERNAL, 1.0),
            ],
            winch::Setting::Rate(rate) => &[(winch::RATE, rate), (winch::INTERNAL, 0.0)],
        };
        for &(var, x) in settings {
            plant.set_by_name(var, x).map_err(failed)?;
        }
        Ok(Done::Winch {
            mode: plan.mode,
            at: plant.time(),
            notes: plan.notes,
        })
    }

    /// The value references of what telemetry reads: the Reals, and the tension status.
    fn telemetry_refs(plant: &Plant) -> Result<(Vec<u32>, u32), HostError> {
        let names = telemetry::variables();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        Ok((
            plant.real_refs(&refs)?,
            plant.integer_ref(telemetry::CDPM_STATUS)?,
        ))
    }

    /// Between two steps: applies the changes asked for (to the FMU and the loop's config);
    /// whether any came.
    pub fn between_steps(&self, plant: &mut Plant, tap: &Tap, config: &mut Config) -> bool {
        let Some((shared, table)) = &self.link else {
            return false;
        };
        shared.apply_pending(|c| match c {
            Change::Param(i, v) => match table[i].target {
                Target::Fmu(var) => plant
                    .set_by_name(var, v)
                    .map(|()| Done::Param)
                    .map_err(|e| Refusal::Failed(e.to_string())),
                Target::Bridge(f) => {
                    f.set(config, v);
                    Ok(Done::Param)
                }
            },
            Change::Winch(r) => Crane::hoist(plant, tap, config, r),
        })
    }

    /// After a step: a snapshot for telemetry, when the ground-station thread wants one.
    pub fn after_step(&self, plant: &mut Plant, tap: &mut Tap) -> Result<(), HostError> {
        let Some((shared, _)) = &self.link else {
            return Ok(());
        };
        if !shared.snapshot_wanted.swap(false, Ordering::AcqRel) {
            return Ok(());
        }
        let airship = plant.state()?;
        plant.get_reals(&tap.reals, &mut tap.buf)?;
        let cdpm_status = match tap.status {
            Some(vr) => plant.get_integer(vr)?,
            None => 0,
        };
        shared.lock().snapshot = Some(Snapshot {
            time: plant.time(),
            airship,
            values: tap.buf.clone(),
            cdpm_status,
            hoist: tap.hoist,
        });
        Ok(())
    }

    /// A run ended (or never started).
    pub fn ended(&self) {
        if let Some((shared, _)) = &self.link {
            shared.set_running(false);
        }
    }

    /// Sets or clears a failsafe flag, with a STATUSTEXT when it changes.
    pub fn failsafe(&self, link_lost: Option<bool>, stale_thrust: Option<bool>) {
        let Some((shared, _)) = &self.link else {
            return;
        };
        let mut s = shared.lock();
        let State {
            failsafe, notices, ..
        } = &mut *s;
        for (new, flag, texts) in [
            (
                link_lost,
                &mut failsafe.link_lost,
                ["Autopilot link lost", "Autopilot link back"],
            ),
            (
                stale_thrust,
                &mut failsafe.stale_thrust,
                ["Thrust commands stale: thrust 0", "Thrust commands back"],
            ),
        ] {
            if let Some(v) = new.filter(|v| v != flag) {
                *flag = v;
                let text = if v { texts[0] } else { texts[1] };
                notices.push((MavSeverity::MAV_SEVERITY_CRITICAL, text.into()));
            }
        }
    }
}
