pub mod riccati;
