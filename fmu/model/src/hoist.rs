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
            Command::TargetAt(x, speed) => {
                Command::TargetAt(x.clamp(self.l_min, self.l_max), speed.min(self.v_max))
            }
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
    /// Go to this hanging length (m) as `Target` does, cruising at most at this speed (m/s,
    /// > 0; above v_max clipped to it): `hoist.speed`.
    TargetAt(f64, f64),
    /// Follow this rate l̇ (m/s, positive pays out) until the limit it heads for
    /// (`hoist.internal` = false, `in.hoistRate`).
    Rate(f64),
}

impl Command {
    /// The length or rate, and the cruise speed a target asks for (∞: the drive's v_max).
    fn values(self) -> (f64, f64) {
        match self {
            Command::Target(x) => (x, f64::INFINITY),
            Command::TargetAt(x, speed) => (x, speed),
            Command::Rate(r) => (r, f64::INFINITY),
        }
    }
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
        let (value, speed) = cmd.values();
        let speed_ok = match cmd {
            Command::TargetAt(..) => speed > 0.0 && speed.is_finite(),
            Command::Target(_) | Command::Rate(_) => true,
        };
        if !(t.is_finite() && l.is_finite() && v.is_finite() && value.is_finite() && speed_ok) {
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
        let (value, speed) = cmd.values();
        if value.is_nan() {
            return Err(format!("hoist command {cmd:?} is not a number"));
        }
        if speed.is_nan() || speed <= 0.0 {
            return Err(format!("hoist command {cmd:?}: the speed must be > 0"));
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
            Command::Target(x) | Command::TargetAt(x, _) if x == l && v == 0.0 => p.hold(t, l),
            Command::Target(x) | Command::TargetAt(x, _) => {
                let cap = self.command.values().1.min(v_max);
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
                approach(&mut p, s, x, cap, a);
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

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: Limits = Limits {
        l_min: 2.0,
        l_max: 25.0,
        v_max: 0.5,
        a_max: 0.25,
    };

    fn close(x: f64, y: f64, tol: f64) -> bool {
        (x - y).abs() <= tol * (1.0 + x.abs().max(y.abs()))
    }

    /// A drive in the state (l, v) at t, following `cmd` from there.
    fn moving(t: f64, l: f64, v: f64, cmd: Command) -> Drive {
        Drive::from_origin(t, l, v, cmd, LIM).unwrap()
    }

    /// The minimum time from (l0, v0) to (x, 0) under |l̇| ≤ V, |l̈| ≤ a, derived without the
    /// drive's case analysis: (x, 0) is reachable at time T iff T ≥ |v0|/a and x − l0 lies between
    /// ∫ max(−V, v0 − a t, −a (T − t)) dt and ∫ min(V, v0 + a t, a (T − t)) dt over [0, T] (the
    /// pointwise envelopes of every admissible l̇ with l̇(0) = v0, l̇(T) = 0 are themselves
    /// admissible, and the set of reachable lengths is convex). Reachable at T implies reachable
    /// later (hold at rest), so T* is found by bisection.
    fn min_time(l0: f64, v0: f64, x: f64, vm: f64, a: f64) -> f64 {
        let reach = |tt: f64| -> (f64, f64) {
            // Both envelopes are linear between their pieces' pairwise intersections, so the
            // trapezoidal rule over those breakpoints is exact.
            let mut knots = vec![
                0.0,
                tt,
                (vm - v0) / a,
                tt - vm / a,
                (a * tt - v0) / (2.0 * a),
                (v0 + vm) / a,
                (v0 + a * tt) / (2.0 * a),
            ];
            knots.retain(|k| (0.0..=tt).contains(k));
            knots.sort_by(f64::total_cmp);
            let hi = |t: f64| vm.min(v0 + a * t).min(a * (tt - t));
            let lo = |t: f64| (-vm).max(v0 - a * t).max(-a * (tt - t));
            let (mut up, mut down) = (0.0, 0.0);
            for w in knots.windows(2) {
                let h = w[1] - w[0];
                up += 0.5 * h * (hi(w[0]) + hi(w[1]));
                down += 0.5 * h * (lo(w[0]) + lo(w[1]));
            }
            (down, up)
        };
        let feasible = |tt: f64| {
            let (down, up) = reach(tt);
            // Slack for the rounding of the sums only (relative to them: x − l0 is exact for
            // close lengths), as a larger one admits a shorter time for a tiny maneuver.
            let d = x - l0;
            let slack = 8.0 * f64::EPSILON * (up.abs() + down.abs());
            down - slack <= d && d <= up + slack
        };
        let mut lo = v0.abs() / a;
        if feasible(lo) {
            return lo;
        }
        let mut hi = lo + 1.0;
        while !feasible(hi) {
            hi *= 2.0;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if feasible(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }

    /// The instant the profile reaches its hold.
    fn arrival(d: &Drive) -> f64 {
        d.segments().last().unwrap().t
    }

    /// The invariants every profile satisfies (docs/hoisting.md §3); returns the largest |l̇|
    /// after the first segment.
    fn check_profile(d: &Drive) -> f64 {
        let lim = d.limits();
        let a = lim.a_max;
        let segs = d.segments();
        let (t0, l0, v0, _) = d.origin();
        assert!(!segs.is_empty() && segs.len() <= MAX_SEGMENTS, "{d:?}");
        assert_eq!(segs[0].t, t0, "{d:?}");
        // The profile starts from the origin's state (the first segment may have been dropped as
        // lasting no time; then its replacement starts within rounding of it).
        assert!(
            close(segs[0].l, l0, 1e-12) && close(segs[0].v, v0, 1e-12),
            "{d:?}"
        );
        assert!(
            segs.last().unwrap().is_rest(),
            "the last segment holds: {d:?}"
        );
        for s in segs {
            assert!(
                s.a == 0.0 || s.a == a || s.a == -a,
                "l̈ ∈ {{−a, 0, a}}: {d:?}"
            );
            assert!(s.v.abs() <= lim.v_max, "|l̇| ≤ V at a switch: {d:?}");
            assert!(
                lim.l_min <= s.l && s.l <= lim.l_max,
                "l in the limits at a switch: {d:?}"
            );
        }
        for k in 1..segs.len() {
            let (p, s) = (segs[k - 1], segs[k]);
            assert!(p.t < s.t, "switches strictly increasing: {d:?}");
            assert!(p.a != s.a || s.a == 0.0, "no fake switch: {d:?}");
            // Up to rounding: the switching instant is rounded to the time grid, which moves
            // l̇ by a·ulp(t) and l by V·ulp(t) (a long cruise puts a switch at a large t).
            let (l, v, _) = p.at(s.t);
            let grid = 8.0 * f64::EPSILON * s.t.abs();
            let (tol_l, tol_v) = (1e-12 * (1.0 + l.abs()) + lim.v_max * grid, 1e-12 + a * grid);
            assert!(
                (l - s.l).abs() <= tol_l,
                "l continuous at switch {k}: {l} vs {}: {d:?}",
                s.l
            );
            assert!(
                (v - s.v).abs() <= tol_v,
                "l̇ continuous at switch {k}: {v} vs {}: {d:?}",
                s.v
            );
            // Right-continuity: at the instant, the new segment; just before it, the old one.
            assert_eq!(d.segment_at(s.t), s);
            assert_eq!(d.at(s.t).2, s.a);
            assert_eq!(d.segment_at(s.t.next_down()), p);
            assert_eq!(d.next_switch_after(p.t), Some(s.t));
            assert_eq!(d.next_switch_after(s.t.next_down()), Some(s.t));
            assert!(!d.is_holding(s.t.next_down()));
        }
        let end = arrival(d);
        assert_eq!(d.next_switch_after(end), None);
        assert!(d.is_holding(end) && d.is_holding(end + 1e6));
        // Dense sampling of every segment, and past the hold's start.
        let mut vmax_after_first: f64 = 0.0;
        for k in 0..segs.len() {
            let start = segs[k].t;
            let stop = segs.get(k + 1).map_or(start + 10.0, |s| s.t);
            for i in 0..=400 {
                let t = if i == 400 {
                    stop.next_down()
                } else {
                    start + (stop - start) * i as f64 / 400.0
                };
                let (l, v, acc) = d.at(t);
                assert!(lim.l_min <= l && l <= lim.l_max, "l = {l} at {t}: {d:?}");
                // What the clamp of `Drive::at` takes off is rounding only.
                let raw = d.segment_at(t).at(t).0;
                let slack = 1e-12 * (lim.l_max.abs() + lim.v_max * (1.0 + t.abs()));
                assert!(
                    lim.l_min - slack <= raw && raw <= lim.l_max + slack,
                    "{raw} at {t}: {d:?}"
                );
                assert!(
                    v.abs() <= lim.v_max * (1.0 + 1e-12),
                    "|l̇| = {v} at {t}: {d:?}"
                );
                assert!(acc.abs() <= a, "|l̈| = {acc} at {t}: {d:?}");
                if k > 0 {
                    vmax_after_first = vmax_after_first.max(v.abs());
                }
            }
        }
        vmax_after_first
    }

    /// Target-mode checks: the invariants, the hold exactly at the clipped target, the analytic
    /// minimum time.
    fn check_target(d: &Drive) {
        check_profile(d);
        let (t0, l0, v0, cmd) = d.origin();
        let Command::Target(x) = cmd else {
            panic!("not a target: {cmd:?}")
        };
        let end = d.segments().last().unwrap();
        assert_eq!(end.l, x, "holds at the target exactly: {d:?}");
        let lim = d.limits();
        let stop = v0 * v0 / (2.0 * lim.a_max);
        let onto_limit = (v0 > 0.0 && x == lim.l_max) || (v0 < 0.0 && x == lim.l_min);
        let tmin = if onto_limit && stop > (x - l0).abs() {
            // Braking onto a limit from a state that cannot stop before it by rounding only (read
            // off a profile braking onto it): the drive brakes onto it rather than leave the
            // limits. (The minimum time would overshoot and return, which takes ~sqrt(excess/a).)
            assert!(stop - (x - l0).abs() <= lim.stop_slack(t0), "{d:?}");
            v0.abs() / lim.a_max
        } else {
            min_time(l0, v0, x, lim.v_max, lim.a_max)
        };
        assert!(
            close(arrival(d) - t0, tmin, 1e-9),
            "time to target {} vs the minimum {tmin}: {d:?}",
            arrival(d) - t0
        );
    }

    /// Rate-mode checks: the invariants, the hold at the limit r heads for (or where it stopped),
    /// |l̇| ≤ |r| once the first segment is over, a cruise only at r.
    fn check_rate(d: &Drive) {
        let vmax = check_profile(d);
        let (_, _, v0, cmd) = d.origin();
        let Command::Rate(r) = cmd else {
            panic!("not a rate: {cmd:?}")
        };
        let lim = d.limits();
        let segs = d.segments();
        let end = segs.last().unwrap();
        if r > 0.0 {
            assert_eq!(end.l, lim.l_max, "{d:?}");
        } else if r < 0.0 {
            assert_eq!(end.l, lim.l_min, "{d:?}");
        } else {
            assert!(segs.len() <= 2, "r = 0: brake and hold: {d:?}");
            assert!(
                segs[0].a == -v0.signum() * lim.a_max || segs.len() == 1,
                "{d:?}"
            );
        }
        assert!(
            vmax <= r.abs() * (1.0 + 1e-12),
            "|l̇| ≤ |r| after the first segment: {d:?}"
        );
        for s in &segs[..segs.len() - 1] {
            if s.a == 0.0 {
                assert_eq!(s.v, r, "a cruise is at r: {d:?}");
            }
        }
    }

    fn times(d: &Drive) -> Vec<f64> {
        d.segments().iter().map(|s| s.t).collect()
    }

    #[test]
    fn at_rest_is_one_exact_hold_that_no_idle_command_moves() {
        let l = 15.000000000000002;
        let mut d = Drive::at_rest(0.0, l, LIM).unwrap();
        assert_eq!(
            d.segments(),
            &[Segment {
                t: 0.0,
                l,
                v: 0.0,
                a: 0.0
            }]
        );
        assert_eq!(d.command_now(), Command::Target(l));
        for t in [0.0, 1e-3, 0.1, 7.3, 1e3, 1e7] {
            assert_eq!(d.at(t), (l, 0.0, 0.0));
            assert!(d.is_holding(t));
            assert_eq!(d.next_switch_after(t), None);
        }
        let before = d;
        d.command(3.0, Command::Target(l)).unwrap();
        assert_eq!(d, before, "the same target keeps the profile");
        d.command(4.0, Command::Rate(0.0)).unwrap();
        assert_eq!(
            d.segments(),
            &[Segment {
                t: 4.0,
                l,
                v: 0.0,
                a: 0.0
            }]
        );
        d.command(5.0, Command::Target(l)).unwrap();
        assert_eq!(
            d.segments(),
            &[Segment {
                t: 5.0,
                l,
                v: 0.0,
                a: 0.0
            }]
        );
        assert_eq!(d.at(1e4).0.to_bits(), l.to_bits());
        // At the limit a rate heads for, already at rest: nothing to do either.
        let mut top = Drive::at_rest(0.0, 25.0, LIM).unwrap();
        top.command(1.0, Command::Rate(0.3)).unwrap();
        assert_eq!(
            top.segments(),
            &[Segment {
                t: 1.0,
                l: 25.0,
                v: 0.0,
                a: 0.0
            }]
        );
    }

    #[test]
    fn target_from_rest_accelerates_cruises_brakes_and_holds_exactly() {
        // 15 → 22 m: 2 s to reach 0.5 m/s (0.5 m), 6 m of cruise (12 s), 2 s of braking.
        let mut d = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        d.command(0.0, Command::Target(22.0)).unwrap();
        check_target(&d);
        assert_eq!(times(&d), [0.0, 2.0, 14.0, 16.0]);
        let a: Vec<f64> = d.segments().iter().map(|s| s.a).collect();
        assert_eq!(a, [0.25, 0.0, -0.25, 0.0]);
        assert!(close(d.at(2.0).0, 15.5, 1e-15) && close(d.at(14.0).0, 21.5, 1e-15));
        assert_eq!(d.at(16.0), (22.0, 0.0, 0.0));
        assert_eq!(d.at(8.0).1, 0.5);
        // Raising, issued later: 15 → 8 m.
        let mut up = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        up.command(10.0, Command::Target(8.0)).unwrap();
        check_target(&up);
        assert_eq!(times(&up), [10.0, 12.0, 24.0, 26.0]);
        assert_eq!(up.at(30.0), (8.0, 0.0, 0.0));
    }

    #[test]
    fn short_target_is_a_triangle() {
        // 0.5 m: peak sqrt(a·d) = sqrt(0.125) < V, no cruise.
        let mut d = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        d.command(0.0, Command::Target(15.5)).unwrap();
        check_target(&d);
        let vp = 0.125f64.sqrt();
        assert_eq!(d.segments().len(), 3);
        assert!(close(d.segments()[1].t, vp / 0.25, 1e-15));
        assert!(close(arrival(&d), 2.0 * vp / 0.25, 1e-15));
        assert!(close(d.segments()[1].v, vp, 1e-15));
    }

    #[test]
    fn moving_away_brakes_through_zero_in_one_segment() {
        // Raising at 0.4 m/s, told to go to 22 m: +a from −0.4 through 0 up to V in one segment.
        let mut d = moving(0.0, 15.0, -0.4, Command::Rate(-0.4));
        d.command(0.0, Command::Target(22.0)).unwrap();
        check_target(&d);
        let s = d.segments();
        assert_eq!(s.len(), 4);
        assert_eq!((s[0].a, s[1].v), (0.25, 0.5));
        assert!(close(s[1].t, 0.9 / 0.25, 1e-15));
        // It stopped at 15 − 0.32 m, at 1.6 s, before coming back.
        let (l, v, _) = d.at(1.6);
        assert!(close(l, 15.0 - 0.32, 1e-15) && v.abs() < 1e-15, "{l} {v}");
    }

    #[test]
    fn too_fast_to_stop_overshoots_and_returns() {
        // At 0.5 m/s, 0.2 m from the target: stops 0.5 m on, at 15.5, and comes back to 15.2.
        let mut d = moving(0.0, 15.0, 0.5, Command::Rate(0.5));
        d.command(0.0, Command::Target(15.2)).unwrap();
        check_target(&d);
        assert_eq!(d.segments()[0].a, -0.25);
        assert!(close(d.at(2.0).0, 15.5, 1e-15) && d.at(2.0).1 == 0.0);
        assert_eq!(d.at(arrival(&d)).0, 15.2);
        // Exactly able to stop: one braking segment, no overshoot.
        let mut e = moving(0.0, 15.0, 0.5, Command::Rate(0.5));
        e.command(0.0, Command::Target(15.5)).unwrap();
        check_target(&e);
        assert_eq!(e.segments().len(), 2);
        assert_eq!(times(&e), [0.0, 2.0]);
        // Moving at 0.3 m/s while the target is where it is: overshoot and return too.
        let mut f = moving(0.0, 15.0, 0.3, Command::Rate(0.3));
        f.command(0.0, Command::Target(15.0)).unwrap();
        check_target(&f);
    }

    #[test]
    fn rate_ramps_holds_and_brakes_to_stop_exactly_at_the_limit() {
        // 0.3 m/s from rest at 15: 1.2 s ramp (0.18 m), cruise 9.64 m, 1.2 s brake onto 25 m.
        let mut d = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        d.command(0.0, Command::Rate(0.3)).unwrap();
        check_rate(&d);
        let t2 = 1.2 + 9.64 / 0.3;
        let t = times(&d);
        assert_eq!(t.len(), 4);
        assert!(close(t[1], 1.2, 1e-15) && close(t[2], t2, 1e-14) && close(t[3], t2 + 1.2, 1e-14));
        assert_eq!(d.segments()[1].v, 0.3);
        assert!(close(d.segments()[2].l, 25.0 - 0.18, 1e-14));
        assert_eq!(d.at(1e3), (25.0, 0.0, 0.0));
        // Downwards to l_min.
        let mut u = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        u.command(0.0, Command::Rate(-0.5)).unwrap();
        check_rate(&u);
        assert_eq!(u.at(1e3), (2.0, 0.0, 0.0));
        // Too little room for the ramp and the brake: the triangle's peak.
        let mut n = Drive::at_rest(0.0, 24.9, LIM).unwrap();
        n.command(0.0, Command::Rate(0.5)).unwrap();
        check_rate(&n);
        let vp = (0.25f64 * (25.0 - 24.9)).sqrt();
        assert_eq!(n.segments().len(), 3);
        assert!(close(n.segments()[1].v, vp, 1e-12) && close(arrival(&n), 2.0 * vp / 0.25, 1e-12));
    }

    #[test]
    fn rate_reversal_goes_through_zero_in_one_segment() {
        let mut d = moving(0.0, 15.0, 0.4, Command::Rate(0.4));
        d.command(0.0, Command::Rate(-0.3)).unwrap();
        check_rate(&d);
        let s = d.segments();
        assert_eq!(s.len(), 4);
        assert_eq!((s[0].a, s[1].v), (-0.25, -0.3));
        assert!(close(s[1].t, 0.7 / 0.25, 1e-15));
        assert_eq!(d.at(1e3).0, 2.0);
    }

    #[test]
    fn rate_below_the_current_speed_decelerates_to_it() {
        let mut d = moving(0.0, 15.0, 0.5, Command::Rate(0.5));
        d.command(0.0, Command::Rate(0.2)).unwrap();
        check_rate(&d);
        let s = d.segments();
        assert_eq!(s.len(), 4);
        assert_eq!((s[0].a, s[1].v, s[2].a), (-0.25, 0.2, -0.25));
        assert!(close(s[1].t, 1.2, 1e-15));
        // Exactly the room to stop: the deceleration runs straight into the brake (one segment).
        let mut e = moving(0.0, 24.5, 0.5, Command::Rate(0.5));
        e.command(0.0, Command::Rate(0.2)).unwrap();
        check_rate(&e);
        assert_eq!(times(&e), [0.0, 2.0]);
        assert_eq!(e.at(2.0), (25.0, 0.0, 0.0));
    }

    #[test]
    fn rate_zero_stops_where_it_can() {
        let mut d = moving(0.0, 15.0, 0.4, Command::Rate(0.4));
        d.command(0.0, Command::Rate(0.0)).unwrap();
        check_rate(&d);
        assert_eq!(times(&d), [0.0, 1.6]);
        assert!(close(d.at(1.6).0, 15.32, 1e-15));
        let mut u = moving(0.0, 15.0, -0.4, Command::Rate(-0.4));
        u.command(0.0, Command::Rate(-0.0)).unwrap();
        check_rate(&u);
        assert!(close(u.at(5.0).0, 14.68, 1e-15));
    }

    #[test]
    fn commands_are_clipped_and_the_same_command_keeps_the_profile() {
        let mut d = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        d.command(0.0, Command::Target(22.0)).unwrap();
        let first = d;
        d.command(5.0, Command::Target(22.0)).unwrap();
        assert_eq!(d, first);
        d.command(6.0, Command::Target(40.0)).unwrap();
        assert_eq!(d.command_now(), Command::Target(25.0));
        check_target(&d);
        let clipped = d;
        d.command(7.0, Command::Target(26.0)).unwrap();
        assert_eq!(d, clipped, "26 clips to the same 25");
        d.command(8.0, Command::Target(-1.0)).unwrap();
        assert_eq!(d.command_now(), Command::Target(2.0));
        check_target(&d);
        d.command(9.0, Command::Rate(0.9)).unwrap();
        assert_eq!(d.command_now(), Command::Rate(0.5));
        check_rate(&d);
        let rate = d;
        d.command(10.0, Command::Rate(0.6)).unwrap();
        assert_eq!(d, rate);
        d.command(11.0, Command::Rate(-7.0)).unwrap();
        assert_eq!(d.command_now(), Command::Rate(-0.5));
        // A new command starts from where the old profile was at that instant.
        let old = d;
        d.command(12.5, Command::Target(20.0)).unwrap();
        let (l, v, _) = old.at(12.5);
        assert_eq!(d.origin(), (12.5, l, v, Command::Target(20.0)));
        check_target(&d);
    }

    #[test]
    fn from_origin_round_trips_and_refuses_bad_states() {
        let mut d = Drive::at_rest(0.0, 15.0, LIM).unwrap();
        d.command(0.0, Command::Target(22.0)).unwrap();
        d.command(3.3, Command::Rate(-0.2)).unwrap();
        let (t, l, v, c) = d.origin();
        assert_eq!(Drive::from_origin(t, l, v, c, LIM), Ok(d));
        let bad = |t: f64, l: f64, v: f64, c: Command, lim: Limits| {
            let e = Drive::from_origin(t, l, v, c, lim).unwrap_err();
            assert!(!e.is_empty());
            e
        };
        bad(f64::NAN, 15.0, 0.0, Command::Target(15.0), LIM);
        bad(0.0, f64::INFINITY, 0.0, Command::Target(15.0), LIM);
        bad(0.0, 15.0, f64::NAN, Command::Target(15.0), LIM);
        bad(0.0, 15.0, 0.0, Command::Rate(f64::NAN), LIM);
        assert!(bad(0.0, 1.0, 0.0, Command::Target(15.0), LIM).contains("outside"));
        assert!(bad(0.0, 25.5, 0.0, Command::Target(15.0), LIM).contains("outside"));
        assert!(bad(0.0, 15.0, 0.6, Command::Rate(0.5), LIM).contains("v_max"));
        assert!(bad(0.0, 15.0, 0.0, Command::Target(30.0), LIM).contains("command"));
        assert!(bad(0.0, 15.0, 0.0, Command::Rate(0.7), LIM).contains("command"));
        assert!(bad(0.0, 24.9, 0.5, Command::Rate(0.5), LIM).contains("cannot stop"));
        assert!(bad(0.0, 2.1, -0.5, Command::Rate(0.5), LIM).contains("cannot stop"));
        let limits = |l_min, l_max, v_max, a_max| Limits {
            l_min,
            l_max,
            v_max,
            a_max,
        };
        bad(
            0.0,
            15.0,
            0.0,
            Command::Target(15.0),
            limits(20.0, 10.0, 0.5, 0.25),
        );
        bad(
            0.0,
            15.0,
            0.0,
            Command::Target(15.0),
            limits(2.0, 25.0, 0.0, 0.25),
        );
        bad(
            0.0,
            15.0,
            0.0,
            Command::Target(15.0),
            limits(2.0, 25.0, 0.5, -1.0),
        );
        bad(
            0.0,
            15.0,
            0.0,
            Command::Target(15.0),
            limits(2.0, f64::NAN, 0.5, 0.25),
        );
        assert!(Drive::at_rest(0.0, 1.0, LIM).is_err());
        // Refused commands change nothing.
        let before = d;
        assert!(d.command(4.0, Command::Target(f64::NAN)).is_err());
        assert!(
            d.command(1.0, Command::Target(10.0)).is_err(),
            "before the origin"
        );
        assert!(d.command(f64::INFINITY, Command::Target(10.0)).is_err());
        assert_eq!(d, before);
    }

    /// A deterministic linear congruential generator (Knuth's MMIX constants).
    struct Lcg(u64);

    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }
    }

    #[test]
    fn random_commands_from_reachable_states_keep_every_invariant() {
        let mut rng = Lcg(0x5eed_c4a7);
        for case in 0..200 {
            let limits = if case == 0 {
                LIM
            } else {
                let l_min = rng.range(0.5, 5.0);
                Limits {
                    l_min,
                    l_max: l_min + rng.range(0.1, 30.0),
                    v_max: rng.range(0.05, 2.0),
                    a_max: rng.range(0.05, 1.0),
                }
            };
            let l0 = rng.range(limits.l_min, limits.l_max);
            let mut d = Drive::at_rest(0.0, l0, limits).unwrap();
            let mut t = 0.0;
            for _ in 0..60 {
                // Mostly short gaps, so that commands land mid-profile (ramps, brakes, overshoots).
                t += match rng.uniform() {
                    u if u < 0.1 => 0.0,
                    u if u < 0.8 => rng.range(0.0, 3.0),
                    _ => rng.range(0.0, 60.0),
                };
                let span = limits.l_max - limits.l_min;
                let cmd = match rng.uniform() {
                    u if u < 0.1 => d.command_now(),
                    u if u < 0.2 => Command::Rate(0.0),
                    u if u < 0.3 => Command::Target(d.at(t).0),
                    u if u < 0.65 => Command::Target(
                        rng.range(limits.l_min - 0.1 * span, limits.l_max + 0.1 * span),
                    ),
                    _ => Command::Rate(rng.range(-1.3, 1.3) * limits.v_max),
                };
                let old = d;
                d.command(t, cmd).unwrap();
                if limits.clip(cmd) == old.command_now() {
                    assert_eq!(d, old, "the same command keeps the profile");
                    continue;
                }
                let (l, v, _) = old.at(t);
                assert_eq!(d.origin(), (t, l, v, limits.clip(cmd)));
                match cmd {
                    Command::Target(_) => check_target(&d),
                    Command::TargetAt(..) => {
                        check_profile(&d);
                    }
                    Command::Rate(_) => check_rate(&d),
                }
                let (tc, lc, vc, c) = d.origin();
                assert_eq!(
                    Drive::from_origin(tc, lc, vc, c, limits),
                    Ok(d),
                    "round trip"
                );
            }
        }
    }

    /// A target at a speed below v_max cruises at that speed and arrives in the minimum time
    /// for it; a lower speed mid-motion decelerates to it; above v_max it is v_max.
    #[test]
    fn a_target_at_a_speed_cruises_at_it() {
        let lim = LIM;
        let mut d = Drive::at_rest(0.0, 15.0, lim).unwrap();
        d.command(0.0, Command::TargetAt(22.0, 0.2)).unwrap();
        check_profile(&d);
        let top = d.segments().iter().map(|s| s.v.abs()).fold(0.0, f64::max);
        assert_eq!(top, 0.2);
        assert!(close(
            arrival(&d),
            min_time(15.0, 0.0, 22.0, 0.2, lim.a_max),
            1e-9
        ));
        assert_eq!(d.segments().last().unwrap().l, 22.0);
        // Cruising at v_max, then slowed to 0.1: the first segment decelerates.
        let mut e = Drive::at_rest(0.0, 15.0, lim).unwrap();
        e.command(0.0, Command::Target(22.0)).unwrap();
        e.command(5.0, Command::TargetAt(22.0, 0.1)).unwrap();
        check_profile(&e);
        assert_eq!(e.segment_at(5.0).a, -lim.a_max);
        assert_eq!(e.segments().last().unwrap().l, 22.0);
        let mut f = Drive::at_rest(0.0, 15.0, lim).unwrap();
        f.command(0.0, Command::TargetAt(22.0, 9.0)).unwrap();
        assert_eq!(f.command_now(), Command::TargetAt(22.0, lim.v_max));
        assert!(f.command(0.0, Command::TargetAt(22.0, 0.0)).is_err());
        assert!(f.command(0.0, Command::TargetAt(22.0, f64::NAN)).is_err());
        let (t, l, v, cmd) = e.origin();
        assert_eq!(Drive::from_origin(t, l, v, cmd, lim).unwrap(), e);
    }
}
