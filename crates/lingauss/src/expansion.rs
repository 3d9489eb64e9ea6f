//! The quadratic cost model from per-sample cost derivatives, re-expanded around the origin
//! exactly as the reference does (docs/reference.md §1, `Algorithm._eval_cost`; §13 row 2).
//!
//! For each sample `n` and step `t`, with the sample point `ŷ = [x_t; u_t]` and the derivatives
//! `l, lx, lu, lxx, luu, lux` taken there:
//!
//! ```text
//! cv_n = [lx; lu],   Cm_n = [[lxx, luxᵀ], [lux, luu]],
//! cc_n = l − ŷᵀ cv_n + ½ ŷᵀ Cm_n ŷ,   cv_n ← cv_n − Cm_n ŷ,
//! ```
//!
//! so that `l + cv_nᵀ(y − ŷ) + ½ (y − ŷ)ᵀ Cm_n (y − ŷ) = cc_n + cv_nᵀ y + ½ yᵀ Cm_n y`. The model
//! is the mean over samples of `cc_n`, `cv_n`, `Cm_n`; the sampled costs are `cs[n, t] = l`.
//!
//! Shapes: samples `X[N][T×dX]`, `U[N][T×dU]`; `N` [`CostDerivatives`] of `T` steps; output
//! [`QuadraticCost`] (`cc[T]`, `cv[T][dX+dU]`, `Cm[T][(dX+dU)²]`) and `cs[N×T]`.

use dense::matmul;
use faer::{Accum, Col, Mat};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{check_len, cols_from_nested, mats_from_nested};
use crate::quadcost::{CostDerivatives, QuadraticCost};
use crate::samples::TrajectorySamples;

/// Output of [`expand_cost`]: the sample-mean quadratic model and the sampled costs.
#[derive(Clone, Debug)]
pub struct CostExpansion {
    /// `cc[T]`, `cv[T][dX+dU]`, `Cm[T][(dX+dU)²]`, means over samples.
    pub cost: QuadraticCost,
    /// Sampled costs `cs[N×T]` (`cs[n, t] = l` of sample `n`).
    pub cs: Mat<f64>,
}

