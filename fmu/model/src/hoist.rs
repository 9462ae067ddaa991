//! The hoist drive (docs/hoisting.md §3): the hanging cable length l(t) as an exact piecewise
//! quadratic in time, l̈ ∈ {−a, 0, +a}.
//!
//! A [`Command`] issued at an instant t_c (an FMU communication point, or t = 0) replaces the
//! profile from the current (l, l̇) = profile(t_c) on:
//!
//! - [`Command::Target`]`(x)`: the time-optimal profile to (x, 0) with |l̇| ≤ V, |l̈| ≤ a, x clipped
//!   to [l_min, l_max];
//! - [`Command::Rate`]`(r)`: l̇ ramps at ±a to r (clipped to ±V) and holds it, braking at a so as to
//!   stop exactly at the limit it heads for; r = 0 ramps to 0 and holds wherever it stops.
//!
//! The profile is a handful of [`Segment`]s whose switching instants are closed forms
//! (t_k = t_{k−1} + Δv/a, cruise durations from distances), so the integrator can step exactly onto
//! each of them (docs/hoisting.md §3: l̈ is discontinuous there). Nothing here allocates: a
//! [`Drive`] is `Copy`, and what an FMU state has to store is its [`Drive::origin`].

/// The drive's limits: hanging length in [`l_min`, `l_max`], |l̇| ≤ `v_max`, |l̈| ≤ `a_max`
/// (`hoist.lMin`, `cable.length` + `cable.stored`, `hoist.vMax`, `hoist.aMax`; docs/hoisting.md §6).
///
/// [`l_min`]: Limits::l_min
/// [`l_max`]: Limits::l_max
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The shortest hanging length (m).
    pub l_min: f64,
    /// The longest hanging length (m): everything paid out.
    pub l_max: f64,
    /// The largest hoisting speed |l̇| (m/s), > 0.
    pub v_max: f64,
    /// The drive's acceleration a = |l̈| while the speed changes (m/s²), > 0.
    pub a_max: f64,
}

impl Limits {
    /// Checks that the limits can define a drive: all finite, `l_min` ≤ `l_max`, `v_max` > 0 and
    /// `a_max` > 0.
    pub fn check(&self) -> Result<(), String> {
        let Limits {
            l_min,
            l_max,
            v_max,
            a_max,
        } = *self;
        if ![l_min, l_max, v_max, a_max].iter().all(|x| x.is_finite()) {
            return Err(format!("hoist limits must be finite, got {self:?}"));
        }
        if l_min > l_max {
            return Err(format!(
                "hoist limits: l_min = {l_min} m exceeds l_max = {l_max} m"
            ));
        }
        if v_max <= 0.0 || a_max <= 0.0 {
            return Err(format!(
                "hoist limits: v_max = {v_max} m/s and a_max = {a_max} m/s² must be positive"
            ));
        }
        Ok(())
    }

    /// The command as the drive follows it: a target clipped to [`l_min`, `l_max`], a rate to
    /// ±`v_max` (docs/hoisting.md §3). NaN is left as it is (the callers refuse it).
    ///
    /// [`l_min`]: Limits::l_min
    /// [`l_max`]: Limits::l_max
    pub fn clip(&self, cmd: Command) -> Command {
        match cmd {
            Command::Target(x) => Command::Target(x.clamp(self.l_min, self.l_max)),
            Command::Rate(r) => Command::Rate(r.clamp(-self.v_max, self.v_max)),
        }
    }

    /// Room the stop test of [`Drive::from_origin`] allows beyond a limit, for a state at time t.
    ///
    /// A state read off a profile carries rounding: l a few ulps of l, and l̇ = v_k + a (t − t_k)
    /// an error of a·ulp(t), hence v²/(2a) one of V·ulp(t). A drive braking onto a limit is thus
    /// "unstoppable" by that much at any instant of its braking, and its origin must still
    /// round-trip. 1e-12 of the scale is thousands of ulps and physically nothing (< 1 nm).
    fn stop_slack(&self, t: f64) -> f64 {
        1e-12 * (self.l_min.abs() + self.l_max.abs() + self.v_max * (1.0 + t.abs()))
    }
}

/// What the drive is told to do (docs/hoisting.md §3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Go to this hanging length (m) on the time-optimal profile and hold there
    /// (`hoist.internal` = true, `hoist.target`).
    Target(f64),
    /// Follow this rate l̇ (m/s, positive pays out) until the limit it heads for
    /// (`hoist.internal` = false, `in.hoistRate`).
    Rate(f64),
}

