//! What the plant loop and the ground-station thread share: the tunable values in force, the
//! changes the ground station asked for (applied by the loop between two steps, which then
//! reports what is in force), the crane's latest telemetry, and the failsafe flags.

use crane_model::cdpm::TensionStatus;
use crane_model::Enumerated;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::config::Config;
use crate::sensors::AxisState;

use super::params::{Param, Target};
use super::winch::{self, Mode, Now, Request, WinchState};

/// A change asked for by the ground station.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Change {
    /// Parameter `index` to this value.
    Param(usize, f64),
    /// A hoisting action, decided by the loop against the drive's state (only during a run).
    Winch(Request),
}

/// What the loop made of a change it applied.
#[derive(Clone, Debug, PartialEq)]
pub enum Done {
    Param,
    /// The drive's new mode, the simulated time it took effect, and what was clipped.
    Winch {
        mode: Mode,
        at: f64,
        notes: Vec<String>,
    },
}

/// Why a change was not applied.
#[derive(Clone, Debug, PartialEq)]
pub enum Refusal {
    /// Refused for what it asks (a COMMAND_ACK DENIED).
    Denied(String),
    /// The FMU refused it, or the loop did not take it in time.
    Failed(String),
    /// A hoisting action without a run: no drive to move.
    NotRunning,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Denied(e) | Refusal::Failed(e) => f.write_str(e),
            Refusal::NotRunning => f.write_str("Winch: no run, the hoist moves only in a run"),
        }
    }
}

/// The crane's state for telemetry, read from the FMU after a step.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Simulated time, s.
    pub time: f64,
    pub airship: AxisState,
    /// The values of [`super::telemetry::SIGNALS`], in order.
    pub values: Vec<f64>,
    /// `cdpm.status`: a code of the model's `TensionStatus` enumeration.
    pub cdpm_status: i32,
    /// The hoist's limits in this run.
    pub hoist: crane_model::hoist::Limits,
}

impl Snapshot {
    /// Whether the cables have a valid tension distribution (ok, or the fallback's after a
    /// failed closed form); an unknown code is not.
    pub fn tensions_feasible(&self) -> bool {
        TensionStatus::from_code(self.cdpm_status).is_some_and(TensionStatus::usable)
    }

    /// The drive: l, l̇, l̈.
    pub fn drive(&self) -> Now {
        let [l, l_dot, l_ddot] = super::telemetry::DRIVE.map(|i| self.values[i]);
        Now { l, l_dot, l_ddot }
    }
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
    /// Which of `values` is the stabiliser's switch (`ctrl.craneInternal`), if the table has it.
    pub stabiliser_index: Option<usize>,
    /// The hoist's mode (a fresh run's: holding).
    pub winch: WinchState,
    pub pending: Vec<(u64, Change)>,
    /// Tickets applied so far, with what came of each.
    pub applied: Vec<(u64, Result<Done, Refusal>)>,
    pub next_ticket: u64,
    /// A run's FMU instance exists (changes go through it).
    pub running: bool,
    pub snapshot: Option<Snapshot>,
    pub failsafe: Failsafe,
    /// The FMU failed: the bridge stops.
    pub run_error: Option<String>,
    /// Announcements for the ground station.
    pub notices: Vec<(MavSeverity, String)>,
}

pub struct Shared {
    state: Mutex<State>,
    applied: Condvar,
    /// How long a change waits for the loop (at least [`APPLY_WAIT`]).
    apply_wait: Duration,
    /// Set by the ground-station thread when it wants a fresh snapshot.
    pub snapshot_wanted: AtomicBool,
    /// Changes wait (saves a lock per step).
    has_pending: AtomicBool,
    /// The bridge is shutting down.
    pub shutdown: AtomicBool,
}

/// How long a PARAM_SET or command waits for the loop to apply it, at least. In lockstep a step
/// takes microseconds, in real time at most one period (the wait is then 1.5 periods if that is
/// longer); a loop stalled longer (waiting for its autopilot) does not get the change: it is
/// withdrawn and refused, so what the ground station is told is always what is in force.
pub const APPLY_WAIT: Duration = Duration::from_millis(250);

impl State {
    /// Whether the stabiliser (the crane's force law) is on.
    pub fn stabiliser(&self) -> bool {
        self.stabiliser_index.is_some_and(|i| self.values[i] != 0.0)
    }

    /// The WINCH_ACTIONS value of the drive's mode (the heartbeat's custom_mode).
    pub fn winch_mode(&self) -> u32 {
        let now = self.snapshot.as_ref().map(|s| (s.time, s.drive()));
        winch::custom_mode(&self.winch, now)
    }
}

