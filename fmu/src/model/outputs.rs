//! Everything the model reports at one instant, and [`OUTPUTS`], the one table of output names,
//! units and descriptions that CSV files, plots and the FMU use.

use super::actuation::Forces;
use super::dynamics::{Model, Vec4};
use super::simulation::State;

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
}

impl Outputs {
    pub fn new(model: &Model, t: f64, y: &State, dy: &State, forces: &Forces) -> Outputs {
        let x = Vec4::new(y[0], y[1], y[2], y[3]);
        let v = Vec4::new(y[4], y[5], y[6], y[7]);
        let p = model.momenta(&x, &v);
        let (load_x, load_z) = model.load_position(&x);
        let l = model.params().cable_length;
        Outputs {
            time: t,
            y: (*y).into(),
            acc: [dy[4], dy[5], dy[6], dy[7]],
            forces: *forces,
            kinetic: 0.5 * v.dot(&p),
            potential: model.potential(&x),
            p_a: p[0],
            p_c: p[1],
            load_x,
            load_z,
            tip: l * l * y[3],
        }
    }
}

/// One row of the output table.
pub struct OutputSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    pub get: fn(&Outputs) -> f64,
}

macro_rules! out {
    ($name:literal, $unit:literal, $desc:literal, $o:ident => $e:expr) => {
        OutputSpec {
            name: $name,
            unit: $unit,
            description: $desc,
            get: |$o| $e,
        }
    };
}

/// Every output, in the order of CSV columns.
pub const OUTPUTS: &[OutputSpec] = &[
    out!("airship.x", "m", "Airship position x_A", o => o.y[0]),
    out!("airship.v", "m/s", "Airship velocity", o => o.y[4]),
    out!("airship.a", "m/s2", "Airship acceleration", o => o.acc[0]),
    out!("cuboid.x", "m", "Cuboid position x_C relative to the airship", o => o.y[1]),
    out!("cuboid.v", "m/s", "Cuboid velocity relative to the airship", o => o.y[5]),
    out!("cuboid.a", "m/s2", "Cuboid acceleration relative to the airship", o => o.acc[1]),
    out!("cable.theta", "rad", "Cable swing angle from the downward vertical (positive: load towards +X)", o => o.y[2]),
    out!("cable.omega", "rad/s", "Cable swing rate", o => o.y[6]),
    out!("cable.alpha", "rad/s2", "Cable swing angular acceleration", o => o.acc[2]),
    out!("cable.delta", "1/m", "Cable deformation coordinate (tip deflection / l_c^2)", o => o.y[3]),
    out!("cable.deltaDot", "1/(m.s)", "Cable deformation rate", o => o.y[7]),
    out!("cable.deltaDdot", "1/(m.s2)", "Cable deformation acceleration", o => o.acc[3]),
    out!("cable.tip", "m", "Transverse tip deflection of the cable, l_c^2 delta", o => o.tip),
    out!("load.x", "m", "Absolute horizontal position of the load centre", o => o.load_x),
    out!("load.z", "m", "Height of the load centre relative to the suspension point", o => o.load_z),
    out!("force.FA", "N", "Airship thruster force F_A", o => o.forces.fa),
    out!("force.FC", "N", "Crane force F_C on the cuboid", o => o.forces.fc),
    out!("force.gust", "N", "Gust force on the airship (wavelet plus external)", o => o.forces.gust),
    out!("energy.T", "J", "Kinetic energy 1/2 X'^T M X'", o => o.kinetic),
    out!("energy.V", "J", "Potential energy (bending and gravity)", o => o.potential),
    out!("momentum.pA", "N.s", "Generalised momentum (M X')_1", o => o.p_a),
    out!("momentum.pC", "N.s", "Generalised momentum (M X')_2", o => o.p_c),
];

/// The output of that name, if any.
pub fn output(name: &str) -> Option<&'static OutputSpec> {
    OUTPUTS.iter().find(|o| o.name == name)
}
