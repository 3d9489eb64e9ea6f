//! Quadratic cost models over `y = [x; u]`: the per-sample derivatives a cost function returns
//! and the time-varying expansion `c_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y` the optimisers use.

use faer::{Col, ColRef, Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{
    check_finite, check_finite_col, check_len, check_shape, check_symmetric, col_to_vec,
    cols_from_nested, mat_to_rows, mats_from_nested,
};

/// Derivatives of a cost along one trajectory, as a cost function returns them:
/// `l[T]`, `lx[T][dX]`, `lu[T][dU]`, `lxx[T][dX×dX]`, `luu[T][dU×dU]`, `lux[T][dU×dX]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "CostDerivativesJson", into = "CostDerivativesJson")]
pub struct CostDerivatives {
    l: Vec<f64>,
    lx: Vec<Col<f64>>,
    lu: Vec<Col<f64>>,
    lxx: Vec<Mat<f64>>,
    luu: Vec<Mat<f64>>,
    lux: Vec<Mat<f64>>,
}

impl CostDerivatives {
    /// Builds the derivatives of one trajectory, checking shapes, finiteness and the symmetry
    /// of `lxx` and `luu`.
    pub fn new(
        l: Vec<f64>,
        lx: Vec<Col<f64>>,
        lu: Vec<Col<f64>>,
        lxx: Vec<Mat<f64>>,
        luu: Vec<Mat<f64>>,
        lux: Vec<Mat<f64>>,
    ) -> Result<Self> {
        let t_len = l.len();
        if t_len == 0 || lx.is_empty() || lu.is_empty() {
            return Err(LinGaussError::Invalid {
                what: "cost.l".to_owned(),
                reason: "need at least one time step".to_owned(),
            });
        }
        let (dx, du) = (lx[0].nrows(), lu[0].nrows());
        check_len("cost.lx", lx.len(), t_len)?;
        check_len("cost.lu", lu.len(), t_len)?;
        check_len("cost.lxx", lxx.len(), t_len)?;
        check_len("cost.luu", luu.len(), t_len)?;
        check_len("cost.lux", lux.len(), t_len)?;
        for t in 0..t_len {
            if !l[t].is_finite() {
                return Err(LinGaussError::NonFinite {
                    what: "cost.l".to_owned(),
                    row: t,
                    col: 0,
                    value: l[t],
                });
            }
            let w = format!("cost.lx[{t}]");
            check_len(&w, lx[t].nrows(), dx)?;
            check_finite_col(&w, lx[t].as_ref())?;
            let w = format!("cost.lu[{t}]");
            check_len(&w, lu[t].nrows(), du)?;
            check_finite_col(&w, lu[t].as_ref())?;
            let w = format!("cost.lxx[{t}]");
            check_shape(&w, lxx[t].as_ref(), dx, dx)?;
            check_finite(&w, lxx[t].as_ref())?;
            check_symmetric(&w, lxx[t].as_ref())?;
            let w = format!("cost.luu[{t}]");
            check_shape(&w, luu[t].as_ref(), du, du)?;
            check_finite(&w, luu[t].as_ref())?;
            check_symmetric(&w, luu[t].as_ref())?;
            let w = format!("cost.lux[{t}]");
            check_shape(&w, lux[t].as_ref(), du, dx)?;
            check_finite(&w, lux[t].as_ref())?;
        }
        Ok(Self {
            l,
            lx,
            lu,
            lxx,
            luu,
            lux,
        })
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.l.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.lx[0].nrows()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.lu[0].nrows()
    }
    /// Cost values `l[T]`.
    pub fn l(&self) -> &[f64] {
        &self.l
    }
    /// `∂l/∂x` at step t.
    pub fn lx(&self, t: usize) -> ColRef<'_, f64> {
        self.lx[t].as_ref()
    }
    /// `∂l/∂u` at step t.
    pub fn lu(&self, t: usize) -> ColRef<'_, f64> {
        self.lu[t].as_ref()
    }
    /// `∂²l/∂x²` at step t.
    pub fn lxx(&self, t: usize) -> MatRef<'_, f64> {
        self.lxx[t].as_ref()
    }
    /// `∂²l/∂u²` at step t.
    pub fn luu(&self, t: usize) -> MatRef<'_, f64> {
        self.luu[t].as_ref()
    }
    /// `∂²l/∂u∂x` at step t (`dU × dX`).
    pub fn lux(&self, t: usize) -> MatRef<'_, f64> {
        self.lux[t].as_ref()
    }
}

/// A time-varying quadratic cost over `y = [x; u]` (`dX+dU`): `cc[T]`, `cv[T][dX+dU]`,
/// `Cm[T][(dX+dU)×(dX+dU)]`, with `c_t(y) ≈ cc_t + cv_tᵀ y + ½ yᵀ Cm_t y`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "QuadraticCostJson", into = "QuadraticCostJson")]
pub struct QuadraticCost {
    cc: Vec<f64>,
    cv: Vec<Col<f64>>,
    Cm: Vec<Mat<f64>>,
}

