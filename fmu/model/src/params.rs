//! Parameters of the crane–airship model (docs/model-equations.md §2) with the paper's Table 1 defaults.
//!
//! [`PARAMS`] is the single table of every parameter, real or not: its public name (the FMU
//! variable name, the scenario-file key and the command-line option), unit, description, kind
//! (domain, enumeration), tunability and where it lives in [`Params`]. Validation, the command
//! line, scenario files, the FMU's variables and its state are all built on it.

use serde::{Deserialize, Serialize};

use super::cdpm::{Crane, Method};
use super::control::Law;
use super::error::ModelError;
use crate::enumeration::{EnumInfo, Enumerated};

/// Which mass matrix and Coriolis vector the model uses (docs/model-equations.md §5.1–5.2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The paper's reduced model: M̃ of eq. A7 and the Coriolis vector of eq. 27.
    #[default]
    Reduced,
    /// The full second-order model (eq. A5, corrected).
    Full,
    /// A consistent reduction (not in the paper) that keeps Galilean invariance.
    ReducedConsistent,
}

crate::enumeration!(Variant, "ModelVariant", "Mass matrix and Coriolis vector (docs/model-equations.md §5.1)", [
    Variant::Reduced => ("reduced", 1, "The paper's reduced model (eq. 27)"),
    Variant::Full => ("full", 2, "Full second-order model (eq. A5, corrected)"),
    Variant::ReducedConsistent => ("reduced_consistent", 3, "Consistent reduction, Galilean-invariant"),
]);

/// The cuboid's kinetic energy convention (docs/model-equations.md §9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CuboidEnergy {
    /// The paper's T_C = ½ m_C ẋ_C² (eq. 9).
    #[default]
    Paper,
    /// T_C = ½ m_C (ẋ_A + ẋ_C)²: the cuboid rides on the airship.
    Consistent,
}

crate::enumeration!(CuboidEnergy, "CuboidEnergy", "Cuboid kinetic-energy convention (docs/model-equations.md §9)", [
    CuboidEnergy::Paper => ("paper", 1, "T_C = 1/2 m_C xC'^2 (eq. 9)"),
    CuboidEnergy::Consistent => ("consistent", 2, "T_C = 1/2 m_C (xA' + xC')^2"),
]);

/// Whether the crane moves in the X–Z plane (the paper's model) or in three dimensions
/// (docs/spatial.md: gusts from any direction).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// The paper's model: everything in the X–Z plane.
    #[default]
    Planar,
    /// The airship and the cuboid translate in x and y, the cable swings in θ and φ.
    Spatial,
}

crate::enumeration!(Motion, "Motion", "Planar (the paper's) or spatial motion (docs/spatial.md)", [
    Motion::Planar => ("planar", 1, "The paper's model, in the X-Z plane"),
    Motion::Spatial => ("spatial", 2, "Three dimensions: gusts from any direction"),
]);

/// What the spatial model adds to the planar parameters (docs/spatial.md §1, §6); the planar
/// parameters keep their meaning (the x components, θ, δ = δ1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spatial {
    pub motion: Motion,
    /// m_Ay, the airship's sway mass with its added mass (`airship.mY`), kg.
    pub airship_mass_y: f64,
    /// ψ_g, the direction the Ricker gust pushes along, from +X towards +Y, rad.
    pub gust_direction: f64,
    /// The airship's and the cuboid's set points in y, m.
    pub ya_d: f64,
    pub yc_d: f64,
    /// The out-of-plane part of y(0): (y_A, y_C, φ, δ2, ẏ_A, ẏ_C, φ̇, δ̇2).
    pub initial: [f64; 8],
    /// The fixed internal step of the spatial integrator, s (docs/spatial.md §4).
    pub step: f64,
}

impl Default for Spatial {
    /// Planar motion; m_Ay = m_Ax of Table 1, the gust along +X, rest, a 10 ms step.
    fn default() -> Self {
        Spatial {
            motion: Motion::Planar,
            airship_mass_y: 500.0,
            gust_direction: 0.0,
            ya_d: 0.0,
            yc_d: 0.0,
            initial: [0.0; 8],
            step: 0.01,
        }
    }
}

/// The paper's PD stabiliser (eq. 28/29, docs/model-equations.md §5.4) and where each force comes from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Control {
    pub kp_a: f64,
    pub kv_a: f64,
    pub kp_theta: f64,
    pub kv_theta: f64,
    pub kp_delta: f64,
    pub kv_delta: f64,
    pub kp_c: f64,
    pub kv_c: f64,
    pub xa_d: f64,
    pub xc_d: f64,
    /// σ: +1 is the paper's sign, −1 the flipped one (docs/model-equations.md §6).
    pub sign: f64,
    /// F_A from the PD law inside the model (true) or from the input `in.FA` (false).
    pub airship_internal: bool,
    /// F_C from the PD law inside the model (true) or from the input `in.FC` (false).
    pub crane_internal: bool,
    /// The law that makes F_C when `crane_internal` (docs/control.md §1).
    pub law: Law,
    /// The sampled laws' period, s: F_C is computed at t0 + k·period and held in between.
    pub period: f64,
    /// The cuboid's stroke: every internal law keeps |x_C| within it (docs/control.md §3), m.
    pub xc_max: f64,
    /// The crane force limit of every internal law, N.
    pub fc_max: f64,
    /// The LQR and MPC state weights: the diagonal of Q in the order of [`ix`] (docs/control.md §4).
    pub q: [f64; 8],
    /// The LQR and MPC weight of F_C², 1/N².
    pub r: f64,
    /// The MPC's prediction steps.
    pub mpc_horizon: u32,
    /// The MPC's prediction step, s: F_C is held over each (move blocking).
    pub mpc_step: f64,
}

/// The Ricker-wavelet gust (docs/model-equations.md §5.4); A = 0 switches it off.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gust {
    pub amplitude: f64,
    pub frequency: f64,
    pub t0: f64,
}

