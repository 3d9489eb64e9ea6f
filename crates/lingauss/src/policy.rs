//! Time-varying linear-Gaussian (TVLG) policy `u_t ~ N(K_t x_t + k_t, Σ_t)`.

use faer::{Col, ColMut, ColRef, Mat, MatMut, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{
    check_finite, check_finite_col, check_shape, check_symmetric, chol_upper, col_to_vec,
    cols_from_nested, mat_to_rows, mats_from_nested, rel_diff, spd_inverse, symmetrize_in_place,
};

/// Relative tolerance for the consistency of redundant policy fields read from a file.
pub const CONSISTENCY_TOL: f64 = 1e-6;

/// A TVLG policy over `T` steps: gains `K[T][dU×dX]`, offsets `k[T][dU]`, covariances
/// `Σ[T][dU×dU]` with their **upper** Cholesky factors (`Σ = cholᵀ chol`) and precisions.
///
/// Method groups: construction ([`new`](Self::new), [`from_precision`](Self::from_precision),
/// [`from_parts`](Self::from_parts)); sizes ([`horizon`](Self::horizon), [`dx`](Self::dx),
/// [`du`](Self::du)); per-step access ([`gain`](Self::gain), [`offset`](Self::offset),
/// [`covar`](Self::covar), [`chol`](Self::chol), [`precision`](Self::precision)); acting
/// ([`act`](Self::act), [`act_into`](Self::act_into)).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "PolicyJson", into = "PolicyJson")]
pub struct LinGaussPolicy {
    K: Vec<Mat<f64>>,
    k: Vec<Col<f64>>,
    pol_covar: Vec<Mat<f64>>,
    chol_pol_covar: Vec<Mat<f64>>,
    inv_pol_covar: Vec<Mat<f64>>,
}

fn check_gains(K: &[Mat<f64>], k: &[Col<f64>], len: usize, what: &str) -> Result<(usize, usize)> {
    if K.is_empty() {
        return Err(LinGaussError::Invalid {
            what: format!("{what}.K"),
            reason: "a policy needs at least one time step".to_owned(),
        });
    }
    let (du, dx) = (K[0].nrows(), K[0].ncols());
    crate::linalg::check_len(&format!("{what}.K"), K.len(), len)?;
    crate::linalg::check_len(&format!("{what}.k"), k.len(), len)?;
    for t in 0..len {
        check_shape(&format!("{what}.K[{t}]"), K[t].as_ref(), du, dx)?;
        check_finite(&format!("{what}.K[{t}]"), K[t].as_ref())?;
        crate::linalg::check_len(&format!("{what}.k[{t}]"), k[t].nrows(), du)?;
        check_finite_col(&format!("{what}.k[{t}]"), k[t].as_ref())?;
    }
    Ok((du, dx))
}

impl LinGaussPolicy {
    /// Builds a policy from gains, offsets and covariances; computes the upper Cholesky
    /// factors and the precisions. Every covariance must be symmetric (to round-off; it is stored
    /// symmetrised, as the factor and the precision see it) and positive definite.
    pub fn new(K: Vec<Mat<f64>>, k: Vec<Col<f64>>, pol_covar: Vec<Mat<f64>>) -> Result<Self> {
        let (du, _) = check_gains(&K, &k, pol_covar.len(), "policy")?;
        let mut chol = Vec::with_capacity(pol_covar.len());
        let mut inv = Vec::with_capacity(pol_covar.len());
        let mut pol_covar = pol_covar;
        for (t, s) in pol_covar.iter_mut().enumerate() {
            let what = format!("policy.pol_covar[{t}]");
            check_shape(&what, s.as_ref(), du, du)?;
            check_symmetric(&what, s.as_ref())?;
            // Store exactly what the factor and the precision are computed from.
            symmetrize_in_place(s.as_mut());
            chol.push(chol_upper(&what, s.as_ref())?);
            inv.push(spd_inverse(&what, s.as_ref())?);
        }
        Ok(Self {
            K,
            k,
            pol_covar,
            chol_pol_covar: chol,
            inv_pol_covar: inv,
        })
    }

    /// Builds a policy from gains, offsets and precisions `Σ⁻¹` (what an LQR backward pass
    /// produces: `inv_pol_covar = Q_uu`); computes `Σ` and its upper Cholesky factor.
    pub fn from_precision(
        K: Vec<Mat<f64>>,
        k: Vec<Col<f64>>,
        inv_pol_covar: Vec<Mat<f64>>,
    ) -> Result<Self> {
        let (du, _) = check_gains(&K, &k, inv_pol_covar.len(), "policy")?;
        let mut covar = Vec::with_capacity(inv_pol_covar.len());
        let mut chol = Vec::with_capacity(inv_pol_covar.len());
        let mut inv_pol_covar = inv_pol_covar;
        for (t, p) in inv_pol_covar.iter_mut().enumerate() {
            let what = format!("policy.inv_pol_covar[{t}]");
            check_shape(&what, p.as_ref(), du, du)?;
            check_symmetric(&what, p.as_ref())?;
            symmetrize_in_place(p.as_mut());
            let s = spd_inverse(&what, p.as_ref())?;
            chol.push(chol_upper(&format!("policy.pol_covar[{t}]"), s.as_ref())?);
            covar.push(s);
        }
        Ok(Self {
            K,
            k,
            pol_covar: covar,
            chol_pol_covar: chol,
            inv_pol_covar,
        })
    }

    /// Builds a policy from all five fields as stored by the reference, keeping them
    /// bit-for-bit; checks that `cholᵀ chol = Σ` and `Σ⁻¹ Σ = I` to [`CONSISTENCY_TOL`]
    /// and that `chol` is upper triangular.
    pub fn from_parts(
        K: Vec<Mat<f64>>,
        k: Vec<Col<f64>>,
        pol_covar: Vec<Mat<f64>>,
        chol_pol_covar: Vec<Mat<f64>>,
        inv_pol_covar: Vec<Mat<f64>>,
    ) -> Result<Self> {
        let len = pol_covar.len();
        let (du, _) = check_gains(&K, &k, len, "policy")?;
        crate::linalg::check_len("policy.chol_pol_covar", chol_pol_covar.len(), len)?;
        crate::linalg::check_len("policy.inv_pol_covar", inv_pol_covar.len(), len)?;
        for t in 0..len {
            let ws = format!("policy.pol_covar[{t}]");
            let wc = format!("policy.chol_pol_covar[{t}]");
            let wi = format!("policy.inv_pol_covar[{t}]");
            check_shape(&ws, pol_covar[t].as_ref(), du, du)?;
            check_shape(&wc, chol_pol_covar[t].as_ref(), du, du)?;
            check_shape(&wi, inv_pol_covar[t].as_ref(), du, du)?;
            check_symmetric(&ws, pol_covar[t].as_ref())?;
            check_symmetric(&wi, inv_pol_covar[t].as_ref())?;
            check_finite(&wc, chol_pol_covar[t].as_ref())?;
            // Positive definiteness of Σ (also rejects a singular covariance).
            chol_upper(&ws, pol_covar[t].as_ref())?;
            let c = chol_pol_covar[t].as_ref();
            for j in 0..du {
                for i in j + 1..du {
                    if c[(i, j)] != 0.0 {
                        return Err(LinGaussError::Invalid {
                            what: wc,
                            reason: format!(
                                "not upper triangular: entry [{i}, {j}] = {}",
                                c[(i, j)]
                            ),
                        });
                    }
                }
            }
            let recon = c.transpose() * c;
            let err = rel_diff(recon.as_ref(), pol_covar[t].as_ref());
            if err > CONSISTENCY_TOL {
                return Err(LinGaussError::Inconsistent {
                    what: wc,
                    with: ws,
                    error: err,
                });
            }
            let eye = Mat::<f64>::identity(du, du);
            let prod = inv_pol_covar[t].as_ref() * pol_covar[t].as_ref();
            let err = rel_diff(prod.as_ref(), eye.as_ref());
            if err > CONSISTENCY_TOL {
                return Err(LinGaussError::Inconsistent {
                    what: wi,
                    with: ws,
                    error: err,
                });
            }
        }
        Ok(Self {
            K,
            k,
            pol_covar,
            chol_pol_covar,
            inv_pol_covar,
        })
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.K.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.K[0].ncols()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.K[0].nrows()
    }
    /// Gain `K_t` (`dU × dX`).
    pub fn gain(&self, t: usize) -> MatRef<'_, f64> {
        self.K[t].as_ref()
    }
    /// Offset `k_t` (`dU`).
    pub fn offset(&self, t: usize) -> ColRef<'_, f64> {
        self.k[t].as_ref()
    }
    /// Covariance `Σ_t` (`dU × dU`).
    pub fn covar(&self, t: usize) -> MatRef<'_, f64> {
        self.pol_covar[t].as_ref()
    }
    /// Upper Cholesky factor of `Σ_t`: `Σ_t = cholᵀ chol`.
    pub fn chol(&self, t: usize) -> MatRef<'_, f64> {
        self.chol_pol_covar[t].as_ref()
    }
    /// Precision `Σ_t⁻¹`.
    pub fn precision(&self, t: usize) -> MatRef<'_, f64> {
        self.inv_pol_covar[t].as_ref()
    }
    /// All gains, time-major.
    pub fn gains(&self) -> &[Mat<f64>] {
        &self.K
    }
    /// All offsets, time-major.
    pub fn offsets(&self) -> &[Col<f64>] {
        &self.k
    }

    /// Mutable views of step `t`'s five fields, for solvers that write a policy in place (an
    /// LQR backward pass), without re-validation.
    ///
    /// Unchecked: the caller must leave `covar` symmetric positive definite and finite, `chol`
    /// its upper Cholesky factor (`covar = cholᵀ chol`, strictly lower part zero), `precision`
    /// its inverse and `gain`, `offset` finite. Otherwise sampling ([`act`](Self::act)), the
    /// KLs and the forward pass silently use inconsistent values.
    pub fn step_mut_unchecked(&mut self, t: usize) -> PolicyStepMut<'_> {
        PolicyStepMut {
            gain: self.K[t].as_mut(),
            offset: self.k[t].as_mut(),
            covar: self.pol_covar[t].as_mut(),
            chol: self.chol_pol_covar[t].as_mut(),
            precision: self.inv_pol_covar[t].as_mut(),
        }
    }

    /// Writes `u = K_t x + k_t + cholᵀ ε` into `out` (Eq. 7 of the paper with the reference's
    /// square root). `x` has length `dX`, `noise` and `out` length `dU`; shapes are the
    /// caller's contract (checked in debug builds).
    pub fn act_into(
        &self,
        t: usize,
        x: ColRef<'_, f64>,
        noise: ColRef<'_, f64>,
        mut out: ColMut<'_, f64>,
    ) {
        debug_assert_eq!(x.nrows(), self.dx());
        debug_assert_eq!(noise.nrows(), self.du());
        let (K, k, c) = (&self.K[t], &self.k[t], &self.chol_pol_covar[t]);
        for i in 0..self.du() {
            let mut s = k[i];
            for j in 0..self.dx() {
                s += K[(i, j)] * x[j];
            }
            // (cholᵀ ε)_i = Σ_j chol[j, i] ε_j, chol upper so j ≤ i.
            for j in 0..=i {
                s += c[(j, i)] * noise[j];
            }
            out[i] = s;
        }
    }

    /// `u = K_t x + k_t + cholᵀ ε`, checking shapes.
    pub fn act(&self, t: usize, x: ColRef<'_, f64>, noise: ColRef<'_, f64>) -> Result<Col<f64>> {
        if t >= self.horizon() {
            return Err(LinGaussError::Invalid {
                what: "t".to_owned(),
                reason: format!("time step {t} is beyond the horizon {}", self.horizon()),
            });
        }
        crate::linalg::check_len("x", x.nrows(), self.dx())?;
        crate::linalg::check_len("noise", noise.nrows(), self.du())?;
        let mut out = Col::zeros(self.du());
        self.act_into(t, x, noise, out.as_mut());
        Ok(out)
    }
}

