//! The linearisation of the global policy around the samples (docs/reference.md §8; the
//! reference's `AlgorithmMDGPS._update_policy_fit` with `PolicyPrior.fit`), which MDGPS's C-step
//! constrains the local policies against.
//!
//! Input: the samples' states `x[n][t]` (`N` samples of `T` steps, state `dX`), the network's
//! mean actions `û[n][t]` on them (`dU`) and its action covariances `Σ̂[n][t]` (`dU × dU`). For
//! each step `t`, on the `N` points `y_n = [x_n; û_n]` (`D = dX + dU`, weights `1/N`), with a
//! normal-inverse-Wishart prior `(μ0, Φ, m, n0)` ([`dynfit::NiwPrior`]):
//!
//! ```text
//! μ  = (1/N) Σ_n y_n                       (the empirical mean; the prior does not move it)
//! S  = (1/N) Σ_n (y_n − μ)(y_n − μ)ᵀ
//! Σ  = (N S + Φ + (N m/(N+m)) (μ − μ0)(μ − μ0)ᵀ) / (N + n0)        (docs/reference.md §2.2)
//! Σ_xx += sig_reg · 11ᵀ                    (every entry of the x block, at t = 0 only)
//! K_t = (Σ_xx⁻¹ Σ_xu)ᵀ,   k_t = μ_u − K_t μ_x
//! S_t = Σ_uu − K_t Σ_xx K_tᵀ + (1/N) Σ_n Σ̂[n][t]
//! ```
//!
//! and `chol(S_t)` the upper Cholesky factor (`S_t = cholᵀ chol`), all in a
//! [`lingauss::LinGaussPolicy`]. `sig_reg` is [`SIG_REG`] `= 1e-8`, a rank-one `sig_reg·11ᵀ` as the
//! dynamics' regulariser (§2.1).
//!
//! The constant prior ([`ConstantPolicyPrior`], the reference's `PolicyPrior`) is
//! `μ0 = 0`, `Φ = strength · blockdiag(I_dX, 1e-5 · I_dU)`, `m = 0`, `n0 = strength`
//! (default strength `1e-4`); with `m = 0` the mean term vanishes and the fit is ridge
//! regression with a ridge of `strength/(N + strength)` on `Σ_xx`.
//!
//! The prior and its posterior covariance are `dynfit`'s ([`dynfit::NiwPrior`],
//! `NiwPrior::posterior_covariance_in_place`, shared with the dynamics fit); the per-step fit
//! around it is this module's, since `dynfit::fit_posterior` fits dynamics (`x_{t+1}` on
//! `[x_t; u_t]`, steps `t < T−1`, one regulariser at every step), not an action on a state at
//! every step.
//!
//! ## Example
//! Three samples of one step of `û = 2x + 1` (`dX = dU = 1`) under a vanishing prior give back
//! `K = 2`, `k = 1` and the network's variance:
//!
//! ```
//! # fn main() -> Result<(), gps::GpsError> {
//! use faer::{mat, Mat};
//! use gps::{linearize, ConstantPolicyPrior, PolicyFitData};
//!
//! let states = mat![[0.0], [1.0], [3.0]];
//! let pol_mu = mat![[1.0], [3.0], [7.0]];
//! let pol_sig = vec![Mat::from_fn(1, 1, |_, _| 0.25); 3];
//! let data = PolicyFitData { horizon: 1, states: states.as_ref(), pol_mu: pol_mu.as_ref(), pol_sig: &pol_sig };
//! let pol = linearize(&data, &ConstantPolicyPrior::new(0.0)?)?;
//! assert!((pol.gain(0)[(0, 0)] - 2.0).abs() < 1e-6);
//! assert!((pol.offset(0)[0] - 1.0).abs() < 1e-6);
//! assert!((pol.covar(0)[(0, 0)] - 0.25).abs() < 1e-6);
//! # Ok(())
//! # }
//! ```

use dynfit::NiwPrior;
use faer::{Col, Mat, MatRef};
use lingauss::LinGaussPolicy;

