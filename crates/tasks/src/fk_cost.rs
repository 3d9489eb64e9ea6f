//! Forward-kinematics cost terms: a loss on a linear combination of site positions, chain-ruled
//! to the joint angles through the site Jacobians (the reference's `CostFK` and `CostFKBlock`,
//! docs/reference.md §1; docs/tasks.md §0.2–0.3).
//!
//! Residual at step t: `d_t = Σ_k c_k p_k(x_t) − target` (3-D), `p_k` the site positions stored
//! in the state, or several such 3-D blocks stacked into one residual (`3B`-D, one loss on all
//! of them: the reference's `CostFK` on several end-effector points). With
//! `J_t = Σ_k c_k ∂p_k/∂q` (3 × nq per block, from the model's kinematics at the state's `q_t`;
//! second derivatives of the kinematics are dropped, Gauss–Newton as in the reference) and the
//! loss derivatives `g = ∂ℓ/∂d`, `H = ∂²ℓ/∂d²` ([`cost::Loss`], weights `wp ⊙ r_t` with the
//! ramp `r_t`, `wp` repeated per block):
//!
//! ```text
//! ℓ_t = loss(d_t),   lx_t[q] = J_tᵀ g,   lxx_t[q, q] = J_tᵀ H J_t,
//! ```
//!
//! and nothing on the other state entries or the actions (the reference packs the derivatives
//! into the joint-angle block only).

use std::sync::Arc;

use cost::{check_trajectory, CostAccumulator, CostFunction, Loss, Ramp};
use faer::{Col, Mat, MatRef};
use nalgebra::{DMatrix, Isometry3, Matrix3xX, Point3, Vector3};
use physics::{JointFrame, Model};

use crate::layout::StateLayout;

/// One 3-D block of a [`CostSites`] residual: `Σ_k c_k p_k − target`.
#[derive(Clone, Debug, PartialEq)]
pub struct SiteResidual {
    /// `(site index, coefficient c_k)` of the combination.
    pub points: Vec<(usize, f64)>,
    /// The block's target, world frame.
    pub target: Vector3<f64>,
}

/// `loss(Σ_k c_k p_k − target)` over the task's sites (one block or several stacked),
/// derivatives through the site Jacobians.
#[derive(Clone, Debug)]
pub struct CostSites {
    model: Arc<Model>,
    layout: StateLayout,
    /// The residual's 3-D blocks, stacked in order.
    pub residuals: Vec<SiteResidual>,
    /// Per-axis weights `wp` (≥ 0), the same for every block.
    pub wp: [f64; 3],
    /// Time ramp of the weights.
    pub ramp: Ramp,
    /// Multiplier of the last step's weights.
    pub wp_final_multiplier: f64,
    /// Loss shape and parameters.
    pub loss: Loss,
}

impl CostSites {
    /// A term on `Σ_k c_k p_k − target` with unit weights, constant ramp and the given loss.
    /// Fails on a site index out of range.
    pub fn new(
        model: Arc<Model>,
        points: Vec<(usize, f64)>,
        target: Vector3<f64>,
        loss: Loss,
    ) -> crate::Result<Self> {
        Self::stacked(model, vec![SiteResidual { points, target }], loss)
    }

    /// A term on the stacked blocks `residuals` (one loss on the `3B`-D residual) with unit
    /// weights, constant ramp and the given loss. Fails on no block or a site index out of
    /// range.
    pub fn stacked(
        model: Arc<Model>,
        residuals: Vec<SiteResidual>,
        loss: Loss,
    ) -> crate::Result<Self> {
        let nsites = model.scene().sites.len();
        if residuals.is_empty() {
            return Err(crate::error::invalid("CostSites.residuals", "is empty"));
        }
        let points = residuals.iter().flat_map(|r| &r.points);
        if let Some(&(s, _)) = points.clone().find(|(s, _)| *s >= nsites) {
            return Err(crate::error::invalid(
                "CostSites.points",
                format!("site {s} does not exist (the model has {nsites})"),
            ));
        }
        let layout = StateLayout::of(&model);
        Ok(Self {
            model,
            layout,
            residuals,
            wp: [1.0; 3],
            ramp: Ramp::Constant,
            wp_final_multiplier: 1.0,
            loss,
        })
    }

    /// Sets the ramp (builder style).
    pub fn with_ramp(mut self, ramp: Ramp) -> Self {
        self.ramp = ramp;
        self
    }