/// Settings of the adaptive Dormand–Prince 5(4) stepper (see `simulation.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solver {
    /// Relative tolerance of the local error; absolute tolerances follow from it (`simulation.rs`).
    pub tolerance: f64,
    /// Largest internal step, s.
    pub max_step: f64,
    /// Largest number of internal steps one advance may take (bounds the work of one call).
    pub max_steps: u64,
}

/// The hoist that pays the load's cable out and winds it in (docs/hoisting.md §1, §3, §6).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hoist {
    /// s0: cable still on the drum at t = 0 that can be paid out, m.
    pub stored: f64,
    /// The shortest hanging length the drive winds in to, m.
    pub l_min: f64,
    /// Largest hoisting speed |l̇|, m/s.
    pub v_max: f64,
    /// Hoisting acceleration |l̈| of every ramp, m/s².
    pub a_max: f64,
    /// The drive follows `target` on its time-optimal profile (true) or the input
    /// `in.hoistRate` (false).
    pub internal: bool,
    /// The hanging length the internal drive goes to; `None`: `cable.length`, i.e. no motion.
    pub target: Option<f64>,
    /// The internal drive's cruise speed towards the target; `None`: `v_max`.
    pub speed: Option<f64>,
}

impl Hoist {
    /// The longest hanging length, l0 + s0: everything stored paid out.
    pub fn l_max(&self, cable_length: f64) -> f64 {
        cable_length + self.stored
    }
}

/// Indices of the 8-component state y = (x_A, x_C, θ, δ, ẋ_A, ẋ_C, θ̇, δ̇).
pub mod ix {
    pub const XA: usize = 0;
    pub const XC: usize = 1;
    pub const THETA: usize = 2;
    pub const DELTA: usize = 3;
    pub const VA: usize = 4;
    pub const VC: usize = 5;
    pub const OMEGA: usize = 6;
    pub const DELTA_DOT: usize = 7;
}

/// Every parameter of the model, the solver and the initial state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    pub airship_mass: f64,
    pub cuboid_mass: f64,
    pub load_mass: f64,
    pub load_radius: f64,
    pub cable_length: f64,
    pub cable_rho: f64,
    pub cable_e: f64,
    pub cable_i: f64,
    /// I_L; `None` means 2 m_L r_L²/5 from the current m_L and r_L.
    pub load_inertia: Option<f64>,
    pub damping: f64,
    pub g: f64,
    pub variant: Variant,
    pub cuboid_energy: CuboidEnergy,
    pub control: Control,
    pub gust: Gust,
    pub solver: Solver,
    /// y(0) in the order of [`ix`].
    pub initial: [f64; 8],
    /// The eight-cable crane that carries the cuboid (docs/crane-equations.md): geometry and tension method.
    pub crane: Crane,
    /// The hoist: stored cable, drive limits and what it follows.
    pub hoist: Hoist,
    /// The band of |θ| for the settling time of the run statistics, rad (statistics.rs).
    #[serde(default = "default_band")]
    pub stats_band: f64,
    /// Motion in three dimensions and what it adds (docs/spatial.md).
    #[serde(default)]
    pub spatial: Spatial,
}

fn default_band() -> f64 {
    crate::statistics::DEFAULT_BAND
}

impl Default for Params {
    /// Table 1 of the paper, the gust of docs/model-equations.md §11b, rest at the origin.
    fn default() -> Self {
        Params {
            airship_mass: 500.0,
            cuboid_mass: 50.0,
            load_mass: 40.0,
            load_radius: 0.5,
            cable_length: 15.0,
            cable_rho: 1.5,
            cable_e: 2e8,
            cable_i: 1e-4,
            load_inertia: None,
            damping: 0.1,
            g: 9.81,
            variant: Variant::Reduced,
            cuboid_energy: CuboidEnergy::Paper,
            control: Control {
                kp_a: 200.0,
                kv_a: 200.0,
                kp_theta: 200.0,
                kv_theta: 150.0,
                kp_delta: 200.0,
                kv_delta: 150.0,
                kp_c: 100.0,
                kv_c: 100.0,
                xa_d: 0.0,
                xc_d: 0.0,
                sign: 1.0,
                airship_internal: true,
                crane_internal: true,
                law: Law::Pd,
                period: DEFAULT_CONTROL_PERIOD,
                xc_max: 1.5,
                fc_max: 300.0,
                q: DEFAULT_WEIGHTS,
                r: DEFAULT_FORCE_WEIGHT,
                mpc_horizon: 15,
                mpc_step: 0.3,
            },
            gust: Gust {
                amplitude: 200.0,
                frequency: 0.05,
                t0: 20.0,
            },
            solver: Solver {
                tolerance: DEFAULT_TOLERANCE,
                max_step: DEFAULT_MAX_STEP,
                max_steps: 1_000_000,
            },
            initial: [0.0; 8],
            crane: Crane::default(),
            hoist: Hoist {
                stored: 10.0,
                l_min: 2.0,
                v_max: 0.5,
                a_max: 0.25,
                internal: true,
                target: None,
                speed: None,
            },
            stats_band: crate::statistics::DEFAULT_BAND,
            spatial: Spatial::default(),
        }
    }
}

/// The sampled laws' default period, s (100 Hz, a common crane-drive rate).
pub const DEFAULT_CONTROL_PERIOD: f64 = 0.01;

/// The default LQR/MPC state weights by Bryson's rule, 1/(acceptable value)², in the order of
/// [`ix`] (docs/control.md §4): the swing within 0.63° and 0.063 rad/s, the stroke within 1 m
/// and 1 m/s; the airship's own law holds x_A, and δ follows θ. Chosen on the 45 benchmark
/// gusts (fmu/model/examples/laws.rs) as the best compromise of lqr (25/45 within 2°, worst
/// 16.5°) and mpc (26/45, worst 10.1°); the former [0, 1, 820, 0, 0, 1, 2500, 0] gave 24/45,
/// 18.3° and 27/45, 15.0°.
pub const DEFAULT_WEIGHTS: [f64; 8] = [0.0, 1.0, 8200.0, 0.0, 0.0, 1.0, 250.0, 0.0];

/// The default weight of F_C²: 1/(300 N)².
pub const DEFAULT_FORCE_WEIGHT: f64 = 1.0 / 90_000.0;

