//! The iteration driver (paper Algorithm 1; docs/reference.md §7.3): one trait,
//! [`TrajectoryOptimizer`], so the paper's comparison is one switch. An iteration takes the
//! samples of the current controller from any source (a simulator, a file logged on a robot)
//! with the cost derivatives along each of them, and:
//!
//! 1. fits the TVLG dynamics ([`DynamicsModel`]: plain regression, or the NIW posterior under a
//!    GMM prior that is kept and updated across iterations);
//! 2. expands the cost about the samples (`cc, cv, Cm`, and the sampled costs `cs`);
//! 3. from the second iteration on, adjusts the per-step KL bounds by the residual rule
//!    ([`crate::step_adjust`]) with ĉ of the current controller under the new dynamics;
//! 4. runs the algorithm's update ([`crate::pilqr_update`] for [`Pilqr`]).
//!
//! The η of the LQR step warm-starts the next iteration.

use dynfit::{fit_lr, fit_with_prior, ClusterInit, DynamicsPriorGmm, FitParams};
use kl_lqr::KlLqrWorkspace;
use lingauss::{
    approximated_cost, expand_cost, CostDerivatives, LinGaussDynamics, LinGaussPolicy,
    TrajectorySamples,
};
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::step_adjust::{adjust_step_mult, StepAdjustParams, StepAdjustment};
use crate::update::{pilqr_update, PilqrInput, PilqrParams, PilqrUpdate};

/// How the dynamics are fitted each iteration. Its JSON form carries the GMM prior's whole state
/// (window and mixture), so a run can continue in another process.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsModel {
    /// Per-step linear regression (`DynamicsLR`).
    Lr,
    /// The NIW posterior under a GMM prior over `(x, u, x')`, updated with every batch and kept
    /// across iterations (`DynamicsLRPrior` + `DynamicsPriorGMM`).
    GmmPrior(Box<DynamicsPriorGmm>),
}

impl DynamicsModel {
    /// Fits the dynamics of `samples` (updating the prior first); `init` seeds the prior's
    /// first EM (ignored once it is initialised).
    pub fn fit(
        &mut self,
        samples: &TrajectorySamples,
        params: &FitParams,
        init: &ClusterInit,
    ) -> Result<LinGaussDynamics> {
        Ok(match self {
            Self::Lr => fit_lr(samples, params)?,
            Self::GmmPrior(prior) => {
                prior.update(samples, init)?;
                fit_with_prior(samples, prior, params)?
            }
        })
    }

    /// The first two stages of every model-based iteration: [`fit`](Self::fit) on the batch's
    /// samples, and the cost expansion (model `cc, cv, Cm` and sampled costs `cs`) from its
    /// derivatives.
    pub fn fit_and_expand(
        &mut self,
        batch: &SampleBatch<'_>,
        params: &FitParams,
        init: &ClusterInit,
    ) -> Result<(LinGaussDynamics, lingauss::CostExpansion)> {
        let dynamics = self.fit(batch.samples, params, init)?;
        let expansion = expand_cost(batch.samples, batch.derivs)?;
        Ok((dynamics, expansion))
    }
}

/// One batch for an iteration: samples of the current controller (with their stored noise) and
/// the cost derivatives along each sample (`N` of them), e.g. from `cost::eval_samples`.
#[derive(Clone, Copy, Debug)]
pub struct SampleBatch<'a> {
    /// The samples.
    pub samples: &'a TrajectorySamples,
    /// `derivs[n]`: the cost and its derivatives along sample `n`.
    pub derivs: &'a [CostDerivatives],
}