use crate::error::{check_finite_mat, check_len, GpsError, Result};

/// The reference's regulariser of the state block at `t = 0` (added to every entry).
pub const SIG_REG: f64 = 1e-8;

/// The action block of the constant prior's scatter, relative to its state block
/// (`Φ = strength · blockdiag(I, PRIOR_COND · I)`).
pub const PRIOR_COND: f64 = 1e-5;

/// The reference's default strength of the constant policy prior (`POLICY_PRIOR`).
pub const DEFAULT_STRENGTH: f64 = 1e-4;

/// The constant policy prior (the reference's `PolicyPrior`): the same NIW prior at every step,
/// `μ0 = 0`, `Φ = strength · blockdiag(I_dX, 1e-5 · I_dU)`, `m = 0`, `n0 = strength`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantPolicyPrior {
    strength: f64,
}

impl Default for ConstantPolicyPrior {
    /// Strength [`DEFAULT_STRENGTH`] (`1e-4`), the reference's default.
    fn default() -> Self {
        Self {
            strength: DEFAULT_STRENGTH,
        }
    }
}

impl ConstantPolicyPrior {
    /// A prior of the given strength; [`GpsError::Invalid`] unless it is finite and `≥ 0`.
    pub fn new(strength: f64) -> Result<Self> {
        if !(strength.is_finite() && strength >= 0.0) {
            return Err(GpsError::Invalid(format!(
                "policy prior strength must be finite and non-negative, got {strength}"
            )));
        }
        Ok(Self { strength })
    }

    /// The strength.
    pub fn strength(&self) -> f64 {
        self.strength
    }

    /// The prior over `[x; u]` for state `dx` and action `du`.
    pub fn niw(&self, dx: usize, du: usize) -> NiwPrior {
        let d = dx + du;
        let phi = Mat::from_fn(d, d, |i, j| match (i == j, i < dx) {
            (true, true) => self.strength,
            (true, false) => self.strength * PRIOR_COND,
            _ => 0.0,
        });
        NiwPrior {
            mu0: Col::zeros(d),
            Phi: phi,
            m: 0.0,
            n0: self.strength,
        }
    }
}

impl PolicyPrior for ConstantPolicyPrior {
    /// [`ConstantPolicyPrior::niw`] at every step.
    fn step_priors(&self, data: &PolicyFitData<'_>) -> Result<Vec<NiwPrior>> {
        let (_, dx, du) = data.check()?;
        Ok(vec![self.niw(dx, du); data.horizon])
    }
}

/// A prior of the policy linearisation: one NIW prior over `[x; u]` (`D = dX + dU`) per step
/// for the data being fitted ([`ConstantPolicyPrior`], the reference's `PolicyPrior`, and
/// [`crate::PolicyPriorGmm`], its `PolicyPriorGMM`).
pub trait PolicyPrior {
    /// The `T` priors for `data` (`priors[t]` over the points `[x_t; û_t]` of step `t`).
    /// Errors as the data's checks in [`linearize_with_priors`], and the prior's own.
    fn step_priors(&self, data: &PolicyFitData<'_>) -> Result<Vec<NiwPrior>>;
}

/// What the linearisation is fitted on: `N` samples of `horizon` steps, one row per sample and
/// step, row `n·T + t` (sample-major, the layout of [`crate::TrainData`]).
#[derive(Clone, Copy, Debug)]
pub struct PolicyFitData<'a> {
    /// `T ≥ 1`.
    pub horizon: usize,
    /// The states, `N·T × dX`.
    pub states: MatRef<'a, f64>,
    /// The network's mean actions on them, `N·T × dU`.
    pub pol_mu: MatRef<'a, f64>,
    /// The network's action covariances, `N·T` symmetric `dU × dU` matrices.
    pub pol_sig: &'a [Mat<f64>],
}

