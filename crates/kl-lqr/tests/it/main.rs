//! Integration tests of the `kl-lqr` crate in one binary: conformance with the reference's
//! LQR-FLM searches, properties on random problems, the analytic Riccati limit and exact
//! identities, crafted inputs that must give typed results and finite policies, and the initial
//! controllers (golden cases, properties, bad input).

mod common;
mod golden_init;
mod golden_lqr;
mod init;
mod properties;
mod riccati;
mod robustness;
mod simd_levels;
