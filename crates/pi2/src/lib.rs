//! # pi2 — PI² with a KL-bounded temperature for TVLG policies
//!
//! The model-free half of PILQR (Chebotar et al., ICML 2017, §3.2, Eq. 2–4; Theodorou et al.
//! 2010; the REPS-style temperature of Peters et al. 2010). For each time step `t` and the
//! cost-to-go `S_it = Σ_{t'≥t} c_{it'}` of `N` samples:
//!
//! ```text
//! p_it ∝ exp(−S_it / η_t)                                            (Eq. 3)
//! η_t = argmin_{η ≥ η_min}  η ε + η log (1/N) Σ_i exp(−S_it / η)      (Eq. 4)
//!      ⇔  KL(p_t ‖ uniform) = ε  (or η_min when the bound is inactive)
//! ```
//!
//! and the policy is refitted from the reweighted controls ([`update`]): the reference's
//! feedforward update (mean of the reweighted feedforward controls, `K` kept, damped
//! covariance; default) or the paper's weighted maximum-likelihood refit of `K`, `k`, `Σ`.
//!
//! * [`temperature`] — cost-to-go, log-sum-exp softmax weights, the exact dual root;
//! * [`update`] — [`pi2_update`] with [`Pi2Params`] (temperature rule, covariance update,
//!   control source, refit, singular-covariance retries).
//!
//! Everything is computed with the minimum cost-to-go subtracted (log-sum-exp), so costs of
//! 1e6 and temperatures of 1e-3 neither overflow nor underflow to NaN.
//!
//! ## Reference quirks (docs/reference.md §13)
//! | row | reference | here |
//! |---|---|---|
//! | 15 | singular-covariance retry loses the increment in dual mode, can spin | increment kept, bounded, typed error; [`RetryRule::Reference`] (still bounded) |
//! | 21 | damped covariance, `K` unchanged, feedforward samples | default; [`CovarianceUpdate::WeightedMl`], [`Refit::WeightedMl`] options |
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod error;
pub mod temperature;
pub mod update;

pub use error::{Pi2Error, Result};
pub use temperature::{softmax_weights, solve_temperature, Temperature};
pub use update::{
    pi2_update, well_conditioned, ControlSource, CovarianceUpdate, Pi2Params, Pi2Update, Refit,
    RetryRule, TemperatureRule, PIVOT_RATIO,
};
