//! Everything the model reports at one instant, and [`OUTPUTS`], the one table of output names,
//! units and descriptions that CSV files, plots and the FMU use.

use super::actuation::Forces;
use super::cdpm::CraneState;
use super::control::stabiliser::Counts;
use super::control::Law;
use super::dynamics::{Model, Vec4};
use super::hoisting::{self, Reeling};
use super::params::Params;
use super::simulation::State;
use super::statistics::Statistics;
use crate::Enumerated;

/// The outputs at one instant (state, accelerations, forces, energies, momenta, load position).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    pub time: f64,
    pub y: [f64; 8],
    /// Ẍ = (ẍ_A, ẍ_C, θ̈, δ̈).
    pub acc: [f64; 4],
    pub forces: Forces,
    pub kinetic: f64,
    pub potential: f64,
    pub p_a: f64,
    pub p_c: f64,
    pub load_x: f64,
    pub load_z: f64,
    pub tip: f64,
    /// Axial force at the top of the hoisting cable, N (docs/hoisting.md §5).
    pub cable_tension: f64,
    /// The hanging length and its rates.
    pub reel: Reeling,
    /// m_C(t): the cuboid with the drum and the cable still on it, kg.
    pub cuboid_mass: f64,
    /// −F_l: the force with which the drive holds the load up, N.
    pub hoist_force: f64,
    /// F_l l̇: the power the drive delivers to the system, W.
    pub hoist_power: f64,
    /// The eight crane cables.
    pub crane: CraneState,
    /// The crane law's own state (docs/control.md §8).
    pub control: ControlReport,
    /// The run's statistics so far (statistics.rs).
    pub stats: Statistics,
    /// What motion = spatial adds (all 0 in the planar model).
    pub lateral: Lateral,
}

/// The y components, φ and δ2 of motion = spatial (docs/spatial.md §7); the fields above keep
/// their planar meaning there (the x components, θ, δ = δ1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lateral {
    /// (y_A, y_C, φ, δ2, ẏ_A, ẏ_C, φ̇, δ̇2).
    pub y: [f64; 8],
    /// (ÿ_A, ÿ_C, φ̈, δ̈2).
    pub acc: [f64; 4],
    pub load_y: f64,
    pub fa: f64,
    pub fc: f64,
    pub gust: f64,
    /// The momenta ∂T/∂ẏ_A, ∂T/∂ẏ_C.
    pub p_a: f64,
    pub p_c: f64,
    /// Run statistic: max of the swing magnitude α = |s| (the chord's angle from the downward
    /// vertical), rad; in the plane it is `stats.thetaPeak`.
    pub swing_peak: f64,
    /// The crane law's F_Cy demand before the limits, N (0 when F_C is the input).
    pub demand: f64,
}

/// What the crane's law is doing at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlReport {
    /// The law making F_C; `None` when F_C is the input in.FC.
    pub active: Option<Law>,
    /// Its demand before the limits, N.
    pub demand: f64,
    pub saturated: bool,
    pub guarded: bool,
    /// Predicted stroke use (1: the cuboid would reach ctrl.xcMax).
    pub stroke_use: f64,
    /// The sampled laws' counters.
    pub counts: Counts,
    /// The MPC's solver iterations at the last sample.
    pub iterations: u32,
}

