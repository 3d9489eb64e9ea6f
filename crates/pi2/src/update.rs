//! The PI² policy update (paper §3.2; docs/reference.md §6, §13 rows 15 and 21).
//!
//! At every step `t`, with weights `p_i` from the temperature ([`crate::temperature`]):
//!
//! * **Feedforward refit** ([`Refit::Feedforward`], the reference, default): `K_t` is kept; the
//!   "samples" are the feedforward controls `f_it` — `u_it − K_t x_it` of the recorded actions
//!   ([`ControlSource::Sampled`]) or the replay `k_t + chol_tᵀ ε_it` of the stored noise through
//!   the given policy ([`ControlSource::Replayed`], PILQR's `use_lqr_actions`). New mean
//!   `k_t = Σ_i p_i f_it`, weighted covariance `C_t = Σ_i p_i (f_it − k_t)(f_it − k_t)ᵀ`.
//! * **Weighted maximum likelihood** ([`Refit::WeightedMl`], the paper's description): `[K_t k_t]`
//!   is the weighted least-squares fit of the recorded `u_it` on `[x_it; 1]` (ridge `λ` on the
//!   state block), `C_t` the weighted covariance of its residuals.
//!
//! The covariance is `C_t` ([`CovarianceUpdate::WeightedMl`]) or the damped scaling of the old
//! one that keeps its shape ([`CovarianceUpdate::Damped`], default damping 2):
//! `Σ_t = (tr(Σ_old⁻¹ C_t)/dU)^(1/damping) · Σ_old`.
//!
//! When the new `Σ_t` is singular (the weights collapse onto too few samples) the temperature at
//! that step is raised, `η_t ← η_t + δ_t` with `δ_t` doubling from `del0`, at most `max_retries`
//! times ([`RetryRule::Keep`]); the reference loses the increment in dual mode and can spin
//! forever ([`RetryRule::Reference`] reproduces that, still capped), then
//! [`Pi2Error::SingularCovariance`].

use dense::small::chol_lower_packed;
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, Side};
use lingauss::replay::check_samples_policy;
use lingauss::{feedforward_controls, LinGaussError, LinGaussPolicy, TrajectorySamples};
use serde::{Deserialize, Serialize};

use crate::error::{Pi2Error, Result};
use crate::temperature::{cost_to_go_into, softmax_weights, solve_temperature};

/// How the temperature of each step is chosen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TemperatureRule {
    /// From the KL dual with bound `kl_threshold` (nats; reference default 1.0).
    Dual {
        /// The KL bound `ε` of every step.
        kl_threshold: f64,
    },
    /// Fixed temperatures, one per step.
    Fixed(Vec<f64>),
}

/// The new covariance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum CovarianceUpdate {
    /// `(tr(Σ_old⁻¹ C)/dU)^(1/damping) · Σ_old` (reference default, damping 2.0).
    Damped {
        /// The damping exponent's inverse (> 0).
        damping: f64,
    },
    /// The weighted covariance `C` itself (the reference's damping `None`).
    WeightedMl,
}

impl CovarianceUpdate {
    /// The update the reference's `covariance_damping` hyperparameter names: a damping, or
    /// `None` for the weighted covariance itself.
    pub fn from_reference_damping(damping: Option<f64>) -> Self {
        match damping {
            Some(damping) => CovarianceUpdate::Damped { damping },
            None => CovarianceUpdate::WeightedMl,
        }
    }
}

/// The controls PI² reweights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ControlSource {
    /// The recorded actions minus the policy's feedback, `u_it − K_t x_it` (reference default).
    #[default]
    Sampled,
    /// The stored noise replayed through the given policy, `k_t + chol_tᵀ ε_it` (PILQR's
    /// `use_lqr_actions`: the given policy is the LQR-FLM result).
    Replayed,
}

/// Which policy parameters are refitted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Refit {
    /// `k_t` and `Σ_t` only; `K_t` kept (the reference).
    Feedforward,
    /// `K_t`, `k_t`, `Σ_t` by weighted maximum likelihood on the recorded `(x, u)` (the paper).
    WeightedMl {
        /// Ridge added to the weighted state moments (≥ 0; 1e-6 by default).
        regularization: f64,
    },
}

/// How a singular new covariance raises the temperature (docs/reference.md §13 row 15).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RetryRule {
    /// Keep the increment: `η_t ← η_t + δ_t` (the fix).
    #[default]
    Keep,
    /// The reference: in dual mode the temperature is re-solved and the increment lost.
    Reference,
}

