//! Integration tests of the `physics-bullet` backend in one binary: joint-space dynamics
//! (armature exactly), kinematics against the model, limits, contacts, history-free and
//! thread-independent stepping, and bad input. The reference scenes are `physics::conformance`'s.

mod common;
mod contacts;
mod determinism;
mod dynamics;
mod kinematics;
mod limits;
#[path = "../../../physics/tests/backend/materials.rs"]
mod materials;
mod robustness;
