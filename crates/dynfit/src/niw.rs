//! The normal-inverse-Wishart prior handed to the per-step posterior (docs/reference.md §2.2
//! "Posterior"; `algorithm_utils.gauss_fit_joint_prior`).

use faer::{Col, Mat, MatMut};
use lingauss::linalg::{col_from_slice, col_to_vec, mat_from_rows, mat_to_rows};
use serde::{Deserialize, Serialize};

use crate::error::{DynFitError, Result};
use crate::util::{check_finite, check_shape};

/// A normal-inverse-Wishart prior `(μ0, Φ, m, n0)` on the joint Gaussian of `D`-vectors.
///
/// For the dynamics, `D = 2dX + dU` and the vectors are `[x_t; u_t; x_{t+1}]`; for the initial
/// state, `D = dX`. The posterior covariance from `N` points with empirical mean `μ̂` and
/// covariance `Ŝ` (ddof 0) is
///
/// `Σ = (N Ŝ + Φ + (N m/(N+m)) (μ̂−μ0)(μ̂−μ0)ᵀ) / (N + n0)`,
///
/// and the posterior mean is `μ̂` (the reference does not mix `μ0` into the mean). `m = n0 = 0`,
/// `Φ = 0` is the vanishing prior: the posterior is then plain regression.
///
/// JSON form: `{"mu0": [D], "Phi": [D][D], "m": m, "n0": n0}` (the golden files' names).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NiwPriorJson", into = "NiwPriorJson")]
pub struct NiwPrior {
    /// Prior mean `μ0` (`D`).
    pub mu0: Col<f64>,
    /// Prior scatter `Φ` (`D × D`, symmetric PSD; already multiplied by `m` when it comes from
    /// [`crate::DynamicsPriorGmm`]).
    pub Phi: Mat<f64>,
    /// Pseudo-count of the mean, `m ≥ 0`.
    pub m: f64,
    /// Pseudo-count of the covariance, `n0` (may be slightly negative for a GMM fitted on fewer
    /// than `D + 2` points; the fit only needs `N + n0 > 0`).
    pub n0: f64,
}

impl NiwPrior {
    /// Builds and validates a prior (see [`NiwPrior::validate`]).
    pub fn new(mu0: Col<f64>, Phi: Mat<f64>, m: f64, n0: f64) -> Result<Self> {
        let p = Self { mu0, Phi, m, n0 };
        p.validate("NiwPrior", p.dim())?;
        Ok(p)
    }

    /// The vanishing prior of dimension `d`: `μ0 = 0`, `Φ = 0`, `m = n0 = 0`.
    pub fn vanishing(d: usize) -> Self {
        Self {
            mu0: Col::zeros(d),
            Phi: Mat::zeros(d, d),
            m: 0.0,
            n0: 0.0,
        }
    }

    /// The posterior covariance in place: `sigma` holds the empirical covariance `S` (weights
    /// `1/n`) of `n` points with mean `mean`, and becomes
    /// `(n S + Φ + (n m/(n+m))(mean − μ0)(mean − μ0)ᵀ)/(n + n0)`, symmetrised (docs/reference.md
    /// §2.2 "Posterior"). Shapes are the caller's (`D` entries, `D × D`).
    pub fn posterior_covariance_in_place(&self, n: f64, mean: &[f64], mut sigma: MatMut<'_, f64>) {
        let d = self.dim();
        let (c, denom) = self.mean_weight_and_count(n);
        for j in 0..d {
            let dj = mean[j] - self.mu0[j];
            for i in 0..d {
                let di = mean[i] - self.mu0[i];
                sigma[(i, j)] = (n * sigma[(i, j)] + self.Phi[(i, j)] + c * di * dj) / denom;
            }
        }
        lingauss::linalg::symmetrize_in_place(sigma);
    }

    /// The strength scaling of a GMM's inference result (the reference's
    /// `DynamicsPriorGMM.eval` / `PolicyPriorGMM.eval`): `n0 ← n0·strength`, `m ← m·strength`,
    /// then `Φ ← Φ·m` with the scaled `m` ([`crate::Gmm::inference`] returns `Φ` normalised to
    /// `m = 1`).
    pub fn scale_strength(&mut self, strength: f64) {
        self.n0 *= strength;
        self.m *= strength;
        let m = self.m;
        for j in 0..self.Phi.ncols() {
            for i in 0..self.Phi.nrows() {
                self.Phi[(i, j)] *= m;
            }
        }
    }

    /// For `n` points: the weight `n m/(n+m)` of the mean's outer product (0 when `n + m = 0`)
    /// and the posterior count `n + n0`.
    pub(crate) fn mean_weight_and_count(&self, n: f64) -> (f64, f64) {
        let c = if n + self.m > 0.0 {
            n * self.m / (n + self.m)
        } else {
            0.0
        };
        (c, n + self.n0)
    }

    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.mu0.nrows()
    }

    /// Checks dimension `d`, finiteness, and `m ≥ 0`; `what` prefixes error messages.
    pub fn validate(&self, what: &str, d: usize) -> Result<()> {
        check_shape(|| format!("{what}.mu0"), self.mu0.as_mat(), d, 1)?;
        check_finite(|| format!("{what}.mu0"), self.mu0.as_mat())?;
        check_shape(|| format!("{what}.Phi"), self.Phi.as_ref(), d, d)?;
        check_finite(|| format!("{what}.Phi"), self.Phi.as_ref())?;
        for (name, v) in [("m", self.m), ("n0", self.n0)] {
            if !v.is_finite() {
                return Err(DynFitError::NonFinite {
                    what: format!("{what}.{name}"),
                    row: 0,
                    col: 0,
                    value: v,
                });
            }
        }
        if self.m < 0.0 {
            return Err(DynFitError::InvalidParameter {
                name: "NiwPrior.m",
                value: self.m,
                reason: "must be non-negative",
            });
        }
        Ok(())
    }

    /// Checks that the posterior from `n` points is defined: `n + n0 > 0`.
    pub(crate) fn check_count(&self, n: usize) -> Result<()> {
        if n as f64 + self.n0 <= 0.0 || self.n0.is_nan() {
            return Err(DynFitError::InvalidParameter {
                name: "NiwPrior.n0",
                value: self.n0,
                reason: "N + n0 must be positive",
            });
        }
        Ok(())
    }
}

/// JSON form of [`NiwPrior`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct NiwPriorJson {
    pub mu0: Vec<f64>,
    pub Phi: Vec<Vec<f64>>,
    pub m: f64,
    pub n0: f64,
}

impl TryFrom<NiwPriorJson> for NiwPrior {
    type Error = DynFitError;
    fn try_from(j: NiwPriorJson) -> Result<Self> {
        let d = j.mu0.len();
        let mu0 = col_from_slice("NiwPrior.mu0", &j.mu0, d)?;
        let Phi = mat_from_rows("NiwPrior.Phi", &j.Phi, d, d)?;
        NiwPrior::new(mu0, Phi, j.m, j.n0)
    }
}

impl From<NiwPrior> for NiwPriorJson {
    fn from(p: NiwPrior) -> Self {
        Self {
            mu0: col_to_vec(p.mu0.as_ref()),
            Phi: mat_to_rows(p.Phi.as_ref()),
            m: p.m,
            n0: p.n0,
        }
    }
}