/// Diagnostics of one iteration (serialisable).
#[derive(Clone, Debug, Serialize)]
pub struct IterationReport {
    /// Iteration index (0-based).
    pub iteration: usize,
    /// Mean over samples of the total sampled cost.
    pub sampled_cost_mean: f64,
    /// Standard deviation over samples of the total sampled cost (ddof 0).
    pub sampled_cost_std: f64,
    /// Expected cost of the new controller under the fitted model (Laplace).
    pub predicted_cost: f64,
    /// KL of the new controller to the sampling one, per step, under the new marginal.
    pub kl_per_t: Vec<f64>,
    /// LQR dual per step (the warm start of the next iteration).
    pub eta: Vec<f64>,
    /// Step multipliers used this iteration.
    pub step_mult: Vec<f64>,
    /// Per-step KL bounds used this iteration.
    pub epsilon: Vec<f64>,
    /// The residual rule's ratio of the totals (absent in the first iteration).
    pub residual_ratio: Option<f64>,
    /// PI² temperatures of the residual step (empty for LQR-FLM-only).
    pub pi2_eta: Vec<f64>,
    /// Wall time of the dynamics fit and cost expansion, s (0 for PI²; not reproducible).
    pub fit_seconds: f64,
}

/// An iterative trajectory optimiser: LQR-FLM, PI² or PILQR.
pub trait TrajectoryOptimizer {
    /// Short name (`pilqr`, `lqr-flm`, `pi2`).
    fn name(&self) -> &'static str;
    /// The controller to draw the next samples with.
    fn policy(&self) -> &LinGaussPolicy;
    /// One iteration on samples drawn with [`policy`](Self::policy); `init` seeds a GMM prior's
    /// first EM.
    fn iterate(&mut self, batch: &SampleBatch<'_>, init: &ClusterInit) -> Result<IterationReport>;
}

/// Settings of the PILQR driver (`ALG_PILQR` defaults, generated for the horizon).
#[derive(Clone, Debug)]
pub struct PilqrConfig {
    /// Per-step base KL bounds (`kl_step`; `linspace(0.4, 0.2, T)`).
    pub base_kl_step: Vec<f64>,
    /// The residual rule.
    pub step_adjust: StepAdjustParams,
    /// The update.
    pub update: PilqrParams,
    /// The dynamics fit.
    pub fit: FitParams,
    /// Initial step multiplier (1).
    pub initial_step_mult: f64,
    /// Initial LQR dual (1).
    pub initial_eta: f64,
}

impl PilqrConfig {
    /// This config under `fidelity`: the update's and the dynamics fit's switches
    /// ([`PilqrParams::with_fidelity`], [`FitParams::with_fidelity`]); a GMM prior takes its
    /// own ([`dynfit::GmmPriorParams::with_fidelity`]).
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        self.update = self.update.with_fidelity(fidelity);
        self.fit = self.fit.with_fidelity(fidelity);
        self
    }

    /// The reference's settings for horizon `t_len`.
    pub fn for_horizon(t_len: usize) -> Self {
        Self {
            base_kl_step: crate::linspace(0.4, 0.2, t_len),
            step_adjust: StepAdjustParams::for_horizon(t_len),
            update: PilqrParams::default(),
            fit: FitParams::default(),
            initial_step_mult: 1.0,
            initial_eta: 1.0,
        }
    }
}

/// Everything a [`Pilqr`] driver carries from one iteration to the next (JSON form): the
/// controller to sample next, the LQR duals, the step multipliers, the iteration count and the
/// dynamics model with its prior. Saved after an iteration and restored with
/// [`Pilqr::from_state`], a run continues with the numbers an uninterrupted run would give.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PilqrState {
    /// Iterations done.
    pub iteration: usize,
    /// The controller to draw the next samples with.
    pub policy: LinGaussPolicy,
    /// LQR duals per step (the next warm start).
    pub eta: Vec<f64>,
    /// Step multipliers per step.
    pub step_mult: Vec<f64>,
    /// The dynamics model (and the GMM prior's state).
    pub dynamics: DynamicsModel,
}

/// Checks that a restored state's per-step arrays and the config's bounds fit its policy's horizon.
fn check_state_lengths(
    policy: &LinGaussPolicy,
    eta: &[f64],
    step_mult: &[f64],
    base_kl_step: &[f64],
) -> Result<()> {
    let t_len = policy.horizon();
    lingauss::linalg::check_len("state.eta", eta.len(), t_len)?;
    lingauss::linalg::check_len("state.step_mult", step_mult.len(), t_len)?;
    lingauss::linalg::check_len("config.base_kl_step", base_kl_step.len(), t_len)?;
    Ok(())
}

