//! Cost estimates of a TVLG policy under a quadratic cost model `c_t(y) ≈ cc_t + cv_tᵀ y +
//! ½ yᵀ Cm_t y`, `y = [x; u]` (docs/reference.md §3).
//!
//! * **Laplace estimate** ([`estimate_cost`], `TrajOptLQRPython.estimate_cost`): the expected
//!   cost under the forward-pass marginal `y_t ~ N(μ_t, Σ_t)`,
//!   `ĉ_t = cc_t + ½ tr(Σ_t Cm_t) + ½ μ_tᵀ Cm_t μ_t + μ_tᵀ cv_t` (`T` values).
//! * **Noise-replay cost model ĉ** ([`approximated_cost`], `traj_opt_utils.approximated_cost`;
//!   paper §4.3): each sample's stored noise `ε_i` is replayed through `policy` (the sampling
//!   controller) and the *mean* dynamics, without dynamics noise:
//!   `u_t = K_t x_t + k_t + cholᵀ ε_it`, `x_{t+1} = Fm_t y_t + fv_t`,
//!   `ĉ_it = cc_t + ½ y_tᵀ Cm_t y_t + y_tᵀ cv_t` (no trace term). The replay starts at `x0mu`
//!   ([`CHatStart::X0Mu`], the reference, default) or at the sample's own `x_0`
//!   ([`CHatStart::SampleX0`], docs/reference.md §13 row 22). Outputs `mu_all[N][T×(dX+dU)]` and
//!   `predicted_cost[N×T]`.
//!
//! Both preallocate once per call; nothing allocates per time step.

use dense::matmul;
use faer::{Accum, Col, ColRef, Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::dynamics::LinGaussDynamics;
use crate::error::{LinGaussError, Result};
use crate::fidelity::Fidelity;
use crate::forward::{check_policy_dynamics, forward, TrajDistribution};
use crate::policy::LinGaussPolicy;
use crate::quadcost::QuadraticCost;
use crate::samples::TrajectorySamples;

fn check_cost(cost: &QuadraticCost, t_len: usize, dxu: usize) -> Result<()> {
    if (cost.horizon(), cost.dxu()) != (t_len, dxu) {
        return Err(LinGaussError::Shape {
            what: "cost (T, dX+dU)".to_owned(),
            expected: format!("{:?}", (t_len, dxu)),
            found: format!("{:?}", (cost.horizon(), cost.dxu())),
        });
    }
    Ok(())
}

/// `cc + ½ yᵀ Cm y + yᵀ cv`, using `tmp` (length `dX+dU`) for `Cm y`.
fn quadratic_value(
    cc: f64,
    cv: ColRef<'_, f64>,
    Cm: MatRef<'_, f64>,
    y: ColRef<'_, f64>,
    tmp: &mut Col<f64>,
) -> f64 {
    matmul(
        tmp.as_mut().as_mat_mut(),
        Accum::Replace,
        Cm,
        y.as_mat(),
        1.0,
    );
    let quad: f64 = y.transpose() * tmp.as_ref();
    let lin: f64 = y.transpose() * cv;
    cc + 0.5 * quad + lin
}

/// Laplace estimate of the expected cost per step under a trajectory distribution
/// (`T` values; module docs). `marginal` and `cost` must share `T` and `dX+dU`.
pub fn estimate_cost(marginal: &TrajDistribution, cost: &QuadraticCost) -> Result<Vec<f64>> {
    let (t_len, n) = (marginal.horizon(), marginal.dxu());
    check_cost(cost, t_len, n)?;
    let mut tmp = Col::zeros(n);
    let mut out = Vec::with_capacity(t_len);
    for t in 0..t_len {
        let (sig, Cm) = (marginal.sigma(t), cost.cm(t));
        // tr(Σ Cm) = Σ_ij Σ_ij Cm_ij (Σ symmetric).
        let tr = crate::linalg::frobenius_dot(sig, Cm);
        out.push(
            quadratic_value(cost.cc()[t], cost.cv(t), Cm, marginal.mu(t), &mut tmp) + 0.5 * tr,
        );
    }
    Ok(out)
}

/// [`forward`] of `policy` under `dynamics`, then [`estimate_cost`] (`T` values).
pub fn estimate_cost_of(
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    cost: &QuadraticCost,
) -> Result<Vec<f64>> {
    let m = forward(policy, dynamics)?;
    estimate_cost(&m, cost)
}

/// Where the noise replay of [`approximated_cost`] starts (docs/reference.md §13 row 22).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CHatStart {
    /// From the fitted initial-state mean `x0mu` for every sample (the reference).
    #[default]
    X0Mu,
    /// From each sample's own recorded `x_0`.
    SampleX0,
}

