//! The crane's stabilisers (docs/control.md): which law makes F_C, the crane's force and stroke
//! limits every internal law obeys, and the sampled laws' design and runtime.
//!
//! - [`limits`]: the force saturation and the stroke guard (§3);
//! - [`design`]: LQR gains at one length or scheduled over the hanging length (§4, §5);
//! - [`riccati`]: the algebraic Riccati equations and the zero-order-hold discretisation;
//! - [`mpc`]: the constrained model-predictive law (§6);
//! - [`stabiliser`]: the sampled law's state in time, zero-order hold and counters (§7).

pub mod design;
pub mod limits;
pub mod mpc;
pub mod riccati;
pub mod stabiliser;

use serde::{Deserialize, Serialize};

/// The law that makes F_C when the crane force is internal (`ctrl.law`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// The paper's PD law (eq. 29), evaluated continuously as the paper's equations have it.
    #[default]
    Pd,
    /// Infinite-horizon LQR on the linearisation at the start-up length.
    Lqr,
    /// LQR designed over a grid of hanging lengths and interpolated at the current one.
    LqrScheduled,
    /// Constrained model-predictive control on the linearisation at the current length.
    Mpc,
}

crate::enumeration!(Law, "ControlLaw", "Law of the crane force F_C (docs/control.md)", [
    Law::Pd => ("pd", 1, "The paper's PD law (eq. 29), continuous"),
    Law::Lqr => ("lqr", 2, "LQR at the start-up cable length, sampled at ctrl.period"),
    Law::LqrScheduled => ("lqr_scheduled", 3, "LQR scheduled over the hanging length, sampled at ctrl.period"),
    Law::Mpc => ("mpc", 4, "Constrained MPC at the current length, sampled at ctrl.period"),
]);

impl Law {
    /// Whether the law is sampled at `ctrl.period` and held (zero-order hold) between samples.
    pub fn is_sampled(self) -> bool {
        self != Law::Pd
    }
}