/// The default relative tolerance. Chosen by measurement (docs/solver.md): it meets the
/// trajectory bounds across the whole user envelope, open loop included.
pub const DEFAULT_TOLERANCE: f64 = 1e-10;
/// The default largest internal step, s: short enough never to step over a gust of up to 1 Hz.
pub const DEFAULT_MAX_STEP: f64 = 0.1;

/// The domain of a real parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// Any finite number.
    Finite,
    /// Finite and > 0.
    Positive,
    /// Finite and ≥ 0.
    NonNegative,
    /// Finite and within [lo, hi].
    Range(f64, f64),
}

impl Domain {
    /// The (min, max) a tool can check before asking the model (an FMU's Real bounds).
    pub fn bounds(self) -> (Option<f64>, Option<f64>) {
        match self {
            Domain::NonNegative => (Some(0.0), None),
            Domain::Range(lo, hi) => (Some(lo), Some(hi)),
            Domain::Finite | Domain::Positive => (None, None),
        }
    }

    fn check(self, value: f64) -> Result<(), String> {
        let ok = value.is_finite()
            && match self {
                Domain::Finite => true,
                Domain::Positive => value > 0.0,
                Domain::NonNegative => value >= 0.0,
                Domain::Range(lo, hi) => (lo..=hi).contains(&value),
            };
        if ok {
            Ok(())
        } else {
            Err(match self {
                Domain::Finite => "must be a finite number".into(),
                Domain::Positive => "must be a finite number > 0".into(),
                Domain::NonNegative => "must be a finite number >= 0".into(),
                Domain::Range(lo, hi) => format!("must be a finite number in [{lo:e}, {hi:e}]"),
            })
        }
    }
}

/// Whether a parameter may change while a simulation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tunability {
    /// Structural or initial: fixed once the simulation starts.
    Fixed,
    /// Gains, set points and gust: may change between steps.
    Tunable,
}

/// The accessors of a real parameter.
pub struct Real {
    pub domain: Domain,
    pub get: fn(&Params) -> f64,
    pub set: fn(&mut Params, f64),
}

/// The accessors of an integer parameter, and its range.
pub struct Integer {
    pub min: i64,
    pub max: i64,
    /// A value in [min, max] that is still refused (ctrl.sign's 0), if any.
    pub excluded: Option<i64>,
    pub get: fn(&Params) -> i64,
    pub set: fn(&mut Params, i64),
}

/// The accessors of a Boolean parameter.
pub struct Boolean {
    pub get: fn(&Params) -> bool,
    pub set: fn(&mut Params, bool),
}

/// The accessors of an enumeration parameter, by code.
pub struct Enumeration {
    pub info: EnumInfo,
    pub get: fn(&Params) -> i32,
    /// Refuses a code that is not an item.
    pub set: fn(&mut Params, i32) -> Result<(), String>,
}

/// What a parameter holds.
pub enum Kind {
    Real(Real),
    Integer(Integer),
    Boolean(Boolean),
    Enumeration(Enumeration),
}

/// One row of the parameter table.
pub struct Param {
    pub name: &'static str,
    /// The symbol in the docs and the paper.
    pub symbol: &'static str,
    /// The unit ("1": dimensionless; "" for integers, Booleans and enumerations).
    pub unit: &'static str,
    pub description: &'static str,
    pub tunability: Tunability,
    pub kind: Kind,
}

macro_rules! real {
    ($name:literal, $sym:literal, $unit:literal, $dom:expr, $tun:ident, $desc:literal, $($field:tt)+) => {
        Param {
            name: $name,
            symbol: $sym,
            unit: $unit,
            description: $desc,
            tunability: Tunability::$tun,
            kind: Kind::Real(Real {
                domain: $dom,
                get: |p| p.$($field)+,
                set: |p, v| p.$($field)+ = v,
            }),
        }
    };
}

macro_rules! boolean {
    ($name:expr, $desc:literal, $($field:tt)+) => {
        Param {
            name: $name,
            symbol: "",
            unit: "",
            description: $desc,
            tunability: Tunability::Tunable,
            kind: Kind::Boolean(Boolean {
                get: |p| p.$($field)+,
                set: |p, v| p.$($field)+ = v,
            }),
        }
    };
}

macro_rules! enumeration_param {
    ($name:expr, $ty:ty, $tun:ident, $desc:literal, $($field:tt)+) => {
        Param {
            name: $name,
            symbol: "",
            unit: "",
            description: $desc,
            tunability: Tunability::$tun,
            kind: Kind::Enumeration(Enumeration {
                info: <$ty as Enumerated>::INFO,
                get: |p| p.$($field)+.code(),
                set: |p, code| {
                    p.$($field)+ = <$ty>::from_code(code).ok_or_else(|| {
                        format!("{code} is not a {} code", <$ty as Enumerated>::INFO.type_name)
                    })?;
                    Ok(())
                },
            }),
        }
    };
}

use Domain::*;