impl PolicyFitData<'_> {
    /// `(N, dX, dU)` after checking the shapes and finiteness; `N ≥ 2`.
    pub(crate) fn check(&self) -> Result<(usize, usize, usize)> {
        let t_len = self.horizon;
        if t_len == 0 {
            return Err(GpsError::Invalid("policy fit: horizon must be ≥ 1".into()));
        }
        let rows = self.states.nrows();
        if rows % t_len != 0 {
            return Err(GpsError::Invalid(format!(
                "policy fit: {rows} state rows are not a whole number of samples of {t_len} steps"
            )));
        }
        let n = rows / t_len;
        if n < 2 {
            return Err(GpsError::Invalid(format!(
                "policy fit: need at least 2 samples, got {n}"
            )));
        }
        let (dx, du) = (self.states.ncols(), self.pol_mu.ncols());
        if dx == 0 || du == 0 {
            return Err(GpsError::Invalid(format!(
                "policy fit: empty state ({dx}) or action ({du}) dimension"
            )));
        }
        check_len("policy fit: pol_mu rows (N·T)", rows, self.pol_mu.nrows())?;
        check_len("policy fit: pol_sig (N·T)", rows, self.pol_sig.len())?;
        check_finite_mat("policy fit: states", self.states)?;
        check_finite_mat("policy fit: pol_mu", self.pol_mu)?;
        for (i, s) in self.pol_sig.iter().enumerate() {
            let what = format!("policy fit: pol_sig[{i}]");
            check_len(&format!("{what} rows"), du, s.nrows())?;
            check_len(&format!("{what} columns"), du, s.ncols())?;
            check_finite_mat(&what, s.as_ref())?;
            lingauss::linalg::check_symmetric(&what, s.as_ref())?;
        }
        Ok((n, dx, du))
    }
}

/// The linearisation (module doc; the reference's `PolicyPrior.fit` / `PolicyPriorGMM.fit`):
/// [`linearize_with_priors`] with the priors [`PolicyPrior::step_priors`] gives for `data`
/// (for [`ConstantPolicyPrior`], `prior.niw(dX, dU)` at every step).
pub fn linearize<P: PolicyPrior + ?Sized>(
    data: &PolicyFitData<'_>,
    prior: &P,
) -> Result<LinGaussPolicy> {
    data.check()?;
    let priors = prior.step_priors(data)?;
    linearize_with_priors(data, &priors)
}