impl Outputs {
    /// The planar outputs while the drive imposes `reel`; `crane` is left at its default (use
    /// [`Outputs::with_crane`]).
    pub fn new(
        model: &Model,
        t: f64,
        y: &State,
        dy: &State,
        forces: &Forces,
        reel: &Reeling,
    ) -> Outputs {
        let x = Vec4::new(y[0], y[1], y[2], y[3]);
        let v = Vec4::new(y[4], y[5], y[6], y[7]);
        let acc = Vec4::new(dy[4], dy[5], dy[6], dy[7]);
        let params = model.params();
        let l = reel.l;
        let c = model.coefficients_at(l);
        let p = model.momenta_with(&c, &x, &v);
        let (load_x, load_z) = model.load_position(&x, l);
        // The l̇ terms of T and of the momenta (docs/hoisting.md §5), skipped at rest so that a
        // run that never hoists reports what it always did.
        let (mut kinetic, mut p_a, mut p_c) = (0.5 * v.dot(&p), p[0], p[1]);
        if reel.moving() {
            let (t_l, p_l) = hoisting::kinetic_and_momentum(params, &c, reel, &x, &v);
            kinetic += t_l;
            p_a += p_l;
            p_c += p_l;
        }
        let f_l = hoisting::drive_force(params, &c, reel, &x, &v, &acc);
        let stored = params.hoist.stored - (l - params.cable_length);
        Outputs {
            time: t,
            y: (*y).into(),
            acc: acc.into(),
            forces: *forces,
            kinetic,
            potential: Model::potential_with(&c, &x),
            p_a,
            p_c,
            load_x,
            load_z,
            tip: l * l * y[3],
            // The drive's force less the stored cable's spin inertia (docs/hoisting.md §5).
            cable_tension: -f_l + params.cable_rho * stored * reel.l_ddot,
            reel: *reel,
            cuboid_mass: params.cuboid_mass - params.cable_rho * (l - params.cable_length),
            hoist_force: -f_l,
            hoist_power: f_l * reel.l_dot,
            crane: CraneState::default(),
            control: ControlReport::default(),
            stats: Statistics::default(),
            lateral: Lateral::default(),
        }
    }

    /// Adds the eight crane cables (docs/crane-equations.md: kinematics and tension distribution, ≈ 5 µs,
    /// which is why [`Outputs::new`] leaves them out: most readers want the planar outputs).
    pub fn with_crane(mut self, p: &Params) -> Outputs {
        // The weight the crane carries: cuboid with its drum, load and hanging cable
        // (docs/hoisting.md §8; constant while hoisting, as the cable only moves between them).
        let weight = (self.cuboid_mass + (p.load_mass + p.cable_rho * self.reel.l)) * p.g;
        // In the plane the y components are exactly 0: the planar crane.
        let (y, lat) = (&self.y, &self.lateral);
        self.crane = p.crane.state_at(
            [y[1], lat.y[1]],
            [y[5], lat.y[5]],
            [self.acc[1], lat.acc[1]],
            [self.forces.fc, lat.fc],
            weight,
        );
        self
    }
}

/// The model's inputs, by public name: the external forces F_A, F_C and the gust's (N), the
/// hoisting rate (m/s), and the forces' y components of motion = spatial (N).
pub const INPUTS: [&str; 7] = [
    "in.FA",
    "in.FC",
    "in.Fgust",
    "in.hoistRate",
    "in.FAy",
    "in.FCy",
    "in.FgustY",
];
/// Declared dependencies are the union over both motions (one model description serves both):
/// in 3-D every acceleration depends on every force, in either axis.
const ALL: &[&str] = &INPUTS;
const FA: &[&str] = &[INPUTS[0]];
const FC: &[&str] = &[INPUTS[1]];
const GUST: &[&str] = &[INPUTS[2]];
const RATE: &[&str] = &[INPUTS[3]];
const FAY: &[&str] = &[INPUTS[4]];
const FCY: &[&str] = &[INPUTS[5]];
const GUSTY: &[&str] = &[INPUTS[6]];
/// The forces, in both axes: what the y accelerations hold (the spatial model has no hoist).
const FORCES: &[&str] = &[
    INPUTS[0], INPUTS[1], INPUTS[2], INPUTS[4], INPUTS[5], INPUTS[6],
];
/// The hoist's outputs exist in the planar model only (the spatial one has no hoist yet).
const PLANAR: &[&str] = &[INPUTS[0], INPUTS[1], INPUTS[2], INPUTS[3]];
/// The crane's tensions balance w_req = (F_Cx, F_Cy, weight).
const FC_BOTH: &[&str] = &[INPUTS[1], INPUTS[5]];

