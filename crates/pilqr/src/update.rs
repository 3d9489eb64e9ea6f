//! One PILQR update (paper §4, Algorithm 1 lines 6–8; docs/reference.md §7.1, §13 rows 20–22).
//!
//! Given samples `τ_i` of the controller `p̄` (with their stored noise `ε_i`), their per-step
//! costs `cs[N×T]`, the fitted TVLG dynamics and the quadratic cost model:
//!
//! 1. **LQR-FLM** ([`kl_lqr`], per-step constraint): `p_lqr` against `p̄` with bounds `ε_t`.
//! 2. **Cost model ĉ** ([`lingauss::approximated_cost`]): each sample's noise replayed through
//!    `p̄` (the sampling controller) under the mean fitted dynamics; residual `S̃ = cs − ĉ`.
//! 3. **Temperature** `η_t` from the PI² dual on the *full* sampled cost-to-go (Algorithm 1,
//!    line 6, as the reference: [`ResidualTemperature::FullCost`]; or on the residual's own
//!    cost-to-go for study, [`ResidualTemperature::OwnDual`]).
//! 4. **PI² on the residual** with that fixed `η_t`, reweighting the replayed controls of the LQR
//!    policy `k_lqr + chol_lqrᵀ ε_i` (Eq. 5: the LQR step plus the residual step is one
//!    full-cost PI² update): `K = K_lqr`, `k = Σ p_i (k_lqr + chol_lqrᵀ ε_i)`, covariance the LQR
//!    one scaled by the damped weighted-ML multiplier.
//!
//! The LQR `η` warm-starts the next iteration.

use faer::{Mat, MatRef};
use kl_lqr::{KlLqrWorkspace, LqrProblem, StepKlParams, StepKlSolution};
use lingauss::{
    approximated_cost, CHatStart, LinGaussDynamics, LinGaussPolicy, QuadraticCost,
    TrajectorySamples,
};
use pi2::{pi2_update, solve_temperature, ControlSource, Pi2Params, Pi2Update, TemperatureRule};
use serde::{Deserialize, Serialize};

use crate::error::{PilqrError, Result};

/// Which cost-to-go the residual step's temperature comes from (docs/reference.md §13 row 20).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ResidualTemperature {
    /// The dual on the full sampled cost-to-go (paper Algorithm 1, the reference).
    #[default]
    FullCost,
    /// The dual on the residual's own cost-to-go (experimental).
    OwnDual,
}

/// Settings of a PILQR update; the defaults are the reference's (`ALG_PILQR`, `TRAJ_OPT_PI2`)
/// except the per-step LQR search, which is the fast one ([`kl_lqr::StepSearch::Fast`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PilqrParams {
    /// The per-step LQR-FLM step.
    pub lqr: StepKlParams,
    /// The PI² step: its temperature rule gives the KL bound of the dual (`Dual`, default ε = 1)
    /// or fixed temperatures; its control source is always the replay through the LQR policy.
    pub pi2: Pi2Params,
    /// Where ĉ's noise replay starts (`x0mu`, the reference).
    pub c_hat_start: CHatStart,
    /// The residual step's temperature.
    pub residual_temperature: ResidualTemperature,
}

impl PilqrParams {
    /// These parameters under `fidelity`: the LQR step's and the PI² step's switches
    /// ([`StepKlParams::with_fidelity`], [`Pi2Params::with_fidelity`]) and, with
    /// [`Fidelity::Reference`](lingauss::Fidelity), ĉ from `x0mu` and the full-cost temperature
    /// (§13 rows 20, 22, the defaults).
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        self.lqr = self.lqr.with_fidelity(fidelity);
        self.pi2 = self.pi2.with_fidelity(fidelity);
        self.c_hat_start = self.c_hat_start.with_fidelity(fidelity);
        if fidelity.is_reference() {
            self.residual_temperature = ResidualTemperature::FullCost;
        }
        self
    }
}

impl Default for PilqrParams {
    fn default() -> Self {
        Self {
            lqr: StepKlParams::default(),
            pi2: Pi2Params::default(),
            c_hat_start: CHatStart::X0Mu,
            residual_temperature: ResidualTemperature::FullCost,
        }
    }
}

/// The inputs of one update.
#[derive(Clone, Copy, Debug)]
pub struct PilqrInput<'a> {
    /// Samples of `prev`, with their stored noise.
    pub samples: &'a TrajectorySamples,
    /// Their per-step costs `cs[N×T]`.
    pub costs: MatRef<'a, f64>,
    /// The controller the samples came from (p̄).
    pub prev: &'a LinGaussPolicy,
    /// Fitted dynamics.
    pub dynamics: &'a LinGaussDynamics,
    /// Quadratic cost model `cc, cv, Cm`.
    pub cost_model: &'a QuadraticCost,
    /// LQR dual warm start `η[T]`.
    pub eta: &'a [f64],
    /// Per-step KL bounds `ε_t = base_kl_step[t] · step_mult[t]`.
    pub epsilon: &'a [f64],
}

