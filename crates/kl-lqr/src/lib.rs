//! # kl-lqr — KL-constrained LQR (LQR-FLM)
//!
//! The model-based half of PILQR (Chebotar et al., ICML 2017, §3.1 and appendix 8.1; Levine &
//! Abbeel 2014): given TVLG dynamics `x_{t+1} ~ N(Fm_t [x_t; u_t] + fv_t, Σ_dyn,t)`, a quadratic
//! cost expansion `c_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y` over `y = [x; u]` and a reference TVLG
//! policy `p̄(u|x) = N(K̄_t x + k̄_t, Σ̄_t)`, find the TVLG policy `p` that minimises the expected
//! cost subject to a KL bound against `p̄`:
//!
//! * [`traj`] — one bound on the whole trajectory, `Σ_t E[KL_t] ≤ ε` (Levine & Abbeel 2014;
//!   the reference's default outside PILQR and for MDGPS), dual `η` by the reference's
//!   geometric bracket search;
//! * [`per_step`] — one bound per step, `E[KL_t] ≤ ε_t` (paper Eq. 1; what the paper calls
//!   LQR-FLM), duals `η_t` by exact per-step roots in backward sweeps (default) or by the
//!   reference's bracket + Adam search.
//!
//! The Lagrangian is minimised by the backward pass of [`backward`] (paper appendix 8.1):
//!
//! ```text
//! Q_t = C̃_t + Fm_tᵀ V_{t+1} Fm_t,   q_t = c̃_t + Fm_tᵀ (v_{t+1} + V_{t+1} fv_t),
//! Σ_t = M_t⁻¹,   K_t = −M_t⁻¹ G_t,   k_t = −M_t⁻¹ g_t,
//! trajectory level:  C̃ = (C + η·PKL)/(η + ν),  M = Q_uu,  G = Q_ux,  g = q_u,
//! per step:          C̃ = C,  M = Q_uu/η_t + Σ̄_t⁻¹,  G = Q_ux/η_t − Σ̄_t⁻¹K̄_t,  g = q_u/η_t − Σ̄_t⁻¹k̄_t,
//! ```
//!
//! (`PKL` the quadratic form of `−log p̄`); the KL per step, nats, is that of
//! [`lingauss::traj_distr_kl`] under the new policy's state marginal (or
//! [`lingauss::traj_distr_kl_alt`] under `p̄`'s, `use_prev_distr`).
//!
//! With no bound at all ([`Dual::Unconstrained`], [`unconstrained_lqr`]) the same pass is plain
//! LQR, `C̃ = C`, `M = Q_uu`: the initial controllers of [`init`] (`init_lqr`) run on it.
//!
//! ## Use
//! Build an [`LqrProblem`] (checks that shapes agree), bind it to a [`KlLqrWorkspace`] (every
//! buffer for one `(T, dX, dU)`, made once and reused across iterations through
//! [`KlLqrSolver::into_workspace`]) or make a [`KlLqrSolver::new`] with a workspace of its own,
//! and call [`KlLqrSolver::solve_trajectory`] or [`KlLqrSolver::solve_per_step`]. Each
//! returns a [`KlLqrSolution`]: the policy, `η` (the warm start for the next iteration) and the
//! `η` of the returned policy, the KL per step and in total, backward-pass counts, whether the
//! constraint was met, and the expected cost under the fitted model. [`KlLqrSolver::backward_pass`] runs one pass for a given `η`.
//!
//! ## Example
//! One LQR-FLM step on a scalar integrator with a quadratic cost, from a broad zero controller,
//! with a per-step KL bound of 0.1 nats:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use faer::{col, mat, Col};
//! use kl_lqr::{KlLqrSolver, LqrProblem, StepKlParams};
//! use lingauss::{estimate_cost, forward, LinGaussDynamics, LinGaussPolicy, QuadraticCost};
//!
//! // x_{t+1} = x_t + u_t + N(0, 0.01), x_0 ~ N(1, 0.01); c_t = ½ x² + 0.05 u²; p̄ = N(0, 1).
//! let t_len = 4;
//! let dynamics = LinGaussDynamics::new(
//!     vec![mat![[1.0, 1.0]]; t_len],
//!     vec![Col::zeros(1); t_len],
//!     vec![mat![[0.01]]; t_len],
//!     col![1.0],
//!     mat![[0.01]],
//! )?;
//! let cost = QuadraticCost::new(
//!     vec![0.0; t_len],
//!     vec![Col::zeros(2); t_len],
//!     vec![mat![[1.0, 0.0], [0.0, 0.1]]; t_len],
//! )?;
//! let prev = LinGaussPolicy::new(
//!     vec![mat![[0.0]]; t_len],
//!     vec![col![0.0]; t_len],
//!     vec![mat![[1.0]]; t_len],
//! )?;
//!
//! let mut solver = KlLqrSolver::new(LqrProblem::new(&dynamics, &cost, &prev)?);
//! let epsilon = vec![0.1; t_len];
//! let sol = solver.solve_per_step(&vec![1.0; t_len], &epsilon, &StepKlParams::default())?;
//! assert!(sol.converged);
//! for (kl, eps) in sol.kl_per_t.iter().zip(&epsilon) {
//!     assert!((kl - eps).abs() < 0.1 * eps); // each bound is met (and active)
//! }
//! // The step lowers the expected cost under the model.
//! let cost_prev: f64 = estimate_cost(&forward(&prev, &dynamics)?, &cost)?
//!     .iter()
//!     .sum();
//! assert!(sol.predicted_cost < cost_prev);
//! # Ok(())
//! # }
//! ```
//!
//! ## Robustness
//! Whenever `M_t` is not positive definite the reference searches raise `η` (at that step) by
//! `δ`, doubling from `del0` ([`PdRetryParams`]), and the fast per-step search moves that step's
//! root bracket up; as `η → ∞`, `M_t` tends to `Σ̄⁻¹` (per step) or
//! `Σ̄⁻¹`-dominated (trajectory level), which is positive definite. Past `eta_limit` the solve
//! fails with [`KlLqrError::NoPositiveDefiniteSolution`] naming the step and the smallest
//! eigenvalue; overflow gives [`KlLqrError::NonFinite`]. No NaN policy is ever returned.
//!
//! ## Reference quirks (docs/reference.md §13)
//! | row | reference | here |
//! |---|---|---|
//! | 11 | trajectory-level bracket, 10 % tolerance, returned η one step ahead on exhaustion | reproduced; `eta_of_returned_policy` exposed |
//! | 12 | per-step bracket (20) + Adam (200), last step frozen, η one step ahead | [`StepSearch::Reference`] reproduces it (`adam_last_step` option); [`StepSearch::Fast`] is the default |
//! | 13 | per-step non-PD increments accumulate (η₀ aliases η) | fixed; [`PdRetry::ReferenceAccumulate`] |
//! | 14 | per-step non-PD at t = 0 taken as success, NaN policy | fixed (retried); [`PdT0::Reference`] reports it as an error |
//! | 16 | scalar `kl_step` / numpy-scalar η crash | targets and η are explicit per-step slices |
//! | 17 | `update_in_bwd_pass = False` crash | dropped |
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod backward;
pub mod error;
pub mod init;
pub mod per_step;
pub mod problem;
mod search;
pub mod solution;
pub mod traj;

pub use backward::{
    unconstrained_lqr, Dual, KlLqrSolver, KlLqrWorkspace, PdRetry, PdRetryParams, PdT0,
};
pub use error::{KlLqrError, Result};
pub use init::{guess_dynamics, init_lqr, init_pd, ActuatedIndices, InitLqrParams, InitPdParams};
pub use per_step::{AdamParams, StepKlParams, StepSearch};
pub use problem::LqrProblem;
pub use solution::{KlLqrSolution, StepKlSolution, TraceEntry, TrajKlSolution};
pub use traj::TrajKlParams;