/// The PILQR driver (Algorithm 1).
#[derive(Debug)]
pub struct Pilqr {
    config: PilqrConfig,
    dynamics: DynamicsModel,
    policy: LinGaussPolicy,
    eta: Vec<f64>,
    step_mult: Vec<f64>,
    iteration: usize,
    workspace: Option<KlLqrWorkspace>,
    /// The last iteration's stages, for inspection.
    last: Option<(LinGaussDynamics, Option<StepAdjustment>, PilqrUpdate)>,
}

impl Pilqr {
    /// A driver starting from `initial` (e.g. `kl_lqr::init_lqr`).
    pub fn new(initial: LinGaussPolicy, dynamics: DynamicsModel, config: PilqrConfig) -> Self {
        let t_len = initial.horizon();
        Self {
            eta: vec![config.initial_eta; t_len],
            step_mult: vec![config.initial_step_mult; t_len],
            config,
            dynamics,
            policy: initial,
            iteration: 0,
            workspace: None,
            last: None,
        }
    }

    /// The LQR dual per step (the next warm start).
    pub fn eta(&self) -> &[f64] {
        &self.eta
    }

    /// The state to carry to the next iteration (see [`PilqrState`]).
    pub fn state(&self) -> PilqrState {
        PilqrState {
            iteration: self.iteration,
            policy: self.policy.clone(),
            eta: self.eta.clone(),
            step_mult: self.step_mult.clone(),
            dynamics: self.dynamics.clone(),
        }
    }

    /// A driver continuing from `state` with `config`; fails when the state's lengths do not fit
    /// its policy's horizon.
    pub fn from_state(state: PilqrState, config: PilqrConfig) -> Result<Self> {
        check_state_lengths(
            &state.policy,
            &state.eta,
            &state.step_mult,
            &config.base_kl_step,
        )?;
        Ok(Self {
            config,
            dynamics: state.dynamics,
            policy: state.policy,
            eta: state.eta,
            step_mult: state.step_mult,
            iteration: state.iteration,
            workspace: None,
            last: None,
        })
    }

    /// The current step multipliers.
    pub fn step_mult(&self) -> &[f64] {
        &self.step_mult
    }

    /// The last iteration's fitted dynamics, step adjustment and update.
    pub fn last_stages(
        &self,
    ) -> Option<(&LinGaussDynamics, Option<&StepAdjustment>, &PilqrUpdate)> {
        self.last.as_ref().map(|(d, a, u)| (d, a.as_ref(), u))
    }
}