impl Shared {
    pub fn new(values: Vec<f64>, stabiliser_index: Option<usize>, apply_wait: Duration) -> Shared {
        Shared {
            state: Mutex::new(State {
                values,
                stabiliser_index,
                winch: WinchState::default(),
                pending: Vec::new(),
                applied: Vec::new(),
                next_ticket: 0,
                running: false,
                snapshot: None,
                failsafe: Failsafe::default(),
                run_error: None,
                notices: Vec::new(),
            }),
            applied: Condvar::new(),
            apply_wait: apply_wait.max(APPLY_WAIT),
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
    /// a parameter applies at once (it is a start value of the next run), and a hoisting action
    /// is refused. `Err` when it was refused; the value in force is then unchanged.
    pub fn change(&self, c: Change) -> Result<Done, Refusal> {
        let mut s = self.lock();
        if !s.running {
            return start_value(&mut s, c);
        }
        let ticket = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push((ticket, c));
        self.has_pending.store(true, Ordering::Release);
        let deadline = Instant::now() + self.apply_wait;
        loop {
            if let Some(i) = s.applied.iter().position(|(t, _)| *t == ticket) {
                return s.applied.swap_remove(i).1;
            }
            if !s.running {
                // The run ended first: a parameter is a start value of the next run.
                s.pending.retain(|(t, _)| *t != ticket);
                return start_value(&mut s, c);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                // The loop applies under this lock, so the change is either done (seen above)
                // or still waiting: withdrawn, nothing changed.
                s.pending.retain(|(t, _)| *t != ticket);
                return Err(Refusal::Failed(format!(
                    "not applied: the simulation did not step within {} ms",
                    self.apply_wait.as_millis()
                )));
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
    pub fn apply_pending(&self, mut apply: impl FnMut(Change) -> Result<Done, Refusal>) -> bool {
        if !self.has_pending.swap(false, Ordering::AcqRel) {
            return false;
        }
        let mut s = self.lock();
        let pending = std::mem::take(&mut s.pending);
        for (ticket, c) in pending {
            let result = apply(c);
            if let Ok(done) = &result {
                record(&mut s, c, done);
            }
            s.applied.push((ticket, result));
        }
        drop(s);
        self.applied.notify_all();
        true
    }

    /// Loop side: a run starts (`true`, after the instance is initialised) or ends.
    pub fn set_running(&self, running: bool) {
        let mut s = self.lock();
        s.running = running;
        // Every run's drive starts holding its start length.
        s.winch = WinchState::default();
        if !running {
            s.snapshot = None;
            // Whatever was not applied is a start value of the next run (a parameter), or
            // refused (a hoisting action).
            let pending = std::mem::take(&mut s.pending);
            for (ticket, c) in pending {
                let result = start_value(&mut s, c);
                s.applied.push((ticket, result));
            }
        }
        drop(s);
        self.applied.notify_all();
    }

    /// The config of a run with the values in force: bridge fields set, FMU parameters (the
    /// stabiliser's switch among them) as start values.
    pub fn overlay(&self, table: &[Param], config: &mut Config) {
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
    }
}

fn record(s: &mut State, c: Change, done: &Done) {
    match (c, done) {
        (Change::Param(i, v), _) => s.values[i] = v,
        (Change::Winch(_), Done::Winch { mode, at, .. }) => {
            s.winch = WinchState {
                mode: *mode,
                since: *at,
            }
        }
        (Change::Winch(_), Done::Param) => {}
    }
}

/// A change without a running instance: a parameter becomes a start value of the next run; a
/// hoisting action has no drive to move.
fn start_value(s: &mut State, c: Change) -> Result<Done, Refusal> {
    match c {
        Change::Param(..) => {
            record(s, c, &Done::Param);
            Ok(Done::Param)
        }
        Change::Winch(_) => Err(Refusal::NotRunning),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A plant loop in a thread: applies what is pending every 100 µs, refusing negative values.
    fn looping(shared: &Arc<Shared>) -> std::thread::JoinHandle<()> {
        let s = shared.clone();
        std::thread::spawn(move || {
            while !s.shutdown.load(Ordering::Acquire) {
                s.apply_pending(|c| match c {
                    Change::Param(_, v) if v < 0.0 => Err(Refusal::Failed("negative".into())),
                    Change::Param(..) => Ok(Done::Param),
                    Change::Winch(_) => Ok(Done::Winch {
                        mode: Mode::Retract,
                        at: 1.5,
                        notes: vec![],
                    }),
                });
                std::thread::sleep(Duration::from_micros(100));
            }
        })
    }

    #[test]
    fn changes_are_answered_once_the_loop_applied_them_and_refusals_change_nothing() {
        let shared = Arc::new(Shared::new(vec![1.0, 2.0], Some(1), APPLY_WAIT));
        // No run: a parameter applies at once, as a start value; the hoist does not move.
        shared.change(Change::Param(0, 5.0)).unwrap();
        assert_eq!(shared.lock().values, [5.0, 2.0]);
        assert_eq!(
            shared.change(Change::Winch(Request::Retract)),
            Err(Refusal::NotRunning)
        );
        shared.set_running(true);
        let l = looping(&shared);
        shared.change(Change::Param(1, 3.0)).unwrap();
        assert!(shared.lock().stabiliser());
        shared.change(Change::Param(1, 0.0)).unwrap();
        assert!(shared.change(Change::Param(1, -1.0)).is_err());
        shared.change(Change::Winch(Request::Retract)).unwrap();
        let s = shared.lock();
        assert_eq!(
            (s.values.as_slice(), s.stabiliser(), s.winch.mode),
            (&[5.0, 0.0][..], false, Mode::Retract)
        );
        assert!(s.applied.is_empty() && s.pending.is_empty());
        drop(s);
        shared.shutdown.store(true, Ordering::Release);
        l.join().unwrap();
    }

    #[test]
    fn a_stalled_loop_gets_no_change_and_the_asker_is_told() {
        let shared = Shared::new(vec![1.0], None, APPLY_WAIT);
        shared.set_running(true);
        let e = shared.change(Change::Param(0, 9.0)).unwrap_err();
        assert!(e.to_string().contains("did not step"), "{e}");
        // The loop wakes up later: nothing is left to apply.
        shared.apply_pending(|_| panic!("a withdrawn change was applied"));
        assert_eq!(shared.lock().values, [1.0]);
    }
}