/// Settings of a PI² update; the defaults are the reference's (`TRAJ_OPT_PI2`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pi2Params {
    /// Temperature rule (dual with ε = 1.0).
    pub temperature: TemperatureRule,
    /// Lower bound of the dual's temperature (1e-3).
    pub min_temperature: f64,
    /// New covariance (damped, 2.0).
    pub covariance: CovarianceUpdate,
    /// Controls reweighted (sampled).
    pub controls: ControlSource,
    /// Parameters refitted (feedforward).
    pub refit: Refit,
    /// First temperature increment on a singular covariance (1e-4).
    pub del0: f64,
    /// Increases at most, per step (50).
    pub max_retries: usize,
    /// How increments combine.
    pub retry: RetryRule,
}

impl Pi2Params {
    /// These parameters with the retry rule of `fidelity` ([`RetryRule::Keep`] or
    /// [`RetryRule::Reference`], §13 row 15); with [`Fidelity::Reference`](lingauss::Fidelity)
    /// also the reference's feedforward refit (§13 row 21, the default). The covariance update
    /// and the temperature are hyper-parameters and stay.
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        match fidelity {
            lingauss::Fidelity::Fixed => self.retry = RetryRule::Keep,
            lingauss::Fidelity::Reference => {
                self.retry = RetryRule::Reference;
                self.refit = Refit::Feedforward;
            }
        }
        self
    }
}

impl Default for Pi2Params {
    fn default() -> Self {
        Self {
            temperature: TemperatureRule::Dual { kl_threshold: 1.0 },
            min_temperature: 1e-3,
            covariance: CovarianceUpdate::Damped { damping: 2.0 },
            controls: ControlSource::Sampled,
            refit: Refit::Feedforward,
            del0: 1e-4,
            max_retries: 50,
            retry: RetryRule::Keep,
        }
    }
}

/// The result of a PI² update.
#[derive(Clone, Debug, Serialize)]
pub struct Pi2Update {
    /// The new policy.
    pub policy: LinGaussPolicy,
    /// The dual's temperature per step (zeros with fixed temperatures, as the reference).
    pub eta_returned: Vec<f64>,
    /// The temperature the weights were computed with, per step (after any increase).
    pub eta_used: Vec<f64>,
    /// Weights `[T][N]`.
    pub weights: Vec<Vec<f64>>,
    /// `KL(p_t ‖ uniform)` of each step's weights (nats).
    pub weights_kl: Vec<f64>,
    /// The reweighted feedforward controls `f_it`, `N` matrices `T × dU`.
    #[serde(skip)]
    pub feedforward: Vec<Mat<f64>>,
    /// Temperature increases on singular covariances, over all steps.
    pub n_retries: usize,
}

fn invalid(what: &str, reason: String) -> Pi2Error {
    LinGaussError::Invalid {
        what: what.to_owned(),
        reason,
    }
    .into()
}

