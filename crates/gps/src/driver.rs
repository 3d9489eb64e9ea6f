//! The MDGPS iteration driver (docs/reference.md §8; the reference's
//! `AlgorithmMDGPS.iteration` with `TrajOptLQRPython`, trajectory-level KL, or
//! `AlgorithmMDGPSPILQR` with `TrajOptPILQR`): MDGPS-LQR-FLM or MDGPS-PILQR ([`LocalUpdate`])
//! over `M` conditions, from samples of any source.
//!
//! One [`Mdgps::iterate`] on the batches of all conditions (samples, cost derivatives along
//! them, the observations the network acts on), in the reference's order:
//!
//! ```text
//! 1. per condition m: F_m, (c_m, cs_m) = fit + expand                   (pilqr::DynamicsModel)
//! 2. iteration 0 only: S-step on the current local policies (catch-up)  (SStepTargets, train)
//! 3. per m: p̄_m = linearize(network on the samples, prior_m)            (linearize, PolicyPriorGmm)
//! 4. iteration ≥ 1: step_mult ← step_adjust(previous and current)       (step_adjust)
//! 5. per m: p_m, η_m = c_step(F_m, c_m, p̄_m, η_m, step_mult)           (c_step)
//! 6. one S-step on the targets of every condition stacked                (SStepTargets, train)
//!    and the network's variance from their precisions                   (policy_variance)
//! 7. advance: local policies ← p_m; keep p̄_m, F_m, c_m, cs_m for step 4
//! ```
//!
//! MDGPS-PILQR ([`LocalUpdate::Pilqr`]) replaces steps 4 and 5 by PILQR's: the `res_percent`
//! rule on ĉ of the local policy under the new model (per condition and step,
//! [`pilqr::adjust_step_mult`]; skipped without a rule, the reference's `'const'`), and
//! [`pilqr::pilqr_update_against`] with per-step bounds `ε_t = base_kl_step[t]·step_mult[t]`:
//! its LQR-FLM step against `p̄_m`, ĉ and the PI² step on the residual from the local policy
//! and the samples' stored noise (with on-policy samples, the network's noise replayed through
//! the local policy, as the reference).
//!
//! MDGPS-PI² ([`LocalUpdate::Pi2`], the reference's `AlgorithmPIGPS`) replaces steps 4 and 5 by
//! [`pi2::pi2_update`] of each local policy on its samples' costs (Eq. 2–4, the per-step KL
//! bound on the sample weights): no step rule and no constraint towards `p̄_m`. The dynamics are
//! still fitted in step 1, for the report's predicted costs and `KL(p_m ‖ p̄_m)` only (the
//! reference skips the fit, `fit_dynamics: False`); the update does not read them.
//!
//! The driver holds everything that is carried across iterations ([`MdgpsState`]: the network
//! with its whitening and variance, Adam's moments, the local policies, the duals `η_m`, the
//! step multiplier, the dynamics models with their GMM priors, the policy priors and the
//! previous iteration's linearisations, models and sampled costs); its serde (JSON) form
//! restores a run bit for bit ([`Mdgps::from_state`]). An iteration that fails leaves the
//! driver as it was.
//!
//! **Sampling** is the caller's: off-policy from [`Mdgps::local_policies`] (the TVLG
//! controllers, e.g. `tasks::sample_some`), or on-policy from the network
//! ([`Mdgps::network`], [`NetworkPolicy::state_feedback`] as the control of a rollout) once
//! [`Mdgps::samples_from_network`] says so (with `sample_on_policy`, every iteration after the
//! first, as the reference). The iteration itself does not depend on where the samples came
//! from.
//!
//! Every random draw of the driver is seeded: the network's initial weights by
//! [`MdgpsConfig::network_seed`], the shuffle of update `k` (0 the catch-up, `i + 1` the S-step of
//! iteration `i`) by [`update_seed`]`(train.seed, k)`, the GMMs' first EM by the caller's
//! [`ClusterInit`] per condition.

use dynfit::{ClusterInit, FitParams};
use faer::{Mat, MatRef};
use lingauss::{
    CostDerivatives, LinGaussDynamics, LinGaussPolicy, QuadraticCost, TrajectorySamples,
};
use pilqr::{DynamicsModel, SampleBatch};
use serde::{Deserialize, Serialize};

use crate::error::{check_len, GpsError, Result};
use crate::mdgps::{
    c_step, laplace_cost, step_adjust, CStepParams, SStepTargets, StepAdjustCondition,
    StepAdjustInfo, StepAdjustParams, INIT_POL_WT,
};
use crate::{
    linearize, policy_variance, train, Adam, ConstantPolicyPrior, Mlp, NetworkPolicy,
    PolicyFitData, PolicyPriorGmm, PolicyPriorGmmParams, PriorSamples, TrainConfig, TrainData,
    DEFAULT_STRENGTH,
};

/// Which prior the policy linearisation uses (docs/reference.md §8 "Priors").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicyPriorConfig {
    /// The constant prior of the given strength ([`ConstantPolicyPrior`], the reference's
    /// `PolicyPrior`; default strength `1e-4`).
    Constant {
        /// `Φ = strength·blockdiag(I, 1e-5 I)`, `n0 = strength`.
        strength: f64,
    },
    /// A GMM policy prior per condition, kept across iterations ([`PolicyPriorGmm`], the
    /// reference's `PolicyPriorGMM`).
    Gmm(PolicyPriorGmmParams),
}

impl Default for PolicyPriorConfig {
    /// The constant prior of strength [`DEFAULT_STRENGTH`] (`ALG_MDGPS`'s default; the
    /// reference's MDGPS examples use the GMM prior).
    fn default() -> Self {
        Self::Constant {
            strength: DEFAULT_STRENGTH,
        }
    }
}