/// Every parameter, in the order documents list them (and the FMU numbers them).
pub const PARAMS: &[Param] = &[
    real!(
        "airship.m",
        "m_A",
        "kg",
        Positive,
        Fixed,
        "Airship mass including added mass",
        airship_mass
    ),
    real!(
        "cuboid.m",
        "m_C",
        "kg",
        Positive,
        Fixed,
        "Cuboid (crane trunk) mass",
        cuboid_mass
    ),
    real!(
        "load.m",
        "m_L",
        "kg",
        Positive,
        Fixed,
        "Load (container) mass",
        load_mass
    ),
    real!(
        "load.r",
        "r_L",
        "m",
        Positive,
        Fixed,
        "Distance from the cable end to the load centre",
        load_radius
    ),
    real!(
        "cable.length",
        "l_c",
        "m",
        Positive,
        Fixed,
        "Hoisting cable length",
        cable_length
    ),
    real!(
        "cable.rho",
        "rho",
        "kg/m",
        Positive,
        Fixed,
        "Cable mass per unit length",
        cable_rho
    ),
    real!(
        "cable.E",
        "E",
        "Pa",
        Positive,
        Fixed,
        "Cable Young's modulus",
        cable_e
    ),
    real!(
        "cable.I",
        "I_z3",
        "m4",
        Positive,
        Fixed,
        "Second moment of area of the cable section",
        cable_i
    ),
    real!(
        "cable.ke",
        "k_e",
        "s",
        NonNegative,
        Fixed,
        "Kelvin-Voigt (Rayleigh) damping coefficient of the cable",
        damping
    ),
    real!(
        "g",
        "g",
        "m/s2",
        NonNegative,
        Fixed,
        "Gravitational acceleration",
        g
    ),
    Param {
        name: "ctrl.sign",
        symbol: "sigma",
        unit: "",
        description: "Sign of the theta/delta feedback in F_C: +1 paper, -1 flipped",
        tunability: Tunability::Fixed,
        kind: Kind::Integer(Integer {
            min: -1,
            max: 1,
            excluded: Some(0),
            get: |p| p.control.sign as i64,
            set: |p, v| p.control.sign = v as f64,
        }),
    },
    real!(
        "ctrl.kpA",
        "k_pA",
        "N/m",
        Finite,
        Tunable,
        "Airship position gain",
        control.kp_a
    ),
    real!(
        "ctrl.kvA",
        "k_vA",
        "N.s/m",
        Finite,
        Tunable,
        "Airship velocity gain",
        control.kv_a
    ),
    real!(
        "ctrl.kpTheta",
        "k_ptheta",
        "N/rad",
        Finite,
        Tunable,
        "Swing-angle gain in F_C",
        control.kp_theta
    ),
    real!(
        "ctrl.kvTheta",
        "k_vtheta",
        "N.s/rad",
        Finite,
        Tunable,
        "Swing-rate gain in F_C",
        control.kv_theta
    ),
    real!(
        "ctrl.kpDelta",
        "k_pdelta",
        "N.m",
        Finite,
        Tunable,
        "Cable-deformation gain in F_C",
        control.kp_delta
    ),
    real!(
        "ctrl.kvDelta",
        "k_vdelta",
        "N.m.s",
        Finite,
        Tunable,
        "Cable-deformation-rate gain in F_C",
        control.kv_delta
    ),
    real!(
        "ctrl.kpC",
        "k_pC",
        "N/m",
        Finite,
        Tunable,
        "Cuboid position gain",
        control.kp_c
    ),
    real!(
        "ctrl.kvC",
        "k_vC",
        "N.s/m",
        Finite,
        Tunable,
        "Cuboid velocity gain",
        control.kv_c
    ),
    real!(
        "ctrl.xAd",
        "x_Ad",
        "m",
        Finite,
        Tunable,
        "Airship position set point",
        control.xa_d
    ),
    real!(
        "ctrl.xCd",
        "x_Cd",
        "m",
        Finite,
        Tunable,
        "Cuboid position set point (relative to the airship)",
        control.xc_d
    ),
    real!(
        "gust.A",
        "A",
        "N",
        Finite,
        Tunable,
        "Ricker gust amplitude (0 switches the wavelet off)",
        gust.amplitude
    ),
    real!(
        "gust.f",
        "f",
        "Hz",
        Positive,
        Tunable,
        "Ricker gust peak frequency",
        gust.frequency
    ),
    real!(
        "gust.t0",
        "t0",
        "s",
        Finite,
        Tunable,
        "Time of the gust peak",
        gust.t0
    ),
    real!(
        "solver.tolerance",
        "rtol",
        "1",
        Range(1e-14, 1e-3),
        Fixed,
        "Relative tolerance of the adaptive Runge-Kutta stepper",
        solver.tolerance
    ),
    real!(
        "solver.maxStep",
        "h_max",
        "s",
        Range(1e-6, 1e3),
        Fixed,
        "Largest internal step of the stepper",
        solver.max_step
    ),
    real!(
        "init.xA",
        "x_A(0)",
        "m",
        Finite,
        Fixed,
        "Initial airship position",
        initial[0]
    ),
    real!(
        "init.xC",
        "x_C(0)",
        "m",
        Finite,
        Fixed,
        "Initial cuboid position relative to the airship",
        initial[1]
    ),
    real!(
        "init.theta",
        "theta(0)",
        "rad",
        Finite,
        Fixed,
        "Initial swing angle (positive: load towards +X)",
        initial[2]
    ),
    real!(
        "init.delta",
        "delta(0)",
        "1/m",
        Finite,
        Fixed,
        "Initial cable deformation (tip deflection / l_c^2)",
        initial[3]
    ),
    real!(
        "init.vA",
        "x_A'(0)",
        "m/s",
        Finite,
        Fixed,
        "Initial airship velocity",
        initial[4]
    ),
    real!(
        "init.vC",
        "x_C'(0)",
        "m/s",
        Finite,
        Fixed,
        "Initial cuboid velocity relative to the airship",
        initial[5]
    ),
    real!(
        "init.omega",
        "theta'(0)",
        "rad/s",
        Finite,
        Fixed,
        "Initial swing rate",
        initial[6]
    ),
    real!(
        "init.deltaDot",
        "delta'(0)",
        "1/(m.s)",
        Finite,
        Fixed,
        "Initial cable deformation rate",
        initial[7]
    ),
    real!(
        "cdpm.tMin",
        "t_min",
        "N",
        NonNegative,
        Fixed,
        "Lowest admissible tension of the crane's eight cables",
        crane.geometry.t_min
    ),
    real!(
        "cdpm.tMax",
        "t_max",
        "N",
        Positive,
        Fixed,
        "Highest admissible tension of the crane's eight cables",
        crane.geometry.t_max
    ),
    Param {
        name: "cdpm.drumRadius",
        symbol: "r",
        unit: "m",
        description: "Winch drum radius of the eight cables (q = l / r)",
        tunability: Tunability::Fixed,
        kind: Kind::Real(Real {
            domain: Positive,
            get: |p| p.crane.geometry.drum_radius[0],
            set: |p, v| p.crane.geometry.drum_radius = [v; 8],
        }),
    },
    enumeration_param!(
        MODEL,
        Variant,
        Fixed,
        "Model variant (docs/model-equations.md §5.1)",
        variant
    ),
    enumeration_param!(
        CUBOID_ENERGY,
        CuboidEnergy,
        Fixed,
        "Cuboid kinetic-energy convention (docs/model-equations.md §9)",
        cuboid_energy
    ),
    enumeration_param!(
        TENSION_METHOD,
        Method,
        Tunable,
        "Tension distribution of the crane's eight cables (docs/crane-equations.md §5)",
        crane.method
    ),
    boolean!(
        AIRSHIP_INTERNAL,
        "F_A from the internal PD law (true) or the input in.FA",
        control.airship_internal
    ),
    boolean!(
        CRANE_INTERNAL,
        "F_C from the internal PD law (true) or the input in.FC",
        control.crane_internal
    ),
    Param {
        name: MAX_STEPS,
        symbol: "",
        unit: "",
        description: "Work cap: most internal steps one advance may take",
        tunability: Tunability::Fixed,
        kind: Kind::Integer(Integer {
            min: 1,
            // The FMU reads it as an Integer (i32).
            max: i32::MAX as i64,
            excluded: None,
            get: |p| p.solver.max_steps as i64,
            set: |p, v| p.solver.max_steps = v.max(0) as u64,
        }),
    },
    real!(
        "cable.stored",
        "s_0",
        "m",
        NonNegative,
        Fixed,
        "Cable on the hoist drum at t = 0 that can be paid out (part of cuboid.m)",
        hoist.stored
    ),
    real!(
        "hoist.lMin",
        "l_min",
        "m",
        Positive,
        Fixed,
        "Shortest hanging cable length the hoist winds in to",
        hoist.l_min
    ),
    real!(
        "hoist.vMax",
        "v_max",
        "m/s",
        Positive,
        Fixed,
        "Largest hoisting speed",
        hoist.v_max
    ),
    real!(
        "hoist.aMax",
        "a_max",
        "m/s2",
        Positive,
        Fixed,
        "Hoisting acceleration of every ramp",
        hoist.a_max
    ),
    boolean!(
        HOIST_INTERNAL,
        "The hoist goes to hoist.target (true) or follows the rate in.hoistRate (false)",
        hoist.internal
    ),
    Param {
        name: HOIST_TARGET,
        symbol: "l_target",
        unit: "m",
        description: "Hanging cable length the hoist goes to (clipped to [hoist.lMin, cable.length + cable.stored]; default cable.length: no motion)",
        tunability: Tunability::Tunable,
        kind: Kind::Real(Real {
            domain: Finite,
            get: |p| p.hoist_target(),
            set: |p, v| p.hoist.target = Some(v),
        }),
    },
    Param {
        name: HOIST_SPEED,
        symbol: "v_target",
        unit: "m/s",
        description: "Cruise speed of the hoist towards hoist.target (above hoist.vMax clipped to it; default hoist.vMax)",
        tunability: Tunability::Tunable,
        kind: Kind::Real(Real {
            domain: Positive,
            get: |p| p.hoist.speed.unwrap_or(p.hoist.v_max),
            set: |p, v| p.hoist.speed = Some(v),
        }),
    },
    enumeration_param!(
        CONTROL_LAW,
        Law,
        Tunable,
        "Law of the crane force F_C when ctrl.craneInternal (docs/control.md)",
        control.law
    ),
    real!(
        "ctrl.period",
        "T_s",
        "s",
        Range(1e-4, 1.0),
        Fixed,
        "Control period of the sampled laws (lqr, lqr_scheduled, mpc): F_C is held in between",
        control.period
    ),
    real!(
        "ctrl.xcMax",
        "x_Cmax",
        "m",
        Positive,
        Tunable,
        "Stroke of the cuboid: every internal law keeps |x_C| within it (stroke guard)",
        control.xc_max
    ),
    real!(
        "ctrl.fcMax",
        "F_Cmax",
        "N",
        Positive,
        Tunable,
        "Crane force limit: every internal law's F_C saturates at it",
        control.fc_max
    ),
    real!(
        "ctrl.qXA",
        "q_x_A",
        "1/m2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the airship position squared",
        control.q[0]
    ),
    real!(
        "ctrl.qXC",
        "q_x_C",
        "1/m2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the cuboid position squared",
        control.q[1]
    ),
    real!(
        "ctrl.qTheta",
        "q_theta",
        "1/rad2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the swing angle squared",
        control.q[2]
    ),
    real!(
        "ctrl.qDelta",
        "q_delta",
        "m2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the cable deformation squared",
        control.q[3]
    ),
    real!(
        "ctrl.qVA",
        "q_x_A'",
        "s2/m2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the airship velocity squared",
        control.q[4]
    ),
    real!(
        "ctrl.qVC",
        "q_x_C'",
        "s2/m2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the cuboid velocity squared",
        control.q[5]
    ),
    real!(
        "ctrl.qOmega",
        "q_theta'",
        "s2/rad2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the swing rate squared",
        control.q[6]
    ),
    real!(
        "ctrl.qDeltaDot",
        "q_delta'",
        "m2.s2",
        NonNegative,
        Tunable,
        "LQR/MPC weight of the cable deformation rate squared",
        control.q[7]
    ),
    real!(
        "ctrl.r",
        "r",
        "1/N2",
        Positive,
        Tunable,
        "LQR/MPC weight of F_C squared",
        control.r
    ),
    Param {
        name: "ctrl.mpcHorizon",
        symbol: "N",
        unit: "",
        description: "Prediction steps of the MPC",
        tunability: Tunability::Fixed,
        kind: Kind::Integer(Integer {
            min: 2,
            max: 200,
            excluded: None,
            get: |p| i64::from(p.control.mpc_horizon),
            set: |p, v| p.control.mpc_horizon = v.clamp(0, i64::from(u32::MAX)) as u32,
        }),
    },
    real!(
        "ctrl.mpcStep",
        "T_p",
        "s",
        Range(1e-3, 10.0),
        Fixed,
        "Prediction step of the MPC: F_C is held over each",
        control.mpc_step
    ),
    real!(
        "stats.band",
        "b_theta",
        "rad",
        Positive,
        Tunable,
        "Band of |theta| for stats.settlingTime (default 0.5 deg)",
        stats_band
    ),
    enumeration_param!(
        MOTION,
        Motion,
        Fixed,
        "Planar (the paper's) or spatial motion: gusts from any direction (docs/spatial.md)",
        spatial.motion
    ),
    real!(
        "airship.mY",
        "m_Ay",
        "kg",
        Positive,
        Fixed,
        "Airship sway mass including added mass (motion = spatial)",
        spatial.airship_mass_y
    ),
    real!(
        "gust.direction",
        "psi_g",
        "rad",
        Finite,
        Tunable,
        "Direction the gust pushes along, from +X towards +Y (motion = spatial)",
        spatial.gust_direction
    ),
    real!(
        "ctrl.yAd",
        "y_Ad",
        "m",
        Finite,
        Tunable,
        "Airship set point in y (motion = spatial)",
        spatial.ya_d
    ),
    real!(
        "ctrl.yCd",
        "y_Cd",
        "m",
        Finite,
        Tunable,
        "Cuboid set point in y (motion = spatial)",
        spatial.yc_d
    ),
    real!(
        "init.yA",
        "y_A(0)",
        "m",
        Finite,
        Fixed,
        "Initial airship position y (motion = spatial)",
        spatial.initial[0]
    ),
    real!(
        "init.yC",
        "y_C(0)",
        "m",
        Finite,
        Fixed,
        "Initial cuboid position y relative to the airship (motion = spatial)",
        spatial.initial[1]
    ),
    real!(
        "init.phi",
        "phi(0)",
        "rad",
        Finite,
        Fixed,
        "Initial out-of-plane swing angle (motion = spatial)",
        spatial.initial[2]
    ),
    real!(
        "init.delta2",
        "delta2(0)",
        "1/m",
        Finite,
        Fixed,
        "Initial out-of-plane cable deformation (motion = spatial)",
        spatial.initial[3]
    ),
    real!(
        "init.vyA",
        "vy_A(0)",
        "m/s",
        Finite,
        Fixed,
        "Initial airship velocity y (motion = spatial)",
        spatial.initial[4]
    ),
    real!(
        "init.vyC",
        "vy_C(0)",
        "m/s",
        Finite,
        Fixed,
        "Initial cuboid velocity y relative to the airship (motion = spatial)",
        spatial.initial[5]
    ),
    real!(
        "init.phiDot",
        "phi'(0)",
        "rad/s",
        Finite,
        Fixed,
        "Initial out-of-plane swing rate (motion = spatial)",
        spatial.initial[6]
    ),
    real!(
        "init.delta2Dot",
        "delta2'(0)",
        "1/(m.s)",
        Finite,
        Fixed,
        "Initial out-of-plane cable deformation rate (motion = spatial)",
        spatial.initial[7]
    ),
    real!(
        "spatial.step",
        "h_s",
        "s",
        Range(1e-5, 1.0),
        Fixed,
        "Fixed internal step of the spatial integrator (motion = spatial)",
        spatial.step
    ),
];

