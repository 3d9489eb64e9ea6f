//! # lingauss — the linear-Gaussian core of pilqr
//!
//! Shared types and Gaussian machinery for trajectory-centric reinforcement learning
//! (PILQR, Chebotar et al., ICML 2017; LQR-FLM, Levine & Abbeel 2014). Every type has a
//! validated constructor (shape, finiteness, symmetry, positive-definiteness) and a serde
//! JSON form with the reference implementation's field names and layouts.
//!
//! ## Types
//! * [`LinGaussPolicy`] — TVLG policy `u_t ~ N(K_t x_t + k_t, Σ_t)`; `Σ_t = cholᵀ chol` with the
//!   **upper** Cholesky factor; actions from stored noise `u = K x + k + cholᵀ ε` (paper Eq. 7).
//! * [`LinGaussDynamics`] — `x_{t+1} ~ N(Fm_t [x_t; u_t] + fv_t, Σ_dyn,t)`, `x_0 ~ N(x0mu, x0sigma)`.
//! * [`TrajectorySamples`] — `X[N][T][dX]`, `U[N][T][dU]`, stored noise `ε[N][T][dU]`, costs `cs[N][T]`.
//! * [`CostDerivatives`] and [`QuadraticCost`] — per-sample cost derivatives and the
//!   quadratic expansion `c_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y`, `y = [x; u]`.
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
//!
//! Unknown fields are rejected; every validation failure names the field and its index.
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod error;
pub mod linalg;

mod dynamics;
mod policy;
mod quadcost;
mod samples;

pub use dynamics::{DynamicsJson, LinGaussDynamics};
pub use error::{LinGaussError, Result};
pub use policy::{LinGaussPolicy, PolicyJson, CONSISTENCY_TOL};
pub use quadcost::{CostDerivatives, CostDerivativesJson, QuadraticCost, QuadraticCostJson};
pub use samples::{SamplesJson, TrajectorySamples};