/// The C-step of MDGPS-PILQR (docs/reference.md §7, §8 "MDGPS-PILQR").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PilqrCStep {
    /// The per-step base KL bounds (`T`), `ε_t = base_kl_step[t]·step_mult[t]`.
    pub base_kl_step: Vec<f64>,
    /// The `res_percent` rule for the per-step multipliers (per condition); `None` keeps them
    /// (`'const'`).
    pub step_adjust: Option<pilqr::StepAdjustParams>,
    /// The update (per-step LQR-FLM search, PI² on the residual).
    pub update: pilqr::PilqrParams,
}

/// Which local update the C-step runs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalUpdate {
    /// Trajectory-level LQR-FLM against the linearisation (MDGPS-LQR-FLM; `c_step`,
    /// `step_adjust`, `initial_eta` and `initial_step_mult` of [`MdgpsConfig`]).
    #[default]
    LqrFlm,
    /// PILQR with its LQR-FLM step against the linearisation (MDGPS-PILQR).
    Pilqr(Box<PilqrCStep>),
    /// PI² on the sampled costs from the local policy (MDGPS-PI², the reference's
    /// `AlgorithmPIGPS`): model-free, no step rule; the network enters through the S-step and
    /// the samples (on-policy sampling) only.
    Pi2(Box<pi2::Pi2Params>),
}

/// Settings of the MDGPS driver. The defaults are the reference's (`ALG_MDGPS`,
/// `POLICY_OPT_TF`, `POLICY_PRIOR_GMM`) with the paper's network for the reacher (two hidden
/// layers of 32, appendix 8.3) and the MDGPS default of 4,000 Adam iterations per update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MdgpsConfig {
    /// Hidden layer widths (default `[32, 32]`; the door's `[100, 100]`).
    pub hidden: Vec<usize>,
    /// Seed of the network's initial weights (default 1, the reference's `random_seed`).
    pub network_seed: u64,
    /// Adam's learning rate (default 0.001).
    pub learning_rate: f64,
    /// One update's Adam iterations, batch size, weight decay and the base seed of its shuffles
    /// (default 4,000, 25, 0.005, 0; update `k` shuffles with [`update_seed`]`(seed, k)`).
    pub train: TrainConfig,
    /// The entropy regulariser of the policy variance (default 0).
    pub ent_reg: f64,
    /// The weight of every sample and step in the S-step (`init_pol_wt`, default 0.01).
    pub pol_wt: f64,
    /// The C-step (`kl_step`, default 0.2, and the trajectory-level search).
    pub c_step: CStepParams,
    /// The step rule (`laplace`, multiplier in `[0.01, 10]`).
    pub step_adjust: StepAdjustParams,
    /// The first step multiplier (default 1).
    pub initial_step_mult: f64,
    /// The first C-step's dual `η` (default 1).
    pub initial_eta: f64,
    /// The policy linearisation's prior (default the constant prior, `ALG_MDGPS`'s).
    pub policy_prior: PolicyPriorConfig,
    /// The per-step dynamics fit (`dynfit`'s defaults).
    pub fit: FitParams,
    /// Sample the network rather than the local policies after the first iteration
    /// (`sample_on_policy`, default false); read by [`Mdgps::samples_from_network`].
    pub sample_on_policy: bool,
    /// The local update (default MDGPS-LQR-FLM's).
    pub local_update: LocalUpdate,
}

impl Default for MdgpsConfig {
    fn default() -> Self {
        Self {
            hidden: vec![32, 32],
            network_seed: 1,
            learning_rate: 1e-3,
            train: TrainConfig {
                iterations: 4000,
                ..TrainConfig::default()
            },
            ent_reg: 0.0,
            pol_wt: INIT_POL_WT,
            c_step: CStepParams::default(),
            step_adjust: StepAdjustParams::default(),
            initial_step_mult: 1.0,
            initial_eta: 1.0,
            policy_prior: PolicyPriorConfig::default(),
            fit: FitParams::default(),
            sample_on_policy: false,
            local_update: LocalUpdate::LqrFlm,
        }
    }
}

impl MdgpsConfig {
    /// Checks what the stages do not check before work starts: non-empty positive hidden
    /// widths, finite positive learning rate, `pol_wt`, `initial_eta`, `initial_step_mult`
    /// and `kl_step`, at least one Adam iteration and a positive batch size, a finite
    /// non-negative `ent_reg`, and the prior's settings.
    pub fn validate(&self) -> Result<()> {
        if self.hidden.contains(&0) {
            return Err(GpsError::Invalid(
                "MDGPS: hidden layer widths must be positive".into(),
            ));
        }
        for (name, v) in [
            ("learning_rate", self.learning_rate),
            ("pol_wt", self.pol_wt),
            ("initial_eta", self.initial_eta),
            ("initial_step_mult", self.initial_step_mult),
            ("c_step.kl_step", self.c_step.kl_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GpsError::Invalid(format!(
                    "MDGPS: {name} must be finite and positive, got {v}"
                )));
            }
        }
        if !(self.ent_reg.is_finite() && self.ent_reg >= 0.0) {
            return Err(GpsError::Invalid(format!(
                "MDGPS: ent_reg must be finite and non-negative, got {}",
                self.ent_reg
            )));
        }
        if self.train.iterations == 0 || self.train.batch_size == 0 {
            return Err(GpsError::Invalid(
                "MDGPS: train.iterations and train.batch_size must be at least 1".into(),
            ));
        }
        match &self.policy_prior {
            PolicyPriorConfig::Constant { strength } => {
                ConstantPolicyPrior::new(*strength)?;
            }
            PolicyPriorConfig::Gmm(p) => p.validate()?,
        }
        if let LocalUpdate::Pilqr(p) = &self.local_update {
            let t = p.base_kl_step.len();
            if t == 0 || p.base_kl_step.iter().any(|&v| !(v.is_finite() && v > 0.0)) {
                return Err(GpsError::Invalid(
                    "MDGPS-PILQR: base_kl_step must be non-empty, finite and positive".into(),
                ));
            }
            if let Some(a) = &p.step_adjust {
                check_len("MDGPS-PILQR: min_step_mult (T)", t, a.min_step_mult.len())?;
                check_len("MDGPS-PILQR: max_step_mult (T)", t, a.max_step_mult.len())?;
            }
        }
        Ok(())
    }
}

