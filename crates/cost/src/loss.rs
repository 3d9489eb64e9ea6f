//! Loss shapes on a weighted residual and their chain rule through residual Jacobians
//! (the reference's `evall1l2term` / `evallogl2term`, docs/reference.md §1, paper Eq. 8).
//!
//! For one time step with residual `d ∈ ℝ^Dd`, per-dimension weights `wp ∈ ℝ^Dd` (≥ 0) and
//! `q = alpha + Σ_i (wp_i d_i)²`:
//!
//! * sqrt shape ([`LossShape::L1L2`]): `ℓ = ½ l2 Σ_i wp_i d_i² + l1 √q`;
//! * log shape ([`LossShape::LogL2`]): `ℓ = ½ l2 Σ_i wp_i d_i² + ½ l1 log q`.
//!
//! `wp` enters the l2 part linearly and the l1 part squared (docs/reference.md §13 row 3: that is
//! the definition). With `s_i = wp_i² d_i` the residual-space derivatives are
//!
//! * `∂ℓ/∂d_i = l2 wp_i d_i + l1 g s_i`,
//! * `∂²ℓ/∂d_i∂d_j = δ_ij (l2 wp_i + l1 g wp_i²) − l1 c s_i s_j`,
//!
//! with `g = q^{-1/2}`, `c = q^{-3/2}` (sqrt) and `g = 1/q`, `c = 2/q²` (log). The reference's
//! log Hessian uses `c = 1/q²` (the factor 2 is missing, docs/reference.md §13 row 4); select it
//! with [`LogHessian::Reference`]. The state-space derivatives for `d = d(x)` with Jacobian
//! `Jd = ∂d/∂x` (`Dd × Dx`) and second derivatives `Jdd_i = ∂²d_i/∂x²` (`Dx × Dx` each) are
//!
//! * `lx = Jdᵀ ∂ℓ/∂d`,
//! * `lxx = Jdᵀ (∂²ℓ/∂d²) Jd + ½ Σ_i (∂ℓ/∂d_i) (Jdd_i + Jdd_iᵀ)`.
//!
//! Paper Eq. 8, `ℓ(z) = ½ α‖z‖² + β √(γ + ‖z‖²)`, is the sqrt shape with `wp = 1`,
//! `l2 = α`, `l1 = β`, `alpha = γ`.

use dense::matmul;
use faer::{Accum, Col, ColMut, ColRef, Mat, MatMut, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{
    check_finite_mat_lazy, check_finite_scalar, check_finite_slice, check_len, check_len_lazy,
    check_nonneg_scalar, check_nonneg_slice, check_shape, check_shape_lazy, CostError, Result,
};

/// Which loss shape is applied to the weighted residual.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossShape {
    /// `½ l2 Σ wp d² + l1 √(alpha + Σ (wp d)²)`: the reference's `evall1l2term`, paper Eq. 8.
    #[default]
    #[serde(alias = "evall1l2term")]
    L1L2,
    /// `½ l2 Σ wp d² + ½ l1 log(alpha + Σ (wp d)²)`: the reference's `evallogl2term`.
    #[serde(alias = "evallogl2term")]
    LogL2,
}

/// Hessian of the log shape.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogHessian {
    /// The exact Hessian (default).
    #[default]
    Exact,
    /// The reference's Hessian, whose outer-product term lacks a factor 2
    /// (docs/reference.md §13 row 4; `golden/costs.json` stores it).
    Reference,
}

impl LogHessian {
    /// The Hessian [`Fidelity`](lingauss::Fidelity) names: exact when fixed, the reference's.
    pub fn for_fidelity(fidelity: lingauss::Fidelity) -> Self {
        match fidelity {
            lingauss::Fidelity::Fixed => LogHessian::Exact,
            lingauss::Fidelity::Reference => LogHessian::Reference,
        }
    }
}

/// A loss shape with its parameters. Defaults are the reference's `COST_STATE`:
/// sqrt shape, `l1 = 0`, `l2 = 1`, `alpha = 1e-2`, exact log Hessian.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Loss {
    /// Shape (default [`LossShape::L1L2`]).
    pub shape: LossShape,
    /// Weight of the sqrt / log part (paper β); ≥ 0. Default 0.
    pub l1: f64,
    /// Weight of the quadratic part (paper α); ≥ 0. Default 1.
    pub l2: f64,
    /// Constant inside the sqrt / log (paper γ); > 0. Default 1e-2.
    pub alpha: f64,
    /// Log-shape Hessian (default [`LogHessian::Exact`]); ignored by the sqrt shape.
    pub log_hessian: LogHessian,
}