fn check_positive(what: &str, v: f64) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(
            what,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

fn check_params(params: &Pi2Params, t_len: usize) -> Result<()> {
    check_positive("min_temperature", params.min_temperature)?;
    check_positive("del0", params.del0)?;
    match &params.temperature {
        TemperatureRule::Dual { kl_threshold } => check_positive("kl_threshold", *kl_threshold)?,
        TemperatureRule::Fixed(eta) => {
            lingauss::linalg::check_len("fixed temperature", eta.len(), t_len)?;
            for (t, &e) in eta.iter().enumerate() {
                check_positive(&format!("fixed temperature[{t}]"), e)?;
            }
        }
    }
    if let CovarianceUpdate::Damped { damping } = params.covariance {
        check_positive("covariance damping", damping)?;
    }
    if let Refit::WeightedMl { regularization } = params.refit {
        if !(regularization >= 0.0 && regularization.is_finite()) {
            return Err(invalid(
                "refit regularization",
                format!("must be non-negative and finite, got {regularization}"),
            ));
        }
    }
    Ok(())
}

/// The feedforward controls `f_it` (module docs), `N` matrices `T × dU`.
fn feedforward(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
    source: ControlSource,
) -> Result<Vec<Mat<f64>>> {
    Ok(match source {
        ControlSource::Replayed => feedforward_controls(samples, policy)?,
        ControlSource::Sampled => (0..samples.len())
            .map(|n| {
                let (x, u) = (samples.x(n), samples.u(n));
                let mut f = u.to_owned();
                for t in 0..policy.horizon() {
                    let K = policy.gain(t);
                    for i in 0..policy.du() {
                        let kx: f64 = (0..policy.dx()).map(|j| K[(i, j)] * x[(t, j)]).sum();
                        f[(t, i)] -= kx;
                    }
                }
                f
            })
            .collect(),
    })
}

/// One step's refit for weights `w`: `(K_t, k_t, C_t)`.
fn refit_step(
    t: usize,
    w: &[f64],
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
    ff: &[Mat<f64>],
    refit: Refit,
) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    let (dx, du) = (policy.dx(), policy.du());
    match refit {
        Refit::Feedforward => {
            let mut mean = vec![0.0; du];
            for (n, &p) in w.iter().enumerate() {
                for i in 0..du {
                    mean[i] += p * ff[n][(t, i)];
                }
            }
            let mut c = Mat::zeros(du, du);
            for (n, &p) in w.iter().enumerate() {
                for j in 0..du {
                    let dj = ff[n][(t, j)] - mean[j];
                    for i in 0..du {
                        c[(i, j)] += p * (ff[n][(t, i)] - mean[i]) * dj;
                    }
                }
            }
            Ok((policy.gain(t).to_owned(), mean, c))
        }
        Refit::WeightedMl { regularization } => {
            // A = Σ p x̃x̃ᵀ + λ I_x, B = Σ p u x̃ᵀ with x̃ = [x; 1]; [K k] = B A⁻¹.
            let m = dx + 1;
            let xt = |n: usize, j: usize| {
                if j < dx {
                    samples.x(n)[(t, j)]
                } else {
                    1.0
                }
            };
            let mut a = Mat::<f64>::zeros(m, m);
            let mut b = Mat::<f64>::zeros(du, m);
            for (n, &p) in w.iter().enumerate() {
                for j in 0..m {
                    let xj = xt(n, j);
                    for i in 0..m {
                        a[(i, j)] += p * xt(n, i) * xj;
                    }
                    for i in 0..du {
                        b[(i, j)] += p * samples.u(n)[(t, i)] * xj;
                    }
                }
            }
            for j in 0..dx {
                a[(j, j)] += regularization;
            }
            if !well_conditioned(a.as_ref()) {
                return Err(Pi2Error::SingularRefit { t });
            }
            let llt = a
                .llt(Side::Lower)
                .map_err(|_| Pi2Error::SingularRefit { t })?;
            // [K k]ᵀ = A⁻¹ Bᵀ (A symmetric).
            let sol = llt.solve(b.transpose());
            let kk: MatRef<'_, f64> = sol.as_ref();
            let K = Mat::from_fn(du, dx, |i, j| kk[(j, i)]);
            let k: Vec<f64> = (0..du).map(|i| kk[(dx, i)]).collect();
            let mut c = Mat::zeros(du, du);
            let mut r = vec![0.0; du];
            for (n, &p) in w.iter().enumerate() {
                for i in 0..du {
                    r[i] = samples.u(n)[(t, i)]
                        - k[i]
                        - (0..dx)
                            .map(|j| K[(i, j)] * samples.x(n)[(t, j)])
                            .sum::<f64>();
                }
                for j in 0..du {
                    for i in 0..du {
                        c[(i, j)] += p * r[i] * r[j];
                    }
                }
            }
            if !lingauss::linalg::all_finite_mat(K.as_ref()) {
                return Err(Pi2Error::SingularRefit { t });
            }
            Ok((K, k, c))
        }
    }
}

/// The new covariance from the weighted one (module docs).
fn new_covariance(
    c: &Mat<f64>,
    policy: &LinGaussPolicy,
    t: usize,
    rule: CovarianceUpdate,
) -> Mat<f64> {
    match rule {
        CovarianceUpdate::WeightedMl => c.clone(),
        CovarianceUpdate::Damped { damping } => {
            let du = policy.du();
            let P = policy.precision(t);
            let mut tr = 0.0;
            for i in 0..du {
                for j in 0..du {
                    tr += P[(i, j)] * c[(j, i)];
                }
            }
            let mult = (tr / du as f64).max(0.0).powf(1.0 / damping);
            Mat::from_fn(du, du, |i, j| mult * policy.covar(t)[(i, j)])
        }
    }
}

/// Smallest accepted ratio of a squared Cholesky pivot to the largest diagonal entry: a
/// condition number of at most ~1e12. Below it a covariance (or the refit's moment matrix) is
/// numerically singular, whatever the signs of its round-off pivots say.
pub const PIVOT_RATIO: f64 = 1e-12;

