pub mod mpc;
pub mod riccati;