fn cost_stats(cs: faer::MatRef<'_, f64>) -> (f64, f64) {
    let totals: Vec<f64> = (0..cs.nrows())
        .map(|n| (0..cs.ncols()).map(|t| cs[(n, t)]).sum())
        .collect();
    let n = totals.len().max(1) as f64;
    let mean = totals.iter().sum::<f64>() / n;
    let var = totals.iter().map(|c| (c - mean) * (c - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

impl TrajectoryOptimizer for Pilqr {
    fn name(&self) -> &'static str {
        "pilqr"
    }

    fn policy(&self) -> &LinGaussPolicy {
        &self.policy
    }

    fn iterate(&mut self, batch: &SampleBatch<'_>, init: &ClusterInit) -> Result<IterationReport> {
        let samples = batch.samples;
        let fit_start = std::time::Instant::now();
        let (dynamics, expansion) = self
            .dynamics
            .fit_and_expand(batch, &self.config.fit, init)?;
        let fit_seconds = fit_start.elapsed().as_secs_f64();
        let cs = expansion.cs.as_ref();
        let adjustment = if self.iteration > 0 {
            let c_hat = approximated_cost(
                samples,
                &self.policy,
                &dynamics,
                &expansion.cost,
                self.config.update.c_hat_start,
            )?
            .predicted_cost;
            let adj = adjust_step_mult(
                cs,
                c_hat.as_ref(),
                &self.step_mult,
                &self.config.step_adjust,
            )?;
            self.step_mult.clone_from(&adj.step_mult);
            Some(adj)
        } else {
            None
        };
        let epsilon: Vec<f64> = self
            .config
            .base_kl_step
            .iter()
            .zip(&self.step_mult)
            .map(|(b, m)| b * m)
            .collect();
        let input = PilqrInput {
            samples,
            costs: cs,
            prev: &self.policy,
            dynamics: &dynamics,
            cost_model: &expansion.cost,
            eta: &self.eta,
            epsilon: &epsilon,
        };
        let update = pilqr_update(&input, &self.config.update, &mut self.workspace)?;
        let (mean, std) = cost_stats(cs);
        let m = lingauss::forward(&update.policy, &dynamics)?;
        let predicted_cost = lingauss::estimate_cost(&m, &expansion.cost)?.iter().sum();
        let kl_per_t = lingauss::traj_distr_kl(&m, &update.policy, &self.policy)?.per_t;
        let report = IterationReport {
            iteration: self.iteration,
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost,
            kl_per_t,
            eta: update.lqr.eta.clone(),
            step_mult: self.step_mult.clone(),
            epsilon,
            residual_ratio: adjustment.as_ref().map(|a| a.total_ratio),
            pi2_eta: update.pi2_eta.clone(),
            fit_seconds,
        };
        self.eta.clone_from(&update.lqr.eta);
        self.policy = update.policy.clone();
        self.iteration += 1;
        self.last = Some((dynamics, adjustment, update));
        Ok(report)
    }
}

/// Settings of the LQR-FLM driver: the per-step constraint of the paper's LQR-FLM baseline with
/// the reference's step adjustment from predicted against actual improvement
/// (`AlgorithmTrajOpt._stepadjust` + `_set_new_mult`, docs/reference.md §4, §8).
#[derive(Clone, Debug)]
pub struct LqrFlmConfig {
    /// Per-step base KL bounds.
    pub base_kl_step: Vec<f64>,
    /// Lower bounds of the step multipliers, per step.
    pub min_step_mult: Vec<f64>,
    /// Upper bounds of the step multipliers, per step.
    pub max_step_mult: Vec<f64>,
    /// The LQR step.
    pub lqr: kl_lqr::StepKlParams,
    /// The dynamics fit.
    pub fit: FitParams,
}

impl LqrFlmConfig {
    /// This config under `fidelity`: the LQR step's and the dynamics fit's switches
    /// ([`kl_lqr::StepKlParams::with_fidelity`], [`FitParams::with_fidelity`]).
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        self.lqr = self.lqr.with_fidelity(fidelity);
        self.fit = self.fit.with_fidelity(fidelity);
        self
    }

    /// The PILQR experiments' bounds (`linspace(0.4, 0.2, T)`, multipliers in
    /// `[linspace(0.01, 0.5, T), linspace(10, 5, T)]`) for horizon `t_len`.
    pub fn for_horizon(t_len: usize) -> Self {
        let p = StepAdjustParams::for_horizon(t_len);
        Self {
            base_kl_step: crate::linspace(0.4, 0.2, t_len),
            min_step_mult: p.min_step_mult,
            max_step_mult: p.max_step_mult,
            lqr: kl_lqr::StepKlParams::default(),
            fit: FitParams::default(),
        }
    }
}

/// The multiplier of the improvement rule: `predicted / (2·max(1e-4, predicted − actual))`,
/// clipped to `[0.1, 5]` (hard-coded in the reference, docs/reference.md §13 row 23).
pub fn improvement_multiplier(predicted: f64, actual: f64) -> f64 {
    (predicted / (2.0 * (predicted - actual).max(1e-4))).clamp(0.1, 5.0)
}

/// The LQR-FLM driver.
#[derive(Debug)]
pub struct LqrFlm {
    config: LqrFlmConfig,
    dynamics: DynamicsModel,
    policy: LinGaussPolicy,
    eta: Vec<f64>,
    step_mult: Vec<f64>,
    iteration: usize,
    workspace: Option<KlLqrWorkspace>,
    /// The previous iteration's sampling controller, dynamics and cost model.
    prev: Option<PreviousIteration>,
}

/// What the improvement rule of [`LqrFlm`] keeps from the previous iteration.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreviousIteration {
    /// The controller that drew the previous samples.
    pub policy: LinGaussPolicy,
    /// The dynamics fitted to them.
    pub dynamics: LinGaussDynamics,
    /// The cost model expanded about them.
    pub cost: lingauss::QuadraticCost,
}