/// The shuffle seed of update `k` (0: iteration 0's catch-up update, `i + 1`: the S-step of
/// iteration `i`) from the base seed (splitmix64 of both).
pub fn update_seed(seed: u64, k: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    mix(seed ^ mix(k.wrapping_add(0x6D64_6770)))
}

/// The states of `samples` as one `N·T × dX` matrix, row `n·T + t` (the observations of the
/// low-dimensional tasks, whose network acts on the state).
pub fn state_rows(samples: &TrajectorySamples) -> Mat<f64> {
    let t_len = samples.horizon();
    Mat::from_fn(samples.len() * t_len, samples.dx(), |r, j| {
        samples.x(r / t_len)[(r % t_len, j)]
    })
}

/// One condition's batch for [`Mdgps::iterate`].
#[derive(Clone, Copy, Debug)]
pub struct ConditionBatch<'a> {
    /// The samples (`N ≥ 2` of `T` steps) with the cost derivatives along each.
    pub batch: SampleBatch<'a>,
    /// The observations the network acts on, `N·T × dO`, row `n·T + t` (for state-based tasks
    /// [`state_rows`] of the samples).
    pub obs: MatRef<'a, f64>,
}

impl<'a> ConditionBatch<'a> {
    /// A batch whose observations are `obs` (e.g. [`state_rows`]).
    pub fn new(
        samples: &'a TrajectorySamples,
        derivs: &'a [CostDerivatives],
        obs: MatRef<'a, f64>,
    ) -> Self {
        Self {
            batch: SampleBatch { samples, derivs },
            obs,
        }
    }
}

/// What one condition's previous iteration leaves for the step rule.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreviousCondition {
    /// The network's linearisation `p̄_prev`.
    pub nn: LinGaussPolicy,
    /// The dynamics fitted then.
    pub dynamics: LinGaussDynamics,
    /// The cost model expanded then.
    pub cost: QuadraticCost,
    /// The sampled costs then, `[N][T]`.
    pub cs: Vec<Vec<f64>>,
}

/// Everything the driver carries from one iteration to the next (serde / JSON form; numbers
/// read back bit for bit).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdgpsState {
    /// Iterations done.
    pub iteration: usize,
    /// The global policy (network, whitening, variance).
    pub network: NetworkPolicy,
    /// Adam's state (moments carried across updates, as the reference's TF optimiser).
    pub adam: Adam,
    /// The local policies, one per condition (the next off-policy samplers).
    pub local: Vec<LinGaussPolicy>,
    /// The C-step's dual per condition (the next warm start).
    pub eta: Vec<f64>,
    /// The step multiplier, the same for every condition.
    pub step_mult: f64,
    /// The dynamics model per condition (with its GMM prior's state).
    pub dynamics: Vec<DynamicsModel>,
    /// The GMM policy prior per condition (empty with the constant prior).
    pub policy_priors: Vec<PolicyPriorGmm>,
    /// The previous iteration per condition (empty before the first).
    pub previous: Vec<PreviousCondition>,
    /// MDGPS-PILQR: the per-step duals and step multipliers per condition (empty for
    /// MDGPS-LQR-FLM).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_step: Vec<PerStepState>,
}

/// One condition's per-step state of MDGPS-PILQR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerStepState {
    /// The LQR step's duals `η_t` (the next warm start), `T`.
    pub eta: Vec<f64>,
    /// The step multipliers, `T`.
    pub step_mult: Vec<f64>,
}

/// One condition's figures of an iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConditionReport {
    /// Mean over samples of the total sampled cost.
    pub sampled_cost_mean: f64,
    /// Its standard deviation (ddof 0).
    pub sampled_cost_std: f64,
    /// The new local policy's Laplace cost under the fitted model.
    pub predicted_cost: f64,
    /// The network linearisation's Laplace cost under the fitted model.
    pub nn_cost: f64,
    /// `Σ_t KL(p ‖ p̄)` of the C-step's new policy (MDGPS-PILQR: of its LQR-FLM step).
    pub kl: f64,
    /// The C-step's bound `kl_step·step_mult·T` (MDGPS-PILQR: `Σ_t ε_t`; MDGPS-PI²: the sample
    /// weights' bound `Σ_t kl_threshold`, or with fixed temperatures their KL to uniform).
    pub epsilon: f64,
    /// The C-step's dual (the next warm start; MDGPS-PILQR: the mean over steps; MDGPS-PI²: the
    /// mean temperature used).
    pub eta: f64,
    /// The step multiplier used (MDGPS-PILQR: the condition's mean over steps; MDGPS-PI²: 1).
    pub step_mult: f64,
    /// MDGPS-PILQR from the second iteration: the `res_percent` rule's ratio of the totals.
    pub residual_ratio: Option<f64>,
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MdgpsReport {
    /// Iteration index (0-based).
    pub iteration: usize,
    /// Per condition.
    pub conditions: Vec<ConditionReport>,
    /// The step multiplier used by this iteration's C-step (MDGPS-PILQR: the mean over
    /// conditions and steps).
    pub step_mult: f64,
    /// The step rule's figures (iterations ≥ 1).
    pub step_adjust: Option<StepAdjustInfo>,
    /// Mean batch loss of the first and the last (up to) 50 Adam steps of iteration 0's
    /// catch-up update.
    pub catch_up_loss: Option<(f64, f64)>,
    /// The same of this iteration's S-step.
    pub s_step_loss: (f64, f64),
    /// The network's variance after the S-step.
    pub variance: Vec<f64>,
    /// Wall time of the dynamics fits and cost expansions, s (not reproducible).
    pub fit_seconds: f64,
    /// Wall time of the updates (catch-up and S-step), s (not reproducible).
    pub train_seconds: f64,
}

