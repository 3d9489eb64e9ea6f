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
//!
//! ## Example
//! A few PILQR iterations on the [`synthetic`] point mass with a smooth cost: every batch of
//! samples comes from the current controller, and the mean sampled cost falls.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use cost::eval_samples;
//! use dynfit::ClusterInit;
//! use pilqr::synthetic::{point_mass, point_mass_initial_policy, smooth_cost};
//! use pilqr::{DynamicsModel, Pilqr, PilqrConfig, SampleBatch, TrajectoryOptimizer};
//!
//! let (t_len, n) = (10, 20);
//! let (system, cost) = (point_mass(t_len, 0.2), smooth_cost());
//! let initial = point_mass_initial_policy(t_len, 0.5)?;
//! let mut alg = Pilqr::new(initial, DynamicsModel::Lr, PilqrConfig::for_horizon(t_len));
//! let mut reports = Vec::new();
//! for it in 0..6 {
//!     let samples = system.rollout(alg.policy(), n, it)?; // seeded
//!     let derivs = eval_samples(&cost, &samples)?;
//!     let batch = SampleBatch {
//!         samples: &samples,
//!         derivs: &derivs,
//!     };
//!     reports.push(alg.iterate(&batch, &ClusterInit::Seeded(it))?);
//! }
//! // The last batch (after five updates) costs well under half of the first.
//! assert!(reports[5].sampled_cost_mean < 0.5 * reports[0].sampled_cost_mean);
//! // The quadratic model explains a smooth cost: the residual ratio stays small.
//! for r in &reports[1..] {
//!     assert!(r.residual_ratio.is_some_and(|q| q < 0.1));
//! }
//! # Ok(())
//! # }
//! ```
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
    dual_temperatures, pilqr_update, pilqr_update_against, residual_step, PilqrInput, PilqrParams,
    PilqrUpdate, ResidualTemperature,
};