    /// Sets the last step's weight multiplier (builder style).
    pub fn with_final_multiplier(mut self, multiplier: f64) -> Self {
        self.wp_final_multiplier = multiplier;
        self
    }
}

/// Buffers of one evaluation, allocated once per trajectory.
struct Scratch {
    poses: Vec<Isometry3<f64>>,
    frames: Vec<JointFrame>,
    site_jac: Matrix3xX<f64>,
    jac: DMatrix<f64>,
    d: Vec<f64>,
    wp: Vec<f64>,
    d1: Col<f64>,
    d2: Mat<f64>,
}

impl CostFunction for CostSites {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> cost::Result<()> {
        check_trajectory(x, u, scale, out)?;
        if out.dx() != self.layout.dx() {
            return Err(cost::CostError::Invalid {
                what: "CostSites: x".to_owned(),
                reason: format!(
                    "dX = {} but the task's state has {} entries",
                    out.dx(),
                    self.layout.dx()
                ),
            });
        }
        let nq = self.layout.nq;
        let t_len = out.horizon();
        let dd = 3 * self.residuals.len();
        let mut ws = Scratch {
            poses: Vec::with_capacity(self.model.scene().bodies.len()),
            frames: Vec::with_capacity(nq),
            site_jac: Matrix3xX::zeros(nq),
            jac: DMatrix::zeros(dd, nq),
            d: vec![0.0; dd],
            wp: vec![0.0; dd],
            d1: Col::zeros(dd),
            d2: Mat::zeros(dd, dd),
        };
        let mut q = vec![0.0; nq];
        for t in 0..t_len {
            for (j, qj) in q.iter_mut().enumerate() {
                *qj = x[(t, j)];
            }
            self.model
                .body_poses(&q, &mut ws.poses)
                .map_err(|e| cost::CostError::Invalid {
                    what: format!("CostSites: x[{t}]"),
                    reason: e.to_string(),
                })?;
            self.model.joint_frames_into(&ws.poses, &mut ws.frames);
            ws.jac.fill(0.0);
            for (b, res) in self.residuals.iter().enumerate() {
                let mut d = -res.target;
                let mut jac = ws.jac.rows_mut(3 * b, 3);
                for &(s, c) in &res.points {
                    let r = self.layout.site(s);
                    d +=
                        c * Vector3::new(x[(t, r.start)], x[(t, r.start + 1)], x[(t, r.start + 2)]);
                    let site = &self.model.scene().sites[s];
                    let p = self.model.site_position(s, &ws.poses);
                    self.model
                        .point_jacobian(site.body, &p, &ws.frames, &mut ws.site_jac);
                    jac += c * &ws.site_jac;
                }
                ws.d[3 * b..3 * b + 3].copy_from_slice(d.as_slice());
            }
            let r_t = self.ramp.value(t, t_len, self.wp_final_multiplier);
            for (w, wp) in ws.wp.iter_mut().zip(self.wp.iter().cycle()) {
                *w = wp * r_t;
            }
            let l = self
                .loss
                .eval_residual(&ws.wp, &ws.d, ws.d1.as_mut(), ws.d2.as_mut())
                .map_err(|e| cost::CostError::Invalid {
                    what: format!("CostSites at step {t}"),
                    reason: e.to_string(),
                })?;
            let s = scale[t];
            let mut step = out.step_mut(t).expect("t < T"); // ok: t < T = out.horizon() by the loop
            *step.l += s * l;
            for a in 0..nq {
                let ja = ws.jac.column(a);
                step.lx[a] += s * (0..dd).map(|i| ja[i] * ws.d1[i]).sum::<f64>();
                for b in 0..nq {
                    let jb = ws.jac.column(b);
                    let mut v = 0.0;
                    for i in 0..dd {
                        for k in 0..dd {
                            v += ja[i] * ws.d2[(i, k)] * jb[k];
                        }
                    }
                    step.lxx[(a, b)] += s * v;
                }
            }
        }
        Ok(())
    }
}

/// The world position of a site combination from a state row (`Σ_k c_k p_k`).
pub fn combination(layout: &StateLayout, x: &[f64], points: &[(usize, f64)]) -> Point3<f64> {
    let mut p = Vector3::zeros();
    for &(s, c) in points {
        let r = layout.site(s);
        p += c * Vector3::new(x[r.start], x[r.start + 1], x[r.start + 2]);
    }
    Point3::from(p)
}
