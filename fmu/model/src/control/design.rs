//! LQR designs on the model's own linearisation (docs/control.md §4, §5): the gain at one hanging
//! length, and a schedule of gains over [lMin, l0 + s0] interpolated at the current length.

use nalgebra::{Complex, DMatrix, SMatrix};

use super::riccati::{self, RiccatiError};
use crate::dynamics::Model;
use crate::error::ModelError;
use crate::linear::{plant, Plant};

/// F_C = −k (y − y_d): one gain row in the order of the state.
pub type Gain = SMatrix<f64, 1, 8>;

/// The schedule's lengths are at most this far apart, m: the gains change by a few per cent
/// per metre (docs/control.md §5), so linear interpolation between them is within the
/// robustness margin of each design.
const GRID_STEP: f64 = 0.5;

/// The design model at hanging length l: the open loop in F_C with the airship on its law.
pub fn plant_at(model: &Model, l: f64) -> Result<Plant, ModelError> {
    plant(model, &model.coefficients_at(l), true).ok_or_else(|| design_error(l, "M0 is singular"))
}

fn design_error(l: f64, reason: impl std::fmt::Display) -> ModelError {
    ModelError::Control {
        reason: format!("no LQR design at cable length {l} m: {reason}"),
    }
}

/// Q = diag(ctrl.q…) and R = ctrl.r as matrices.
pub fn weights(model: &Model) -> (DMatrix<f64>, DMatrix<f64>) {
    let c = &model.params().control;
    (
        DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&c.q)),
        DMatrix::from_element(1, 1, c.r),
    )
}

/// An LQR design at one hanging length, with what it was made from: for tools that check it
/// against an independent solver (the `crane-design` command, docs/control.md §4).
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    pub l: f64,
    pub plant: Plant,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    /// The stabilising solution of AᵀP + PA − PBR⁻¹BᵀP + Q = 0.
    pub p: DMatrix<f64>,
    pub k: Gain,
}

impl Design {
    /// The closed loop's eigenvalues, eig(A − B K), sorted as [`crate::linear::sort_eigenvalues`].
    pub fn closed_loop(&self) -> Vec<Complex<f64>> {
        closed_loop(&self.plant, &self.k)
    }
}

/// eig(A − B K) of a plant under a gain.
pub fn closed_loop(plant: &Plant, k: &Gain) -> Vec<Complex<f64>> {
    let mut ev: Vec<Complex<f64>> = (plant.a - plant.b * k)
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    crate::linear::sort_eigenvalues(&mut ev);
    ev
}

/// The infinite-horizon LQR design at hanging length l (eq. 4.2): K = R⁻¹ Bᵀ P, P the
/// stabilising solution of the continuous algebraic Riccati equation.
pub fn design_at(model: &Model, l: f64) -> Result<Design, ModelError> {
    let plant = plant_at(model, l)?;
    let (q, r) = weights(model);
    let a = DMatrix::from_column_slice(8, 8, plant.a.as_slice());
    let b = DMatrix::from_column_slice(8, 1, plant.b.as_slice());
    let lqr = riccati::lqr(&a, &b, &q, &r).map_err(|e: RiccatiError| {
        let hint = if model.params().control.kp_a <= 0.0 {
            " (the design model needs the airship held by ctrl.kpA > 0: F_C cannot move the \
             system's centre of mass)"
        } else {
            ""
        };
        design_error(l, format!("{e}{hint}"))
    })?;
    Ok(Design {
        l,
        plant,
        q,
        r,
        k: Gain::from_row_slice(lqr.k.as_slice()),
        p: lqr.p,
    })
}

/// The LQR gain at hanging length l ([`design_at`]).
pub fn gain_at(model: &Model, l: f64) -> Result<Gain, ModelError> {
    Ok(design_at(model, l)?.k)
}

/// Gains designed at the lengths of a grid and interpolated linearly in l between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    lengths: Vec<f64>,
    gains: Vec<Gain>,
}

impl Schedule {
    /// One design, at l: the same gain at every length.
    pub fn fixed(model: &Model, l: f64) -> Result<Schedule, ModelError> {
        Ok(Schedule {
            lengths: vec![l],
            gains: vec![gain_at(model, l)?],
        })
    }

    /// Designs on an even grid over [l_min, l_max] at most [`GRID_STEP`] apart.
    pub fn over(model: &Model, l_min: f64, l_max: f64) -> Result<Schedule, ModelError> {
        let n = (((l_max - l_min) / GRID_STEP).ceil() as usize).max(1) + 1;
        let lengths: Vec<f64> = (0..n)
            .map(|i| l_min + (l_max - l_min) * i as f64 / (n - 1) as f64)
            .collect();
        let gains = lengths
            .iter()
            .map(|&l| gain_at(model, l))
            .collect::<Result<_, _>>()?;
        Ok(Schedule { lengths, gains })
    }

    /// The lengths designed at.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The gain at l: linear between the grid's neighbours, the end gains outside it.
    pub fn gain(&self, l: f64) -> Gain {
        let ls = &self.lengths;
        let i = ls.partition_point(|&x| x <= l);
        if i == 0 {
            return self.gains[0];
        }
        if i == ls.len() {
            return self.gains[ls.len() - 1];
        }
        let w = (l - ls[i - 1]) / (ls[i] - ls[i - 1]);
        self.gains[i - 1] * (1.0 - w) + self.gains[i] * w
    }
}
