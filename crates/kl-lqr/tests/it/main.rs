//! Integration tests of the `kl-lqr` crate in one binary: conformance with the reference's
//! LQR-FLM searches, properties on random problems, the analytic Riccati limit and exact
//! identities, and crafted inputs that must give typed results and finite policies.

mod common;
mod golden_lqr;
mod properties;
mod riccati;
mod robustness;
mod simd_levels;