/// One polynomial piece of a profile, from its start time `t` on:
/// l(τ) = l + v (τ − t) + ½ a (τ − t)².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start time (s).
    pub t: f64,
    /// Hanging length at `t` (m).
    pub l: f64,
    /// l̇ at `t` (m/s).
    pub v: f64,
    /// l̈ over the segment (m/s²): −a, 0 or +a.
    pub a: f64,
}

impl Segment {
    /// (l, l̇, l̈) at time `t` on this segment's polynomial (also outside its span: no clipping).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let dt = t - self.t;
        (
            self.l + self.v * dt + 0.5 * self.a * dt * dt,
            self.v + self.a * dt,
            self.a,
        )
    }

    /// Whether the segment is a hold: l̇ = 0 and l̈ = 0.
    pub fn is_rest(&self) -> bool {
        self.v == 0.0 && self.a == 0.0
    }
}

/// The most segments a profile has: ramp, cruise, brake, hold (docs/hoisting.md §3).
const MAX_SEGMENTS: usize = 4;

/// The hoist drive: the command in force, where it was issued (t_c, l_c, l̇_c), and the profile it
/// gives from t_c on. The last segment is always a hold (there is always a limit to stop at).
/// Two drives are equal when their limits, origins, commands and profiles are.
#[derive(Clone, Copy, Debug)]
pub struct Drive {
    limits: Limits,
    origin: (f64, f64, f64),
    command: Command,
    segments: [Segment; MAX_SEGMENTS],
    len: usize,
}

impl PartialEq for Drive {
    fn eq(&self, other: &Drive) -> bool {
        // The array's slots past the profile are scratch, not part of the drive.
        self.limits == other.limits
            && self.origin == other.origin
            && self.command == other.command
            && self.segments() == other.segments()
    }
}

impl Drive {
    /// At rest at length `l` at time `t`, holding: the command is `Target(l)`. The profile is one
    /// rest segment with exactly this `l` (a simulation that never hoists sees it unchanged).
    /// Refuses limits that fail [`Limits::check`] and an `l` outside them (the limits come from
    /// parameters, so e.g. `hoist.lMin` > `cable.length` has to be an error, not a clip).
    pub fn at_rest(t: f64, l: f64, limits: Limits) -> Result<Drive, String> {
        Drive::from_origin(t, l, 0.0, Command::Target(l), limits)
    }

    /// Rebuilds a drive from its origin (t_c, l_c, l̇_c, command) — what an FMU state stores — after
    /// checking it: finite, l_c inside the limits, |l̇_c| ≤ v_max, the command already clipped
    /// (as [`Drive::origin`] gives it), and the state able to stop inside the limits when braking
    /// at a (docs/hoisting.md §3's invariant; with a rounding slack, since a state read off a
    /// profile that brakes onto a limit is on that edge). The profile is recomputed exactly as
    /// [`Drive::command`] computed it, so `from_origin(d.origin())` equals `d`.
    pub fn from_origin(
        t: f64,
        l: f64,
        v: f64,
        cmd: Command,
        limits: Limits,
    ) -> Result<Drive, String> {
        limits.check()?;
        let value = match cmd {
            Command::Target(x) | Command::Rate(x) => x,
        };
        if !(t.is_finite() && l.is_finite() && v.is_finite() && value.is_finite()) {
            return Err(format!(
                "hoist drive state must be finite, got t = {t}, l = {l}, l̇ = {v}, {cmd:?}"
            ));
        }
        if l < limits.l_min || l > limits.l_max {
            return Err(format!(
                "hoist drive state: l = {l} m outside [{}, {}] m",
                limits.l_min, limits.l_max
            ));
        }
        if v.abs() > limits.v_max {
            return Err(format!(
                "hoist drive state: |l̇| = {} m/s exceeds v_max = {} m/s",
                v.abs(),
                limits.v_max
            ));
        }
        if limits.clip(cmd) != cmd {
            return Err(format!(
                "hoist drive state: command {cmd:?} outside the limits {limits:?}"
            ));
        }
        let stop = v * v.abs() / (2.0 * limits.a_max);
        let slack = limits.stop_slack(t);
        if l + stop > limits.l_max + slack || l + stop < limits.l_min - slack {
            return Err(format!(
                "hoist drive state: l = {l} m at l̇ = {v} m/s cannot stop inside [{}, {}] m \
                 (braking at {} m/s² it stops at {} m)",
                limits.l_min,
                limits.l_max,
                limits.a_max,
                l + stop
            ));
        }
        let mut drive = Drive {
            limits,
            origin: (t, l, v),
            command: cmd,
            segments: [Segment { t, l, v, a: 0.0 }; MAX_SEGMENTS],
            len: 0,
        };
        drive.plan();
        Ok(drive)
    }