/// Everything an [`LqrFlm`] driver carries from one iteration to the next (JSON form; restored
/// with [`LqrFlm::from_state`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrFlmState {
    /// Iterations done.
    pub iteration: usize,
    /// The controller to draw the next samples with.
    pub policy: LinGaussPolicy,
    /// LQR duals per step.
    pub eta: Vec<f64>,
    /// Step multipliers per step.
    pub step_mult: Vec<f64>,
    /// The dynamics model (and the GMM prior's state).
    pub dynamics: DynamicsModel,
    /// The previous iteration, for the improvement rule.
    pub previous: Option<PreviousIteration>,
}

impl LqrFlm {
    /// A driver starting from `initial`.
    pub fn new(initial: LinGaussPolicy, dynamics: DynamicsModel, config: LqrFlmConfig) -> Self {
        let t_len = initial.horizon();
        Self {
            eta: vec![1.0; t_len],
            step_mult: vec![1.0; t_len],
            config,
            dynamics,
            policy: initial,
            iteration: 0,
            workspace: None,
            prev: None,
        }
    }

    /// The state to carry to the next iteration (see [`LqrFlmState`]).
    pub fn state(&self) -> LqrFlmState {
        LqrFlmState {
            iteration: self.iteration,
            policy: self.policy.clone(),
            eta: self.eta.clone(),
            step_mult: self.step_mult.clone(),
            dynamics: self.dynamics.clone(),
            previous: self.prev.clone(),
        }
    }

    /// A driver continuing from `state` with `config`; fails when the state's lengths do not fit
    /// its policy's horizon.
    pub fn from_state(state: LqrFlmState, config: LqrFlmConfig) -> Result<Self> {
        check_state_lengths(
            &state.policy,
            &state.eta,
            &state.step_mult,
            &config.base_kl_step,
        )?;
        Ok(Self {
            config,
            dynamics: state.dynamics,
            policy: state.policy,
            eta: state.eta,
            step_mult: state.step_mult,
            iteration: state.iteration,
            workspace: None,
            prev: state.previous,
        })
    }
}

/// Laplace cost of `policy` under `dynamics` and `cost`, summed over steps.
fn laplace(
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    cost: &lingauss::QuadraticCost,
) -> Result<f64> {
    let m = lingauss::forward(policy, dynamics)?;
    Ok(lingauss::estimate_cost(&m, cost)?.iter().sum())
}

impl TrajectoryOptimizer for LqrFlm {
    fn name(&self) -> &'static str {
        "lqr-flm"
    }

    fn policy(&self) -> &LinGaussPolicy {
        &self.policy
    }

    fn iterate(&mut self, batch: &SampleBatch<'_>, init: &ClusterInit) -> Result<IterationReport> {
        let fit_start = std::time::Instant::now();
        let (dynamics, expansion) = self
            .dynamics
            .fit_and_expand(batch, &self.config.fit, init)?;
        let fit_seconds = fit_start.elapsed().as_secs_f64();
        if let Some(prev) = &self.prev {
            let prev_laplace = laplace(&prev.policy, &prev.dynamics, &prev.cost)?;
            let prev_predicted = laplace(&self.policy, &prev.dynamics, &prev.cost)?;
            let cur_laplace = laplace(&self.policy, &dynamics, &expansion.cost)?;
            let predicted = prev_laplace - prev_predicted;
            let actual = prev_laplace - cur_laplace;
            let mult = improvement_multiplier(predicted, actual);
            for t in 0..self.step_mult.len() {
                self.step_mult[t] = (mult * self.step_mult[t])
                    .min(self.config.max_step_mult[t])
                    .max(self.config.min_step_mult[t]);
            }
        }
        let epsilon: Vec<f64> = self
            .config
            .base_kl_step
            .iter()
            .zip(&self.step_mult)
            .map(|(b, m)| b * m)
            .collect();
        let problem = kl_lqr::LqrProblem::new(&dynamics, &expansion.cost, &self.policy)?;
        let sizes = (problem.horizon(), problem.dx(), problem.du());
        let ws = match self.workspace.take() {
            Some(ws) if ws.sizes() == sizes => ws,
            _ => KlLqrWorkspace::new(sizes.0, sizes.1, sizes.2),
        };
        let mut solver = ws.bind(problem)?;
        let sol = solver.solve_per_step(&self.eta, &epsilon, &self.config.lqr);
        self.workspace = Some(solver.into_workspace());
        let sol = sol?;
        let (mean, std) = cost_stats(expansion.cs.as_ref());
        let report = IterationReport {
            iteration: self.iteration,
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost: sol.predicted_cost,
            kl_per_t: sol.kl_per_t.clone(),
            eta: sol.eta.clone(),
            step_mult: self.step_mult.clone(),
            epsilon,
            residual_ratio: None,
            pi2_eta: Vec::new(),
            fit_seconds,
        };
        let sampled = std::mem::replace(&mut self.policy, sol.policy);
        self.prev = Some(PreviousIteration {
            policy: sampled,
            dynamics,
            cost: expansion.cost,
        });
        self.eta = sol.eta;
        self.iteration += 1;
        Ok(report)
    }
}