/// Whether an output comes from the crane's cables (computed by [`Outputs::with_crane`]). The
/// FMU asks on every output read until the cables are computed: a lookup in a hash set of the
/// rows with the `crane` flag, not a scan of the table. The set is built at compile time (a
/// `static` array, no heap), so a library that is loaded and unloaded many times (an FMU under
/// fmpy) builds nothing and leaves nothing behind.
pub fn needs_crane(name: &str) -> bool {
    let name = name.as_bytes();
    let mut i = fnv1a(name) as usize & (CRANE_SLOTS - 1);
    loop {
        let slot = CRANE_SET[i].as_bytes();
        if slot.is_empty() {
            return false;
        }
        if bytes_equal(slot, name) {
            return true;
        }
        i = (i + 1) & (CRANE_SLOTS - 1);
    }
}

/// Slots of [`CRANE_SET`]: a power of two, at least twice the crane outputs (so probes are
/// short and an empty slot always ends one; `crane_set` refuses to compile otherwise).
const CRANE_SLOTS: usize = 128;

/// The names of the crane's outputs, by open addressing on [`fnv1a`] ("" = empty slot).
static CRANE_SET: [&str; CRANE_SLOTS] = crane_set();

/// FNV-1a, 64-bit: a hash a `const fn` can compute.
const fn fnv1a(b: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < b.len() {
        h ^= b[i] as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
        i += 1;
    }
    h
}

const fn bytes_equal(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

const fn crane_set() -> [&'static str; CRANE_SLOTS] {
    const fn put(set: &mut [&'static str; CRANE_SLOTS], name: &'static str, count: &mut usize) {
        let mut i = fnv1a(name.as_bytes()) as usize & (CRANE_SLOTS - 1);
        while !set[i].is_empty() {
            if bytes_equal(set[i].as_bytes(), name.as_bytes()) {
                return;
            }
            i = (i + 1) & (CRANE_SLOTS - 1);
        }
        set[i] = name;
        *count += 1;
        assert!(2 * *count <= CRANE_SLOTS, "CRANE_SLOTS is too small");
    }
    let mut set = [""; CRANE_SLOTS];
    let mut count = 0;
    let mut i = 0;
    while i < OUTPUTS.len() {
        if OUTPUTS[i].crane {
            put(&mut set, OUTPUTS[i].name, &mut count);
        }
        i += 1;
    }
    let mut w = 0;
    while w < WINCH_OUTPUTS.len() {
        let mut j = 0;
        while j < WINCH_OUTPUTS[w].len() {
            if WINCH_OUTPUTS[w][j].crane {
                put(&mut set, WINCH_OUTPUTS[w][j].name, &mut count);
            }
            j += 1;
        }
        w += 1;
    }
    set
}

/// What an output is read as.
#[derive(Clone, Copy, Debug)]
pub enum OutputKind {
    Real,
    /// A status code, the items of an enumeration (an Enumeration in the FMU).
    Enumeration(crate::EnumInfo),
}

/// One row of the output table.
pub struct OutputSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    pub get: fn(&Outputs) -> f64,
    pub kind: OutputKind,
    /// The inputs the output depends on directly, within one instant: the accelerations solve
    /// M Ẍ = τ − H − …, and τ holds all three forces and H the l̈ a new hoisting rate starts at
    /// once, so do the hoisting-cable tension and the drive's force and power (which hold Ẍ and
    /// l̈) and the winch accelerations (ẍ_C); l̈ follows the rate; each force output is its input
    /// when the matching source is external (the gust always adds its input); the crane's cable
    /// tensions balance w_req = (F_C, 0, weight), so they follow F_C.
    pub feedthrough: &'static [&'static str],
    /// Computed only with the crane's cables ([`Outputs::with_crane`]).
    pub crane: bool,
}

