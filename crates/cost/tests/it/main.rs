//! Integration tests of the `cost` crate: golden conformance (`costs.json`, the synthetic
//! cost of the golden problem files), finite differences over every term and both loss
//! shapes, configuration round trips and typed errors on bad input.

mod bad_input;
mod binary_region;
mod common;
mod config;
mod finite_diff;
mod golden_costs;
mod golden_synthetic;
mod linear_waypoints;
