//! Integration tests of the `physics-ode` backend in one binary: contacts, bit-reproducible
//! stepping, joint-space dynamics, kinematics and readings, joint limits, and bad input that
//! never reaches ODE. The small scenes they share are in `common`.

mod common;
mod contacts;
mod determinism;
mod dynamics;
mod kinematics;
mod limits;
#[path = "../../../physics/tests/backend/materials.rs"]
mod materials;
mod robustness;