macro_rules! out {
    ($name:expr, $unit:literal, $desc:expr, $o:ident => $e:expr) => {
        out!($name, $unit, $desc, $o => $e; feeds &[], crane false)
    };
    ($name:expr, $unit:literal, $desc:expr, $o:ident => $e:expr; feeds $ft:expr) => {
        out!($name, $unit, $desc, $o => $e; feeds $ft, crane false)
    };
    ($name:expr, $unit:literal, $desc:expr, $o:ident => $e:expr; feeds $ft:expr, crane $crane:expr) => {
        OutputSpec {
            name: $name,
            unit: $unit,
            description: $desc,
            get: |$o| $e,
            kind: OutputKind::Real,
            feedthrough: $ft,
            crane: $crane,
        }
    };
}

/// The four outputs of winch i (1-based in names, as FMI array-style names are).
macro_rules! winch {
    ($i:literal) => {
        [
            out!(concat!("winch[", $i, "].l"), "m", concat!("Length of crane cable ", $i), o => o.crane.length[$i - 1]; feeds &[], crane true),
            out!(concat!("winch[", $i, "].qDot"), "rad/s", concat!("Drum speed of winch ", $i, " (positive: paying out)"), o => o.crane.q_dot[$i - 1]; feeds &[], crane true),
            out!(concat!("winch[", $i, "].qDdot"), "rad/s2", concat!("Drum acceleration of winch ", $i, " (paper eq. 30)"), o => o.crane.q_ddot[$i - 1]; feeds ALL, crane true),
            out!(concat!("winch[", $i, "].tension"), "N", concat!("Tension of crane cable ", $i, " (NaN without a feasible distribution)"), o => o.crane.tension[$i - 1]; feeds FC_BOTH, crane true),
        ]
    };
}

