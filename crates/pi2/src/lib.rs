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
//! ## Example
//! Four samples of a zero controller over two steps; the cost `(u − 1)²` favours the last
//! sample, whose control is closest to 1:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use faer::{col, mat, Mat};
//! use lingauss::{LinGaussPolicy, TrajectorySamples};
//! use pi2::{pi2_update, Pi2Params};
//!
//! // dX = dU = 1, T = 2: u ~ N(0, 1), states at 0 (so the feedforward controls are the u).
//! let t_len = 2;
//! let policy = LinGaussPolicy::new(
//!     vec![mat![[0.0]]; t_len],
//!     vec![col![0.0]; t_len],
//!     vec![mat![[1.0]]; t_len],
//! )?;
//! let controls = [-1.0, -0.3, 0.4, 0.9];
//! let xs = vec![Mat::<f64>::zeros(t_len, 1); 4];
//! let us = controls
//!     .iter()
//!     .map(|&u| Mat::from_fn(t_len, 1, |_, _| u))
//!     .collect();
//! let samples = TrajectorySamples::new(xs, us, None, None)?;
//! let costs = Mat::from_fn(4, t_len, |n, _| (controls[n] - 1.0).powi(2));
//!
//! // Default: temperature from the KL dual with ε = 1 nat, feedforward refit.
//! let up = pi2_update(&policy, &samples, costs.as_ref(), &Pi2Params::default())?;
//! for t in 0..t_len {
//!     let w = &up.weights[t];
//!     assert!(w.windows(2).all(|p| p[0] < p[1])); // lower cost, larger weight
//!     assert!((up.weights_kl[t] - 1.0).abs() < 1e-9); // the bound is active (log 4 > 1)
//!     assert!(up.policy.offset(t)[0] > 0.5); // the mean moves towards the best control
//! }
//! # Ok(())
//! # }
//! ```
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
