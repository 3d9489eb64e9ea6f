//! The reference scenes and probes of `physics::conformance`, and the ODE world builder.
#![allow(dead_code)]

pub use physics::conformance::*;
use physics::{Engine, Scene};
use physics_ode::{OdeEngine, OdeWorld};

pub fn build(scene: &Scene) -> OdeWorld {
    OdeEngine::new().build(scene).expect("scene builds")
}

/// ODE has one solver: nothing to check (the Bullet tests assert no fallback here).
pub fn solver_is_exact(_: &OdeWorld, _: &str) {}
