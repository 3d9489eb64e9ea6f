//! Hyperparameters of every routine, with the reference's defaults (`algorithm/dynamics/config.py`,
//! `algorithm/config.py`, the experiments' `regularization = 1e-6`) and the switches of
//! docs/reference.md §13 rows 6–10.

use lingauss::Fidelity;
use serde::{Deserialize, Serialize};

use crate::error::{DynFitError, Result};

/// How `regularization` enters the joint covariance before conditioning (docs/reference.md §2.1 step 3,
/// §13 row 6).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Regularization {
    /// The reference: `regularization` is added to **every entry** of the `[x,u]` block, i.e. a
    /// rank-one `reg·11ᵀ`. It cannot make a rank-deficient `Σ_xu,xu` invertible (`N ≤ dX+dU`).
    #[default]
    RankOne,
    /// `reg·I` on the `[x,u]` block (ridge regression); works with any `N ≥ 2`.
    Diagonal,
}

/// Which algebraic form plain regression ([`crate::fit_lr`]) evaluates. Both give the same fit
/// up to round-off; with a prior the covariance form is always used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RegressionForm {
    /// The sample (Gram) form whenever it applies — [`Regularization::Diagonal`] with
    /// `regularization > 0` and `N ≤ dX+dU` samples — and the covariance form otherwise. With
    /// fewer samples than regressors the sample form works on `N × N` instead of
    /// `(dX+dU) × (dX+dU)` matrices (`regress` module doc).
    #[default]
    Auto,
    /// Always the joint-covariance form of the reference (`DynamicsLR.fit`), in its order of
    /// operations.
    Covariance,
}

/// How the initial-state prior enters `x0sigma` (docs/reference.md §2.2 "Initial state", §13 row 10).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum X0Prior {
    /// The reference: `x0sigma = diag(max(var, initial_state_var)) + Φ0 + (N m0/(N+m0)) d dᵀ/(N+n0)`
    /// with `d = x0mu − μ0`: `Φ0` is added undivided and the empirical part is not weighted.
    #[default]
    Reference,
    /// The normal-inverse-Wishart posterior:
    /// `x0sigma = (N·diag(max(var, initial_state_var)) + Φ0 + (N m0/(N+m0)) d dᵀ)/(N+n0)`.
    Posterior,
}

/// Parameters of the per-step fit (plain regression, §2.1, or the NIW posterior, §2.2) and of
/// the initial-state estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitParams {
    /// Regulariser added to the `[x,u]` block of the joint covariance. Default `1e-6` (the
    /// reference has no default; every experiment uses `1e-6`).
    pub regularization: f64,
    /// Rank-one (reference, default) or diagonal regulariser.
    pub regularization_kind: Regularization,
    /// Form of plain regression. Default [`RegressionForm::Auto`].
    pub form: RegressionForm,
    /// Floor on the per-dimension variance of `x0`. Default `1e-6` (`algorithm/config.py`).
    pub initial_state_var: f64,
    /// How the initial-state prior enters `x0sigma`. Default [`X0Prior::Reference`].
    pub x0_prior: X0Prior,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            regularization: 1e-6,
            regularization_kind: Regularization::RankOne,
            form: RegressionForm::Auto,
            initial_state_var: 1e-6,
            x0_prior: X0Prior::Reference,
        }
    }
}

impl FitParams {
    /// These parameters under `fidelity`: [`Fidelity::Reference`] sets the reference's rank-one
    /// regularisation and its undivided `Φ0` (§13 rows 6, 10, both the defaults);
    /// [`Fidelity::Fixed`] leaves them (design choices, not fixes).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        if fidelity.is_reference() {
            self.regularization_kind = Regularization::RankOne;
            self.x0_prior = X0Prior::Reference;
        }
        self
    }

    /// Checks that `regularization` and `initial_state_var` are finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        nonneg("FitParams.regularization", self.regularization)?;
        nonneg("FitParams.initial_state_var", self.initial_state_var)
    }
}

/// When EM stops (docs/reference.md §2.2 "EM", §13 row 9). Every rule is checked after the E-step, so
/// the final parameters come from the last M-step; the first iteration always runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum EmStop {
    /// Fixed rule (default): stop when `ll < prev_ll`, or when `|ll − prev_ll| < tol·|prev_ll|`.
    #[default]
    Fixed,
    /// The reference: stop when `ll < prev_ll`, or when `|ll − prev_ll| < tol·prev_ll`. The second
    /// test can only fire for `prev_ll > 0`; at realistic sizes the log-likelihood is negative and
    /// EM runs to the first decrease or to `max_iterations`.
    Reference,
    /// Never stop early: exactly `max_iterations` E- and M-steps (benchmarks, diagnostics).
    Never,
}

