//! Forward pass: the state–action marginals of a TVLG policy under linear-Gaussian dynamics
//! (docs/reference.md §3, `TrajOptLQRPython.forward`).
//!
//! With `y_t = [x_t; u_t]` (`dX+dU`), starting from `μ_x,0 = x0mu`, `Σ_x,0 = x0sigma`, for
//! `t = 0 … T−1`:
//!
//! ```text
//! μ_t = [μ_x; K_t μ_x + k_t]
//! Σ_t = [[Σ_x,      Σ_x K_tᵀ          ],
//!        [K_t Σ_x,  K_t Σ_x K_tᵀ + Σ_t^π]]
//! μ_x,t+1 = Fm_t μ_t + fv_t,     Σ_x,t+1 = Fm_t Σ_t Fm_tᵀ + Σ_dyn,t      (t < T−1)
//! ```
//!
//! Shapes: policy `K[T][dU×dX]`, dynamics `Fm[T][dX×(dX+dU)]` (slice `T−1` unused); output
//! [`TrajDistribution`] `mu[T][dX+dU]`, `sigma[T][(dX+dU)×(dX+dU)]`.
//!
//! [`forward`] allocates its output and a [`ForwardWorkspace`] once per call;
//! [`forward_in_place`] reuses both (what a dual search calling the forward pass many times
//! wants). Neither allocates per time step.

use crate::linalg::mirror_lower;
use dense::gemm::{self, Part};
use dense::matmul;
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, Col, ColRef, Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::dynamics::LinGaussDynamics;
use crate::error::{LinGaussError, Result};
use crate::linalg::{
    check_finite, check_finite_col, check_len, check_symmetric, col_to_vec, cols_from_nested,
    mat_to_rows, mats_from_nested,
};
use crate::policy::LinGaussPolicy;

/// A Gaussian trajectory distribution over `y_t = [x_t; u_t]`: means `mu[T][dX+dU]` and
/// covariances `sigma[T][(dX+dU)×(dX+dU)]`, time-major, as the forward pass returns them.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "TrajDistributionJson", into = "TrajDistributionJson")]
pub struct TrajDistribution {
    dx: usize,
    mu: Vec<Col<f64>>,
    sigma: Vec<Mat<f64>>,
}

impl TrajDistribution {
    /// An all-zero distribution of the given sizes (a buffer for [`forward_in_place`]).
    pub fn zeros(horizon: usize, dx: usize, du: usize) -> Self {
        let n = dx + du;
        Self {
            dx,
            mu: (0..horizon).map(|_| Col::zeros(n)).collect(),
            sigma: (0..horizon).map(|_| Mat::zeros(n, n)).collect(),
        }
    }

    /// Builds a distribution from `T` means (`dX+dU`) and covariances, checking shapes,
    /// finiteness and symmetry. `dx` says where the state part ends.
    pub fn new(dx: usize, mu: Vec<Col<f64>>, sigma: Vec<Mat<f64>>) -> Result<Self> {
        if mu.is_empty() {
            return Err(LinGaussError::Invalid {
                what: "traj_distr.mu".to_owned(),
                reason: "need at least one time step".to_owned(),
            });
        }
        let n = mu[0].nrows();
        if dx > n {
            return Err(LinGaussError::Invalid {
                what: "traj_distr.dX".to_owned(),
                reason: format!("dX = {dx} exceeds dX+dU = {n}"),
            });
        }
        check_len("traj_distr.sigma", sigma.len(), mu.len())?;
        for t in 0..mu.len() {
            let w = format!("traj_distr.mu[{t}]");
            check_len(&w, mu[t].nrows(), n)?;
            check_finite_col(&w, mu[t].as_ref())?;
            let w = format!("traj_distr.sigma[{t}]");
            crate::linalg::check_shape(&w, sigma[t].as_ref(), n, n)?;
            check_finite(&w, sigma[t].as_ref())?;
            check_symmetric(&w, sigma[t].as_ref())?;
        }
        Ok(Self { dx, mu, sigma })
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.mu.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.dx
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.dxu() - self.dx
    }
    /// Dimension of `y = [x; u]`.
    pub fn dxu(&self) -> usize {
        self.mu.first().map_or(self.dx, |m| m.nrows())
    }
    /// Joint mean `μ_t` (`dX+dU`).
    pub fn mu(&self, t: usize) -> ColRef<'_, f64> {
        self.mu[t].as_ref()
    }
    /// Joint covariance `Σ_t` (`(dX+dU)×(dX+dU)`).
    pub fn sigma(&self, t: usize) -> MatRef<'_, f64> {
        self.sigma[t].as_ref()
    }
    /// State part of the mean, `μ_t[..dX]`.
    pub fn mu_x(&self, t: usize) -> ColRef<'_, f64> {
        self.mu[t].as_ref().subrows(0, self.dx)
    }
    /// State block of the covariance, `Σ_t[..dX, ..dX]`.
    pub fn sigma_x(&self, t: usize) -> MatRef<'_, f64> {
        self.sigma[t].as_ref().submatrix(0, 0, self.dx, self.dx)
    }
    /// The means flattened in C order (`[T][dX+dU]`), for comparisons and logs.
    pub fn mu_flat(&self) -> Vec<f64> {
        self.mu
            .iter()
            .flat_map(|m| col_to_vec(m.as_ref()))
            .collect()
    }
    /// The covariances flattened in C order (`[T][dX+dU][dX+dU]`).
    pub fn sigma_flat(&self) -> Vec<f64> {
        self.sigma
            .iter()
            .flat_map(|s| mat_to_rows(s.as_ref()).into_iter().flatten())
            .collect()
    }
}