impl Default for Loss {
    fn default() -> Self {
        Self {
            shape: LossShape::L1L2,
            l1: 0.0,
            l2: 1.0,
            alpha: 1e-2,
            log_hessian: LogHessian::Exact,
        }
    }
}

/// Derivatives of a loss along a trajectory, as the reference's `evall1l2term` returns them:
/// `l[T]`, `lx` (`T × Dx`, row t = `∂ℓ_t/∂x_t`), `lxx[T]` (`Dx × Dx` each).
#[derive(Clone, Debug)]
pub struct LossDerivatives {
    /// Loss values `l[T]`.
    pub l: Vec<f64>,
    /// Gradients, `T × Dx`.
    pub lx: Mat<f64>,
    /// Hessians, `T` matrices `Dx × Dx`.
    pub lxx: Vec<Mat<f64>>,
}

/// Scratch space for [`Loss::eval_step`]: residual-space gradient and Hessian and a
/// `Dd × Dx` product buffer. Made once and reused; it resizes itself (allocating) only
/// when `Dd` or `Dx` change.
#[derive(Clone, Debug)]
pub struct LossWorkspace {
    d1: Col<f64>,
    d2: Mat<f64>,
    tmp: Mat<f64>,
}

impl LossWorkspace {
    /// A workspace for residual dimension `Dd` and state dimension `Dx`.
    pub fn new(Dd: usize, Dx: usize) -> Self {
        Self {
            d1: Col::zeros(Dd),
            d2: Mat::zeros(Dd, Dd),
            tmp: Mat::zeros(Dd, Dx),
        }
    }

    fn ensure(&mut self, Dd: usize, Dx: usize) {
        if self.d1.nrows() != Dd || self.tmp.ncols() != Dx {
            *self = Self::new(Dd, Dx);
        }
    }

    /// The residual-space gradient `∂ℓ/∂d` of the last [`Loss::eval_step`] (`Dd`).
    pub fn grad_d(&self) -> ColRef<'_, f64> {
        self.d1.as_ref()
    }

    /// The residual-space Hessian `∂²ℓ/∂d²` of the last [`Loss::eval_step`] (`Dd × Dd`).
    pub fn hess_d(&self) -> MatRef<'_, f64> {
        self.d2.as_ref()
    }
}

impl Loss {
    /// The sqrt shape (`evall1l2term`) with the given weights.
    pub fn l1l2(l1: f64, l2: f64, alpha: f64) -> Self {
        Self {
            shape: LossShape::L1L2,
            l1,
            l2,
            alpha,
            log_hessian: LogHessian::Exact,
        }
    }

    /// The log shape (`evallogl2term`) with the given weights and Hessian mode.
    pub fn logl2(l1: f64, l2: f64, alpha: f64, log_hessian: LogHessian) -> Self {
        Self {
            shape: LossShape::LogL2,
            l1,
            l2,
            alpha,
            log_hessian,
        }
    }

    /// Checks `l1 ≥ 0`, `l2 ≥ 0`, `alpha > 0`, all finite.
    pub fn validate(&self) -> Result<()> {
        check_nonneg_scalar("loss.l1", self.l1)?;
        check_nonneg_scalar("loss.l2", self.l2)?;
        check_finite_scalar("loss.alpha", self.alpha)?;
        if self.alpha <= 0.0 {
            return Err(CostError::Invalid {
                what: "loss.alpha".to_owned(),
                reason: format!("must be > 0, found {}", self.alpha),
            });
        }
        Ok(())
    }

    /// Loss value, residual-space gradient `d1 = ∂ℓ/∂d` and Hessian `d2 = ∂²ℓ/∂d²`.
    /// Lengths are assumed consistent (callers check); no allocation.
    pub(crate) fn residual_kernel(
        &self,
        wp: &[f64],
        d: &[f64],
        mut d1: ColMut<'_, f64>,
        mut d2: MatMut<'_, f64>,
    ) -> f64 {
        let n = wp.len().min(d.len()).min(d1.nrows());
        let mut quad = 0.0;
        let mut q = self.alpha;
        for i in 0..n {
            quad += wp[i] * d[i] * d[i];
            let wd = wp[i] * d[i];
            q += wd * wd;
        }
        let (g, c, val) = match self.shape {
            LossShape::L1L2 => {
                let r = q.sqrt();
                (1.0 / r, 1.0 / (q * r), r)
            }
            LossShape::LogL2 => {
                let c = match self.log_hessian {
                    LogHessian::Exact => 2.0 / (q * q),
                    LogHessian::Reference => 1.0 / (q * q),
                };
                (1.0 / q, c, 0.5 * q.ln())
            }
        };
        let (l1, l2) = (self.l1, self.l2);
        for i in 0..n {
            let s_i = wp[i] * wp[i] * d[i];
            d1[i] = l2 * wp[i] * d[i] + l1 * g * s_i;
            for j in 0..n {
                let s_j = wp[j] * wp[j] * d[j];
                d2[(i, j)] = -l1 * c * s_i * s_j;
            }
            d2[(i, i)] += l2 * wp[i] + l1 * g * wp[i] * wp[i];
        }
        0.5 * l2 * quad + l1 * val
    }

