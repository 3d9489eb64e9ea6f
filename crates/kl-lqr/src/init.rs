//! Initial TVLG controllers (docs/reference.md §9, `policy/lin_gauss_init.py`,
//! `dynamics_utils.guess_dynamics`; §13 row 18).
//!
//! Both take the initial state `x0[dX]`, `dU`, `T` and the actuated state entries: one position
//! index `p_i` and one velocity index `v_i` per action `i` ([`ActuatedIndices`]). The reference
//! assumes the contiguous layout `p_i = i`, `v_i = dU + i` ([`ActuatedIndices::contiguous`],
//! used when `indices` is `None`).
//!
//! **[`init_lqr`]** — hold `x0` under guessed double-integrator dynamics with a plain LQR
//! backward pass. Guessed dynamics (`dX × (dX+dU)`, `dX`), all other rows zero:
//!
//! ```text
//! x'[p_i] = x[p_i] + dt x[v_i] + dt² g_i u_i + dt² a_i,   x'[v_i] = x[v_i] + dt g_i u_i + dt a_i,
//! ```
//!
//! with gains `g = init_gains` (default ones) and accelerations `a = init_acc` (default zeros).
//! Cost `½ yᵀ L y + lᵀ y` with `L = diag(stiffness at p_i, stiffness·stiffness_vel at v_i, 0 at
//! other states, 1 at every action) / init_var`, `l = −L [x0; 0]`, both times `final_weight` at
//! `t = T−1`. The backward pass is this crate's, unconstrained ([`unconstrained_lqr`];
//! `V_T = 0`, `v_T = 0`):
//!
//! ```text
//! Q = L_t + Fdᵀ V Fd,  q = l_t + Fdᵀ (v + V fc),
//! K_t = −Q_uu⁻¹ Q_ux,  k_t = −Q_uu⁻¹ q_u,  Σ_t = Q_uu⁻¹,
//! V = Q_xx + Q_xu K_t,  v = q_x + Q_xu k_t.
//! ```
//!
//! **[`init_pd`]** — a PD controller around `x0`: `K_t[i, p_i] = −pos_gains`,
//! `K_t[i, v_i] = −pos_gains·vel_gains_mult`, zero elsewhere, `k_t = −K_t x0`,
//! `Σ_t = init_var·I`. The reference's `dU < dQ` branch builds a ragged array and crashes;
//! [`ActuatedIndices::reference_pd`] gives that case its intended meaning (gains on the first
//! `dU` positions and their velocities at `dQ + i`).
//!
//! Output: a [`LinGaussPolicy`] of `T` steps, `K[T][dU×dX]`.

use faer::{Col, Mat};
use lingauss::{LinGaussDynamics, LinGaussError, LinGaussPolicy, QuadraticCost};
use serde::{Deserialize, Serialize};

use crate::backward::unconstrained_lqr;
use crate::error::Result;

/// Which state entries are the actuated positions and velocities: `positions[i]` and
/// `velocities[i]` belong to action `i` (both of length `dU`, all indices distinct and `< dX`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatedIndices {
    /// State index of the position driven by action `i`.
    pub positions: Vec<usize>,
    /// State index of the velocity of that position.
    pub velocities: Vec<usize>,
}

impl ActuatedIndices {
    /// The reference's assumption: the first `dU` state entries are the actuated positions and
    /// the next `dU` their velocities.
    pub fn contiguous(du: usize) -> Self {
        Self {
            positions: (0..du).collect(),
            velocities: (du..2 * du).collect(),
        }
    }

    /// The layout the reference's `init_pd` means for `dQ` joint positions: contiguous when
    /// `dU ≥ dQ`; for `dU < dQ` (a branch that crashes in the reference) positions `0..dU` and
    /// velocities `dQ..dQ+dU`.
    pub fn reference_pd(du: usize, dq: usize) -> Self {
        if du < dq {
            Self {
                positions: (0..du).collect(),
                velocities: (dq..dq + du).collect(),
            }
        } else {
            Self::contiguous(du)
        }
    }

    /// Checks the lengths (`dU`), the range (`< dX`) and that no index repeats.
    pub fn validate(&self, dx: usize, du: usize) -> Result<()> {
        lingauss::linalg::check_len("indices.positions", self.positions.len(), du)?;
        lingauss::linalg::check_len("indices.velocities", self.velocities.len(), du)?;
        let mut seen = vec![None::<String>; dx];
        for (name, list) in [
            ("positions", &self.positions),
            ("velocities", &self.velocities),
        ] {
            for (i, &s) in list.iter().enumerate() {
                let what = format!("indices.{name}[{i}]");
                if s >= dx {
                    return Err(LinGaussError::Invalid {
                        what,
                        reason: format!("state index {s} is not below dX = {dx}"),
                    }
                    .into());
                }
                if let Some(prev) = &seen[s] {
                    return Err(LinGaussError::Invalid {
                        what,
                        reason: format!("state index {s} is already used by {prev}"),
                    }
                    .into());
                }
                seen[s] = Some(what);
            }
        }
        Ok(())
    }
}

