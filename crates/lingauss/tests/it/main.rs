//! Integration tests of the `lingauss` crate in one binary: golden conformance (forward pass,
//! KL, cost models), properties of the Gaussian machinery, the forward pass against Monte-Carlo
//! rollouts, and typed errors on bad input.

mod bad_input;
mod golden_fwd_kl;
mod monte_carlo;
mod properties;