/// The parameter of that name, if any.
pub fn param(name: &str) -> Option<&'static Param> {
    PARAMS.iter().find(|p| p.name == name)
}

/// The real parameter of that name, if any.
pub fn real_param(name: &str) -> Option<&'static Real> {
    match &param(name)?.kind {
        Kind::Real(r) => Some(r),
        _ => None,
    }
}

/// Every real parameter with its accessors.
pub fn real_params() -> impl Iterator<Item = (&'static Param, &'static Real)> {
    PARAMS.iter().filter_map(|p| match &p.kind {
        Kind::Real(r) => Some((p, r)),
        _ => None,
    })
}

/// Name of the explicit load-inertia override (not in [`PARAMS`]: it is optional, and the
/// FMU reports it as a calculated parameter).
pub const LOAD_INERTIA: &str = "load.I";
pub const LOAD_INERTIA_DESCRIPTION: &str = "Load moment of inertia 2 m_L r_L^2 / 5";
pub const MAX_STEPS: &str = "solver.maxSteps";
/// The parameter a master's fmi2SetupExperiment tolerance goes to (unless set explicitly).
pub const TOLERANCE: &str = "solver.tolerance";
pub const MODEL: &str = "model";
pub const CUBOID_ENERGY: &str = "cuboidEnergy";
pub const AIRSHIP_INTERNAL: &str = "ctrl.airshipInternal";
pub const CRANE_INTERNAL: &str = "ctrl.craneInternal";
pub const TENSION_METHOD: &str = "cdpm.method";
pub const HOIST_INTERNAL: &str = "hoist.internal";
pub const HOIST_TARGET: &str = "hoist.target";
pub const HOIST_SPEED: &str = "hoist.speed";
pub const CONTROL_LAW: &str = "ctrl.law";
pub const MOTION: &str = "motion";
pub const CTRL_FC_MAX: &str = "ctrl.fcMax";
pub const LOAD_MASS: &str = "load.m";