fn resolve(indices: &Option<ActuatedIndices>, dx: usize, du: usize) -> Result<ActuatedIndices> {
    let idx = indices
        .clone()
        .unwrap_or_else(|| ActuatedIndices::contiguous(du));
    idx.validate(dx, du)?;
    Ok(idx)
}

fn check_positive(what: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v > 0.0) {
        return Err(LinGaussError::Invalid {
            what: what.to_owned(),
            reason: format!("must be finite and positive, found {v}"),
        }
        .into());
    }
    Ok(())
}

fn check_finite_scalar(what: &str, v: f64) -> Result<()> {
    if !v.is_finite() {
        return Err(LinGaussError::NonFinite {
            what: what.to_owned(),
            row: 0,
            col: 0,
            value: v,
        }
        .into());
    }
    Ok(())
}

fn check_common(x0: &[f64], du: usize, horizon: usize) -> Result<usize> {
    if horizon == 0 {
        return Err(LinGaussError::Invalid {
            what: "T".to_owned(),
            reason: "need at least one time step".to_owned(),
        }
        .into());
    }
    if du == 0 {
        return Err(LinGaussError::Invalid {
            what: "dU".to_owned(),
            reason: "need at least one action".to_owned(),
        }
        .into());
    }
    for (i, &v) in x0.iter().enumerate() {
        check_finite_scalar(&format!("x0[{i}]"), v)?;
    }
    Ok(x0.len())
}

/// Hyper-parameters of [`init_lqr`] with the reference defaults (`INIT_LG_LQR`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitLqrParams {
    /// Overall cost scale divisor; the initial covariance grows with it. Default 1.
    pub init_var: f64,
    /// Position stiffness. Default 1.
    pub stiffness: f64,
    /// Velocity stiffness as a multiple of `stiffness`. Default 0.5.
    pub stiffness_vel: f64,
    /// Multiplier of the cost at the last step. Default 1.
    pub final_weight: f64,
    /// Guessed per-action accelerations `a[dU]`; empty (default) means zeros.
    pub init_acc: Vec<f64>,
    /// Guessed per-action gains `g[dU]`; empty (default) means ones.
    pub init_gains: Vec<f64>,
    /// Actuated positions and velocities; `None` (default) is the reference's contiguous layout.
    pub indices: Option<ActuatedIndices>,
}

impl Default for InitLqrParams {
    fn default() -> Self {
        Self {
            init_var: 1.0,
            stiffness: 1.0,
            stiffness_vel: 0.5,
            final_weight: 1.0,
            init_acc: Vec::new(),
            init_gains: Vec::new(),
            indices: None,
        }
    }
}

/// Hyper-parameters of [`init_pd`] with the reference defaults (`INIT_LG_PD`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitPdParams {
    /// Action covariance `Σ_t = init_var·I`. Default 10.
    pub init_var: f64,
    /// Position gain. Default 10.
    pub pos_gains: f64,
    /// Velocity gain as a multiple of `pos_gains`. Default 0.01.
    pub vel_gains_mult: f64,
    /// Actuated positions and velocities; `None` (default) is the reference's contiguous layout
    /// (see [`ActuatedIndices::reference_pd`] for the reference's `dQ`).
    pub indices: Option<ActuatedIndices>,
}

impl Default for InitPdParams {
    fn default() -> Self {
        Self {
            init_var: 10.0,
            pos_gains: 10.0,
            vel_gains_mult: 0.01,
            indices: None,
        }
    }
}

/// The guessed dynamics `(Fd[dX×(dX+dU)], fc[dX])` of `guess_dynamics` on the given layout
/// (module docs).
pub fn guess_dynamics(
    gains: &[f64],
    acc: &[f64],
    dx: usize,
    dt: f64,
    indices: &ActuatedIndices,
) -> Result<(Mat<f64>, Col<f64>)> {
    let du = gains.len();
    lingauss::linalg::check_len("init_acc", acc.len(), du)?;
    indices.validate(dx, du)?;
    let mut Fd = Mat::zeros(dx, dx + du);
    let mut fc = Col::zeros(dx);
    for i in 0..du {
        let (p, v) = (indices.positions[i], indices.velocities[i]);
        Fd[(p, p)] = 1.0;
        Fd[(p, v)] = dt;
        Fd[(p, dx + i)] = dt * dt * gains[i];
        Fd[(v, v)] = 1.0;
        Fd[(v, dx + i)] = dt * gains[i];
        fc[p] = acc[i] * dt * dt;
        fc[v] = acc[i] * dt;
    }
    Ok((Fd, fc))
}

