//! What the plant loop and the ground-station thread share: the tunable values in force, the
//! changes the ground station asked for (applied by the loop between two steps, which then
//! reports what is in force), the crane's latest telemetry, and the failsafe flags.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::config::Config;
use crate::sensors::AxisState;

use super::params::{Param, Target};

/// A change asked for by the ground station.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Change {
    /// Parameter `index` to this value.
    Param(usize, f64),
    /// The stabiliser (the crane's force law) on or off.
    Stabiliser(bool),
}

/// The crane's state for telemetry, read from the FMU after a step.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// Simulated time, s.
    pub time: f64,
    pub airship: AxisState,
    /// The values of [`super::telemetry::SIGNALS`], in order.
    pub values: Vec<f64>,
    /// `cdpm.status`: 0 ok, 1 infeasible, 2 closed form fell back, 3 singular.
    pub cdpm_status: i32,
}

/// Failsafe states of the loop, shown in the HEARTBEAT and announced by STATUSTEXT.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Failsafe {
    /// The autopilot link closed during a run, or lockstep replies stopped coming.
    pub link_lost: bool,
    /// Real-time thruster commands went stale (thrust at zero).
    pub stale_thrust: bool,
}

pub struct State {
    /// Parameter values in force, by index.
    pub values: Vec<f64>,
    pub stabiliser: bool,
    pub pending: Vec<(u64, Change)>,
    /// Tickets applied so far, with an error where the FMU refused the change.
    pub applied: Vec<(u64, Option<String>)>,
    pub next_ticket: u64,
    /// A run's FMU instance exists (changes go through it).
    pub running: bool,
    pub snapshot: Option<Snapshot>,
    pub failsafe: Failsafe,
    /// The FMU failed: the bridge stops.
    pub fmu_error: Option<String>,
    /// Announcements for the ground station.
    pub notices: Vec<(MavSeverity, String)>,
}

pub struct Shared {
    state: Mutex<State>,
    applied: Condvar,
    /// Set by the ground-station thread when it wants a fresh snapshot.
    pub snapshot_wanted: AtomicBool,
    /// Changes wait (saves a lock per step).
    has_pending: AtomicBool,
    /// The bridge is shutting down.
    pub shutdown: AtomicBool,
}

/// How long a PARAM_SET or command waits for the loop to apply it. In lockstep a step takes
/// microseconds, in real time at most one period; a stalled loop (waiting for its autopilot)
/// gets the change at its next step, and the answer says the value the next step will use.
const APPLY_WAIT: Duration = Duration::from_millis(500);

impl Shared {
    pub fn new(values: Vec<f64>, stabiliser: bool) -> Shared {
        Shared {
            state: Mutex::new(State {
                values,
                stabiliser,
                pending: Vec::new(),
                applied: Vec::new(),
                next_ticket: 0,
                running: false,
                snapshot: None,
                failsafe: Failsafe::default(),
                fmu_error: None,
                notices: Vec::new(),
            }),
            applied: Condvar::new(),
            snapshot_wanted: AtomicBool::new(false),
            has_pending: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
        }
    }

    /// The state, also after a thread panicked while holding it (the data stay consistent:
    /// every update is a plain store).
    pub fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Asks for a change and waits until the loop has applied it. Without a running instance
    /// the change applies at once (it is a start value of the next run). `Err` when the FMU
    /// refused it; the value in force is then unchanged.
    pub fn change(&self, c: Change) -> Result<(), String> {
        let mut s = self.lock();
        if !s.running {
            record(&mut s, c);
            return Ok(());
        }
        let ticket = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push((ticket, c));
        self.has_pending.store(true, Ordering::Release);
        let deadline = Instant::now() + APPLY_WAIT;
        loop {
            if let Some(i) = s.applied.iter().position(|(t, _)| *t == ticket) {
                let (_, error) = s.applied.swap_remove(i);
                return error.map_or(Ok(()), Err);
            }
            if !s.running {
                // The run ended first: the change is a start value of the next run.
                s.pending.retain(|(t, _)| *t != ticket);
                record(&mut s, c);
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                log::warn!("the loop did not take {c:?} within {APPLY_WAIT:?}; it applies at its next step");
                record(&mut s, c);
                return Ok(());
            }
            s = self
                .applied
                .wait_timeout(s, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// Loop side, between two steps: applies the pending changes with `apply` (to the FMU and
    /// the loop's config) and reports each result; whether there were any.
    pub fn apply_pending(&self, mut apply: impl FnMut(Change) -> Result<(), String>) -> bool {
        if !self.has_pending.swap(false, Ordering::AcqRel) {
            return false;
        }
        let mut s = self.lock();
        let pending = std::mem::take(&mut s.pending);
        for (ticket, c) in pending {
            let result = apply(c);
            if result.is_ok() {
                record(&mut s, c);
            }
            s.applied.push((ticket, result.err()));
        }
        drop(s);
        self.applied.notify_all();
        true
    }

    /// Loop side: a run starts (`true`, after the instance is initialised) or ends.
    pub fn set_running(&self, running: bool) {
        let mut s = self.lock();
        s.running = running;
        if !running {
            s.snapshot = None;
            // Whatever was not applied is a start value of the next run.
            let pending = std::mem::take(&mut s.pending);
            for (ticket, c) in pending {
                record(&mut s, c);
                s.applied.push((ticket, None));
            }
        }
        drop(s);
        self.applied.notify_all();
    }

    pub fn set_failsafe(&self, f: impl FnOnce(&mut Failsafe)) {
        f(&mut self.lock().failsafe);
    }

    pub fn notice(&self, severity: MavSeverity, text: impl Into<String>) {
        self.lock().notices.push((severity, text.into()));
    }

    /// The config of a run with the values in force: bridge fields set, FMU parameters and the
    /// stabiliser as start values.
    pub fn overlay(&self, table: &[Param], stabiliser_var: &str, config: &mut Config) {
        let s = self.lock();
        for (p, &v) in table.iter().zip(&s.values) {
            match p.target {
                Target::Fmu(var) => {
                    config
                        .fmu
                        .parameters
                        .insert(var.into(), crate::config::Value::Number(v));
                }
                Target::Bridge(f) => f.set(config, v),
            }
        }
        config.fmu.parameters.insert(
            stabiliser_var.into(),
            crate::config::Value::Bool(s.stabiliser),
        );
    }
}

fn record(s: &mut State, c: Change) {
    match c {
        Change::Param(i, v) => s.values[i] = v,
        Change::Stabiliser(on) => s.stabiliser = on,
    }
}
