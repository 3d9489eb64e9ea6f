//! Integration tests of the `gps` crate in one binary: the gradient against finite
//! differences, Adam against a hand-computed trajectory, the loss against plain loops, training
//! on a fixed regression problem, the whitening, the reference's batching and weight
//! normalisation, determinism, the JSON round trip and the typed errors.

mod adam;
mod common;
mod data_handling;
mod driver;
mod gradient;
mod linearize;
mod loss;
mod mdgps;
mod mdgps_units;
mod persistence;
mod training;