/// JSON form of [`TrajDistribution`]: `dX`, `mu[T][dX+dU]`, `sigma[T][dX+dU][dX+dU]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct TrajDistributionJson {
    pub dX: usize,
    pub mu: Vec<Vec<f64>>,
    pub sigma: Vec<Vec<Vec<f64>>>,
}

impl TryFrom<TrajDistributionJson> for TrajDistribution {
    type Error = LinGaussError;
    fn try_from(j: TrajDistributionJson) -> Result<Self> {
        let t_len = j.mu.len();
        let n = j.mu.first().map_or(0, |v| v.len());
        let mu = cols_from_nested("traj_distr.mu", &j.mu, t_len, n)?;
        let sigma = mats_from_nested("traj_distr.sigma", &j.sigma, t_len, n, n)?;
        Self::new(j.dX, mu, sigma)
    }
}

impl From<TrajDistribution> for TrajDistributionJson {
    fn from(d: TrajDistribution) -> Self {
        TrajDistributionJson {
            dX: d.dx,
            mu: d.mu.iter().map(|c| col_to_vec(c.as_ref())).collect(),
            sigma: d.sigma.iter().map(|s| mat_to_rows(s.as_ref())).collect(),
        }
    }
}

/// Checks that a policy and dynamics have the same `T`, `dX` and `dU`.
pub fn check_policy_dynamics(policy: &LinGaussPolicy, dynamics: &LinGaussDynamics) -> Result<()> {
    let p = (policy.horizon(), policy.dx(), policy.du());
    let d = (dynamics.horizon(), dynamics.dx(), dynamics.du());
    if p != d {
        return Err(LinGaussError::Shape {
            what: "dynamics (T, dX, dU) against the policy".to_owned(),
            expected: format!("{p:?}"),
            found: format!("{d:?}"),
        });
    }
    Ok(())
}

/// Scratch space of the forward pass for one `(dX, dU)`: the product `Fm_t Σ_t`
/// (`dX × (dX+dU)`).
#[derive(Clone, Debug)]
pub struct ForwardWorkspace {
    fm_sigma: Mat<f64>,
}

impl ForwardWorkspace {
    /// Allocates the workspace for state dimension `dx` and action dimension `du`.
    pub fn new(dx: usize, du: usize) -> Self {
        Self {
            fm_sigma: Mat::zeros(dx, dx + du),
        }
    }
}

/// The forward pass (module docs): `policy` and `dynamics` must share `T`, `dX`, `dU`.
pub fn forward(policy: &LinGaussPolicy, dynamics: &LinGaussDynamics) -> Result<TrajDistribution> {
    check_policy_dynamics(policy, dynamics)?;
    let mut out = TrajDistribution::zeros(policy.horizon(), policy.dx(), policy.du());
    let mut ws = ForwardWorkspace::new(policy.dx(), policy.du());
    forward_in_place(policy, dynamics, &mut out, &mut ws)?;
    Ok(out)
}

