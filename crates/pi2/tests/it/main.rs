//! Integration tests of the `pi2` crate in one binary: conformance with the reference's PI²,
//! properties on random inputs, and crafted inputs that must give typed results and finite
//! policies.

mod common;
mod golden_pi2;
mod properties;
mod robustness;