impl QuadraticCost {
    /// Builds a quadratic cost, checking shapes, finiteness and the symmetry of `Cm`.
    pub fn new(cc: Vec<f64>, cv: Vec<Col<f64>>, Cm: Vec<Mat<f64>>) -> Result<Self> {
        let t_len = cc.len();
        if t_len == 0 || cv.is_empty() {
            return Err(LinGaussError::Invalid {
                what: "cost.cc".to_owned(),
                reason: "need at least one time step".to_owned(),
            });
        }
        let n = cv[0].nrows();
        check_len("cost.cv", cv.len(), t_len)?;
        check_len("cost.Cm", Cm.len(), t_len)?;
        for t in 0..t_len {
            if !cc[t].is_finite() {
                return Err(LinGaussError::NonFinite {
                    what: "cost.cc".to_owned(),
                    row: t,
                    col: 0,
                    value: cc[t],
                });
            }
            let w = format!("cost.cv[{t}]");
            check_len(&w, cv[t].nrows(), n)?;
            check_finite_col(&w, cv[t].as_ref())?;
            let w = format!("cost.Cm[{t}]");
            check_shape(&w, Cm[t].as_ref(), n, n)?;
            check_finite(&w, Cm[t].as_ref())?;
            check_symmetric(&w, Cm[t].as_ref())?;
        }
        Ok(Self { cc, cv, Cm })
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.cc.len()
    }
    /// Dimension of `y = [x; u]`.
    pub fn dxu(&self) -> usize {
        self.cv[0].nrows()
    }
    /// Constant terms `cc[T]`.
    pub fn cc(&self) -> &[f64] {
        &self.cc
    }
    /// Linear term `cv_t`.
    pub fn cv(&self, t: usize) -> ColRef<'_, f64> {
        self.cv[t].as_ref()
    }
    /// Quadratic term `Cm_t`.
    pub fn cm(&self, t: usize) -> MatRef<'_, f64> {
        self.Cm[t].as_ref()
    }
}

/// JSON form of [`CostDerivatives`] (one trajectory; the golden files stack these `[N][T]…`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CostDerivativesJson {
    pub l: Vec<f64>,
    pub lx: Vec<Vec<f64>>,
    pub lu: Vec<Vec<f64>>,
    pub lxx: Vec<Vec<Vec<f64>>>,
    pub luu: Vec<Vec<Vec<f64>>>,
    pub lux: Vec<Vec<Vec<f64>>>,
}

impl TryFrom<CostDerivativesJson> for CostDerivatives {
    type Error = LinGaussError;
    fn try_from(j: CostDerivativesJson) -> Result<Self> {
        let t_len = j.l.len();
        let dx = j.lx.first().map_or(0, |v| v.len());
        let du = j.lu.first().map_or(0, |v| v.len());
        Self::new(
            j.l,
            cols_from_nested("cost.lx", &j.lx, t_len, dx)?,
            cols_from_nested("cost.lu", &j.lu, t_len, du)?,
            mats_from_nested("cost.lxx", &j.lxx, t_len, dx, dx)?,
            mats_from_nested("cost.luu", &j.luu, t_len, du, du)?,
            mats_from_nested("cost.lux", &j.lux, t_len, du, dx)?,
        )
    }
}

impl From<CostDerivatives> for CostDerivativesJson {
    fn from(c: CostDerivatives) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        let vecs = |v: &[Col<f64>]| v.iter().map(|c| col_to_vec(c.as_ref())).collect();
        CostDerivativesJson {
            l: c.l,
            lx: vecs(&c.lx),
            lu: vecs(&c.lu),
            lxx: nest(&c.lxx),
            luu: nest(&c.luu),
            lux: nest(&c.lux),
        }
    }
}

/// JSON form of [`QuadraticCost`]: the reference's `traj_info` names `cc`, `cv`, `Cm`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct QuadraticCostJson {
    pub cc: Vec<f64>,
    pub cv: Vec<Vec<f64>>,
    pub Cm: Vec<Vec<Vec<f64>>>,
}

impl TryFrom<QuadraticCostJson> for QuadraticCost {
    type Error = LinGaussError;
    fn try_from(j: QuadraticCostJson) -> Result<Self> {
        let t_len = j.cc.len();
        let n = j.cv.first().map_or(0, |v| v.len());
        Self::new(
            j.cc,
            cols_from_nested("cost.cv", &j.cv, t_len, n)?,
            mats_from_nested("cost.Cm", &j.Cm, t_len, n, n)?,
        )
    }
}

impl From<QuadraticCost> for QuadraticCostJson {
    fn from(c: QuadraticCost) -> Self {
        QuadraticCostJson {
            cc: c.cc,
            cv: c.cv.iter().map(|v| col_to_vec(v.as_ref())).collect(),
            Cm: c.Cm.iter().map(|m| mat_to_rows(m.as_ref())).collect(),
        }
    }
}
