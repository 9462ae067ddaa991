//! The crane's hoist as MAVLink's winch (docs/gcs.md, "The winch"): what a `MAV_CMD_DO_WINCH`
//! action asks of the FMU's drive, worked out against the drive's state at the communication
//! point where it takes effect, and what WINCH_STATUS and the heartbeat say of the drive.
//!
//! Signs are MAVLink's (common.xml, DO_WINCH and WINCH_STATUS): a positive length or rate
//! releases line, i.e. pays out and lowers the load, as a positive `in.hoistRate` and `cable.lDot`
//! do in the model; `line_length` is the hanging length `cable.l`.
//!
//! Everything here is pure: the plant loop reads the state, [`plan`] decides, the loop sets the
//! FMU's variables the plan names.

use crane_model::hoist::Limits;
use mavlink::dialects::ardupilotmega::{MavWinchStatusFlag, WinchActions};

/// Lengths closer than this are the same length (the drive's profile ends exactly on its target;
/// this only absorbs rounding of a length given from outside).
pub const SAME_LENGTH: f64 = 1e-9;

/// The FMU's variables of the drive.
pub const INTERNAL: &str = "hoist.internal";
pub const TARGET: &str = "hoist.target";
pub const SPEED: &str = "hoist.speed";
pub const RATE: &str = "in.hoistRate";
/// What is read of the drive between two steps ...
pub const STATE: [&str; 3] = ["cable.l", "cable.lDot", "cable.lDdot"];
/// ... and its limits, once per run: `hoist.lMin`, `cable.length` + `cable.stored`,
/// `hoist.vMax`, `hoist.aMax`.
pub const LIMITS: [&str; 5] = [
    "hoist.lMin",
    "cable.length",
    "cable.stored",
    "hoist.vMax",
    "hoist.aMax",
];

/// The limits from the values of [`LIMITS`], in order.
pub fn limits(v: [f64; 5]) -> Limits {
    Limits {
        l_min: v[0],
        l_max: v[1] + v[2],
        v_max: v[3],
        a_max: v[4],
    }
}

/// A hoisting action a ground station asked for (DO_WINCH, its parameters checked).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// Pay out (`delta` > 0) or wind (< 0) this length relative to the current one, cruising at
    /// |`rate`| (0: the drive's largest speed).
    RelativeLength { delta: f64, rate: f64 },
    /// Follow this rate (m/s, positive pays out).
    Rate(f64),
    /// Stop as fast as the drive can and hold where it stops.
    Hold,
    /// Wind in to the shortest length.
    Retract,
    /// Lower to the delivery length (`gcs.deliver_length`) and hold there.
    Deliver,
    /// Lock, only when fully retracted and at rest.
    Lock,
}

/// What the drive is doing, as the last accepted action set it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// Holding (after HOLD or a rate of 0; a fresh run's drive holds its start length).
    #[default]
    Hold,
    /// Going to a length (RELATIVE_LENGTH_CONTROL).
    Length,
    /// Following a non-zero rate (RATE_CONTROL).
    Rate,
    /// Winding in to the shortest length (RETRACT).
    Retract,
    /// Lowering to the delivery length (DELIVER).
    Deliver,
    /// Locked at the shortest length (LOCK).
    Locked,
}

impl Mode {
    /// The WINCH_ACTIONS value of the mode.
    pub fn action(self) -> u32 {
        (match self {
            Mode::Hold => WinchActions::WINCH_HOLD,
            Mode::Length => WinchActions::WINCH_RELATIVE_LENGTH_CONTROL,
            Mode::Rate => WinchActions::WINCH_RATE_CONTROL,
            Mode::Retract => WinchActions::WINCH_RETRACT,
            Mode::Deliver => WinchActions::WINCH_DELIVER,
            Mode::Locked => WinchActions::WINCH_LOCK,
        }) as u32
    }
}

/// The mode in force and the simulated time it was set at.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WinchState {
    pub mode: Mode,
    pub since: f64,
}

