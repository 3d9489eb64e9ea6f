//! # lingauss — the linear-Gaussian core of pilqr
//!
//! Shared types and Gaussian machinery for trajectory-centric reinforcement learning
//! (PILQR, Chebotar et al., ICML 2017; LQR-FLM, Levine & Abbeel 2014). Every type has a
//! validated constructor (shape, finiteness, symmetry, positive-definiteness) and a serde
//! JSON form with the reference implementation's field names and layouts.
//!
//! ## Example
//! The forward pass of a feedback policy on a scalar integrator, and the KL of a shifted copy:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use faer::{col, mat, Col};
//! use lingauss::{forward, traj_distr_kl, LinGaussDynamics, LinGaussPolicy};
//!
//! // x_{t+1} = x_t + u_t + N(0, 0.01) over T = 3 steps (Fm = [A B]), x_0 ~ N(1, 0.01).
//! let t_len = 3;
//! let dynamics = LinGaussDynamics::new(
//!     vec![mat![[1.0, 1.0]]; t_len],
//!     vec![Col::zeros(1); t_len],
//!     vec![mat![[0.01]]; t_len],
//!     col![1.0],
//!     mat![[0.01]],
//! )?;
//! // u_t ~ N(−0.5 x_t + k, 0.04): the mean state halves every step.
//! let policy = |k: f64| {
//!     LinGaussPolicy::new(
//!         vec![mat![[-0.5]]; t_len],
//!         vec![col![k]; t_len],
//!         vec![mat![[0.04]]; t_len],
//!     )
//! };
//! let (prev, new) = (policy(0.0)?, policy(0.2)?);
//! let marginal = forward(&prev, &dynamics)?;
//! assert!((marginal.mu_x(2)[0] - 0.25).abs() < 1e-12);
//! // Σ_x,1 = (1 − 0.5)²·0.01 + 0.04 + 0.01 (state, action and process noise).
//! assert!((marginal.sigma_x(1)[(0, 0)] - 0.0525).abs() < 1e-12);
//!
//! // Offsets 0.2 apart under equal covariances 0.04: KL_t = 0.2² / (2·0.04) = 0.5 nats.
//! let kl = traj_distr_kl(&forward(&new, &dynamics)?, &new, &prev)?;
//! assert!(kl.per_t.iter().all(|k| (k - 0.5).abs() < 1e-9));
//! assert!((kl.total - 1.5).abs() < 1e-9);
//! # Ok(())
//! # }
//! ```
//!
//! ## Types
//! * [`LinGaussPolicy`] — TVLG policy `u_t ~ N(K_t x_t + k_t, Σ_t)`; `Σ_t = cholᵀ chol` with the
//!   **upper** Cholesky factor; actions from stored noise `u = K x + k + cholᵀ ε` (paper Eq. 7).
//! * [`LinGaussDynamics`] — `x_{t+1} ~ N(Fm_t [x_t; u_t] + fv_t, Σ_dyn,t)`, `x_0 ~ N(x0mu, x0sigma)`.
//! * [`TrajectorySamples`] — `X[N][T][dX]`, `U[N][T][dU]`, stored noise `ε[N][T][dU]`, costs `cs[N][T]`.
//! * [`CostDerivatives`] and [`QuadraticCost`] — per-sample cost derivatives and the
//!   quadratic expansion `c_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y`, `y = [x; u]`.
//!
//! ## Gaussian machinery
//! Shapes: `T` steps, `N` samples, state `dX`, action `dU`, `y = [x; u]` (`dX+dU`).
//!
//! | module | implements | inputs → outputs |
//! |---|---|---|
//! | [`replay`] | paper Eq. 7 with stored noise: `u_t = K_t x_t + k_t + cholᵀ ε_t` at the samples' own states, and the feedforward replay `k_t + cholᵀ ε_t` (docs/reference.md §0, §6) | samples, policy → `N × [T×dU]` |
//! | [`forward`](mod@forward) | forward pass `μ_t`, `Σ_t` of the state–action marginal (docs/reference.md §3) | policy, dynamics → [`TrajDistribution`] `mu[T][dX+dU]`, `sigma[T][(dX+dU)²]` |
//! | [`kl`] | `traj_distr_kl` (quadratic forms M, v, c under the new marginal) and `traj_distr_kl_alt` (closed form under any state marginal), nats, clamped at 0 per step (docs/reference.md §3) | marginal, new, prev → [`KlDivergence`] `per_t[T]`, total |
//! | [`cost_estimate`] | Laplace cost `cc + ½tr(ΣCm) + ½μᵀCmμ + μᵀcv`; the PILQR model ĉ by noise replay through the mean dynamics from `x0mu` (or each sample's `x0`, [`CHatStart`]) (docs/reference.md §3, §13 row 22) | marginal, cost → `[T]`; samples, policy, dynamics, cost → `mu_all[N][T×(dX+dU)]`, `ĉ[N×T]` |
//! | [`expansion`] | the cost model `cc, cv, Cm` re-expanded about the origin from per-sample derivatives, averaged over samples, and `cs` (docs/reference.md §1) | samples, `N` [`CostDerivatives`] → [`QuadraticCost`], `cs[N×T]` |
//! | `strategies` | (feature `proptest-strategies`) proptest strategies for SPD matrices, policies, dynamics, samples and costs | sizes → strategies |
//!
//! The per-step products and factorisations run on the `dense` crate's kernels. The per-step
//! loops (forward pass, KLs, cost estimates) allocate once per call; the
//! `_in_place` forms with [`ForwardWorkspace`] / [`KlWorkspace`] do not allocate at all.
//!
//! ## JSON forms
//! Arrays are nested lists in C order. Policies, dynamics and cost expansions are time-major;
//! samples are sample-major, then time:
//!
//! | type | fields |
//! |---|---|
//! | policy | `K[T][dU][dX]`, `k[T][dU]`, `pol_covar[T][dU][dU]`, optional `chol_pol_covar` (upper), `inv_pol_covar` |
//! | dynamics | `Fm[T][dX][dX+dU]`, `fv[T][dX]`, `dyn_covar[T][dX][dX]`, `x0mu[dX]`, `x0sigma[dX][dX]` |
//! | samples | `X[N][T][dX]`, `U[N][T][dU]`, optional `noise[N][T][dU]`, optional `cs[N][T]` |
//! | cost derivatives | `l[T]`, `lx[T][dX]`, `lu[T][dU]`, `lxx[T][dX][dX]`, `luu[T][dU][dU]`, `lux[T][dU][dX]` |
//! | quadratic cost | `cc[T]`, `cv[T][dX+dU]`, `Cm[T][dX+dU][dX+dU]` |
//! | stacked cost derivatives | `l[N][T]`, `lx[N][T][dX]`, … (as the golden files store them) |
//! | trajectory distribution | `dX`, `mu[T][dX+dU]`, `sigma[T][dX+dU][dX+dU]` |
//!
//! Unknown fields are rejected; every validation failure names the field and its index. Read
//! files with [`json::from_str`] / [`json::from_reader`]: their errors also carry the path of a
//! malformed entry (`K[1][0][2]`), and numbers read back bit-for-bit.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod cost_estimate;
pub mod error;
pub mod expansion;
pub mod fidelity;
pub mod forward;
pub mod json;
pub mod kl;
pub mod linalg;
pub mod replay;
#[cfg(feature = "proptest-strategies")]
pub mod strategies;

mod dynamics;
mod policy;
mod quadcost;
mod samples;

pub use cost_estimate::{
    approximated_cost, estimate_cost, estimate_cost_of, ApproximatedCost, CHatStart,
};
pub use dynamics::{DynamicsBuilder, DynamicsJson, LinGaussDynamics};
pub use error::{LinGaussError, Result};
pub use expansion::{expand_cost, CostExpansion, StackedCostDerivativesJson};
pub use fidelity::Fidelity;
pub use forward::{forward, forward_in_place, ForwardWorkspace, TrajDistribution};
pub use kl::{
    traj_distr_kl, traj_distr_kl_alt, traj_distr_kl_alt_in_place, traj_distr_kl_alt_step,
    traj_distr_kl_in_place, traj_distr_kl_step, KlDivergence, KlWorkspace,
};
pub use policy::{LinGaussPolicy, PolicyJson, PolicyStepMut, CONSISTENCY_TOL};
pub use quadcost::{CostDerivatives, CostDerivativesJson, QuadraticCost, QuadraticCostJson};
pub use replay::{feedforward_controls, replay_controls};
pub use samples::{SamplesJson, TrajectorySamples};
