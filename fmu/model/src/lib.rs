//! The planar airship – cuboid – flexible cable – load model of Guesmi, Azouz and Neji (2023),
//! as specified, with the paper's typos resolved, in docs/model-equations.md. Nothing here knows of FMI.
//!
//! - [`params`]: every parameter with its default, domain and public name;
//! - [`coefficients`]: the constants a0 … a11, K_ff, G_ff, G_rf, G_rr, B44 (§4);
//! - [`dynamics`]: M(X), C(X, Ẋ), Q(X), B, energies and momenta (§5);
//! - [`hoist`]: the hoist drive, l(t) as exact piecewise polynomials (docs/hoisting.md §3);
//! - [`hoisting`]: what a varying l adds: H, the drive force, energies (docs/hoisting.md §4–§5);
//! - [`actuation`]: the PD stabiliser, external forces and the Ricker gust (§5.4);
//! - [`simulation`]: state, clock and the adaptive Dormand–Prince 5(4) stepper (docs/solver.md);
//! - [`dopri`]: that stepper's tableau, shared with the spatial model's fixed step;
//! - [`outputs`]: what is reported at each instant;
//! - [`statistics`]: running extrema, settling time and worst tensions of a run (`stats.*`);
//! - [`linear`]: the linearisation at the origin (§6);
//! - [`spatial`]: the 3-D model: x and y motion, swing in θ and φ, bending in δ1, δ2 (docs/spatial.md);
//! - [`dual`], [`tangent`]: exact directional derivatives and Jacobians of the right-hand side and the
//!   smooth outputs by forward-mode automatic differentiation (docs/derivatives.md);
//! - [`control`]: the stabilisers: laws, limits, LQR and MPC design (docs/control.md).

pub mod actuation;
pub mod cdpm;
pub mod coefficients;
pub mod control;
pub mod dopri;
pub mod dual;
pub mod dynamics;
pub mod enumeration;
pub mod error;
pub mod hoist;
pub mod hoisting;
pub mod linear;
pub mod outputs;
pub mod params;
pub mod simulation;
pub mod spatial;
pub mod statistics;
pub mod tangent;

pub use actuation::{Forces, Inputs};
pub use coefficients::Coefficients;
pub use dynamics::Model;
pub use enumeration::{EnumInfo, Enumerated};
pub use error::ModelError;
pub use outputs::{all_outputs, needs_crane, Outputs, OUTPUTS};
pub use params::{CuboidEnergy, Motion, Param, Params, Variant, PARAMS};
pub use simulation::{Clock, Simulation, SolverStats, State};
pub use statistics::Statistics;
pub use tangent::{Direction, Tangent};
