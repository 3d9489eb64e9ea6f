//! Linear-Gaussian dynamics `x_{t+1} ~ N(Fm_t [x_t; u_t] + fv_t, Σ_dyn,t)` with an initial-state
//! distribution `x_0 ~ N(x0mu, x0sigma)`.

use faer::{Col, ColRef, Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{
    check_finite, check_finite_col, check_len, check_psd, check_shape, check_symmetric,
    col_from_slice, col_to_vec, cols_from_nested, mat_from_rows, mat_to_rows, mats_from_nested,
};

/// Fitted (or true) linear-Gaussian dynamics over `T` steps, time-major:
/// `Fm[T][dX × (dX+dU)]`, `fv[T][dX]`, `dyn_covar[T][dX × dX]`, plus `x0mu[dX]`, `x0sigma[dX × dX]`.
/// By the reference's convention the slice `t = T−1` is unused (left at zero by the fitters).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "DynamicsJson", into = "DynamicsJson")]
pub struct LinGaussDynamics {
    Fm: Vec<Mat<f64>>,
    fv: Vec<Col<f64>>,
    dyn_covar: Vec<Mat<f64>>,
    x0mu: Col<f64>,
    x0sigma: Mat<f64>,
}

impl LinGaussDynamics {
    /// Builds dynamics, checking shapes, finiteness and that every covariance is symmetric
    /// positive semi-definite (round-off tolerated).
    pub fn new(
        Fm: Vec<Mat<f64>>,
        fv: Vec<Col<f64>>,
        dyn_covar: Vec<Mat<f64>>,
        x0mu: Col<f64>,
        x0sigma: Mat<f64>,
    ) -> Result<Self> {
        let d = Self::new_psd_unchecked(Fm, fv, dyn_covar, x0mu, x0sigma)?;
        for t in 0..d.horizon() {
            check_psd(&format!("dynamics.dyn_covar[{t}]"), d.dyn_covar(t))?;
        }
        check_psd("dynamics.x0sigma", d.x0sigma())?;
        Ok(d)
    }

    /// As [`new`](Self::new), but the covariances are only checked to be finite and symmetric,
    /// not positive semi-definite (no eigenvalue test).
    ///
    /// For fitters whose covariances are PSD by construction up to round-off (e.g. a Schur
    /// complement `Σ_x'x' − Vᵀ V`) and which check definiteness against the scale of their own
    /// data: a fitted `dyn_covar` of a (nearly) deterministic system is zero up to round-off, and
    /// the relative eigenvalue test of [`new`](Self::new) would reject it. What breaks if the
    /// caller is wrong: a forward pass may produce an indefinite state covariance.
    pub fn new_psd_unchecked(
        Fm: Vec<Mat<f64>>,
        fv: Vec<Col<f64>>,
        dyn_covar: Vec<Mat<f64>>,
        x0mu: Col<f64>,
        x0sigma: Mat<f64>,
    ) -> Result<Self> {
        if Fm.is_empty() {
            return Err(LinGaussError::Invalid {
                what: "dynamics.Fm".to_owned(),
                reason: "dynamics need at least one time step".to_owned(),
            });
        }
        let t_len = Fm.len();
        let dx = Fm[0].nrows();
        let dxu = Fm[0].ncols();
        if dxu < dx {
            return Err(LinGaussError::Shape {
                what: "dynamics.Fm[0]".to_owned(),
                expected: format!("[{dx}, {dx} + dU]"),
                found: format!("[{dx}, {dxu}]"),
            });
        }
        check_len("dynamics.fv", fv.len(), t_len)?;
        check_len("dynamics.dyn_covar", dyn_covar.len(), t_len)?;
        for t in 0..t_len {
            let w = format!("dynamics.Fm[{t}]");
            check_shape(&w, Fm[t].as_ref(), dx, dxu)?;
            check_finite(&w, Fm[t].as_ref())?;
            let w = format!("dynamics.fv[{t}]");
            check_len(&w, fv[t].nrows(), dx)?;
            check_finite_col(&w, fv[t].as_ref())?;
            let w = format!("dynamics.dyn_covar[{t}]");
            check_shape(&w, dyn_covar[t].as_ref(), dx, dx)?;
            check_finite(&w, dyn_covar[t].as_ref())?;
            check_symmetric(&w, dyn_covar[t].as_ref())?;
        }
        check_len("dynamics.x0mu", x0mu.nrows(), dx)?;
        check_finite_col("dynamics.x0mu", x0mu.as_ref())?;
        check_shape("dynamics.x0sigma", x0sigma.as_ref(), dx, dx)?;
        check_finite("dynamics.x0sigma", x0sigma.as_ref())?;
        check_symmetric("dynamics.x0sigma", x0sigma.as_ref())?;
        Ok(Self {
            Fm,
            fv,
            dyn_covar,
            x0mu,
            x0sigma,
        })
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.Fm.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.Fm[0].nrows()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.Fm[0].ncols() - self.dx()
    }
    /// `Fm_t` (`dX × (dX+dU)`), acting on `y = [x; u]`.
    pub fn fm(&self, t: usize) -> MatRef<'_, f64> {
        self.Fm[t].as_ref()
    }
    /// `fv_t` (`dX`).
    pub fn fv(&self, t: usize) -> ColRef<'_, f64> {
        self.fv[t].as_ref()
    }
    /// `Σ_dyn,t` (`dX × dX`).
    pub fn dyn_covar(&self, t: usize) -> MatRef<'_, f64> {
        self.dyn_covar[t].as_ref()
    }
    /// Initial-state mean (`dX`).
    pub fn x0mu(&self) -> ColRef<'_, f64> {
        self.x0mu.as_ref()
    }
    /// Initial-state covariance (`dX × dX`).
    pub fn x0sigma(&self) -> MatRef<'_, f64> {
        self.x0sigma.as_ref()
    }
}

/// JSON form of [`LinGaussDynamics`]: the reference's `traj_info` field names.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DynamicsJson {
    pub Fm: Vec<Vec<Vec<f64>>>,
    pub fv: Vec<Vec<f64>>,
    pub dyn_covar: Vec<Vec<Vec<f64>>>,
    pub x0mu: Vec<f64>,
    pub x0sigma: Vec<Vec<f64>>,
}

impl TryFrom<DynamicsJson> for LinGaussDynamics {
    type Error = LinGaussError;
    fn try_from(j: DynamicsJson) -> Result<Self> {
        let t_len = j.Fm.len();
        let dx = j.Fm.first().map_or(0, |m| m.len());
        let dxu = j.Fm.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let Fm = mats_from_nested("dynamics.Fm", &j.Fm, t_len, dx, dxu)?;
        let fv = cols_from_nested("dynamics.fv", &j.fv, t_len, dx)?;
        let S = mats_from_nested("dynamics.dyn_covar", &j.dyn_covar, t_len, dx, dx)?;
        let x0mu = col_from_slice("dynamics.x0mu", &j.x0mu, dx)?;
        let x0sigma = mat_from_rows("dynamics.x0sigma", &j.x0sigma, dx, dx)?;
        Self::new(Fm, fv, S, x0mu, x0sigma)
    }
}

impl From<LinGaussDynamics> for DynamicsJson {
    fn from(d: LinGaussDynamics) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        DynamicsJson {
            Fm: nest(&d.Fm),
            fv: d.fv.iter().map(|c| col_to_vec(c.as_ref())).collect(),
            dyn_covar: nest(&d.dyn_covar),
            x0mu: col_to_vec(d.x0mu.as_ref()),
            x0sigma: mat_to_rows(d.x0sigma.as_ref()),
        }
    }
}