    /// One time step in residual space: returns `ℓ`, writes `∂ℓ/∂d` into `d1` (`Dd`) and
    /// `∂²ℓ/∂d²` into `d2` (`Dd × Dd`). `wp` and `d` have length `Dd`; `wp ≥ 0`.
    pub fn eval_residual(
        &self,
        wp: &[f64],
        d: &[f64],
        d1: ColMut<'_, f64>,
        d2: MatMut<'_, f64>,
    ) -> Result<f64> {
        self.validate()?;
        let dd = d.len();
        check_len("wp", wp.len(), dd)?;
        check_len("d1", d1.nrows(), dd)?;
        check_shape("d2", (d2.nrows(), d2.ncols()), (dd, dd))?;
        check_nonneg_slice("wp", 0, wp)?;
        check_finite_slice("d", 0, d)?;
        Ok(self.residual_kernel(wp, d, d1, d2))
    }

    /// One time step in state space: returns `ℓ` and writes `lx = Jdᵀ ∂ℓ/∂d` (`Dx`) and
    /// `lxx = Jdᵀ ∂²ℓ/∂d² Jd + ½ Σ_i ∂ℓ/∂d_i (Jdd_i + Jdd_iᵀ)` (`Dx × Dx`), overwriting them.
    ///
    /// Shapes: `wp`, `d`: `Dd`; `jd`: `Dd × Dx`; `jdd`: `Dd` matrices `Dx × Dx` (`None` = 0);
    /// `Dx = lx.nrows()`. Errors on shape mismatch, non-finite input or a negative weight
    /// (reported at row 0). Does not allocate once `ws` has the right size.
    pub fn eval_step(
        &self,
        wp: &[f64],
        d: &[f64],
        jd: MatRef<'_, f64>,
        jdd: Option<&[Mat<f64>]>,
        lx: ColMut<'_, f64>,
        lxx: MatMut<'_, f64>,
        ws: &mut LossWorkspace,
    ) -> Result<f64> {
        self.validate()?;
        let (dd, dx) = (d.len(), lx.nrows());
        check_step_inputs(0, wp, d, jd, jdd, dx)?;
        check_shape("lxx", (lxx.nrows(), lxx.ncols()), (dx, dx))?;
        ws.ensure(dd, dx);
        Ok(self.step_unchecked(wp, d, jd, jdd, lx, lxx, ws))
    }

    /// [`Loss::eval_step`] without the checks: shapes are consistent, `ws` is sized.
    fn step_unchecked(
        &self,
        wp: &[f64],
        d: &[f64],
        jd: MatRef<'_, f64>,
        jdd: Option<&[Mat<f64>]>,
        mut lx: ColMut<'_, f64>,
        mut lxx: MatMut<'_, f64>,
        ws: &mut LossWorkspace,
    ) -> f64 {
        let l = self.residual_kernel(wp, d, ws.d1.as_mut(), ws.d2.as_mut());
        // lx = Jdᵀ d1
        matmul(
            lx.as_mut().as_mat_mut(),
            Accum::Replace,
            jd.transpose(),
            ws.d1.as_ref().as_mat(),
            1.0,
        );
        // lxx = Jdᵀ (d2 Jd)
        matmul(ws.tmp.as_mut(), Accum::Replace, ws.d2.as_ref(), jd, 1.0);
        matmul(
            lxx.as_mut(),
            Accum::Replace,
            jd.transpose(),
            ws.tmp.as_ref(),
            1.0,
        );
        if let Some(jdd) = jdd {
            let dx = lxx.nrows();
            for (i, h) in jdd.iter().enumerate() {
                let w = 0.5 * ws.d1[i];
                for b in 0..dx {
                    for a in 0..dx {
                        lxx[(a, b)] += w * (h[(a, b)] + h[(b, a)]);
                    }
                }
            }
        }
        lingauss::linalg::symmetrize_in_place(lxx);
        l
    }