/// The drive now: l, l̇, l̈.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Now {
    pub l: f64,
    pub l_dot: f64,
    pub l_ddot: f64,
}

impl Now {
    pub fn at_rest(&self) -> bool {
        self.l_dot == 0.0 && self.l_ddot == 0.0
    }
}

/// How the drive is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Setting {
    /// `hoist.internal` = true: to `target` (m) cruising at `speed` (m/s).
    Target { target: f64, speed: f64 },
    /// `hoist.internal` = false: `in.hoistRate` = this (m/s).
    Rate(f64),
}

/// What an accepted action does.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub setting: Setting,
    pub mode: Mode,
    /// What was clipped, for STATUSTEXTs (each at most 50 characters).
    pub notes: Vec<String>,
}

/// A number for a STATUSTEXT: at most three decimals, no trailing zeros.
pub fn num(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// The drive's setting for `r` with the drive at `now` under `lim`; `Err`: DENIED, why (at most
/// 50 characters). Lengths beyond the drive's range and speeds beyond its largest are clipped,
/// with a note each; a motion that clipping leaves nothing of (paying out at the longest length,
/// winding at the shortest, with the drive at rest) is denied.
pub fn plan(r: Request, now: &Now, lim: &Limits, deliver: f64) -> Result<Plan, String> {
    let mut notes = Vec::new();
    let to = |want: f64, notes: &mut Vec<String>| {
        let target = want.clamp(lim.l_min, lim.l_max);
        if target != want {
            notes.push(format!(
                "Winch length clipped to {} m (asked {} m)",
                num(target),
                num(want)
            ));
        }
        target
    };
    let speed = |asked: f64, notes: &mut Vec<String>| {
        if asked > lim.v_max {
            notes.push(format!(
                "Winch rate clipped to {} m/s (asked {} m/s)",
                num(lim.v_max),
                num(asked)
            ));
        }
        asked.min(lim.v_max)
    };
    let stuck = |dir: f64| -> Option<String> {
        let at_max = now.l >= lim.l_max - SAME_LENGTH;
        let at_min = now.l <= lim.l_min + SAME_LENGTH;
        match () {
            _ if !now.at_rest() => None,
            _ if dir > 0.0 && at_max => Some(format!(
                "Winch denied: already at the longest {} m",
                num(lim.l_max)
            )),
            _ if dir < 0.0 && at_min => Some(format!(
                "Winch denied: already at the shortest {} m",
                num(lim.l_min)
            )),
            _ => None,
        }
    };
    let (setting, mode) = match r {
        Request::RelativeLength { delta, rate } => {
            if let Some(why) = stuck(delta) {
                return Err(why);
            }
            let target = to(now.l + delta, &mut notes);
            let cruise = if rate == 0.0 {
                lim.v_max
            } else {
                speed(rate.abs(), &mut notes)
            };
            (
                Setting::Target {
                    target,
                    speed: cruise,
                },
                Mode::Length,
            )
        }
        Request::Rate(rate) => {
            if let Some(why) = stuck(rate) {
                return Err(why);
            }
            let clipped = speed(rate.abs(), &mut notes).copysign(rate);
            let mode = if clipped == 0.0 {
                Mode::Hold
            } else {
                Mode::Rate
            };
            (Setting::Rate(clipped), mode)
        }
        Request::Hold => (Setting::Rate(0.0), Mode::Hold),
        Request::Retract => (
            Setting::Target {
                target: lim.l_min,
                speed: lim.v_max,
            },
            Mode::Retract,
        ),
        Request::Deliver => (
            Setting::Target {
                target: to(deliver, &mut notes),
                speed: lim.v_max,
            },
            Mode::Deliver,
        ),
        Request::Lock => {
            if !(now.at_rest() && (now.l - lim.l_min).abs() <= SAME_LENGTH) {
                return Err(format!(
                    "Winch LOCK denied: l = {} m, not at rest at {} m",
                    num(now.l),
                    num(lim.l_min)
                ));
            }
            (
                Setting::Target {
                    target: lim.l_min,
                    speed: lim.v_max,
                },
                Mode::Locked,
            )
        }
    };
    Ok(Plan {
        setting,
        mode,
        notes,
    })
}

/// The WINCH_ACTIONS value the heartbeat's custom_mode carries: the drive's mode, HOLD once a
/// motion has ended (the drive at rest in a snapshot taken after the action), LOCK while locked.
pub fn custom_mode(w: &WinchState, now: Option<(f64, Now)>) -> u32 {
    let ended = now.is_some_and(|(t, n)| t > w.since && n.at_rest());
    match w.mode {
        Mode::Locked => Mode::Locked.action(),
        _ if ended => Mode::Hold.action(),
        m => m.action(),
    }
}

/// WINCH_STATUS's flags that are true of the drive (HEALTHY is the tension distribution's, set
/// by the caller): FULLY_RETRACTED at the shortest length, MOVING while l̇ or l̈ is not 0,
/// CLUTCH_ENGAGED always (the drum is always driven: RELAXED is refused), LOCKED while locked,
/// ARRESTING while paying out and braking (l̇ > 0, l̈ < 0), RETRACTING while a RETRACT moves.
/// Never set: DROPPING (the drive never freewheels), GROUND_SENSE (no ground in the model),
/// REDELIVER, ABANDON_LINE, LOCKING (the lock is immediate), LOAD_LINE, LOAD_PAYLOAD.
pub fn flags(w: &WinchState, now: &Now, lim: &Limits) -> MavWinchStatusFlag {
    use MavWinchStatusFlag as F;
    let mut f = F::MAV_WINCH_STATUS_CLUTCH_ENGAGED;
    let moving = !now.at_rest();
    if now.l <= lim.l_min + SAME_LENGTH {
        f |= F::MAV_WINCH_STATUS_FULLY_RETRACTED;
    }
    if moving {
        f |= F::MAV_WINCH_STATUS_MOVING;
    }
    if w.mode == Mode::Locked {
        f |= F::MAV_WINCH_STATUS_LOCKED;
    }
    if now.l_dot > 0.0 && now.l_ddot < 0.0 {
        f |= F::MAV_WINCH_STATUS_ARRESTING;
    }
    if w.mode == Mode::Retract && moving {
        f |= F::MAV_WINCH_STATUS_RETRACTING;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: Limits = Limits {
        l_min: 2.0,
        l_max: 25.0,
        v_max: 0.5,
        a_max: 0.25,
    };

    fn rest(l: f64) -> Now {
        Now {
            l,
            ..Now::default()
        }
    }

    #[test]
    fn lengths_and_rates_are_clipped_with_a_note_and_empty_motions_denied() {
        let p = plan(
            Request::RelativeLength {
                delta: 2.0,
                rate: -0.25,
            },
            &rest(15.0),
            &LIM,
            20.0,
        )
        .unwrap();
        assert_eq!(
            (p.setting, p.mode, p.notes.len()),
            (
                Setting::Target {
                    target: 17.0,
                    speed: 0.25
                },
                Mode::Length,
                0
            )
        );
        // No rate: the largest speed.
        let p = plan(
            Request::RelativeLength {
                delta: -20.0,
                rate: 0.0,
            },
            &rest(15.0),
            &LIM,
            20.0,
        )
        .unwrap();
        assert_eq!(
            p.setting,
            Setting::Target {
                target: 2.0,
                speed: 0.5
            }
        );
        assert_eq!(p.notes, ["Winch length clipped to 2 m (asked -5 m)"]);
        let p = plan(Request::Rate(-2.0), &rest(15.0), &LIM, 20.0).unwrap();
        assert_eq!((p.setting, p.mode), (Setting::Rate(-0.5), Mode::Rate));
        assert_eq!(p.notes, ["Winch rate clipped to 0.5 m/s (asked 2 m/s)"]);
        assert_eq!(
            plan(Request::Rate(0.0), &rest(15.0), &LIM, 20.0)
                .unwrap()
                .mode,
            Mode::Hold
        );
        // At a limit and at rest, further that way: nothing to do. Moving, it stops there.
        let e = plan(Request::Rate(0.1), &rest(25.0), &LIM, 20.0).unwrap_err();
        assert_eq!(e, "Winch denied: already at the longest 25 m");
        let e = plan(
            Request::RelativeLength {
                delta: -1.0,
                rate: 0.0,
            },
            &rest(2.0),
            &LIM,
            20.0,
        )
        .unwrap_err();
        assert!(e.contains("shortest 2 m"), "{e}");
        let moving = Now {
            l: 25.0 - 1e-12,
            l_dot: 0.01,
            l_ddot: -0.25,
        };
        assert!(plan(Request::Rate(0.1), &moving, &LIM, 20.0).is_ok());
        assert!(plan(Request::Rate(-0.1), &rest(25.0), &LIM, 20.0).is_ok());
        // The delivery length is clipped too; retract at the shortest is fine.
        let p = plan(Request::Deliver, &rest(15.0), &LIM, 40.0).unwrap();
        assert_eq!(
            p.setting,
            Setting::Target {
                target: 25.0,
                speed: 0.5
            }
        );
        assert_eq!(p.notes.len(), 1);
        assert_eq!(
            plan(Request::Retract, &rest(2.0), &LIM, 20.0).unwrap().mode,
            Mode::Retract
        );
        for n in p.notes {
            assert!(n.len() <= 50, "{n}");
        }
    }

    #[test]
    fn lock_only_fully_retracted_at_rest_and_the_mode_shows_the_drive() {
        let e = plan(Request::Lock, &rest(15.0), &LIM, 20.0).unwrap_err();
        assert_eq!(e, "Winch LOCK denied: l = 15 m, not at rest at 2 m");
        let creeping = Now {
            l: 2.0,
            l_dot: -1e-3,
            l_ddot: 0.25,
        };
        assert!(plan(Request::Lock, &creeping, &LIM, 20.0).is_err());
        let p = plan(Request::Lock, &rest(2.0), &LIM, 20.0).unwrap();
        assert_eq!(p.mode, Mode::Locked);
        let locked = WinchState {
            mode: Mode::Locked,
            since: 1.0,
        };
        let f = flags(&locked, &rest(2.0), &LIM);
        use MavWinchStatusFlag as F;
        assert_eq!(
            f,
            F::MAV_WINCH_STATUS_CLUTCH_ENGAGED
                | F::MAV_WINCH_STATUS_FULLY_RETRACTED
                | F::MAV_WINCH_STATUS_LOCKED
        );
        assert_eq!(custom_mode(&locked, Some((2.0, rest(2.0)))), 3);
        // A retract: RETRACT while it moves (and in a snapshot from before it), HOLD after.
        let w = WinchState {
            mode: Mode::Retract,
            since: 5.0,
        };
        let winding = Now {
            l: 10.0,
            l_dot: -0.5,
            l_ddot: 0.0,
        };
        assert_eq!(custom_mode(&w, Some((6.0, winding))), 6);
        assert_eq!(custom_mode(&w, Some((4.0, rest(15.0)))), 6);
        assert_eq!(custom_mode(&w, Some((60.0, rest(2.0)))), 5);
        assert!(flags(&w, &winding, &LIM).contains(F::MAV_WINCH_STATUS_RETRACTING));
        let braking_down = Now {
            l: 17.0,
            l_dot: 0.1,
            l_ddot: -0.25,
        };
        assert!(flags(&WinchState::default(), &braking_down, &LIM)
            .contains(F::MAV_WINCH_STATUS_ARRESTING | F::MAV_WINCH_STATUS_MOVING));
        assert_eq!(num(0.30000001192092896), "0.3");
        assert_eq!(num(-0.0), "0");
    }
}
