//! # pilqr — combining model-based and model-free updates (PILQR)
//!
//! Chebotar, Hausman, Zhang, Sukhatme, Schaal, Levine, *Combining Model-Based and Model-Free
//! Updates for Trajectory-Centric Reinforcement Learning*, ICML 2017. The cost of a trajectory
//! is split into the part a quadratic model under the fitted TVLG dynamics explains and the
//! residual it does not (§4.1–4.3):
//!
//! ```text
//! S_it = Σ_{t'≥t} c(x_it', u_it') = Ŝ_it + S̃_it,      Ŝ_it from the quadratic model ĉ (§4.3),
//! ```
//!
//! and the policy is improved by an LQR-FLM step on `ĉ` (per-step KL bounds `ε_t`, Eq. 1) followed
//! by a PI² step on the residual `S̃` with the temperature of the full-cost dual (Eq. 4–5,
//! Algorithm 1). The bounds `ε_t` follow the residual ratio (§4.4).
//!
//! * [`update`] — one PILQR update ([`pilqr_update`]) and its stages;
//! * [`step_adjust`] — the `res_percent` rule for the step multipliers of `ε_t`;
//! * [`driver`] — the iteration (fit dynamics, expand the cost, adjust `ε_t`, update) behind the
//!   [`TrajectoryOptimizer`] trait, implemented by [`Pilqr`], [`LqrFlm`] and [`Pi2Only`] — the
//!   paper's three-way comparison is one switch;
//! * [`synthetic`] — a seeded time-varying linear-Gaussian system to run them on.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod driver;
pub mod error;
pub mod step_adjust;
pub mod synthetic;
pub mod update;

pub use driver::{
    improvement_multiplier, DynamicsModel, IterationReport, LqrFlm, LqrFlmConfig, LqrFlmState,
    Pi2Only, Pi2OnlyState, Pilqr, PilqrConfig, PilqrState, PreviousIteration, SampleBatch,
    TrajectoryOptimizer,
};
pub use error::{PilqrError, Result};
pub use step_adjust::{adjust_step_mult, linspace, StepAdjustParams, StepAdjustment};
pub use update::{
    dual_temperatures, pilqr_update, residual_step, PilqrInput, PilqrParams, PilqrUpdate,
    ResidualTemperature,
};