/// Every output, in the order of CSV columns.
pub const OUTPUTS: &[OutputSpec] = &[
    out!("airship.x", "m", "Airship position x_A", o => o.y[0]),
    out!("airship.v", "m/s", "Airship velocity", o => o.y[4]),
    out!("airship.a", "m/s2", "Airship acceleration", o => o.acc[0]; feeds ALL),
    out!("cuboid.x", "m", "Cuboid position x_C relative to the airship", o => o.y[1]),
    out!("cuboid.v", "m/s", "Cuboid velocity relative to the airship", o => o.y[5]),
    out!("cuboid.a", "m/s2", "Cuboid acceleration relative to the airship", o => o.acc[1]; feeds ALL),
    out!("cable.theta", "rad", "Cable swing angle from the downward vertical (positive: load towards +X)", o => o.y[2]),
    out!("cable.omega", "rad/s", "Cable swing rate", o => o.y[6]),
    out!("cable.alpha", "rad/s2", "Cable swing angular acceleration", o => o.acc[2]; feeds ALL),
    out!("cable.delta", "1/m", "Cable deformation coordinate (tip deflection / l_c^2)", o => o.y[3]),
    out!("cable.deltaDot", "1/(m.s)", "Cable deformation rate", o => o.y[7]),
    out!("cable.deltaDdot", "1/(m.s2)", "Cable deformation acceleration", o => o.acc[3]; feeds ALL),
    out!("cable.tip", "m", "Transverse tip deflection of the cable, l_c^2 delta", o => o.tip),
    out!("load.x", "m", "Absolute horizontal position of the load centre", o => o.load_x),
    out!("load.z", "m", "Height of the load centre relative to the suspension point", o => o.load_z),
    out!("force.FA", "N", "Airship thruster force F_A", o => o.forces.fa; feeds FA),
    out!("force.FC", "N", "Crane force F_C on the cuboid", o => o.forces.fc; feeds FC),
    out!("force.gust", "N", "Gust force on the airship (wavelet plus external)", o => o.forces.gust; feeds GUST),
    out!("energy.T", "J", "Kinetic energy of the closed system, 1/2 q'^T M q' with q = (X, l)", o => o.kinetic),
    out!("energy.V", "J", "Potential energy (bending and gravity)", o => o.potential),
    out!("momentum.pA", "N.s", "Generalised momentum dT/dxA' (constant without forces, also while hoisting)", o => o.p_a),
    out!("momentum.pC", "N.s", "Generalised momentum dT/dxC' (constant without forces, also while hoisting)", o => o.p_c),
    out!("cable.tension", "N", "Axial tension at the top of the hanging cable: hoist.force less the stored cable's spin inertia", o => o.cable_tension; feeds PLANAR),
    out!("cable.l", "m", "Hanging cable length l", o => o.reel.l),
    out!("cable.lDot", "m/s", "Hoisting rate (positive: paying out, lowering the load)", o => o.reel.l_dot),
    out!("cable.lDdot", "m/s2", "Hoisting acceleration", o => o.reel.l_ddot; feeds RATE),
    out!("cuboid.mass", "kg", "Cuboid mass with the drum and the cable still on it, m_C - rho (l - l0)", o => o.cuboid_mass),
    out!("hoist.force", "N", "Force with which the hoist holds the load up (-F_l)", o => o.hoist_force; feeds PLANAR),
    out!("hoist.power", "W", "Power the hoist delivers to the system, F_l l' (negative while lowering)", o => o.hoist_power; feeds PLANAR),
    OutputSpec {
        name: "cdpm.status",
        unit: "",
        description: "Crane tension distribution: 0 ok, 1 infeasible, 2 chosen method failed (tensions from the barycentric fallback), 3 singular, 4 invalid input",
        get: |o| f64::from(o.crane.status.code()),
        kind: OutputKind::Enumeration(<crate::cdpm::TensionStatus as crate::Enumerated>::INFO),
        feedthrough: FC_BOTH,
        crane: true,
    },
    out!("ctrl.active", "1", "Code of the law making F_C (1 pd, 2 lqr, 3 lqr_scheduled, 4 mpc: the ControlLaw items; lqr_scheduled while the MPC falls back); 0 when F_C is the input in.FC", o => o.control.active.map_or(0.0, |l| f64::from(l.code()))),
    out!("ctrl.demand", "N", "The law's F_C demand before the stroke guard and the force limit", o => o.control.demand),
    out!("ctrl.saturated", "1", "1 while the force limit ctrl.fcMax clips the law's F_C, else 0", o => f64::from(u8::from(o.control.saturated))),
    out!("ctrl.guarded", "1", "1 while the stroke guard changes the law's F_C, else 0", o => f64::from(u8::from(o.control.guarded))),
    out!("ctrl.strokeUse", "1", "Predicted stroke use: the MPC's largest |x_C| over its horizon, otherwise the braking stopping point's, over ctrl.xcMax", o => o.control.stroke_use),
    out!("ctrl.updates", "1", "Control updates of the sampled law so far", o => o.control.counts.updates as f64),
    out!("ctrl.saturations", "1", "Control updates the force limit clipped", o => o.control.counts.saturated as f64),
    out!("ctrl.guardings", "1", "Control updates the stroke guard changed", o => o.control.counts.guarded as f64),
    out!("ctrl.fallbacks", "1", "MPC updates that fell back to the scheduled LQR (solver not done within its iteration bound)", o => o.control.counts.fallbacks as f64),
    out!("ctrl.mpcIterations", "1", "Solver iterations of the MPC at the last update", o => f64::from(o.control.iterations)),
    out!("cdpm.minTensionMargin", "N", "Distance of the closest crane cable tension to a limit", o => o.crane.margin; feeds FC_BOTH, crane true),
    out!("cdpm.residual", "1", "Relative wrench residual |W t - w_req| / |w_req| of the reported tensions", o => o.crane.residual; feeds FC_BOTH, crane true),
    out!("stats.thetaPeak", "rad", "Run statistics: max |theta| at the start and every accepted internal step", o => o.stats.theta_peak),
    out!("stats.deltaPeak", "1/m", "Run statistics: max |delta| at the start and every accepted internal step", o => o.stats.delta_peak),
    out!("stats.xAPeak", "m", "Run statistics: max |x_A| at the start and every accepted internal step", o => o.stats.xa_peak),
    out!("stats.xCPeak", "m", "Run statistics: max |x_C| at the start and every accepted internal step", o => o.stats.xc_peak),
    out!("stats.FAPeak", "N", "Run statistics: max |F_A| applied, at the start and every accepted internal step", o => o.stats.fa_peak),
    out!("stats.FCPeak", "N", "Run statistics: max |F_C| applied, at the start and every accepted internal step", o => o.stats.fc_peak),
    out!("stats.strokeUsePeak", "1", "Run statistics: max of ctrl.strokeUse at the start and every accepted internal step", o => o.stats.stroke_use_peak),
    out!("stats.settlingTime", "s", "Run statistics: the last instant |theta| was outside stats.band (exits into the band interpolated linearly between internal steps); 0 if never", o => o.stats.settling_time),
    out!("stats.tensionMarginMin", "N", "Run statistics: min of cdpm.minTensionMargin, sampled every 0.05 s of simulated time (NaN: no finite sample)", o => o.stats.margin_min),
    out!("stats.tensionMin", "N", "Run statistics: min tension of the eight crane cables, sampled every 0.05 s of simulated time (NaN: no finite sample)", o => o.stats.tension_min),
    OutputSpec {
        name: "stats.tensionStatusWorst",
        unit: "",
        description: "Run statistics: the highest cdpm.status code, sampled every 0.05 s of simulated time",
        get: |o| f64::from(o.stats.status_worst),
        kind: OutputKind::Enumeration(<crate::cdpm::TensionStatus as crate::Enumerated>::INFO),
        feedthrough: &[],
        crane: false,
    },
    out!("stats.tensionNotOk", "1", "Run statistics: 1 if a sampled cdpm.status (every 0.05 s of simulated time) was not ok, else 0", o => f64::from(u8::from(o.stats.not_ok))),
    out!("stats.tensionSamples", "1", "Run statistics: tension distributions sampled so far", o => o.stats.tension_samples as f64),
    out!("airship.y", "m", "Airship position y_A (motion = spatial)", o => o.lateral.y[0]),
    out!("airship.vy", "m/s", "Airship velocity y (motion = spatial)", o => o.lateral.y[4]),
    out!("airship.ay", "m/s2", "Airship acceleration y (motion = spatial)", o => o.lateral.acc[0]; feeds FORCES),
    out!("cuboid.y", "m", "Cuboid position y_C relative to the airship (motion = spatial)", o => o.lateral.y[1]),
    out!("cuboid.vy", "m/s", "Cuboid velocity y relative to the airship (motion = spatial)", o => o.lateral.y[5]),
    out!("cuboid.ay", "m/s2", "Cuboid acceleration y relative to the airship (motion = spatial)", o => o.lateral.acc[1]; feeds FORCES),
    out!("cable.phi", "rad", "Cable swing angle out of the X-Z plane (positive: load towards +Y; motion = spatial)", o => o.lateral.y[2]),
    out!("cable.phiDot", "rad/s", "Out-of-plane swing rate (motion = spatial)", o => o.lateral.y[6]),
    out!("cable.delta2", "1/m", "Out-of-plane cable deformation coordinate along b2 (motion = spatial)", o => o.lateral.y[3]),
    out!("cable.delta2Dot", "1/(m.s)", "Out-of-plane cable deformation rate (motion = spatial)", o => o.lateral.y[7]),
    out!("load.y", "m", "Absolute y position of the load centre (motion = spatial)", o => o.lateral.load_y),
    out!("force.FAy", "N", "Airship thruster force y (motion = spatial)", o => o.lateral.fa; feeds FAY),
    out!("force.FCy", "N", "Crane force y on the cuboid (motion = spatial)", o => o.lateral.fc; feeds FCY),
    out!("force.gustY", "N", "Gust force y on the airship, wavelet plus external (motion = spatial)", o => o.lateral.gust; feeds GUSTY),
    out!("momentum.pAy", "N.s", "Generalised momentum dT/dyA' (motion = spatial)", o => o.lateral.p_a),
    out!("momentum.pCy", "N.s", "Generalised momentum dT/dyC' (motion = spatial)", o => o.lateral.p_c),
    out!("stats.swingPeak", "rad", "Run statistics: max swing magnitude |s|, the cable chord's angle from the downward vertical, at the start and every internal step (both motions; planar: stats.thetaPeak)", o => o.lateral.swing_peak),
    out!("cable.swing", "rad", "Swing magnitude |s|: the cable chord's angle from the downward vertical (both motions; planar: |theta|)", o => crate::spatial::swing::chord_angle(o.y[2], o.lateral.y[2])),
    out!("ctrl.demandY", "N", "The law's F_Cy demand before the stroke guard and the force limit (motion = spatial; ctrl.demand is its x component)", o => o.lateral.demand),
];