/// The linearisation (module doc) with one prior per step, `priors[t]` over `[x; u]`
/// (`D = dX + dU`).
///
/// Errors: [`GpsError::Shape`] / [`GpsError::Invalid`] on inconsistent sizes, fewer than two
/// samples or a prior of the wrong dimension or with `N + n0 ≤ 0`; [`GpsError::NonFinite`] on a
/// NaN or infinity in the data or a prior; [`GpsError::LinGauss`] on a covariance `Σ̂` that is not
/// symmetric; [`GpsError::FitNotPositiveDefinite`] when `Σ_xx` of a step is not positive definite
/// or numerically singular, or `S_t` is not positive definite.
pub fn linearize_with_priors(
    data: &PolicyFitData<'_>,
    priors: &[NiwPrior],
) -> Result<LinGaussPolicy> {
    let (n, dx, du) = data.check()?;
    let t_len = data.horizon;
    let d = dx + du;
    check_len("policy fit: priors (one per step)", t_len, priors.len())?;
    for (t, p) in priors.iter().enumerate() {
        p.validate(&format!("policy fit: priors[{t}]"), d)
            .map_err(|e| match e {
                dynfit::DynFitError::NonFinite { what, .. } => GpsError::NonFinite { what },
                e => GpsError::Invalid(e.to_string()),
            })?;
        if n as f64 + p.n0 <= 0.0 {
            return Err(GpsError::Invalid(format!(
                "policy fit: priors[{t}].n0 = {}: N + n0 must be positive",
                p.n0
            )));
        }
    }
    let nf = n as f64;
    let (mut gains, mut offsets, mut covars) = (
        Vec::with_capacity(t_len),
        Vec::with_capacity(t_len),
        Vec::with_capacity(t_len),
    );
    let mut sigma = Mat::<f64>::zeros(d, d);
    let mut mean = vec![0.0; d];
    let mut sxx = vec![0.0; dx * dx];
    let mut sol = vec![0.0; dx * du];
    for (t, p) in priors.iter().enumerate() {
        let point = |s: usize, i: usize| {
            let r = s * t_len + t;
            if i < dx {
                data.states[(r, i)]
            } else {
                data.pol_mu[(r, i - dx)]
            }
        };
        // Empirical mean and covariance (weights 1/N).
        for (i, m) in mean.iter_mut().enumerate() {
            *m = (0..n).map(|s| point(s, i)).sum::<f64>() / nf;
        }
        for j in 0..d {
            for i in j..d {
                let c = (0..n)
                    .map(|s| (point(s, i) - mean[i]) * (point(s, j) - mean[j]))
                    .sum::<f64>()
                    / nf;
                sigma[(i, j)] = c;
                sigma[(j, i)] = c;
            }
        }
        // NIW posterior.
        p.posterior_covariance_in_place(nf, &mean, sigma.as_mut());
        if t == 0 {
            for j in 0..dx {
                for i in 0..dx {
                    sigma[(i, j)] += SIG_REG;
                }
            }
        }
        // Conditioning: K = (Σ_xx⁻¹ Σ_xu)ᵀ through Σ_xx = L Lᵀ.
        for j in 0..dx {
            for i in 0..dx {
                sxx[i + j * dx] = sigma[(i, j)];
            }
        }
        for j in 0..du {
            for i in 0..dx {
                sol[i + j * dx] = sigma[(i, dx + j)];
            }
        }
        let what_xx = || format!("Σ_xx of the policy fit at t = {t}");
        dense::small::chol_lower_packed(&mut sxx, dx).map_err(|pivot| {
            GpsError::FitNotPositiveDefinite {
                what: what_xx(),
                reason: format!("Cholesky pivot {pivot} is not positive"),
            }
        })?;
        for j in 0..dx {
            let (l, a) = (sxx[j + j * dx], sigma[(j, j)]);
            let ratio = l * l / a;
            if ratio.is_nan() || ratio < dynfit::SINGULAR_RATIO {
                return Err(GpsError::FitNotPositiveDefinite {
                    what: what_xx(),
                    reason: format!(
                        "numerically singular: pivot {j} has L_jj²/A_jj = {ratio:e}; use more \
                         samples or a stronger prior"
                    ),
                });
            }
        }
        dense::small::solve_chol_lower_packed(&sxx, dx, &mut sol);
        let gain = Mat::from_fn(du, dx, |i, j| sol[j + i * dx]);
        let offset = Col::from_fn(du, |i| {
            mean[dx + i] - (0..dx).map(|j| gain[(i, j)] * mean[j]).sum::<f64>()
        });
        // S_t = Σ_uu − K Σ_xx Kᵀ (Σ_xx with the regulariser, as conditioned) + mean Σ̂.
        let kx = Mat::from_fn(du, dx, |i, j| {
            (0..dx).map(|l| gain[(i, l)] * sigma[(l, j)]).sum::<f64>()
        });
        let mut cov = Mat::from_fn(du, du, |i, j| {
            sigma[(dx + i, dx + j)] - (0..dx).map(|l| kx[(i, l)] * gain[(j, l)]).sum::<f64>()
        });
        lingauss::linalg::symmetrize_in_place(cov.as_mut());
        for j in 0..du {
            for i in 0..du {
                cov[(i, j)] += (0..n)
                    .map(|s| data.pol_sig[s * t_len + t][(i, j)])
                    .sum::<f64>()
                    / nf;
            }
        }
        lingauss::linalg::chol_upper("", cov.as_ref()).map_err(|e| {
            GpsError::FitNotPositiveDefinite {
                what: format!("pol_S of the policy fit at t = {t}"),
                reason: e.to_string(),
            }
        })?;
        gains.push(gain);
        offsets.push(offset);
        covars.push(cov);
    }
    Ok(LinGaussPolicy::new(gains, offsets, covars)?)
}
