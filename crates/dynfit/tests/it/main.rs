//! Integration tests of the `dynfit` crate in one binary: golden conformance of the plain
//! regression and of the GMM prior with the NIW posterior, properties and fixed-seed statistical
//! checks, and typed errors on bad input. Proptest keeps the failing cases it finds in
//! `tests/proptest-regressions/<module>.txt` (its place for a test binary with a `main.rs`).

mod bad_input;
mod common;
mod golden_gmm;
mod golden_lr;
mod properties;
mod threads;