    /// The whole trajectory, as the reference's `evall1l2term(wp, d, Jd, Jdd, l1, l2, alpha)`:
    /// `wp`, `d` are `T × Dd`; `jd` holds `T` matrices `Dd × Dx`; `jdd` holds `T` lists of `Dd`
    /// matrices `Dx × Dx` (`None` = all zero). Errors name the field and the time step (row).
    pub fn eval_trajectory(
        &self,
        wp: MatRef<'_, f64>,
        d: MatRef<'_, f64>,
        jd: &[Mat<f64>],
        jdd: Option<&[Vec<Mat<f64>>]>,
    ) -> Result<LossDerivatives> {
        self.validate()?;
        let (t_len, dd) = (d.nrows(), d.ncols());
        check_shape("wp", (wp.nrows(), wp.ncols()), (t_len, dd))?;
        check_len("Jd", jd.len(), t_len)?;
        if let Some(jdd) = jdd {
            check_len("Jdd", jdd.len(), t_len)?;
        }
        let dx = jd.first().map_or(0, |m| m.ncols());
        let mut ws = LossWorkspace::new(dd, dx);
        let mut out = LossDerivatives {
            l: vec![0.0; t_len],
            lx: Mat::zeros(t_len, dx),
            lxx: (0..t_len).map(|_| Mat::zeros(dx, dx)).collect(),
        };
        let mut lx_t = Col::<f64>::zeros(dx);
        let (mut wp_t, mut d_t) = (vec![0.0; dd], vec![0.0; dd]);
        for t in 0..t_len {
            for i in 0..dd {
                wp_t[i] = wp[(t, i)];
                d_t[i] = d[(t, i)];
            }
            let jdd_t = jdd.map(|v| v[t].as_slice());
            check_step_inputs(t, &wp_t, &d_t, jd[t].as_ref(), jdd_t, dx)?;
            out.l[t] = self.step_unchecked(
                &wp_t,
                &d_t,
                jd[t].as_ref(),
                jdd_t,
                lx_t.as_mut(),
                out.lxx[t].as_mut(),
                &mut ws,
            );
            for a in 0..dx {
                out.lx[(t, a)] = lx_t[a];
            }
        }
        Ok(out)
    }
}

/// Validates one step's residual inputs; `row` is the time step named in errors.
fn check_step_inputs(
    row: usize,
    wp: &[f64],
    d: &[f64],
    jd: MatRef<'_, f64>,
    jdd: Option<&[Mat<f64>]>,
    dx: usize,
) -> Result<()> {
    let dd = d.len();
    check_len_lazy(|| format!("wp[{row}]"), wp.len(), dd)?;
    check_nonneg_slice("wp", row, wp)?;
    check_finite_slice("d", row, d)?;
    check_shape_lazy(|| format!("Jd[{row}]"), (jd.nrows(), jd.ncols()), (dd, dx))?;
    check_finite_mat_lazy(|| format!("Jd[{row}]"), jd)?;
    if let Some(jdd) = jdd {
        check_len_lazy(|| format!("Jdd[{row}]"), jdd.len(), dd)?;
        for (i, h) in jdd.iter().enumerate() {
            let w = || format!("Jdd[{row}][{i}]");
            check_shape_lazy(w, (h.nrows(), h.ncols()), (dx, dx))?;
            check_finite_mat_lazy(w, h.as_ref())?;
        }
    }
    Ok(())
}

/// The reference's `evall1l2term(wp, d, Jd, Jdd, l1, l2, alpha)`: sqrt shape over a
/// trajectory. Shapes as in [`Loss::eval_trajectory`].
pub fn evall1l2term(
    wp: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    jd: &[Mat<f64>],
    jdd: Option<&[Vec<Mat<f64>>]>,
    l1: f64,
    l2: f64,
    alpha: f64,
) -> Result<LossDerivatives> {
    Loss::l1l2(l1, l2, alpha).eval_trajectory(wp, d, jd, jdd)
}

/// The reference's `evallogl2term(wp, d, Jd, Jdd, l1, l2, alpha)`: log shape over a
/// trajectory, with the exact Hessian or the reference's ([`LogHessian`]). Shapes as in
/// [`Loss::eval_trajectory`].
pub fn evallogl2term(
    wp: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    jd: &[Mat<f64>],
    jdd: Option<&[Vec<Mat<f64>>]>,
    l1: f64,
    l2: f64,
    alpha: f64,
    log_hessian: LogHessian,
) -> Result<LossDerivatives> {
    Loss::logl2(l1, l2, alpha, log_hessian).eval_trajectory(wp, d, jd, jdd)
}