/// The forward pass into a preallocated `out` (sizes `T`, `dX`, `dU`, e.g. from
/// [`TrajDistribution::zeros`]) with a reusable workspace; no allocation.
pub fn forward_in_place(
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    out: &mut TrajDistribution,
    ws: &mut ForwardWorkspace,
) -> Result<()> {
    check_policy_dynamics(policy, dynamics)?;
    let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
    if (out.horizon(), out.dx(), out.du()) != (t_len, dx, du) {
        return Err(LinGaussError::Shape {
            what: "forward output buffer (T, dX, dU)".to_owned(),
            expected: format!("{:?}", (t_len, dx, du)),
            found: format!("{:?}", (out.horizon(), out.dx(), out.du())),
        });
    }
    if (ws.fm_sigma.nrows(), ws.fm_sigma.ncols()) != (dx, dx + du) {
        return Err(LinGaussError::Shape {
            what: "forward workspace (dX, dX+dU)".to_owned(),
            expected: format!("{:?}", (dx, dx + du)),
            found: format!("{:?}", (ws.fm_sigma.nrows(), ws.fm_sigma.ncols())),
        });
    }
    out.sigma[0].fill(0.0);
    out.sigma[0]
        .as_mut()
        .submatrix_mut(0, 0, dx, dx)
        .copy_from(dynamics.x0sigma());
    out.mu[0]
        .as_mut()
        .subrows_mut(0, dx)
        .copy_from(dynamics.x0mu());
    for t in 0..t_len {
        let K = policy.gain(t);
        {
            let (top, bot) = out.sigma[t].as_mut().split_at_row_mut(dx);
            let (sxx, mut sxu) = top.split_at_col_mut(dx);
            let sxx = sxx.rb();
            matmul(sxu.rb_mut(), Accum::Replace, sxx, K.transpose(), 1.0);
            let (mut sux, mut suu) = bot.split_at_col_mut(dx);
            // K Σxx = (Σxx Kᵀ)ᵀ: a copy instead of a product. (faer takes a slow path for this
            // product when dU < 8 and the destination starts at row dX not a multiple of the
            // SIMD width: 36 µs per step at dX = 38, dU = 6.)
            sux.copy_from(sxu.rb().transpose());
            suu.copy_from(policy.covar(t));
            matmul(suu.rb_mut(), Accum::Add, K, sxu.rb(), 1.0);
        }
        {
            let (mx, mut mu_u) = out.mu[t].as_mut().split_at_row_mut(dx);
            mu_u.copy_from(policy.offset(t));
            matmul(mu_u.as_mat_mut(), Accum::Add, K, mx.rb().as_mat(), 1.0);
        }
        if t + 1 < t_len {
            let Fm = dynamics.fm(t);
            let (head, tail) = out.sigma.split_at_mut(t + 1);
            let (sig_t, sig_next) = (&head[t], &mut tail[0]);
            matmul(
                ws.fm_sigma.as_mut(),
                Accum::Replace,
                Fm,
                sig_t.as_ref(),
                1.0,
            );
            sig_next.fill(0.0);
            let mut nxx = sig_next.as_mut().submatrix_mut(0, 0, dx, dx);
            nxx.copy_from(dynamics.dyn_covar(t));
            // Σ_x,t+1 = Σ_dyn + (Fm Σ) Fmᵀ on its lower triangle, mirrored: exactly symmetric.
            let fm_sigma = ws.fm_sigma.as_ref();
            gemm::matmul(
                nxx.rb_mut(),
                Accum::Add,
                fm_sigma,
                Fm.transpose(),
                1.0,
                Part::Lower,
            );
            mirror_lower(nxx);
            let (mhead, mtail) = out.mu.split_at_mut(t + 1);
            let mut nx = mtail[0].as_mut();
            nx.fill(0.0);
            let mut nx = nx.subrows_mut(0, dx);
            nx.copy_from(dynamics.fv(t));
            matmul(
                nx.as_mat_mut(),
                Accum::Add,
                Fm,
                mhead[t].as_ref().as_mat(),
                1.0,
            );
        }
    }
    Ok(())
}