/// The PI²-only driver: the reference's `TrajOptPI2` on the sampled costs. PI² uses no model:
/// the report's `predicted_cost` is the sampled mean, and `kl_per_t`, `step_mult` and `epsilon`
/// are empty.
#[derive(Debug)]
pub struct Pi2Only {
    params: pi2::Pi2Params,
    policy: LinGaussPolicy,
    iteration: usize,
}

/// Everything a [`Pi2Only`] driver carries from one iteration to the next (JSON form).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pi2OnlyState {
    /// Iterations done.
    pub iteration: usize,
    /// The controller to draw the next samples with.
    pub policy: LinGaussPolicy,
}

impl Pi2Only {
    /// A driver starting from `initial` with PI² settings `params` (reference: dual ε = 1,
    /// damping 2, sampled controls, `K` kept).
    pub fn new(initial: LinGaussPolicy, params: pi2::Pi2Params) -> Self {
        Self {
            params,
            policy: initial,
            iteration: 0,
        }
    }

    /// The state to carry to the next iteration.
    pub fn state(&self) -> Pi2OnlyState {
        Pi2OnlyState {
            iteration: self.iteration,
            policy: self.policy.clone(),
        }
    }

    /// A driver continuing from `state` with PI² settings `params`.
    pub fn from_state(state: Pi2OnlyState, params: pi2::Pi2Params) -> Self {
        Self {
            params,
            policy: state.policy,
            iteration: state.iteration,
        }
    }
}

impl TrajectoryOptimizer for Pi2Only {
    fn name(&self) -> &'static str {
        "pi2"
    }

    fn policy(&self) -> &LinGaussPolicy {
        &self.policy
    }

    fn iterate(&mut self, batch: &SampleBatch<'_>, _init: &ClusterInit) -> Result<IterationReport> {
        let cs = cost_matrix(batch.derivs, batch.samples)?;
        let update = pi2::pi2_update(&self.policy, batch.samples, cs.as_ref(), &self.params)?;
        let (mean, std) = cost_stats(cs.as_ref());
        let report = IterationReport {
            iteration: self.iteration,
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost: mean,
            kl_per_t: Vec::new(),
            eta: update.eta_used.clone(),
            step_mult: Vec::new(),
            epsilon: Vec::new(),
            residual_ratio: None,
            pi2_eta: update.eta_used,
            fit_seconds: 0.0,
        };
        self.policy = update.policy;
        self.iteration += 1;
        Ok(report)
    }
}

/// The sampled costs `cs[N×T]` (`derivs[n].l`), checked against the samples.
fn cost_matrix(derivs: &[CostDerivatives], samples: &TrajectorySamples) -> Result<faer::Mat<f64>> {
    lingauss::linalg::check_len("derivs (one per sample)", derivs.len(), samples.len())?;
    for (n, d) in derivs.iter().enumerate() {
        lingauss::linalg::check_len(&format!("derivs[{n}].l"), d.horizon(), samples.horizon())?;
    }
    Ok(faer::Mat::from_fn(
        samples.len(),
        samples.horizon(),
        |n, t| derivs[n].l()[t],
    ))
}