    /// Issues `cmd` at time `t` from the current (l, l̇) of this drive's profile. The command is
    /// clipped first (docs/hoisting.md §3); the same command as now (same mode and clipped value)
    /// keeps the profile, origin included, so re-sending a command at every communication point
    /// does not restart it. Refuses (changing nothing) a NaN value, a non-finite `t` and a `t`
    /// before the origin (the profile before it was the previous command's).
    pub fn command(&mut self, t: f64, cmd: Command) -> Result<(), String> {
        let value = match cmd {
            Command::Target(x) | Command::Rate(x) => x,
        };
        if value.is_nan() {
            return Err(format!("hoist command {cmd:?} is not a number"));
        }
        if !t.is_finite() || t < self.origin.0 {
            return Err(format!(
                "hoist command at t = {t} s: must be finite and not before the current \
                 command's t = {} s",
                self.origin.0
            ));
        }
        let cmd = self.limits.clip(cmd);
        if cmd == self.command {
            return Ok(());
        }
        let (l, v, _) = self.at(t);
        self.origin = (t, l, v);
        self.command = cmd;
        self.plan();
        Ok(())
    }

    /// The origin (t_c, l_c, l̇_c, clipped command): all [`Drive::from_origin`] needs.
    pub fn origin(&self) -> (f64, f64, f64, Command) {
        let (t, l, v) = self.origin;
        (t, l, v, self.command)
    }

    /// The command in force, clipped.
    pub fn command_now(&self) -> Command {
        self.command
    }

    /// The drive's limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// The profile's segments, in time order; the first starts at the origin's t_c, the last is
    /// the hold.
    pub fn segments(&self) -> &[Segment] {
        &self.segments[..self.len]
    }

    /// The segment in force at `t`, right-continuous: at a switching instant, the one that starts
    /// there (docs/hoisting.md §3: outputs take the value just after the switch). A `t` before the
    /// origin gives the first segment.
    pub fn segment_at(&self, t: f64) -> Segment {
        let segments = self.segments();
        let k = segments.iter().rposition(|s| s.t <= t).unwrap_or(0);
        segments[k]
    }

    /// (l, l̇, l̈) at `t`, right-continuous. l is clamped to [l_min, l_max]: a brake that ends on a
    /// limit starts from a length computed by the previous polynomials, so its peak can miss the
    /// limit by an ulp, and l must never leave the limits (docs/hoisting.md §3).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let (l, v, a) = self.segment_at(t).at(t);
        (l.clamp(self.limits.l_min, self.limits.l_max), v, a)
    }

    /// The first switching instant strictly after `t`, if any: the integrator steps exactly onto
    /// each (docs/hoisting.md §3).
    pub fn next_switch_after(&self, t: f64) -> Option<f64> {
        self.segments()[1..].iter().map(|s| s.t).find(|&s| s > t)
    }

    /// Whether the drive is at rest at `t` and stays so (the hold, no further switch).
    pub fn is_holding(&self, t: f64) -> bool {
        let last = self.segments[self.len - 1];
        t >= last.t && last.is_rest()
    }

    /// Computes the profile of the command from the origin (docs/hoisting.md §3).
    fn plan(&mut self) {
        let (t, l, v) = self.origin;
        let Limits {
            l_min,
            l_max,
            v_max,
            a_max: a,
        } = self.limits;
        let mut p = Builder {
            segments: self.segments,
            len: 0,
            origin: (t, l, v),
        };
        match self.command {
            // Not moving, nothing to do: one rest segment with l exactly as it is.
            Command::Target(x) if x == l && v == 0.0 => p.hold(t, l),
            Command::Target(x) => {
                let d = x - l;
                // Heading for the limit that is the target: the state can stop inside the limits
                // (the invariant), so "too fast to stop" there is rounding (within the slack of
                // `from_origin`), and overshooting would leave the limits: brake onto it instead.
                let onto_limit = (v > 0.0 && x == l_max) || (v < 0.0 && x == l_min);
                // Moving away from x, or towards it too fast to stop: brake through v = 0 and
                // come back, in one segment (the same acceleration); otherwise head for x.
                let s = if onto_limit {
                    v.signum()
                } else if v * d < 0.0 || v * v / (2.0 * a) > d.abs() {
                    -v.signum()
                } else {
                    d.signum()
                };
                approach(&mut p, s, x, v_max, a);
            }
            // (A float pattern compares with ==, so −0.0 is rate 0 too.)
            Command::Rate(0.0) => {
                // Ramp to 0 and hold wherever it stops; the state can stop inside the limits
                // (the invariant), so the clamp only takes off rounding.
                p.push(t, v, -v.signum() * a);
                let ts = t + v.abs() / a;
                let ls = p.last_at(ts).clamp(l_min, l_max);
                p.hold(ts, ls);
            }
            Command::Rate(r) => {
                let goal = if r > 0.0 { l_max } else { l_min };
                approach(&mut p, r.signum(), goal, r.abs(), a);
            }
        }
        self.segments = p.segments;
        self.len = p.len;
    }
}