/// EM parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmParams {
    /// Maximum number of EM iterations (E-steps). Default 100 (`DYN_PRIOR_GMM['max_iters']`).
    pub max_iterations: usize,
    /// Stop rule. Default [`EmStop::Fixed`].
    pub stop: EmStop,
    /// Relative tolerance of the convergence test. Default `1e-5` (the reference's constant).
    pub tolerance: f64,
}

impl Default for EmParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            stop: EmStop::Fixed,
            tolerance: 1e-5,
        }
    }
}

impl EmParams {
    /// These parameters with the stop rule of `fidelity` ([`EmStop::Fixed`] or
    /// [`EmStop::Reference`], §13 row 9).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.stop = match fidelity {
            Fidelity::Fixed => EmStop::Fixed,
            Fidelity::Reference => EmStop::Reference,
        };
        self
    }

    /// Checks `max_iterations ≥ 1` and a finite, non-negative tolerance.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "EmParams.max_iterations",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        nonneg("EmParams.tolerance", self.tolerance)
    }
}

/// How many trajectories the prior's data window keeps (docs/reference.md §2.2 "Prior data window",
/// §13 row 8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Window {
    /// The reference's off-by-one: keep the last `max_samples − 1` trajectories (19 by default).
    #[default]
    Reference,
    /// Keep the last `max_samples` trajectories.
    Exact,
}

/// Parameters of the GMM dynamics prior (`DynamicsPriorGMM`, defaults of `DYN_PRIOR_GMM`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GmmPriorParams {
    /// Minimum number of points per cluster when choosing `K`. Default 20 (experiments: 40).
    pub min_samples_per_cluster: usize,
    /// Maximum number of clusters. Default 50 (experiments: 20 or 2).
    pub max_clusters: usize,
    /// Size of the trajectory window (see [`Window`]). Default 20.
    pub max_samples: usize,
    /// Prior strength: multiplies `m`, `n0` (and so `Φ`). Default 1.0.
    pub strength: f64,
    /// Window convention. Default [`Window::Reference`] (keeps `max_samples − 1`).
    pub window: Window,
    /// EM parameters (default: at most 100 iterations, [`EmStop::Fixed`]).
    pub em: EmParams,
}

impl Default for GmmPriorParams {
    fn default() -> Self {
        Self {
            min_samples_per_cluster: 20,
            max_clusters: 50,
            max_samples: 20,
            strength: 1.0,
            window: Window::Reference,
            em: EmParams::default(),
        }
    }
}

impl GmmPriorParams {
    /// These parameters under `fidelity`: the EM stop rule ([`EmParams::with_fidelity`]) and,
    /// with [`Fidelity::Reference`], the reference's window of `max_samples − 1` trajectories
    /// (§13 row 8, the default).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.em = self.em.clone().with_fidelity(fidelity);
        if fidelity.is_reference() {
            self.window = Window::Reference;
        }
        self
    }

    /// Number of trajectories the window keeps.
    pub fn window_len(&self) -> usize {
        match self.window {
            Window::Reference => self.max_samples.saturating_sub(1),
            Window::Exact => self.max_samples,
        }
    }

    /// Checks every field: positive counts, a window of at least one trajectory, a finite
    /// positive strength and valid EM parameters.
    pub fn validate(&self) -> Result<()> {
        if self.min_samples_per_cluster == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "GmmPriorParams.min_samples_per_cluster",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if self.max_clusters == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "GmmPriorParams.max_clusters",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if self.window_len() == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "GmmPriorParams.max_samples",
                value: self.max_samples as f64,
                reason: "the window must keep at least one trajectory (max_samples ≥ 2 with Window::Reference)",
            });
        }
        if !(self.strength.is_finite() && self.strength > 0.0) {
            return Err(DynFitError::InvalidParameter {
                name: "GmmPriorParams.strength",
                value: self.strength,
                reason: "must be finite and positive",
            });
        }
        self.em.validate()
    }
}

fn nonneg(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(DynFitError::InvalidParameter {
            name,
            value,
            reason: "must be finite and non-negative",
        })
    }
}
