//! # cost — loss shapes and cost terms for trajectory-centric RL
//!
//! Costs `Σ_t ℓ_t(x_t, u_t)` with analytic first and second derivatives per time step, as
//! the trajectory optimisers of pilqr (LQR-FLM, PI², PILQR) consume them through
//! [`lingauss::CostDerivatives`]. This restates the reference's `algorithm/cost/`
//! (docs/reference.md §1) and the PILQR paper's appendix 8.3 (Chebotar et al., ICML 2017).
//!
//! ## Example
//! A state term with the sqrt loss of paper Eq. 8 plus an action term, evaluated along one
//! trajectory; its value, its action gradient and its state gradient (against a central
//! difference) are checked:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use cost::{CostAction, CostFunction, CostState, CostSum, Loss, Ramp, WeightedCost};
//! use faer::mat;
//!
//! // ℓ_t = ½‖x_t − (1, 0)‖² + √(0.01 + ‖x_t − (1, 0)‖²) + ½·0.1 u_t².
//! let state = CostState {
//!     indices: None,
//!     target: vec![1.0, 0.0],
//!     wp: vec![1.0, 1.0],
//!     ramp: Ramp::Constant,
//!     wp_final_multiplier: 1.0,
//!     loss: Loss::l1l2(1.0, 1.0, 1e-2),
//! };
//! let action = CostAction { wu: vec![0.1] };
//! let cost = CostSum {
//!     terms: vec![
//!         WeightedCost {
//!             weight: 1.0,
//!             cost: state.into(),
//!         },
//!         WeightedCost {
//!             weight: 1.0,
//!             cost: action.into(),
//!         },
//!     ],
//! };
//!
//! let x = mat![[0.0, 0.0], [0.5, 0.2], [0.9, 0.1]]; // T = 3 states, dX = 2
//! let u = mat![[1.0], [0.5], [0.1]]; // dU = 1
//! let d = cost.eval(x.as_ref(), u.as_ref())?;
//! // t = 0: residual (−1, 0), so ℓ_0 = ½ + √1.01 + 0.05, and ∂ℓ_0/∂u = 0.1·u_0.
//! assert!((d.l()[0] - (0.5 + 1.01_f64.sqrt() + 0.05)).abs() < 1e-12);
//! assert!((d.lu(0)[0] - 0.1).abs() < 1e-15);
//! // ∂ℓ_1/∂x_1 against a central difference.
//! let h = 1e-6;
//! for j in 0..2 {
//!     let (mut xp, mut xm) = (x.clone(), x.clone());
//!     xp[(1, j)] += h;
//!     xm[(1, j)] -= h;
//!     let lp = cost.eval(xp.as_ref(), u.as_ref())?.l()[1];
//!     let lm = cost.eval(xm.as_ref(), u.as_ref())?.l()[1];
//!     assert!((d.lx(1)[j] - (lp - lm) / (2.0 * h)).abs() < 1e-6);
//! }
//! # Ok(())
//! # }
//! ```
//!
//! ## Loss shapes ([`loss`], docs/reference.md §1, paper Eq. 8)
//! On a residual `d ∈ ℝ^Dd` with weights `wp ∈ ℝ^Dd` (≥ 0), `q = alpha + Σ_i (wp_i d_i)²`:
//!
//! * sqrt ([`LossShape::L1L2`], the reference's `evall1l2term`):
//!   `ℓ = ½ l2 Σ_i wp_i d_i² + l1 √q`;
//! * log ([`LossShape::LogL2`], `evallogl2term`): `ℓ = ½ l2 Σ_i wp_i d_i² + ½ l1 log q`.
//!
//! `wp` appears linearly in the l2 part and squared in the l1 part: that is the reference's
//! definition and is reproduced (docs/reference.md §13 row 3). Paper Eq. 8,
//! `ℓ(z) = ½ α ‖z‖² + β √(γ + ‖z‖²)`, is the sqrt shape with `wp = 1` and
//! `l2 ↔ α`, `l1 ↔ β`, `alpha ↔ γ`.
//!
//! With `s = wp ⊙ wp ⊙ d`: `∂ℓ/∂d = l2 wp ⊙ d + l1 g s` and
//! `∂²ℓ/∂d² = diag(l2 wp + l1 g wp²) − l1 c s sᵀ`, where `g = q^{-1/2}`, `c = q^{-3/2}` (sqrt)
//! and `g = 1/q`, `c = 2/q²` (log). The reference's log Hessian has `c = 1/q²`
//! (docs/reference.md §13 row 4); [`LogHessian::Exact`] is the default and
//! [`LogHessian::Reference`] reproduces the reference. Through a residual `d(x)` with
//! Jacobian `Jd` (`Dd × Dx`) and second derivatives `Jdd` (`Dd × Dx × Dx`):
//! `lx = Jdᵀ ∂ℓ/∂d`, `lxx = Jdᵀ (∂²ℓ/∂d²) Jd + ½ Σ_i (∂ℓ/∂d_i)(Jdd_i + Jdd_iᵀ)`.
//! Trajectory form: [`evall1l2term`] / [`evallogl2term`] / [`Loss::eval_trajectory`] take
//! `wp`, `d` as `T × Dd`, `Jd` as `T` matrices `Dd × Dx`, `Jdd` as `T × Dd` matrices
//! `Dx × Dx`, and return [`LossDerivatives`] `l[T]`, `lx` `T × Dx`, `lxx[T]` `Dx × Dx`.
//! [`Loss::eval_step`] is the allocation-free per-step kernel.
//!
//! ## Ramps ([`ramp`])
//! [`ramp_multiplier`]`(ramp, T, wp_final_multiplier)` → `[T]`: constant 1, linear
//! `(t+1)/T`, quadratic `((t+1)/T)²`, final-only `[t = T−1]`; the last entry is then
//! multiplied by `wp_final_multiplier`. f64 (the reference uses float32; ≤ 2e-7 relative).
//!
//! ## Cost terms ([`terms`])
//! Input of every term: one trajectory, `X` `T × dX` (row t = `x_t`) and `U` `T × dU`.
//! Output ([`CostFunction::eval`]): [`lingauss::CostDerivatives`] with `l[T]`, `lx[T][dX]`,
//! `lu[T][dU]`, `lxx[T][dX×dX]`, `luu[T][dU×dU]`, `lux[T][dU×dX]`.
//!
//! | term | `ℓ_t` |
//! |---|---|
//! | [`CostAction`] | `½ Σ_j wu_j u_j²` |
//! | [`CostState`] | `loss(wp·r_t; x_t[idx] − target)` (reference `CostState`, `r_t` the ramp) |
//! | [`CostWaypoint`] | as `CostState` with a target piecewise linear in t between knots |
//! | [`CostLinearWaypoints`] | `loss(A_k x_t)` with unit weights, `A_k` a sparse linear map per time segment `k` (reference `CostLinWP`) |
//! | [`CostBilinear`] | `u_tᵀ S_t (x_t − target)`, `S` `[T][dU][dX]` |
//! | [`CostTimeWeighted`] | `r_t · ℓ'_t` for an inner term and a ramp |
//! | [`CostSum`] | `Σ_k w_k ℓ^k_t` (reference `CostSum`); [`WeightedSum`] the same over any term type |
//! | [`CostBinaryRegion`] | `inside_cost` if `‖x_t[idx] − target‖₁ ≤ max_distance`, else `outside_cost`; zero derivatives (reference `CostBinaryRegion`) |
//!
//! [`CostConfig`] is the serde-tagged union of all terms (unknown fields rejected), so a task
//! or a config file can describe a cost; [`eval_samples`] evaluates a cost on every sample of
//! a [`lingauss::TrajectorySamples`] (`N` results) and [`sampled_costs`] stacks their values
//! into `cs[N × T]`. [`SyntheticCostParams`] reads the golden files' `cost_params`.
//!
//! ## Errors
//! Every failure is a [`CostError`] naming the field and, where relevant, the time step and
//! index: shape mismatches, NaN/Inf, out-of-range indices, negative weights, `alpha ≤ 0`.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod error;
pub mod linear_waypoints;
pub mod loss;
pub mod ramp;
pub mod terms;

pub use error::{CostError, Result};
pub use linear_waypoints::{CostLinearWaypoints, WaypointSegment};
pub use loss::{
    evall1l2term, evallogl2term, LogHessian, Loss, LossDerivatives, LossShape, LossWorkspace,
};
pub use ramp::{ramp_multiplier, Ramp};
pub use terms::{
    check_trajectory, eval_samples, sampled_costs, CostAccumulator, CostAction, CostBilinear,
    CostBinaryRegion, CostConfig, CostFunction, CostState, CostSum, CostTimeWeighted, CostWaypoint,
    StepMut, SyntheticCostParams, Waypoint, WeightedCost, WeightedSum,
};