/// LQR initial controller holding `x0[dX]` over `horizon` steps of length `dt` (module docs).
pub fn init_lqr(
    params: &InitLqrParams,
    x0: &[f64],
    du: usize,
    dt: f64,
    horizon: usize,
) -> Result<LinGaussPolicy> {
    let dx = check_common(x0, du, horizon)?;
    check_positive("init_lqr.init_var", params.init_var)?;
    check_positive("init_lqr.final_weight", params.final_weight)?;
    check_positive("init_lqr.dt", dt)?;
    check_finite_scalar("init_lqr.stiffness", params.stiffness)?;
    check_finite_scalar("init_lqr.stiffness_vel", params.stiffness_vel)?;
    let idx = resolve(&params.indices, dx, du)?;
    let gains = if params.init_gains.is_empty() {
        vec![1.0; du]
    } else {
        params.init_gains.clone()
    };
    let acc = if params.init_acc.is_empty() {
        vec![0.0; du]
    } else {
        params.init_acc.clone()
    };
    lingauss::linalg::check_len("init_lqr.init_gains", gains.len(), du)?;
    for (i, (&g, &a)) in gains.iter().zip(&acc).enumerate() {
        check_finite_scalar(&format!("init_lqr.init_gains[{i}]"), g)?;
        check_finite_scalar(&format!("init_lqr.init_acc[{i}]"), a)?;
    }
    let (Fd, fc) = guess_dynamics(&gains, &acc, dx, dt, &idx)?;
    let n = dx + du;
    let mut L = Mat::<f64>::zeros(n, n);
    for i in 0..du {
        L[(idx.positions[i], idx.positions[i])] = params.stiffness / params.init_var;
        L[(idx.velocities[i], idx.velocities[i])] =
            params.stiffness * params.stiffness_vel / params.init_var;
        L[(dx + i, dx + i)] = 1.0 / params.init_var;
    }
    let mut l = Col::<f64>::zeros(n);
    for i in 0..dx {
        l[i] = -L[(i, i)] * x0[i];
    }
    // The cost, times `final_weight` at the last step; the guessed dynamics at every step (the
    // pass never reads the last one, nor the noise and the initial state).
    let weight = |t: usize| {
        if t + 1 == horizon {
            params.final_weight
        } else {
            1.0
        }
    };
    let cost = QuadraticCost::new(
        vec![0.0; horizon],
        (0..horizon).map(|t| weight(t) * &l).collect(),
        (0..horizon).map(|t| weight(t) * &L).collect(),
    )?;
    let dynamics = LinGaussDynamics::new(
        vec![Fd; horizon],
        vec![fc; horizon],
        vec![Mat::zeros(dx, dx); horizon],
        Col::from_fn(dx, |i| x0[i]),
        Mat::zeros(dx, dx),
    )?;
    unconstrained_lqr(&dynamics, &cost)
}

/// PD initial controller around `x0[dX]` over `horizon` steps (module docs).
pub fn init_pd(
    params: &InitPdParams,
    x0: &[f64],
    du: usize,
    horizon: usize,
) -> Result<LinGaussPolicy> {
    let dx = check_common(x0, du, horizon)?;
    check_positive("init_pd.init_var", params.init_var)?;
    check_finite_scalar("init_pd.pos_gains", params.pos_gains)?;
    check_finite_scalar("init_pd.vel_gains_mult", params.vel_gains_mult)?;
    let idx = resolve(&params.indices, dx, du)?;
    let mut K0 = Mat::<f64>::zeros(du, dx);
    for i in 0..du {
        K0[(i, idx.positions[i])] = -params.pos_gains;
        K0[(i, idx.velocities[i])] = -params.pos_gains * params.vel_gains_mult;
    }
    let mut k0 = Col::<f64>::zeros(du);
    for i in 0..du {
        k0[i] = -(0..dx).map(|j| K0[(i, j)] * x0[j]).sum::<f64>();
    }
    let sd = params.init_var.sqrt();
    let covar = Mat::<f64>::from_fn(du, du, |i, j| if i == j { params.init_var } else { 0.0 });
    let chol = Mat::<f64>::from_fn(du, du, |i, j| if i == j { sd } else { 0.0 });
    let inv = Mat::<f64>::from_fn(
        du,
        du,
        |i, j| if i == j { 1.0 / params.init_var } else { 0.0 },
    );
    Ok(LinGaussPolicy::from_parts(
        vec![K0; horizon],
        vec![k0; horizon],
        vec![covar; horizon],
        vec![chol; horizon],
        vec![inv; horizon],
    )?)
}
