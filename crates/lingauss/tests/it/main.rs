//! Integration tests of the `lingauss` crate in one binary: golden conformance (forward pass,
//! KL, cost models, initial controllers), properties of the Gaussian machinery and of the initial
//! controllers, the forward pass against Monte-Carlo rollouts, and typed errors on bad input.

mod bad_input;
mod golden_fwd_kl;
mod golden_init;
mod init;
mod monte_carlo;
mod properties;