/// The MDGPS-LQR-FLM driver (module doc).
///
/// Method groups: construction ([`new`](Self::new), [`from_state`](Self::from_state));
/// sampling ([`local_policies`](Self::local_policies), [`network`](Self::network),
/// [`samples_from_network`](Self::samples_from_network)); the iteration
/// ([`iterate`](Self::iterate)); the state ([`state`](Self::state),
/// [`iteration`](Self::iteration), [`config`](Self::config)).
#[derive(Clone, Debug)]
pub struct Mdgps {
    config: MdgpsConfig,
    state: MdgpsState,
    obs_dim: usize,
}

impl Mdgps {
    /// A driver for `initial.len()` conditions starting from the local policies `initial`
    /// (all of the same `T`, `dX`, `dU`), one dynamics model per condition, and a fresh
    /// network `dO → hidden → dU` for observations of width `obs_dim`.
    ///
    /// Errors: [`GpsError::Invalid`] on no condition, settings out of their domain
    /// ([`MdgpsConfig::validate`]), or local policies of different sizes;
    /// [`GpsError::Shape`] on a count of dynamics models other than the conditions'.
    pub fn new(
        config: MdgpsConfig,
        initial: Vec<LinGaussPolicy>,
        dynamics: Vec<DynamicsModel>,
        obs_dim: usize,
    ) -> Result<Self> {
        config.validate()?;
        let Some(first) = initial.first() else {
            return Err(GpsError::Invalid("MDGPS: no condition".into()));
        };
        let du = first.du();
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(&config.hidden);
        sizes.push(du);
        let net = Mlp::new(&sizes, config.network_seed)?;
        let adam = Adam::new(net.params().len(), config.learning_rate)?;
        let m = initial.len();
        let policy_priors = match &config.policy_prior {
            PolicyPriorConfig::Constant { .. } => Vec::new(),
            PolicyPriorConfig::Gmm(p) => (0..m)
                .map(|_| PolicyPriorGmm::new(p.clone()))
                .collect::<Result<_>>()?,
        };
        let state = MdgpsState {
            iteration: 0,
            network: NetworkPolicy::new(net),
            adam,
            eta: vec![config.initial_eta; m],
            step_mult: config.initial_step_mult,
            per_step: match &config.local_update {
                LocalUpdate::LqrFlm | LocalUpdate::Pi2(_) => Vec::new(),
                LocalUpdate::Pilqr(_) => (0..m)
                    .map(|_| PerStepState {
                        eta: vec![config.initial_eta; du_t(&initial)],
                        step_mult: vec![config.initial_step_mult; du_t(&initial)],
                    })
                    .collect(),
            },
            local: initial,
            dynamics,
            policy_priors,
            previous: Vec::new(),
        };
        Self::from_state(config, state)
    }