/// Builds the quadratic cost model and the sampled costs from `derivs[n]`, the derivatives
/// along sample `n` of `samples` (module docs).
pub fn expand_cost(
    samples: &TrajectorySamples,
    derivs: &[CostDerivatives],
) -> Result<CostExpansion> {
    let (n_samples, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
    check_len("cost_derivs (one per sample)", derivs.len(), n_samples)?;
    for (n, d) in derivs.iter().enumerate() {
        let found = (d.horizon(), d.dx(), d.du());
        if found != (t_len, dx, du) {
            return Err(LinGaussError::Shape {
                what: format!("cost_derivs[{n}] (T, dX, dU) against the samples"),
                expected: format!("{:?}", (t_len, dx, du)),
                found: format!("{found:?}"),
            });
        }
    }
    let nxu = dx + du;
    let inv_n = 1.0 / n_samples as f64;
    let mut cc = vec![0.0; t_len];
    let mut cv: Vec<Col<f64>> = (0..t_len).map(|_| Col::zeros(nxu)).collect();
    let mut Cm: Vec<Mat<f64>> = (0..t_len).map(|_| Mat::zeros(nxu, nxu)).collect();
    let mut cs = Mat::zeros(n_samples, t_len);
    let mut cm_n = Mat::<f64>::zeros(nxu, nxu);
    let mut cv_n = Col::<f64>::zeros(nxu);
    let mut yhat = Col::<f64>::zeros(nxu);
    let mut cm_y = Col::<f64>::zeros(nxu);
    for (n, d) in derivs.iter().enumerate() {
        for t in 0..t_len {
            let l = d.l()[t];
            cs[(n, t)] = l;
            yhat.as_mut()
                .subrows_mut(0, dx)
                .copy_from(samples.state(n, t).transpose());
            yhat.as_mut()
                .subrows_mut(dx, du)
                .copy_from(samples.action(n, t).transpose());
            cv_n.as_mut().subrows_mut(0, dx).copy_from(d.lx(t));
            cv_n.as_mut().subrows_mut(dx, du).copy_from(d.lu(t));
            cm_n.as_mut()
                .submatrix_mut(0, 0, dx, dx)
                .copy_from(d.lxx(t));
            cm_n.as_mut()
                .submatrix_mut(0, dx, dx, du)
                .copy_from(d.lux(t).transpose());
            cm_n.as_mut()
                .submatrix_mut(dx, 0, du, dx)
                .copy_from(d.lux(t));
            cm_n.as_mut()
                .submatrix_mut(dx, dx, du, du)
                .copy_from(d.luu(t));
            matmul(
                cm_y.as_mut().as_mat_mut(),
                Accum::Replace,
                cm_n.as_ref(),
                yhat.as_ref().as_mat(),
                1.0,
            );
            let (mut y_cv, mut y_cm_y) = (0.0, 0.0);
            for i in 0..nxu {
                y_cv += yhat[i] * cv_n[i];
                y_cm_y += yhat[i] * cm_y[i];
            }
            cc[t] += inv_n * (l - y_cv + 0.5 * y_cm_y);
            for i in 0..nxu {
                cv[t][i] += inv_n * (cv_n[i] - cm_y[i]);
            }
            for j in 0..nxu {
                for i in 0..nxu {
                    Cm[t][(i, j)] += inv_n * cm_n[(i, j)];
                }
            }
        }
    }
    Ok(CostExpansion {
        cost: QuadraticCost::new(cc, cv, Cm)?,
        cs,
    })
}

/// JSON form of `N` trajectories' cost derivatives stacked sample-major, as the golden files
/// store them: `l[N][T]`, `lx[N][T][dX]`, `lu[N][T][dU]`, `lxx[N][T][dX][dX]`,
/// `luu[N][T][dU][dU]`, `lux[N][T][dU][dX]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct StackedCostDerivativesJson {
    pub l: Vec<Vec<f64>>,
    pub lx: Vec<Vec<Vec<f64>>>,
    pub lu: Vec<Vec<Vec<f64>>>,
    pub lxx: Vec<Vec<Vec<Vec<f64>>>>,
    pub luu: Vec<Vec<Vec<Vec<f64>>>>,
    pub lux: Vec<Vec<Vec<Vec<f64>>>>,
}

impl StackedCostDerivativesJson {
    /// Splits into one [`CostDerivatives`] per sample; errors name the sample,
    /// e.g. `cost_derivs[3]: cost.lxx[2][1]`.
    pub fn into_per_sample(self) -> Result<Vec<CostDerivatives>> {
        let n = self.l.len();
        check_len("cost_derivs.lx", self.lx.len(), n)?;
        check_len("cost_derivs.lu", self.lu.len(), n)?;
        check_len("cost_derivs.lxx", self.lxx.len(), n)?;
        check_len("cost_derivs.luu", self.luu.len(), n)?;
        check_len("cost_derivs.lux", self.lux.len(), n)?;
        let t_len = self.l.first().map_or(0, |v| v.len());
        let dx = self
            .lx
            .first()
            .and_then(|m| m.first())
            .map_or(0, |v| v.len());
        let du = self
            .lu
            .first()
            .and_then(|m| m.first())
            .map_or(0, |v| v.len());
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let one = || -> Result<CostDerivatives> {
                check_len("cost.l", self.l[i].len(), t_len)?;
                CostDerivatives::new(
                    self.l[i].clone(),
                    cols_from_nested("cost.lx", &self.lx[i], t_len, dx)?,
                    cols_from_nested("cost.lu", &self.lu[i], t_len, du)?,
                    mats_from_nested("cost.lxx", &self.lxx[i], t_len, dx, dx)?,
                    mats_from_nested("cost.luu", &self.luu[i], t_len, du, du)?,
                    mats_from_nested("cost.lux", &self.lux[i], t_len, du, dx)?,
                )
            };
            out.push(one().map_err(|e| e.at(&format!("cost_derivs[{i}]")))?);
        }
        Ok(out)
    }
}