impl Param {
    /// The value as a number: a real, an integer, 0/1 for a Boolean, an enumeration's code.
    pub fn get_number(&self, p: &Params) -> f64 {
        match &self.kind {
            Kind::Real(r) => (r.get)(p),
            Kind::Integer(i) => (i.get)(p) as f64,
            Kind::Boolean(b) => f64::from(u8::from((b.get)(p))),
            Kind::Enumeration(e) => f64::from((e.get)(p)),
        }
    }

    /// Sets the value from a number (what [`Param::get_number`] gives); a whole number for an
    /// integer or an enumeration code, 0 or 1 for a Boolean. Domains of reals and integers are
    /// checked by [`Params::validate`]; an enumeration code that is not an item is refused here.
    pub fn set_number(&self, p: &mut Params, v: f64) -> Result<(), String> {
        let whole = || {
            (v.fract() == 0.0 && v.abs() < 9.0e15)
                .then_some(v as i64)
                .ok_or_else(|| format!("{}: {v} is not a whole number", self.name))
        };
        match &self.kind {
            Kind::Real(r) => (r.set)(p, v),
            Kind::Integer(i) => (i.set)(p, whole()?),
            Kind::Boolean(b) if v == 0.0 || v == 1.0 => (b.set)(p, v == 1.0),
            Kind::Boolean(_) => return Err(format!("{}: {v} is not 0 or 1", self.name)),
            Kind::Enumeration(e) => {
                let code = i32::try_from(whole()?).map_err(|e| e.to_string())?;
                (e.set)(p, code).map_err(|e| format!("{}: {e}", self.name))?
            }
        }
        Ok(())
    }