/// Mutable views of one step of a [`LinGaussPolicy`]
/// ([`step_mut_unchecked`](LinGaussPolicy::step_mut_unchecked)).
#[derive(Debug)]
pub struct PolicyStepMut<'a> {
    /// `K_t` (`dU × dX`).
    pub gain: MatMut<'a, f64>,
    /// `k_t` (`dU`).
    pub offset: ColMut<'a, f64>,
    /// `Σ_t` (`dU × dU`).
    pub covar: MatMut<'a, f64>,
    /// Upper Cholesky factor of `Σ_t`.
    pub chol: MatMut<'a, f64>,
    /// `Σ_t⁻¹`.
    pub precision: MatMut<'a, f64>,
}

/// JSON form of [`LinGaussPolicy`]: the reference's field names and time-major layouts.
/// `chol_pol_covar` and `inv_pol_covar` are optional on input (computed when absent) and
/// always written.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PolicyJson {
    pub K: Vec<Vec<Vec<f64>>>,
    pub k: Vec<Vec<f64>>,
    pub pol_covar: Vec<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chol_pol_covar: Option<Vec<Vec<Vec<f64>>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inv_pol_covar: Option<Vec<Vec<Vec<f64>>>>,
}

impl TryFrom<PolicyJson> for LinGaussPolicy {
    type Error = LinGaussError;
    fn try_from(j: PolicyJson) -> Result<Self> {
        let t_len = j.K.len();
        let du = j.K.first().map_or(0, |m| m.len());
        let dx = j.K.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let K = mats_from_nested("policy.K", &j.K, t_len, du, dx)?;
        let k = cols_from_nested("policy.k", &j.k, t_len, du)?;
        let S = mats_from_nested("policy.pol_covar", &j.pol_covar, t_len, du, du)?;
        match (j.chol_pol_covar, j.inv_pol_covar) {
            (Some(c), Some(i)) => {
                let c = mats_from_nested("policy.chol_pol_covar", &c, t_len, du, du)?;
                let i = mats_from_nested("policy.inv_pol_covar", &i, t_len, du, du)?;
                Self::from_parts(K, k, S, c, i)
            }
            _ => Self::new(K, k, S),
        }
    }
}

impl From<LinGaussPolicy> for PolicyJson {
    fn from(p: LinGaussPolicy) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        PolicyJson {
            K: nest(&p.K),
            k: p.k.iter().map(|c| col_to_vec(c.as_ref())).collect(),
            pol_covar: nest(&p.pol_covar),
            chol_pol_covar: Some(nest(&p.chol_pol_covar)),
            inv_pol_covar: Some(nest(&p.inv_pol_covar)),
        }
    }
}
