//! Integration tests of the `pilqr` crate in one binary: conformance of the update, the step
//! rule and two whole iterations with the reference, the paper's claims in miniature on the
//! synthetic point mass, bit-identical resume, and typed errors on bad input.

mod bad_input;
mod behaviour;
mod golden_pilqr;
mod golden_settings;
mod golden_two_iter;
mod resume;