    /// What values the parameter takes, for help texts: "a, b or c", "true or false", ...
    pub fn accepted(&self) -> String {
        match &self.kind {
            Kind::Real(_) => self.unit.to_string(),
            Kind::Integer(i) if i.excluded.is_some() => format!("{} or {}", i.min, i.max),
            Kind::Integer(i) => format!("integer >= {}", i.min),
            Kind::Boolean(_) => "true or false".into(),
            Kind::Enumeration(e) => e.info.names(),
        }
    }

    /// Sets the value from text, as command lines and scenario files give it: a number, a
    /// whole number, true/false/1/0, or an enumeration item's name (or code).
    pub fn set_text(&self, p: &mut Params, text: &str) -> Result<(), String> {
        let text = text.trim();
        let bad = |what: &str| format!("parameter {}: '{text}' is not {what}", self.name);
        match &self.kind {
            Kind::Real(r) => (r.set)(p, text.parse().map_err(|_| bad("a number"))?),
            Kind::Integer(i) => (i.set)(p, text.parse().map_err(|_| bad("a whole number"))?),
            Kind::Boolean(b) => (b.set)(
                p,
                match text {
                    "true" | "1" => true,
                    "false" | "0" => false,
                    _ => return Err(bad("true or false")),
                },
            ),
            Kind::Enumeration(e) => {
                let code = e
                    .info
                    .code_of(text)
                    .or_else(|| text.parse().ok())
                    .ok_or_else(|| bad(&e.info.names()))?;
                (e.set)(p, code).map_err(|_| bad(&e.info.names()))?
            }
        }
        Ok(())
    }

    /// Checks the value against the row's domain.
    fn check(&self, p: &Params) -> Result<(), ModelError> {
        let refuse = |value: f64, reason: String| ModelError::Parameter {
            name: self.name,
            value,
            reason,
        };
        match &self.kind {
            Kind::Real(r) => {
                let value = (r.get)(p);
                r.domain
                    .check(value)
                    .map_err(|reason| refuse(value, reason))
            }
            Kind::Integer(i) => {
                let v = (i.get)(p);
                if v < i.min || v > i.max || Some(v) == i.excluded {
                    let reason = match i.excluded {
                        Some(_) => format!("must be {}", self.accepted()),
                        None if v > i.max => format!("must be at most {}", i.max),
                        None => format!("must be at least {}", i.min),
                    };
                    Err(refuse(v as f64, reason))
                } else {
                    Ok(())
                }
            }
            Kind::Boolean(_) | Kind::Enumeration(_) => Ok(()),
        }
    }
}

impl Params {
    /// I_L: the explicit value if one was set, else 2 m_L r_L²/5 (docs/model-equations.md §2).
    pub fn load_inertia(&self) -> f64 {
        self.load_inertia
            .unwrap_or(0.4 * self.load_mass * self.load_radius * self.load_radius)
    }

    /// The internal drive's target: the one set, or `cable.length` (no motion).
    pub fn hoist_target(&self) -> f64 {
        self.hoist.target.unwrap_or(self.cable_length)
    }