/// The eight winches' outputs, in cable order.
pub const WINCH_OUTPUTS: [[OutputSpec; 4]; 8] = [
    winch!(1),
    winch!(2),
    winch!(3),
    winch!(4),
    winch!(5),
    winch!(6),
    winch!(7),
    winch!(8),
];

/// Every output: the planar model's, then the winches'.
pub fn all_outputs() -> impl Iterator<Item = &'static OutputSpec> {
    OUTPUTS.iter().chain(WINCH_OUTPUTS.iter().flatten())
}

/// The output of that name, if any.
pub fn output(name: &str) -> Option<&'static OutputSpec> {
    all_outputs().find(|o| o.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Params, Simulation};

    #[test]
    fn needs_crane_names_exactly_the_outputs_the_crane_computes() {
        let mut sim = Simulation::new(Params::default()).unwrap();
        for _ in 0..2500 {
            sim.advance(0.01).unwrap(); // into the gust response: nothing is at rest
        }
        let (full, planar) = (sim.outputs().unwrap(), sim.planar_outputs().unwrap());
        let mut crane = 0;
        for o in all_outputs() {
            let (a, b) = ((o.get)(&full), (o.get)(&planar));
            if needs_crane(o.name) {
                crane += 1;
                // Computed only with the crane: different from the empty default.
                assert!(
                    a.to_bits() != b.to_bits(),
                    "{} is not from the crane",
                    o.name
                );
            } else {
                assert_eq!(a.to_bits(), b.to_bits(), "{} depends on the crane", o.name);
            }
        }
        assert_eq!(crane, 8 * 4 + 3);
    }

    /// The set compares whole names: a name one byte away from a crane output's (same length,
    /// so the length check alone does not tell them apart), a prefix and an extension are not
    /// crane outputs.
    #[test]
    fn needs_crane_refuses_names_near_the_crane_outputs() {
        let crane: Vec<&str> = all_outputs().filter(|o| o.crane).map(|o| o.name).collect();
        for name in &crane {
            assert!(needs_crane(name), "{name}");
            let mut near = name.as_bytes().to_vec();
            for k in [0, near.len() - 1] {
                near[k] = if near[k] == b'#' { b'%' } else { b'#' };
                let near = std::str::from_utf8(&near).unwrap();
                assert!(!needs_crane(near), "{near}");
            }
            assert!(!needs_crane(&name[..name.len() - 1]), "{name} prefix");
            assert!(!needs_crane(&format!("{name}x")), "{name} extended");
        }
    }

    /// The lookup by name: every output finds its own row, an unknown name none.
    #[test]
    fn output_finds_each_row_by_its_name() {
        for o in all_outputs() {
            assert!(std::ptr::eq(output(o.name).unwrap(), o), "{}", o.name);
        }
        assert!(output("cable.thetaa").is_none() && output("").is_none());
    }
}