/// The result of one update, with every intermediate the paper names.
#[derive(Clone, Debug, Serialize)]
pub struct PilqrUpdate {
    /// The new controller (after the residual PI² step).
    pub policy: LinGaussPolicy,
    /// The LQR-FLM step (its `eta` warm-starts the next iteration).
    pub lqr: StepKlSolution,
    /// The cost model ĉ `[N×T]` of the samples.
    #[serde(skip)]
    pub c_hat: Mat<f64>,
    /// The residual `cs − ĉ` `[N×T]`.
    #[serde(skip)]
    pub residual: Mat<f64>,
    /// The residual step's temperatures (from the full cost by default).
    pub pi2_eta: Vec<f64>,
    /// The residual PI² step (weights on the residual, their KL to uniform).
    pub pi2: Pi2Update,
}

/// The residual step's temperatures: the PI² dual per step on the cost-to-go of `costs[N×T]`.
pub fn dual_temperatures(
    costs: MatRef<'_, f64>,
    kl_threshold: f64,
    min_temperature: f64,
) -> Vec<f64> {
    let (n, t_len) = (costs.nrows(), costs.ncols());
    let mut s = vec![0.0; n];
    let mut scratch = vec![0.0; n];
    (0..t_len)
        .map(|t| {
            pi2::temperature::cost_to_go_into(n, t_len, t, |i, u| costs[(i, u)], &mut s);
            solve_temperature(&s, kl_threshold, min_temperature, &mut scratch).eta
        })
        .collect()
}

/// The residual PI² step (module docs, step 4) of the LQR policy `lqr_policy` on `residual`
/// with fixed temperatures `eta[T]`; `params` gives the covariance rule and the retries.
pub fn residual_step(
    lqr_policy: &LinGaussPolicy,
    samples: &TrajectorySamples,
    residual: MatRef<'_, f64>,
    eta: &[f64],
    params: &Pi2Params,
) -> Result<Pi2Update> {
    let p = Pi2Params {
        temperature: TemperatureRule::Fixed(eta.to_vec()),
        controls: ControlSource::Replayed,
        ..params.clone()
    };
    Ok(pi2_update(lqr_policy, samples, residual, &p)?)
}

/// One PILQR update (module docs). `workspace` (for the LQR step) is reused when given and of
/// the right sizes, and handed back in `*workspace`.
pub fn pilqr_update(
    input: &PilqrInput<'_>,
    params: &PilqrParams,
    workspace: &mut Option<KlLqrWorkspace>,
) -> Result<PilqrUpdate> {
    pilqr_update_against(input, input.prev, params, workspace)
}

/// [`pilqr_update`] with the LQR step's KL bounds measured against `lqr_prev` instead of the
/// sampling controller `input.prev` (MDGPS-PILQR, docs/reference.md §8: the LQR-FLM step is
/// constrained against the global policy's linearisation, while ĉ and the PI² step use the
/// local controller and the samples' noise). `lqr_prev` must have the sizes of `input.prev`.
pub fn pilqr_update_against(
    input: &PilqrInput<'_>,
    lqr_prev: &LinGaussPolicy,
    params: &PilqrParams,
    workspace: &mut Option<KlLqrWorkspace>,
) -> Result<PilqrUpdate> {
    let PilqrInput {
        samples,
        costs,
        prev,
        dynamics,
        cost_model,
        eta,
        epsilon,
    } = *input;
    lingauss::replay::check_samples_policy(samples, prev)?;
    lingauss::linalg::check_shape("costs", costs, samples.len(), prev.horizon())?;
    lingauss::linalg::check_finite("costs", costs)?;
    // 1. LQR-FLM.
    let problem = LqrProblem::new(dynamics, cost_model, lqr_prev)?;
    let sizes = (problem.horizon(), problem.dx(), problem.du());
    let ws = match workspace.take() {
        Some(ws) if ws.sizes() == sizes => ws,
        _ => KlLqrWorkspace::new(sizes.0, sizes.1, sizes.2),
    };
    let mut solver = ws.bind(problem)?;
    let lqr = solver.solve_per_step(eta, epsilon, &params.lqr);
    *workspace = Some(solver.into_workspace());
    let lqr = lqr?;
    // 2. ĉ from the sampling controller, and the residual.
    let c_hat =
        approximated_cost(samples, prev, dynamics, cost_model, params.c_hat_start)?.predicted_cost;
    let residual = Mat::from_fn(costs.nrows(), costs.ncols(), |i, t| {
        costs[(i, t)] - c_hat[(i, t)]
    });
    // 3. The temperatures.
    let pi2_eta = match &params.pi2.temperature {
        TemperatureRule::Fixed(eta) => eta.clone(),
        TemperatureRule::Dual { kl_threshold } => {
            let on = match params.residual_temperature {
                ResidualTemperature::FullCost => costs,
                ResidualTemperature::OwnDual => residual.as_ref(),
            };
            if !(*kl_threshold > 0.0 && kl_threshold.is_finite()) {
                return Err(PilqrError::Input(lingauss::LinGaussError::Invalid {
                    what: "pi2.kl_threshold".to_owned(),
                    reason: format!("must be positive and finite, got {kl_threshold}"),
                }));
            }
            dual_temperatures(on, *kl_threshold, params.pi2.min_temperature)
        }
    };
    // 4. PI² on the residual.
    let pi2 = residual_step(
        &lqr.policy,
        samples,
        residual.as_ref(),
        &pi2_eta,
        &params.pi2,
    )?;
    Ok(PilqrUpdate {
        policy: pi2.policy.clone(),
        lqr,
        c_hat,
        residual,
        pi2_eta,
        pi2,
    })
}