    /// Sets a parameter by its public name from a number ([`Param::set_number`]).
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), String> {
        match param(name) {
            Some(p) => p.set_number(self, value),
            None if name == LOAD_INERTIA => {
                self.load_inertia = Some(value);
                Ok(())
            }
            None => Err(Params::unknown(name)),
        }
    }

    fn unknown(name: &str) -> String {
        format!(
            "unknown parameter '{name}' (known: {})",
            Params::names().collect::<Vec<_>>().join(", ")
        )
    }

    /// The same parameters with every PD gain zero and both forces external (zero unless an
    /// input sets them): the open loop (docs/model-equations.md §6, §7). Zero gains alone would
    /// still leave the stroke guard of the internal laws (docs/control.md §3).
    pub fn open_loop(mut self) -> Params {
        let c = &mut self.control;
        c.airship_internal = false;
        c.crane_internal = false;
        for gain in [
            &mut c.kp_a,
            &mut c.kv_a,
            &mut c.kp_theta,
            &mut c.kv_theta,
            &mut c.kp_delta,
            &mut c.kv_delta,
            &mut c.kp_c,
            &mut c.kv_c,
        ] {
            *gain = 0.0;
        }
        self
    }

    /// Sets any parameter by its public name from text, as command lines and scenario files
    /// give them ([`Param::set_text`]). Domains are checked later, by [`Params::validate`].
    pub fn set_text(&mut self, name: &str, text: &str) -> Result<(), String> {
        match param(name) {
            Some(p) => p.set_text(self, text),
            None if name == LOAD_INERTIA => {
                let v = text
                    .trim()
                    .parse()
                    .map_err(|_| format!("parameter {name}: '{}' is not a number", text.trim()))?;
                self.set(name, v)
            }
            None => Err(Params::unknown(name)),
        }
    }

    /// Every public parameter name: the table's, then load.I.
    pub fn names() -> impl Iterator<Item = &'static str> {
        PARAMS
            .iter()
            .map(|p| p.name)
            .chain(std::iter::once(LOAD_INERTIA))
    }

    /// Checks every parameter against its domain. The mass-matrix check needs the coefficients
    /// and is done by `Model::new`.
    pub fn validate(&self) -> Result<(), ModelError> {
        for p in PARAMS {
            p.check(self)?;
        }
        if let Some(value) = self.load_inertia {
            Positive
                .check(value)
                .map_err(|reason| ModelError::Parameter {
                    name: LOAD_INERTIA,
                    value,
                    reason,
                })?;
        }
        // The hoist's range holds the start length, and the cuboid's mass holds the cable
        // stored on its drum (docs/hoisting.md §1.3): m_C(t) = m_C − ρ (l − l0) stays > 0.
        let h = &self.hoist;
        if h.l_min > self.cable_length {
            return Err(ModelError::Parameter {
                name: "hoist.lMin",
                value: h.l_min,
                reason: format!("must be at most cable.length = {}", self.cable_length),
            });
        }
        if self.cable_rho * h.stored >= self.cuboid_mass {
            return Err(ModelError::Parameter {
                name: "cable.stored",
                value: h.stored,
                reason: format!(
                    "the stored cable's mass rho * cable.stored = {} kg must be less than \
                     cuboid.m = {} kg, which includes it",
                    self.cable_rho * h.stored,
                    self.cuboid_mass
                ),
            });
        }
        let c = &self.control;
        if c.mpc_step < c.period {
            return Err(ModelError::Parameter {
                name: "ctrl.mpcStep",
                value: c.mpc_step,
                reason: format!("must be at least ctrl.period = {} s", c.period),
            });
        }
        if let Err(reason) = self.crane.geometry.validate() {
            return Err(ModelError::Parameter {
                name: "cdpm.geometry",
                value: f64::NAN,
                reason,
            });
        }
        Ok(())
    }

    /// The hanging weight the crane carries: cuboid (with its drum), load and hanging cable.
    pub fn crane_weight(&self) -> f64 {
        (self.cuboid_mass + self.load_mass + self.cable_rho * self.cable_length) * self.g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names the code refers to by constant are rows of the table (a renamed row would
    /// otherwise leave an error message or a lookup naming nothing).
    #[test]
    fn named_constants_are_rows() {
        for name in [
            MAX_STEPS,
            TOLERANCE,
            MODEL,
            CUBOID_ENERGY,
            AIRSHIP_INTERNAL,
            CRANE_INTERNAL,
            TENSION_METHOD,
            HOIST_INTERNAL,
            HOIST_TARGET,
            HOIST_SPEED,
            CONTROL_LAW,
            MOTION,
            CTRL_FC_MAX,
            LOAD_MASS,
        ] {
            assert!(param(name).is_some(), "{name}");
        }
    }

    #[test]
    fn table_names_are_unique_and_round_trip() {
        let mut p = Params::default();
        for (i, row) in PARAMS.iter().enumerate() {
            assert!(
                PARAMS[..i].iter().all(|q| q.name != row.name),
                "{}",
                row.name
            );
            if let Kind::Real(r) = &row.kind {
                let v = (r.get)(&p) + 0.25;
                p.set(row.name, v).unwrap();
                assert_eq!((r.get)(&p), v, "{}", row.name);
            }
            // Every kind: the number it reads sets it back to the same.
            let n = row.get_number(&p);
            let mut q = p;
            row.set_number(&mut q, n).unwrap();
            assert_eq!(q, p, "{}", row.name);
        }
        // Each non-real kind takes a different value from a number and from its text.
        let mut q = Params::default();
        for (name, number, text) in [
            (MODEL, 2.0, "full"),
            (TENSION_METHOD, 3.0, "minimum_norm"),
            (CRANE_INTERNAL, 0.0, "false"),
            ("ctrl.sign", -1.0, "-1"),
            (MAX_STEPS, 7.0, "7"),
        ] {
            let row = param(name).unwrap();
            row.set_number(&mut q, number).unwrap();
            let mut r = Params::default();
            row.set_text(&mut r, text).unwrap();
            assert_eq!(row.get_number(&r), number, "{name}");
            assert_eq!(row.get_number(&q), number, "{name}");
        }
        assert_eq!(q.crane.method, Method::MinimumNorm);
        assert!(param(MODEL).unwrap().set_number(&mut q, 9.0).is_err());
        assert!(param(CRANE_INTERNAL)
            .unwrap()
            .set_number(&mut q, 0.5)
            .is_err());
        assert!(param(MAX_STEPS).unwrap().set_number(&mut q, 1.5).is_err());
        q.control.sign = 0.0;
        let e = q.validate().unwrap_err().to_string();
        assert!(e.contains("ctrl.sign") && e.contains("-1 or 1"), "{e}");
    }

    #[test]
    fn text_settings_reach_every_kind_of_parameter() {
        let mut p = Params::default();
        p.set_text(MODEL, "full").unwrap();
        p.set_text(CUBOID_ENERGY, "consistent").unwrap();
        p.set_text(AIRSHIP_INTERNAL, "false").unwrap();
        p.set_text(CRANE_INTERNAL, "0").unwrap();
        p.set_text(MAX_STEPS, "10").unwrap();
        p.set_text("cable.length", " 8 ").unwrap();
        p.set_text(LOAD_INERTIA, "3").unwrap();
        assert_eq!(p.variant, Variant::Full);
        assert_eq!(p.cuboid_energy, CuboidEnergy::Consistent);
        assert!(!p.control.airship_internal && !p.control.crane_internal);
        assert_eq!(
            (p.solver.max_steps, p.cable_length, p.load_inertia),
            (10, 8.0, Some(3.0))
        );
        for (name, text) in [
            (MODEL, "fast"),
            (CRANE_INTERNAL, "yes"),
            (MAX_STEPS, "1.5"),
            ("g", "x"),
            ("nope", "1"),
        ] {
            let err = p.set_text(name, text).unwrap_err();
            assert!(err.contains(name), "{err}");
        }
        assert_eq!(Params::names().count(), PARAMS.len() + 1);
        assert!(Params::names().any(|n| n == TENSION_METHOD));
    }

    #[test]
    fn load_inertia_follows_mass_and_radius_unless_set() {
        let mut p = Params::default();
        assert_eq!(p.load_inertia(), 4.0);
        p.load_mass = 120.0;
        assert!((p.load_inertia() - 12.0).abs() < 1e-12);
        p.set(LOAD_INERTIA, 7.0).unwrap();
        p.load_mass = 10.0;
        assert_eq!(p.load_inertia(), 7.0);
    }
}