    /// A driver continuing from `state` with `config`, after checking that they agree: one
    /// local policy, dual, dynamics model (and GMM policy prior with that prior) per
    /// condition, every local policy of the same sizes, a network from `dO` to their `dU`,
    /// Adam's state for its parameters, a previous iteration for every condition or none.
    pub fn from_state(config: MdgpsConfig, state: MdgpsState) -> Result<Self> {
        config.validate()?;
        let m = state.local.len();
        let Some(first) = state.local.first() else {
            return Err(GpsError::Invalid("MDGPS: no condition".into()));
        };
        let dims = (first.horizon(), first.dx(), first.du());
        for (i, p) in state.local.iter().enumerate() {
            if (p.horizon(), p.dx(), p.du()) != dims {
                return Err(GpsError::Invalid(format!(
                    "MDGPS: local policy {i} has T, dX, dU = {:?}, policy 0 has {dims:?}",
                    (p.horizon(), p.dx(), p.du())
                )));
            }
        }
        check_len("MDGPS: duals (one per condition)", m, state.eta.len())?;
        check_len(
            "MDGPS: dynamics models (one per condition)",
            m,
            state.dynamics.len(),
        )?;
        let priors = match config.policy_prior {
            PolicyPriorConfig::Constant { .. } => 0,
            PolicyPriorConfig::Gmm(_) => m,
        };
        check_len(
            "MDGPS: GMM policy priors (one per condition with the GMM prior)",
            priors,
            state.policy_priors.len(),
        )?;
        if !state.previous.is_empty() {
            check_len(
                "MDGPS: previous iterations (one per condition)",
                m,
                state.previous.len(),
            )?;
        }
        if state.iteration > 0 && state.previous.is_empty() {
            return Err(GpsError::Invalid(
                "MDGPS: a state after an iteration needs the previous iteration".into(),
            ));
        }
        for (name, v) in [("step_mult", state.step_mult)]
            .into_iter()
            .chain(state.eta.iter().map(|&e| ("eta", e)))
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(GpsError::Invalid(format!(
                    "MDGPS: {name} must be finite and positive, got {v}"
                )));
            }
        }
        match &config.local_update {
            LocalUpdate::LqrFlm | LocalUpdate::Pi2(_) => check_len(
                "MDGPS-LQR-FLM / MDGPS-PI²: per-step states (none)",
                0,
                state.per_step.len(),
            )?,
            LocalUpdate::Pilqr(p) => {
                check_len(
                    "MDGPS-PILQR: base_kl_step (T)",
                    dims.0,
                    p.base_kl_step.len(),
                )?;
                check_len(
                    "MDGPS-PILQR: per-step states (one per condition)",
                    m,
                    state.per_step.len(),
                )?;
                for (i, ps) in state.per_step.iter().enumerate() {
                    check_len(
                        &format!("MDGPS-PILQR: condition {i} eta (T)"),
                        dims.0,
                        ps.eta.len(),
                    )?;
                    check_len(
                        &format!("MDGPS-PILQR: condition {i} step_mult (T)"),
                        dims.0,
                        ps.step_mult.len(),
                    )?;
                    for &v in ps.eta.iter().chain(&ps.step_mult) {
                        if !(v.is_finite() && v > 0.0) {
                            return Err(GpsError::Invalid(format!(
                                "MDGPS-PILQR: condition {i}: duals and step multipliers must \
                                 be finite and positive, got {v}"
                            )));
                        }
                    }
                }
            }
        }
        let net = state.network.net();
        check_len("MDGPS: network output (dU)", dims.2, net.output_dim())?;
        state.adam.check_state(net.params().len())?;
        let obs_dim = net.input_dim();
        Ok(Self {
            config,
            state,
            obs_dim,
        })
    }

    /// The settings.
    pub fn config(&self) -> &MdgpsConfig {
        &self.config
    }

    /// The state to save (see [`MdgpsState`]).
    pub fn state(&self) -> &MdgpsState {
        &self.state
    }

    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.state.iteration
    }

    /// The local policies, one per condition: the off-policy samplers of the next iteration.
    pub fn local_policies(&self) -> &[LinGaussPolicy] {
        &self.state.local
    }

    /// The global policy.
    pub fn network(&self) -> &NetworkPolicy {
        &self.state.network
    }

    /// Whether the next iteration's samples should come from the network (with
    /// `sample_on_policy`, every iteration after the first) rather than the local policies.
    pub fn samples_from_network(&self) -> bool {
        self.config.sample_on_policy && self.state.iteration > 0
    }

    /// One MDGPS iteration (module doc) on one batch per condition, `inits[m]` seeding the
    /// first EM of condition `m`'s GMMs (dynamics and policy prior). On error the driver is
    /// left as it was.
    ///
    /// Errors: [`GpsError::Shape`] on a count of batches or inits other than the conditions',
    /// observations of the wrong width or rows, samples of other sizes than the local
    /// policies'; [`GpsError::Dynamics`] from a dynamics fit; [`GpsError::Condition`] from a
    /// condition's linearisation, C-step or targets; [`GpsError::Pilqr`] from MDGPS-PILQR's
    /// step rule or update (e.g. samples without their noise); the errors of [`train()`],
    /// [`policy_variance`] and [`step_adjust`].
    pub fn iterate(
        &mut self,
        batches: &[ConditionBatch<'_>],
        inits: &[ClusterInit],
    ) -> Result<MdgpsReport> {
        let mut next = self.state.clone();
        let report = self.iterate_on(&mut next, batches, inits)?;
        self.state = next;
        Ok(report)
    }

    fn check_batches(&self, batches: &[ConditionBatch<'_>], inits: &[ClusterInit]) -> Result<()> {
        let m = self.state.local.len();
        check_len("MDGPS: batches (one per condition)", m, batches.len())?;
        check_len("MDGPS: EM inits (one per condition)", m, inits.len())?;
        let p = &self.state.local[0];
        for (i, b) in batches.iter().enumerate() {
            let s = b.batch.samples;
            let what = |x: &str| format!("MDGPS: condition {i} {x}");
            check_len(&what("horizon"), p.horizon(), s.horizon())?;
            check_len(&what("state width"), p.dx(), s.dx())?;
            check_len(&what("action width"), p.du(), s.du())?;
            check_len(&what("observation width"), self.obs_dim, b.obs.ncols())?;
            check_len(
                &what("observation rows (N·T)"),
                s.len() * s.horizon(),
                b.obs.nrows(),
            )?;
        }
        Ok(())
    }

    fn iterate_on(
        &self,
        st: &mut MdgpsState,
        batches: &[ConditionBatch<'_>],
        inits: &[ClusterInit],
    ) -> Result<MdgpsReport> {
        self.check_batches(batches, inits)?;
        let cfg = &self.config;
        let t_len = st.local[0].horizon();
        let m = batches.len();

        // 1. Dynamics and cost models.
        let fit_start = std::time::Instant::now();
        let mut models = Vec::with_capacity(m);
        for (i, b) in batches.iter().enumerate() {
            let fitted = st.dynamics[i]
                .fit_and_expand(&b.batch, &cfg.fit, &inits[i])
                .map_err(|source| GpsError::Dynamics {
                    condition: i,
                    source,
                })?;
            models.push(fitted);
        }
        let fit_seconds = fit_start.elapsed().as_secs_f64();
        let states: Vec<Mat<f64>> = batches
            .iter()
            .map(|b| state_rows(b.batch.samples))
            .collect();
        let pol_wt = vec![cfg.pol_wt; t_len];

        // 2. Iteration 0: the catch-up update on the initial local policies.
        let train_start = std::time::Instant::now();
        let catch_up_loss = if st.iteration == 0 {
            let initial = st.local.clone();
            Some(self.s_step(st, &initial, &states, batches, &pol_wt, 0)?)
        } else {
            None
        };
        let train_seconds = train_start.elapsed().as_secs_f64();

        // 3. The network's linearisation per condition.
        let mut nn_lin = Vec::with_capacity(m);
        for (i, b) in batches.iter().enumerate() {
            let cond = |source| GpsError::Condition {
                stage: "policy linearisation",
                condition: i,
                source: Box::new(source),
            };
            let lin = self
                .linearize_condition(st, i, &states[i], b, t_len, &inits[i])
                .map_err(cond)?;
            nn_lin.push(lin);
        }

        // 4–5. The local update: MDGPS-LQR-FLM's step rule and C-step, MDGPS-PILQR's
        // res_percent rule and PILQR update, or MDGPS-PI²'s PI² per condition.
        let (new_local, reports, step_adjust_info) = match &cfg.local_update {
            LocalUpdate::LqrFlm => lqr_flm_c_step(cfg, st, &models, &nn_lin)?,
            LocalUpdate::Pilqr(p) => {
                let (local, reports) = pilqr_c_step(st, p, batches, &models, &nn_lin)?;
                (local, reports, None)
            }
            LocalUpdate::Pi2(p) => {
                let (local, reports) = pi2_c_step(st, p, batches, &models, &nn_lin)?;
                (local, reports, None)
            }
        };

        self.finish_iteration(
            st,
            IterationParts {
                new_local,
                reports,
                step_adjust_info,
                models,
                nn_lin,
                states,
                pol_wt,
                catch_up_loss,
                fit_seconds,
                train_seconds,
            },
            batches,
        )
    }

    /// Steps 6 and 7: the S-step on every condition's targets, the advance, the report.
    fn finish_iteration(
        &self,
        st: &mut MdgpsState,
        parts: IterationParts,
        batches: &[ConditionBatch<'_>],
    ) -> Result<MdgpsReport> {
        let IterationParts {
            new_local,
            reports,
            step_adjust_info,
            models,
            nn_lin,
            states,
            pol_wt,
            catch_up_loss,
            fit_seconds,
            mut train_seconds,
        } = parts;
        let m = batches.len();
        // 6. The S-step on every condition's targets.
        let t2 = std::time::Instant::now();
        let k = st.iteration as u64 + 1;
        let s_step_loss = self.s_step(st, &new_local, &states, batches, &pol_wt, k)?;
        train_seconds += t2.elapsed().as_secs_f64();

        // 7. Advance.
        st.previous = (0..m)
            .map(|i| {
                let (dynamics, expansion) = &models[i];
                PreviousCondition {
                    nn: nn_lin[i].clone(),
                    dynamics: dynamics.clone(),
                    cost: expansion.cost.clone(),
                    cs: lingauss::linalg::mat_to_rows(expansion.cs.as_ref()),
                }
            })
            .collect();
        st.local = new_local;
        let iteration = st.iteration;
        st.iteration += 1;
        let step_mult = if st.per_step.is_empty() {
            st.step_mult
        } else {
            reports.iter().map(|r| r.step_mult).sum::<f64>() / reports.len() as f64
        };
        Ok(MdgpsReport {
            iteration,
            conditions: reports,
            step_mult,
            step_adjust: step_adjust_info,
            catch_up_loss,
            s_step_loss,
            variance: st.network.variance().to_vec(),
            fit_seconds,
            train_seconds,
        })
    }

    /// The linearisation of condition `i` (after updating its GMM prior, if any).
    fn linearize_condition(
        &self,
        st: &mut MdgpsState,
        i: usize,
        states: &Mat<f64>,
        b: &ConditionBatch<'_>,
        t_len: usize,
        init: &ClusterInit,
    ) -> Result<LinGaussPolicy> {
        let network = &st.network;
        let pol_mu = network.act(b.obs)?;
        let pol_sig = network.covariances(b.obs.nrows());
        let data = PolicyFitData {
            horizon: t_len,
            states: states.as_ref(),
            pol_mu: pol_mu.as_ref(),
            pol_sig: &pol_sig,
        };
        match &self.config.policy_prior {
            PolicyPriorConfig::Constant { strength } => {
                linearize(&data, &ConstantPolicyPrior::new(*strength)?)
            }
            PolicyPriorConfig::Gmm(_) => {
                let prior = &mut st.policy_priors[i];
                let samples = PriorSamples {
                    horizon: t_len,
                    states: states.as_ref(),
                    obs: b.obs,
                };
                prior.update(&samples, init, |o| network.act(o))?;
                linearize(&data, prior)
            }
        }
    }

    /// One update of the network on the targets of `policies` (one per condition) on the
    /// samples, shuffle seed of update `k`; then the variance. Returns the mean batch loss of
    /// the first and last (up to) 50 Adam steps.
    fn s_step(
        &self,
        st: &mut MdgpsState,
        policies: &[LinGaussPolicy],
        states: &[Mat<f64>],
        batches: &[ConditionBatch<'_>],
        pol_wt: &[f64],
        k: u64,
    ) -> Result<(f64, f64)> {
        let mut targets = Vec::with_capacity(policies.len());
        for (i, (p, x)) in policies.iter().zip(states).enumerate() {
            targets.push(SStepTargets::new(p, x.as_ref(), pol_wt).map_err(|source| {
                GpsError::Condition {
                    stage: "S-step targets",
                    condition: i,
                    source: Box::new(source),
                }
            })?);
        }
        let rows: usize = batches.iter().map(|b| b.obs.nrows()).sum();
        let (d_obs, du) = (self.obs_dim, policies[0].du());
        let mut obs = Mat::<f64>::zeros(rows, d_obs);
        let mut mu = Mat::<f64>::zeros(rows, du);
        let mut prc = Vec::with_capacity(rows);
        let mut wt = Vec::with_capacity(rows);
        let mut r0 = 0;
        for (b, tg) in batches.iter().zip(&targets) {
            let n = b.obs.nrows();
            obs.subrows_mut(r0, n).copy_from(b.obs);
            mu.subrows_mut(r0, n).copy_from(tg.target_mu.as_ref());
            prc.extend(tg.target_prc.iter().cloned());
            wt.extend_from_slice(&tg.weights);
            r0 += n;
        }
        let data = TrainData {
            obs: obs.as_ref(),
            target_mu: mu.as_ref(),
            target_prc: &prc,
            weights: &wt,
        };
        let tc = TrainConfig {
            seed: update_seed(self.config.train.seed, k),
            ..self.config.train.clone()
        };
        let report = train(&mut st.network, &mut st.adam, &data, &tc)?;
        let var = policy_variance(&prc, &report.weights, self.config.ent_reg)?;
        st.network.set_variance(var)?;
        let l = &report.losses;
        let w = l.len().min(50);
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
        Ok((mean(&l[..w]), mean(&l[l.len() - w..])))
    }
}

/// What steps 1–5 of an iteration leave for the S-step and the advance.
struct IterationParts {
    new_local: Vec<LinGaussPolicy>,
    reports: Vec<ConditionReport>,
    step_adjust_info: Option<StepAdjustInfo>,
    models: Vec<(LinGaussDynamics, lingauss::CostExpansion)>,
    nn_lin: Vec<LinGaussPolicy>,
    states: Vec<Mat<f64>>,
    pol_wt: Vec<f64>,
    catch_up_loss: Option<(f64, f64)>,
    fit_seconds: f64,
    train_seconds: f64,
}

/// `T` of the first policy (0 for none).
fn du_t(policies: &[LinGaussPolicy]) -> usize {
    policies.first().map_or(0, LinGaussPolicy::horizon)
}

/// MDGPS-LQR-FLM's steps 4–5: the step rule (iterations ≥ 1) on the previous and current
/// linearisations, models and sampled costs, then the trajectory-level C-step per condition;
/// the duals and the step multiplier are updated in `st`.
fn lqr_flm_c_step(
    cfg: &MdgpsConfig,
    st: &mut MdgpsState,
    models: &[(LinGaussDynamics, lingauss::CostExpansion)],
    nn_lin: &[LinGaussPolicy],
) -> Result<(
    Vec<LinGaussPolicy>,
    Vec<ConditionReport>,
    Option<StepAdjustInfo>,
)> {
    let (m, t_len) = (models.len(), st.local[0].horizon());
    // 4. The step rule.
    let step_adjust_info = if st.iteration > 0 {
        let prev_cs: Vec<Mat<f64>> = st
            .previous
            .iter()
            .map(|p| {
                let n = p.cs.len();
                let t = p.cs.first().map_or(0, Vec::len);
                lingauss::linalg::mat_from_rows("MDGPS: previous cs", &p.cs, n, t)
            })
            .collect::<std::result::Result<_, _>>()?;
        let conditions: Vec<StepAdjustCondition<'_>> = (0..m)
            .map(|i| StepAdjustCondition {
                prev_nn: &st.previous[i].nn,
                prev_lg: &st.local[i],
                prev_dynamics: &st.previous[i].dynamics,
                prev_cost: &st.previous[i].cost,
                prev_cs: prev_cs[i].as_ref(),
                cur_nn: &nn_lin[i],
                cur_dynamics: &models[i].0,
                cur_cost: &models[i].1.cost,
                cur_cs: models[i].1.cs.as_ref(),
            })
            .collect();
        let info = step_adjust(&conditions, st.step_mult, &cfg.step_adjust)?;
        st.step_mult = info.step_mult;
        Some(info)
    } else {
        None
    };

    // 5. The C-step per condition.
    let mut new_local = Vec::with_capacity(m);
    let mut reports = Vec::with_capacity(m);
    for i in 0..m {
        let cond = |stage| {
            move |source| GpsError::Condition {
                stage,
                condition: i,
                source: Box::new(source),
            }
        };
        let (dynamics, expansion) = &models[i];
        let sol = c_step(
            dynamics,
            &expansion.cost,
            &nn_lin[i],
            st.eta[i],
            st.step_mult,
            &cfg.c_step,
        )
        .map_err(cond("C-step"))?;
        let (predicted_cost, nn_cost) =
            laplace_costs("C-step", i, &sol.policy, &nn_lin[i], &models[i])?;
        let (mean, std) = cost_stats(expansion.cs.as_ref());
        reports.push(ConditionReport {
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost,
            nn_cost,
            kl: sol.kl_per_t.iter().sum(),
            epsilon: cfg.c_step.kl_step * st.step_mult * t_len as f64,
            eta: sol.eta,
            step_mult: st.step_mult,
            residual_ratio: None,
        });
        st.eta[i] = sol.eta;
        new_local.push(sol.policy);
    }
    Ok((new_local, reports, step_adjust_info))
}

/// MDGPS-PILQR's steps 4–5 per condition: the `res_percent` rule (iterations ≥ 1, with a rule)
/// on ĉ of the local policy under the new model, then PILQR with its LQR step against the
/// linearisation; the per-step state is updated in `st`.
fn pilqr_c_step(
    st: &mut MdgpsState,
    p: &PilqrCStep,
    batches: &[ConditionBatch<'_>],
    models: &[(LinGaussDynamics, lingauss::CostExpansion)],
    nn_lin: &[LinGaussPolicy],
) -> Result<(Vec<LinGaussPolicy>, Vec<ConditionReport>)> {
    let mut new_local = Vec::with_capacity(batches.len());
    let mut reports = Vec::with_capacity(batches.len());
    let mut workspace = None;
    for (i, b) in batches.iter().enumerate() {
        let cond = |stage| {
            move |source: pilqr::PilqrError| GpsError::Pilqr {
                stage,
                condition: i,
                source,
            }
        };
        let (dynamics, expansion) = &models[i];
        let samples = b.batch.samples;
        let cs = expansion.cs.as_ref();
        let local = &st.local[i];
        let mut residual_ratio = None;
        if let (true, Some(rule)) = (st.iteration > 0, &p.step_adjust) {
            let c_hat = lingauss::approximated_cost(
                samples,
                local,
                dynamics,
                &expansion.cost,
                p.update.c_hat_start,
            )
            .map_err(|e| cond("step adjust")(e.into()))?
            .predicted_cost;
            let adj = pilqr::adjust_step_mult(cs, c_hat.as_ref(), &st.per_step[i].step_mult, rule)
                .map_err(cond("step adjust"))?;
            residual_ratio = Some(adj.total_ratio);
            st.per_step[i].step_mult = adj.step_mult;
        }
        let ps = &st.per_step[i];
        let epsilon: Vec<f64> = p
            .base_kl_step
            .iter()
            .zip(&ps.step_mult)
            .map(|(b, m)| b * m)
            .collect();
        let input = pilqr::PilqrInput {
            samples,
            costs: cs,
            prev: local,
            dynamics,
            cost_model: &expansion.cost,
            eta: &ps.eta,
            epsilon: &epsilon,
        };
        let update = pilqr::pilqr_update_against(&input, &nn_lin[i], &p.update, &mut workspace)
            .map_err(cond("C-step (PILQR)"))?;
        let (predicted_cost, nn_cost) =
            laplace_costs("C-step (PILQR)", i, &update.policy, &nn_lin[i], &models[i])?;
        let (mean, std) = cost_stats(cs);
        let t_len = epsilon.len() as f64;
        reports.push(ConditionReport {
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost,
            nn_cost,
            kl: update.lqr.kl_per_t.iter().sum(),
            epsilon: epsilon.iter().sum(),
            eta: update.lqr.eta.iter().sum::<f64>() / t_len,
            step_mult: ps.step_mult.iter().sum::<f64>() / t_len,
            residual_ratio,
        });
        st.per_step[i].eta.clone_from(&update.lqr.eta);
        new_local.push(update.policy);
    }
    Ok((new_local, reports))
}

/// MDGPS-PI²'s steps 4–5 per condition: PI² on the sampled costs from the local policy; the
/// report's predicted costs and `KL(p ‖ p̄)` come from the fitted models.
fn pi2_c_step(
    st: &MdgpsState,
    params: &pi2::Pi2Params,
    batches: &[ConditionBatch<'_>],
    models: &[(LinGaussDynamics, lingauss::CostExpansion)],
    nn_lin: &[LinGaussPolicy],
) -> Result<(Vec<LinGaussPolicy>, Vec<ConditionReport>)> {
    let mut new_local = Vec::with_capacity(batches.len());
    let mut reports = Vec::with_capacity(batches.len());
    for (i, b) in batches.iter().enumerate() {
        let (dynamics, expansion) = &models[i];
        let cs = expansion.cs.as_ref();
        let update =
            pi2::pi2_update(&st.local[i], b.batch.samples, cs, params).map_err(|source| {
                GpsError::Pilqr {
                    stage: "C-step (PI²)",
                    condition: i,
                    source: source.into(),
                }
            })?;
        let (predicted_cost, nn_cost) =
            laplace_costs("C-step (PI²)", i, &update.policy, &nn_lin[i], &models[i])?;
        let kl = lingauss::forward(&update.policy, dynamics)
            .and_then(|m| lingauss::traj_distr_kl(&m, &update.policy, &nn_lin[i]))
            .map_err(|e| GpsError::Condition {
                stage: "C-step (PI²)",
                condition: i,
                source: Box::new(e.into()),
            })?
            .total;
        let (mean, std) = cost_stats(cs);
        let t_len = update.eta_used.len().max(1) as f64;
        reports.push(ConditionReport {
            sampled_cost_mean: mean,
            sampled_cost_std: std,
            predicted_cost,
            nn_cost,
            kl,
            epsilon: match &params.temperature {
                pi2::TemperatureRule::Dual { kl_threshold } => kl_threshold * t_len,
                pi2::TemperatureRule::Fixed(_) => update.weights_kl.iter().sum(),
            },
            eta: update.eta_used.iter().sum::<f64>() / t_len,
            step_mult: 1.0,
            residual_ratio: None,
        });
        new_local.push(update.policy);
    }
    Ok((new_local, reports))
}

/// The Laplace costs of condition `i`'s new local policy and of the network's linearisation
/// under its fitted model (the report's `predicted_cost`, `nn_cost`); errors name `stage`.
fn laplace_costs(
    stage: &'static str,
    i: usize,
    policy: &LinGaussPolicy,
    nn_lin: &LinGaussPolicy,
    (dynamics, expansion): &(LinGaussDynamics, lingauss::CostExpansion),
) -> Result<(f64, f64)> {
    let err = |source| GpsError::Condition {
        stage,
        condition: i,
        source: Box::new(source),
    };
    Ok((
        laplace_cost(policy, dynamics, &expansion.cost).map_err(err)?,
        laplace_cost(nn_lin, dynamics, &expansion.cost).map_err(err)?,
    ))
}

/// Mean and standard deviation (ddof 0) over samples (rows) of the summed costs.
fn cost_stats(cs: MatRef<'_, f64>) -> (f64, f64) {
    let totals: Vec<f64> = (0..cs.nrows())
        .map(|n| (0..cs.ncols()).map(|t| cs[(n, t)]).sum())
        .collect();
    let n = totals.len().max(1) as f64;
    let mean = totals.iter().sum::<f64>() / n;
    let var = totals.iter().map(|c| (c - mean) * (c - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}