/// Goes from the origin to rest at `goal` in direction `s` (±1) with cruise speed `cap` and
/// acceleration `a`: ramp l̇ from v_c to s·v_p, cruise at s·v_p while v_p = `cap`, brake at a to
/// stop at `goal`, hold there. Serves both modes: in rate mode the goal is the limit r heads for
/// and `cap` = |r| (docs/hoisting.md §3, "Equivalently").
///
/// In the coordinate y = s (l − l_c): distance D = s (goal − l_c), speed w = s v_c. w < 0 is the
/// overshoot case (brake through 0 and come back in the ramp segment; D < 0 if v_c was too fast
/// to stop before the goal), w > `cap` the rate mode's decelerating first segment.
fn approach(p: &mut Builder, s: f64, goal: f64, cap: f64, a: f64) {
    let (t0, l0, v0) = p.origin;
    let d = s * (goal - l0);
    let w = s * v0;
    // Peak speed: the triangle's sqrt(a D + w²/2) (from rest at the stop point when w < 0, which
    // is the same expression), capped. a D + w²/2 ≥ 0 for every state that can stop inside the
    // limits; max(0) takes off rounding.
    let vp = cap.min((a * d + 0.5 * w * w).max(0.0).sqrt());
    let ramp_acc = a * (vp - w).signum();
    let ramp_dist = if vp == w {
        0.0
    } else {
        (vp * vp - w * w) / (2.0 * ramp_acc)
    };
    // A cruise only when the cap is reached: in the triangle case its distance is 0 exactly (and
    // would be computed as ±rounding). When reached it is ≥ 0 mathematically; a negative value is
    // rounding (v_p ≈ the triangle's peak), hence the max(0).
    let cruise = if vp == cap && vp > 0.0 {
        (d - ramp_dist - vp * vp / (2.0 * a)).max(0.0) / vp
    } else {
        0.0
    };
    let t1 = t0 + (vp - w).abs() / a;
    let t2 = t1 + cruise;
    let t3 = t2 + vp / a;
    p.push(t0, v0, s * ramp_acc);
    p.push(t1, s * vp, 0.0);
    p.push(t2, s * vp, -s * a);
    p.hold(t3, goal);
}

/// Collects a profile's segments: each starts at its closed-form instant with l from the previous
/// polynomial (exact continuity of l up to rounding) and the velocity the switch is for (s·v_p,
/// 0): the switching time is rounded to the time grid, so the previous polynomial's l̇ there is off
/// by a·ulp(t), and the known value keeps |l̇| ≤ V exactly in a cruise and 0 in the hold.
struct Builder {
    segments: [Segment; MAX_SEGMENTS],
    len: usize,
    origin: (f64, f64, f64),
}

impl Builder {
    /// l at `t` on the last segment so far (the origin's l before any).
    fn last_at(&self, t: f64) -> f64 {
        match self.len {
            0 => self.origin.1,
            n => self.segments[n - 1].at(t).0,
        }
    }

    /// Appends the segment starting at `t` with l̇ = `v` and l̈ = `acc`. A last segment that would
    /// last no time (it starts at `t`: a zero duration, or one below the time grid's resolution)
    /// is dropped; a segment with the same nonzero acceleration as the last one continues its
    /// polynomial (a decelerating ramp straight into the brake), so it adds no switch.
    fn push(&mut self, t: f64, v: f64, acc: f64) {
        self.push_at(t, self.last_at(t), v, acc);
    }

    /// Appends the final hold at `t`, at exactly `l`.
    fn hold(&mut self, t: f64, l: f64) {
        self.push_at(t, l, 0.0, 0.0);
    }

    fn push_at(&mut self, t: f64, l: f64, v: f64, acc: f64) {
        if self.len > 0 && self.segments[self.len - 1].t >= t {
            self.len -= 1;
        }
        if self.len > 0 && acc != 0.0 && self.segments[self.len - 1].a == acc {
            return;
        }
        self.segments[self.len] = Segment { t, l, v, a: acc };
        self.len += 1;
    }
}
