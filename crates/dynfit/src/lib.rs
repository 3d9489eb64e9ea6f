//! # dynfit — fitting time-varying linear-Gaussian dynamics `p(x_{t+1} | x_t, u_t)`
//!
//! Implements docs/reference.md §2 (the cbfinn/gps `DynamicsLR`, `DynamicsLRPrior`,
//! `DynamicsPriorGMM`, `utility/gmm.GMM`, `gauss_fit_joint_prior`, and the initial-state part of
//! `Algorithm._update_dynamics`), with the switches of §13 rows 6–10. The PILQR paper
//! (Chebotar et al. 2017, §4.1) fits "time-varying linear-Gaussian dynamics … with a GMM prior"
//! following Levine et al. 2016 (appendix A.3); this crate is that fit.
//!
//! ## Example
//! Plain regression recovers a known linear system from a few noise-free rollouts:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use dynfit::{fit_lr, FitParams};
//! use faer::{mat, Mat};
//! use lingauss::TrajectorySamples;
//! use rand::{Rng, SeedableRng};
//!
//! // x_{t+1} = A x_t + B u_t + c, dX = 2, dU = 1: Fm = [A B], fv = c.
//! let fm = mat![[1.0, 0.1, 0.0], [0.0, 0.9, 0.1]];
//! let c = [0.05, -0.02];
//! let (n, t_len) = (10, 5);
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! let (mut xs, mut us) = (Vec::new(), Vec::new());
//! for _ in 0..n {
//!     let mut x = Mat::<f64>::zeros(t_len, 2);
//!     let u = Mat::<f64>::from_fn(t_len, 1, |_, _| rng.random_range(-1.0..1.0));
//!     x[(0, 0)] = rng.random_range(-1.0..1.0);
//!     x[(0, 1)] = rng.random_range(-1.0..1.0);
//!     for t in 0..t_len - 1 {
//!         for i in 0..2 {
//!             let y = [x[(t, 0)], x[(t, 1)], u[(t, 0)]];
//!             x[(t + 1, i)] = (0..3).map(|j| fm[(i, j)] * y[j]).sum::<f64>() + c[i];
//!         }
//!     }
//!     xs.push(x);
//!     us.push(u);
//! }
//! let samples = TrajectorySamples::new(xs, us, None, None)?;
//!
//! let dynamics = fit_lr(&samples, &FitParams::default())?;
//! // Exact but for the small bias of the default regulariser (1e-6).
//! for t in 0..t_len - 1 {
//!     for i in 0..2 {
//!         assert!((dynamics.fv(t)[i] - c[i]).abs() < 1e-4);
//!         for j in 0..3 {
//!             assert!((dynamics.fm(t)[(i, j)] - fm[(i, j)]).abs() < 1e-4);
//!         }
//!     }
//! }
//! # Ok(())
//! # }
//! ```
//!
//! ## Shapes
//! `T` steps, `N` samples, state `dX`, action `dU`, `y = [x; u]` (`dX+dU`), joint points
//! `p = [x_t; u_t; x_{t+1}]` of dimension `D = 2dX + dU`.
//!
//! | quantity | shape |
//! |---|---|
//! | input samples ([`lingauss::TrajectorySamples`]) | `X[N][T×dX]`, `U[N][T×dU]` |
//! | output ([`lingauss::LinGaussDynamics`]) | `Fm[T][dX×(dX+dU)]`, `fv[T][dX]`, `dyn_covar[T][dX×dX]` (slice `T−1` zero), `x0mu[dX]`, `x0sigma[dX×dX]` |
//! | per-step prior ([`NiwPrior`]) | `μ0[D]`, `Φ[D×D]`, scalars `m`, `n0` (`D = dX` for the initial state) |
//! | GMM ([`Gmm`]) | `μ[K×D]`, `Σ[K][D×D]`, `log π[K]`, `N_gmm` |
//! | GMM data | `Npts × D`, `Npts = N_traj (T−1)`, sample-major rows `n (T−1) + t` |
//!
//! ## Equations
//! * **Plain regression** (§2.1, [`fit_lr`]). Per `t < T−1`: empirical mean `μ̂` and covariance
//!   `Ŝ` (ddof 0) of the `N` points; `Σ = Ŝ`; `Σ_yy += reg·11ᵀ` (rank one, the reference,
//!   [`Regularization::RankOne`]) or `reg·I` ([`Regularization::Diagonal`]);
//!   `Fm = (Σ_yy⁻¹ Σ_yx')ᵀ`, `fv = μ̂_x' − Fm μ̂_y`, `dyn_covar = Σ_x'x' − Fm Σ_yy Fmᵀ`.
//!   `N = 1` is an error; with `N ≤ dX+dU` the rank-one regulariser leaves `Σ_yy` singular,
//!   reported as [`DynFitError::Singular`]. With `reg·I` (`reg = λ > 0`) and `N ≤ dX+dU` the
//!   same fit is computed in its **sample form** ([`RegressionForm::Auto`]): with the centred
//!   data rows `X_c`, `Y_c` and `G = X_cX_cᵀ + NλI = L Lᵀ` (`N × N`), `Z = L⁻¹X_c`,
//!   `W = L⁻¹Y_c`, `Fm = WᵀZ` and `dyn_covar = λ WᵀW` (push-through identity; `regress` module).
//! * **NIW posterior** (§2.2 "Posterior", [`fit_posterior`]): as above with
//!   `Σ = (N Ŝ + Φ + (N m/(N+m)) (μ̂−μ0)(μ̂−μ0)ᵀ)/(N + n0)`; the mean stays `μ̂`.
//! * **Initial state** (§2.2, [`initial_state`]): `x0mu = mean X[:,0]`,
//!   `x0sigma = diag(max(var X[:,0], initial_state_var))`; with the prior `(μ0, Φ0, m0, n0)`,
//!   `x0sigma += Φ0 + (N m0/(N+m0)) d dᵀ/(N+n0)`, `d = x0mu − μ0` (reference, §13 row 10) or the
//!   proper posterior ([`X0Prior::Posterior`]).
//! * **GMM prior** (§2.2, [`DynamicsPriorGmm`], [`Gmm`]): window of the last `max_samples − 1`
//!   trajectories ([`Window`], §13 row 8); `K = max(2, min(max_clusters,
//!   ⌊Npts/min_samples_per_cluster⌋))`; initialisation by random (seeded) or injected
//!   assignment with `Σ_k = (1/K) Σ (y−μ_k)(y−μ_k)ᵀ + 2e-6 I`, re-initialised only if `K` changed;
//!   warm-started EM (≤ `max_iterations`, stop rule [`EmStop`], §13 row 9); inference
//!   `w_k = mean_n r_nk`, `μ0 = Σ w_k μ_k`, `Φ = Σ w_k (Σ_k + (μ_k−μ0)(μ_k−μ0)ᵀ)`, `m = 1`,
//!   `n0 = (N_gmm − 2 − D)/N_gmm`, then `m, n0 ×= strength`, `Φ ×= m` — the prior is worth about
//!   one sample (§13 row 7).
//!
//! ## Entry points
//! * [`fit_lr`] — plain regression; [`fit_posterior`] — posterior from given per-step priors;
//!   [`fit_with_prior`] — posterior from a [`DynamicsPriorGmm`]; [`initial_state`].
//! * [`DynamicsPriorGmm::update`] → [`EmInfo`]; [`DynamicsPriorGmm::eval`] /
//!   [`eval_samples`](DynamicsPriorGmm::eval_samples) / [`initial_state`](DynamicsPriorGmm::initial_state).
//! * Parameters: [`FitParams`], [`GmmPriorParams`], [`EmParams`] (reference defaults).
//!
//! All kernels are sequential with workspaces made once per call: faer (`Par::Seq`) for the
//! covariance form and the GMM, whose E-step whitens with explicit inverse Cholesky factors
//! (triangular products, see `gmm`), with the upper vector-register state cleared after faer
//! kernels before our own scalar loops; the sample form runs on `dense::gemm` and
//! `dense::small`, its per-step body compiled for the widest SIMD level available
//! (`dense::with_wide_simd`). Each step's output is validated as it is produced
//! ([`lingauss::DynamicsBuilder`]).
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![allow(non_snake_case)]

pub mod error;
pub mod params;

mod gmm;
mod niw;
mod prior;
mod regress;
mod util;

pub use error::{DynFitError, Result};
pub use gmm::{
    ClusterInit, EmInfo, EmStopReason, Gmm, GmmJson, INIT_SIGMA_REG, LOGMASS_FLOOR, MAX_INIT_DRAWS,
    MSTEP_SIGMA_REG, REBOOT_MASS,
};
pub use niw::{NiwPrior, NiwPriorJson};
pub use params::{
    EmParams, EmStop, FitParams, GmmPriorParams, RegressionForm, Regularization, Window, X0Prior,
};
pub use prior::{fit_with_prior, DynamicsPriorGmm, PriorStateJson};
pub use regress::{fit_lr, fit_posterior, initial_state};
pub use util::{PSD_TOL, SINGULAR_RATIO};