/// Whether the symmetric part of the square matrix `s` is positive definite with a condition
/// number within [`PIVOT_RATIO`] and a finite inverse: the test a new covariance must pass (the
/// same matrix then builds the policy).
pub fn well_conditioned(s: MatRef<'_, f64>) -> bool {
    let n = s.nrows();
    let mut buf: Vec<f64> = (0..n * n)
        .map(|k| {
            let (i, j) = (k % n, k / n);
            0.5 * s[(i, j)] + 0.5 * s[(j, i)]
        })
        .collect();
    let max_diag = (0..n).map(|i| buf[i + i * n]).fold(0.0_f64, f64::max);
    if !(max_diag.is_finite() && max_diag > 0.0) || chol_lower_packed(&mut buf, n).is_err() {
        return false;
    }
    let min_pivot2 = (0..n)
        .map(|i| buf[i + i * n] * buf[i + i * n])
        .fold(f64::INFINITY, f64::min);
    if min_pivot2 < PIVOT_RATIO * max_diag {
        return false;
    }
    let mut inv = vec![0.0; n * n];
    dense::small::inverse_from_chol_lower_packed(&buf, n, &mut inv);
    inv.iter().all(|v| v.is_finite())
}

/// `s` with its symmetric part, `½(s + sᵀ)`.
fn symmetrised(s: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(s.nrows(), s.ncols(), |i, j| {
        0.5 * s[(i, j)] + 0.5 * s[(j, i)]
    })
}

/// The PI² update (module docs) of `policy` from `samples` (`N ≥ 2`, the policy's `T`, `dX`,
/// `dU`; stored noise needed with [`ControlSource::Replayed`]) and per-step costs
/// `costs[N × T]` (the sampled costs, or PILQR's residuals).
pub fn pi2_update(
    policy: &LinGaussPolicy,
    samples: &TrajectorySamples,
    costs: MatRef<'_, f64>,
    params: &Pi2Params,
) -> Result<Pi2Update> {
    check_samples_policy(samples, policy)?;
    let (n_samples, t_len, du) = (samples.len(), policy.horizon(), policy.du());
    if n_samples < 2 {
        return Err(Pi2Error::TooFewSamples { n: n_samples });
    }
    lingauss::linalg::check_shape("costs", costs, n_samples, t_len)?;
    lingauss::linalg::check_finite("costs", costs)?;
    check_params(params, t_len)?;
    let ff = feedforward(samples, policy, params.controls)?;
    let mut s = vec![0.0; n_samples];
    let mut w = vec![0.0; n_samples];
    let mut eta_returned = vec![0.0; t_len];
    let mut eta_used = vec![0.0; t_len];
    let mut weights = Vec::with_capacity(t_len);
    let mut weights_kl = vec![0.0; t_len];
    let (mut gains, mut offsets, mut covs) = (Vec::new(), Vec::new(), Vec::new());
    let mut n_retries = 0;
    for t in 0..t_len {
        cost_to_go_into(n_samples, t_len, t, |n, u| costs[(n, u)], &mut s);
        if let Some(n) = s.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                "costs",
                format!(
                    "the cost-to-go of sample {n} from step {t} overflows ({})",
                    s[n]
                ),
            ));
        }
        let solve = |w: &mut [f64]| match &params.temperature {
            TemperatureRule::Dual { kl_threshold } => {
                solve_temperature(&s, *kl_threshold, params.min_temperature, w).eta
            }
            TemperatureRule::Fixed(eta) => eta[t],
        };
        let mut eta = solve(&mut w);
        if matches!(params.temperature, TemperatureRule::Dual { .. }) {
            eta_returned[t] = eta;
        }
        let mut del = params.del0;
        let mut retries = 0;
        let (K, k, cov) = loop {
            let kl = softmax_weights(&s, eta, &mut w);
            let (K, k, c) = refit_step(t, &w, samples, policy, &ff, params.refit)?;
            let cov = symmetrised(&new_covariance(&c, policy, t, params.covariance));
            if well_conditioned(cov.as_ref()) {
                weights_kl[t] = kl;
                break (K, k, cov);
            }
            if retries == params.max_retries {
                return Err(Pi2Error::SingularCovariance { t, eta, retries });
            }
            retries += 1;
            eta = match (params.retry, &params.temperature) {
                (RetryRule::Reference, TemperatureRule::Dual { .. }) => solve(&mut w),
                _ => eta + del,
            };
            del *= 2.0;
        };
        n_retries += retries;
        eta_used[t] = eta;
        weights.push(w.clone());
        gains.push(K);
        offsets.push(faer::Col::from_fn(du, |i| k[i]));
        covs.push(cov);
    }
    let policy = LinGaussPolicy::new(gains, offsets, covs)?;
    Ok(Pi2Update {
        policy,
        eta_returned,
        eta_used,
        weights,
        weights_kl,
        feedforward: ff,
        n_retries,
    })
}
