//! The constant coefficients of the discretised model (docs/model-equations.md §4), computed from the general
//! integral forms with the shape function Φ(z) = z², so that each line reads like the spec's table.

use super::params::{CuboidEnergy, Params};

/// a0 … a11, the stiffness and gravity terms and the damping of docs/model-equations.md §4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    pub a0: f64,
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub a5: f64,
    pub a6: f64,
    pub a7: f64,
    pub a8: f64,
    pub a9: f64,
    pub a10: f64,
    pub a11: f64,
    pub k_ff: f64,
    pub g_ff: f64,
    pub g_rf: f64,
    pub g_rr: f64,
    pub b44: f64,
    pub load_inertia: f64,
}

impl Coefficients {
    /// The coefficients at the start length `cable.length`.
    pub fn new(p: &Params) -> Coefficients {
        Coefficients::at_length(p, p.cable_length)
    }

    /// The coefficients at the hanging length l, with the cuboid's mass at that length,
    /// m_C(t) = m_C − ρ (l − l0): paying out moves the cable from the drum on the cuboid to the
    /// hanging part (docs/hoisting.md §1.3). At l = l0 this is exactly [`Coefficients::new`].
    pub fn at_length(p: &Params, l: f64) -> Coefficients {
        let (rho, m_l, r_l, g) = (p.cable_rho, p.load_mass, p.load_radius, p.g);
        let m_c = p.cuboid_mass - rho * (l - p.cable_length);
        let i_l = p.load_inertia();

        // Shape-function values and integrals for Φ = z² (docs/model-equations.md §4).
        let phi_l = l * l; // Φ(l)
        let dphi_l = 2.0 * l; // Φ'(l)
        let j1 = l.powi(3) / 3.0;
        let j2 = l.powi(5) / 5.0;
        let j3 = l.powi(4) / 4.0;
        let j4 = 4.0 * l.powi(3) / 3.0;
        let j5 = l.powi(4) / 3.0;
        let j6 = 4.0 * l.powi(5) / 15.0;
        let j7 = 4.0 * l;
        // Load combinations: P = Φ(l) + r_L Φ'(l), Q = J4 + r_L Φ'(l)².
        let pp = phi_l + r_l * dphi_l;
        let qq = j4 + r_l * dphi_l * dphi_l;

        // The cuboid rides on the airship only with the consistent convention (docs/model-equations.md §9).
        let m_c_abs = match p.cuboid_energy {
            CuboidEnergy::Paper => 0.0,
            CuboidEnergy::Consistent => m_c,
        };
        let k_ff = p.cable_e * p.cable_i * j7;
        Coefficients {
            a0: p.airship_mass + m_l + rho * l + m_c_abs,
            a1: m_c + m_l + rho * l,
            a2: 2.0 * (rho * l + m_l + m_c_abs),
            a3: i_l + m_l * (l + r_l).powi(2) + rho * l.powi(3) / 3.0,
            a4: rho * (j2 - j6) + m_l * pp * pp - m_l * (l + r_l) * qq,
            a5: 2.0 * (rho * j1 + m_l * pp),
            a6: -2.0 * (rho * j5 + m_l * qq),
            a7: 2.0 * rho * j3 + 2.0 * m_l * (l + r_l) * pp + 2.0 * i_l * dphi_l,
            a8: rho * l * l + 2.0 * m_l * (l + r_l),
            a9: -(rho * j5 + m_l * qq),
            a10: -2.0 * (rho * j1 + m_l * pp),
            a11: rho * j2 + i_l * dphi_l * dphi_l + m_l * pp * pp,
            k_ff,
            g_ff: g * (rho * j1 + m_l * pp),
            g_rf: g * (rho * j5 + m_l * qq),
            g_rr: -g * (rho * l * l / 2.0 + m_l * (l + r_l)),
            b44: p.damping * k_ff,
            load_inertia: i_l,
        }
    }

    /// (name, value) of every coefficient, in the order of docs/model-equations.md §4, for documents and tests.
    pub fn table(&self) -> [(&'static str, f64); 18] {
        [
            ("a0", self.a0),
            ("a1", self.a1),
            ("a2", self.a2),
            ("a3", self.a3),
            ("a4", self.a4),
            ("a5", self.a5),
            ("a6", self.a6),
            ("a7", self.a7),
            ("a8", self.a8),
            ("a9", self.a9),
            ("a10", self.a10),
            ("a11", self.a11),
            ("K_ff", self.k_ff),
            ("G_ff", self.g_ff),
            ("G_rf", self.g_rf),
            ("G_rr", self.g_rr),
            ("B44", self.b44),
            ("I_L", self.load_inertia),
        ]
    }
}