impl CHatStart {
    /// The start under `fidelity`: [`Fidelity::Reference`] replays from `x0mu` (the reference's,
    /// and the default); [`Fidelity::Fixed`] leaves `self` (a design choice, not a fix).
    pub fn with_fidelity(self, fidelity: Fidelity) -> Self {
        match fidelity {
            Fidelity::Reference => CHatStart::X0Mu,
            Fidelity::Fixed => self,
        }
    }
}

/// Output of [`approximated_cost`].
#[derive(Clone, Debug)]
pub struct ApproximatedCost {
    /// Replayed trajectories, one `T × (dX+dU)` matrix per sample (row `t` = `y_t = [x_t; u_t]`).
    pub mu_all: Vec<Mat<f64>>,
    /// Predicted cost `ĉ[N×T]`.
    pub predicted_cost: Mat<f64>,
}

/// The PILQR cost model ĉ by noise replay (module docs). `samples` must carry noise and share
/// `T`, `dX`, `dU` with `policy`, `dynamics` and `cost`.
pub fn approximated_cost(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    cost: &QuadraticCost,
    start: CHatStart,
) -> Result<ApproximatedCost> {
    check_policy_dynamics(policy, dynamics)?;
    crate::replay::check_samples_policy(samples, policy)?;
    let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
    let n = dx + du;
    check_cost(cost, t_len, n)?;
    let n_samples = samples.len();
    let mut mu_all = Vec::with_capacity(n_samples);
    let mut predicted = Mat::zeros(n_samples, t_len);
    let mut y = Col::<f64>::zeros(n);
    let mut u = Col::<f64>::zeros(du);
    let mut tmp = Col::<f64>::zeros(n);
    let mut xn = Col::<f64>::zeros(dx);
    for i in 0..n_samples {
        let noise = crate::replay::noise_of(samples, i)?;
        let mut m = Mat::zeros(t_len, n);
        match start {
            CHatStart::X0Mu => y.as_mut().subrows_mut(0, dx).copy_from(dynamics.x0mu()),
            CHatStart::SampleX0 => y
                .as_mut()
                .subrows_mut(0, dx)
                .copy_from(samples.state(i, 0).transpose()),
        }
        for t in 0..t_len {
            policy.act_into(
                t,
                y.as_ref().subrows(0, dx),
                noise.row(t).transpose(),
                u.as_mut(),
            );
            y.as_mut().subrows_mut(dx, du).copy_from(u.as_ref());
            m.as_mut().row_mut(t).copy_from(y.as_ref().transpose());
            predicted[(i, t)] =
                quadratic_value(cost.cc()[t], cost.cv(t), cost.cm(t), y.as_ref(), &mut tmp);
            if t + 1 < t_len {
                xn.copy_from(dynamics.fv(t));
                matmul(
                    xn.as_mut().as_mat_mut(),
                    Accum::Add,
                    dynamics.fm(t),
                    y.as_ref().as_mat(),
                    1.0,
                );
                y.as_mut().subrows_mut(0, dx).copy_from(xn.as_ref());
            }
        }
        mu_all.push(m);
    }
    Ok(ApproximatedCost {
        mu_all,
        predicted_cost: predicted,
    })
}
