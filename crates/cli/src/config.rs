//! The run configuration: one typed, serialisable value resolved from the defaults of the task
//! and algorithm (docs/tasks.md §0.5, §1.4, §2.4–2.6), an optional TOML file and the command-line
//! flags, before any work starts. Unknown keys are errors.

use anyhow::{bail, Context, Result};
use cost::LogHessian;
use dynfit::{FitParams, GmmPriorParams};
use kl_lqr::StepKlParams;
use lingauss::Fidelity;
use pi2::{CovarianceUpdate, Pi2Params, TemperatureRule};
use pilqr::{LqrFlmConfig, PilqrConfig, PilqrParams, StepAdjustParams};
use serde::{Deserialize, Serialize};
use tasks::pusher::{PusherConfig, PusherCostShape};
use tasks::reacher::{ReacherConfig, TargetDistribution};
use tasks::InitLayout;
use tasks::Task;

/// The tasks the program knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum TaskName {
    /// Gymnasium's 2-DoF reacher (docs/tasks.md §1).
    Reacher,
    /// The gripper pusher (docs/tasks.md §2).
    Pusher,
    /// Door opening with the hooked 6-DoF arm (docs/tasks.md §3).
    Door,
    /// Power-plug insertion with the 7-DoF PR2 arm (docs/tasks.md §5).
    Plug,
    /// Hockey: a stick on the 7-DoF PR2 arm strikes a puck into a goal 1.4 m away
    /// (docs/tasks.md §4).
    Hockey,
}

/// The trajectory optimisers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum AlgoName {
    /// PILQR: LQR-FLM on the quadratic cost model, then PI² on the residual (Algorithm 1).
    Pilqr,
    /// LQR-FLM alone (per-step KL bounds).
    LqrFlm,
    /// PI² alone (model-free).
    Pi2,
    /// MDGPS with trajectory-level LQR-FLM as the C-step: one neural-network policy for every
    /// condition, trained on the local controllers (the `gps` crate).
    MdgpsLqrFlm,
    /// MDGPS with PILQR as the C-step (its LQR-FLM step constrained against the network, the
    /// `[pilqr]` settings).
    MdgpsPilqr,
    /// MDGPS with PI² as the C-step (the reference's PIGPS: PI² from the local controllers on
    /// the sampled costs, the `[pi2]` settings; no step rule).
    MdgpsPi2,
}

impl AlgoName {
    /// The name used in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            AlgoName::Pilqr => "pilqr",
            AlgoName::LqrFlm => "lqr-flm",
            AlgoName::Pi2 => "pi2",
            AlgoName::MdgpsLqrFlm => "mdgps-lqr-flm",
            AlgoName::MdgpsPilqr => "mdgps-pilqr",
            AlgoName::MdgpsPi2 => "mdgps-pi2",
        }
    }

    /// Whether the algorithm trains a global (network) policy.
    pub fn is_mdgps(self) -> bool {
        matches!(
            self,
            AlgoName::MdgpsLqrFlm | AlgoName::MdgpsPilqr | AlgoName::MdgpsPi2
        )
    }
}

/// The physics backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BackendName {
    /// The Open Dynamics Engine (`physics-ode`).
    Ode,
    /// Bullet (`physics-bullet`).
    Bullet,
}

/// `n` values from `start` to `end` inclusive over the horizon (numpy's `linspace`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Linspace {
    /// Value at `t = 0`.
    pub start: f64,
    /// Value at `t = T − 1`.
    pub end: f64,
}

impl Linspace {
    fn new(start: f64, end: f64) -> Self {
        Self { start, end }
    }

    /// The per-step values for horizon `t_len`.
    pub fn values(&self, t_len: usize) -> Vec<f64> {
        pilqr::linspace(self.start, self.end, t_len)
    }
}

/// Reacher settings (docs/tasks.md §1.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReacherOptions {
    /// `disk` (Gym since 2019) or `square` (Gym ≤ 2018).
    pub targets: Targets,
    /// Training conditions drawn from the seeded reset distribution.
    pub train_conditions: usize,
    /// Seed of the training conditions.
    pub train_seed: u64,
    /// Seed of the test set.
    pub test_seed: u64,
    /// Weight of `½ wu ‖u‖²`.
    pub torque_weight: f64,
    /// Physics steps per 0.02 s control step.
    pub substeps: usize,
}

/// Target distribution of the reacher.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Targets {
    /// Uniform on the disk of radius 0.2.
    Disk,
    /// Uniform on the square [−0.2, 0.2]².
    Square,
}

impl Default for ReacherOptions {
    fn default() -> Self {
        let d = ReacherConfig::default();
        Self {
            targets: Targets::Disk,
            train_conditions: d.train_conditions,
            train_seed: d.train_seed,
            test_seed: d.test_seed,
            torque_weight: d.torque_weight,
            substeps: d.substeps,
        }
    }
}

impl ReacherOptions {
    /// The task crate's configuration.
    pub fn to_task_config(&self) -> ReacherConfig {
        ReacherConfig {
            targets: match self.targets {
                Targets::Disk => TargetDistribution::Disk,
                Targets::Square => TargetDistribution::Square,
            },
            train_conditions: self.train_conditions,
            train_seed: self.train_seed,
            test_seed: self.test_seed,
            torque_weight: self.torque_weight,
            substeps: self.substeps,
        }
    }
}

/// Pusher settings (docs/tasks.md §2.4–2.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PusherOptions {
    /// `log` (the released config) or `sqrt` (the paper's Eq. 8).
    pub cost_shape: Shape,
    /// `exact` (default) or `reference` (the reference's log Hessian without the factor 2).
    pub log_hessian: Hessian,
    /// `explicit` (arm angles and their velocities) or `contiguous` (the reference's layout).
    pub init_layout: Layout,
    /// Physics steps per 0.05 s control step.
    pub substeps: usize,
}

/// Door settings (docs/tasks.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DoorOptions {
    /// `explicit` (arm angles and their velocities) or `contiguous` (the reference's layout).
    pub init_layout: Layout,
    /// Physics steps per 0.05 s control step.
    pub substeps: usize,
    /// Seed of the test positions.
    pub test_seed: u64,
}

impl Default for DoorOptions {
    fn default() -> Self {
        let d = tasks::door::DoorConfig::default();
        Self {
            init_layout: Layout::Explicit,
            substeps: d.substeps,
            test_seed: d.test_seed,
        }
    }
}

impl DoorOptions {
    /// The task crate's configuration.
    pub fn to_task_config(&self) -> tasks::door::DoorConfig {
        tasks::door::DoorConfig {
            init_layout: self.init_layout.into(),
            substeps: self.substeps,
            test_seed: self.test_seed,
        }
    }
}

/// Plug settings (docs/tasks.md §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlugOptions {
    /// Physics steps per 0.05 s control step.
    pub substeps: usize,
    /// `single` (the arm base at its nominal position) or `offsets` (the reference's four
    /// base offsets).
    pub conditions: PlugConditionSet,
}

/// The plug's conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlugConditionSet {
    /// One condition (the paper's single-instance comparison).
    Single,
    /// Four conditions: the base moved by (±0.08, ±0.08, 0).
    Offsets,
}

impl Default for PlugOptions {
    fn default() -> Self {
        Self {
            substeps: tasks::plug::PlugConfig::default().substeps,
            conditions: PlugConditionSet::Single,
        }
    }
}

impl PlugOptions {
    /// The task crate's configuration.
    pub fn to_task_config(&self) -> tasks::plug::PlugConfig {
        tasks::plug::PlugConfig {
            substeps: self.substeps,
            conditions: match self.conditions {
                PlugConditionSet::Single => tasks::plug::PlugConditions::Single,
                PlugConditionSet::Offsets => tasks::plug::PlugConditions::Offsets,
            },
        }
    }
}

/// Hockey settings (docs/tasks.md §4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HockeyOptions {
    /// Physics steps per 0.05 s control step.
    pub substeps: usize,
    /// Start at the pre-strike pose instead of with the pan turned back (the easier variant).
    pub start_at_strike: bool,
    /// The goals' lateral offsets δ (m), one condition each.
    pub goal_offsets: Vec<f64>,
}

impl Default for HockeyOptions {
    fn default() -> Self {
        let d = tasks::hockey::HockeyConfig::default();
        Self {
            substeps: d.substeps,
            start_at_strike: d.start_at_strike,
            goal_offsets: d.goal_offsets,
        }
    }
}

impl HockeyOptions {
    /// The task crate's configuration.
    pub fn to_task_config(&self) -> tasks::hockey::HockeyConfig {
        tasks::hockey::HockeyConfig {
            substeps: self.substeps,
            start_at_strike: self.start_at_strike,
            goal_offsets: self.goal_offsets.clone(),
        }
    }
}

/// Loss shape of the pusher's site terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// `½ α d² + ½ β log(γ + d²)`.
    Log,
    /// `½ α d² + β √(γ + d²)`.
    Sqrt,
}

/// The log shape's Hessian.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hessian {
    /// Exact.
    Exact,
    /// The reference's (missing factor 2).
    Reference,
}

/// `init_lqr`'s index layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// The arm's angles and velocities.
    Explicit,
    /// The reference's first 4 and next 4 state entries.
    Contiguous,
}

impl From<Layout> for InitLayout {
    fn from(layout: Layout) -> Self {
        match layout {
            Layout::Explicit => InitLayout::Explicit,
            Layout::Contiguous => InitLayout::Contiguous,
        }
    }
}

impl Default for PusherOptions {
    fn default() -> Self {
        Self {
            cost_shape: Shape::Log,
            log_hessian: Hessian::Exact,
            init_layout: Layout::Explicit,
            substeps: PusherConfig::default().substeps,
        }
    }
}

impl PusherOptions {
    /// The task crate's configuration.
    pub fn to_task_config(&self) -> PusherConfig {
        PusherConfig {
            shape: match self.cost_shape {
                Shape::Log => PusherCostShape::Log,
                Shape::Sqrt => PusherCostShape::Sqrt,
            },
            log_hessian: match self.log_hessian {
                Hessian::Exact => LogHessian::Exact,
                Hessian::Reference => LogHessian::Reference,
            },
            init_layout: self.init_layout.into(),
            substeps: self.substeps,
        }
    }
}

/// How the model-based algorithms fit the dynamics (docs/tasks.md §0.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicsOptions {
    /// `gmm` (linear regression with a GMM prior kept across iterations) or `lr` (plain).
    pub model: DynamicsKind,
    /// The GMM prior.
    pub prior: GmmPriorParams,
    /// The per-step fit.
    pub fit: FitParams,
}

/// The dynamics model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DynamicsKind {
    /// Regression under the GMM prior.
    Gmm,
    /// Plain per-step regression.
    Lr,
}

impl Default for DynamicsOptions {
    fn default() -> Self {
        Self {
            model: DynamicsKind::Gmm,
            prior: GmmPriorParams {
                max_clusters: 20,
                min_samples_per_cluster: 40,
                max_samples: 20,
                ..GmmPriorParams::default()
            },
            fit: FitParams::default(),
        }
    }
}

/// Per-step KL bounds and their multipliers (docs/tasks.md §0.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepBounds {
    /// Base KL bound per step, `ε_t = kl_step_t · step_mult_t`.
    pub kl_step: Linspace,
    /// Lower bound of the step multipliers.
    pub min_step_mult: Linspace,
    /// Upper bound of the step multipliers.
    pub max_step_mult: Linspace,
}

impl StepBounds {
    fn for_task(task: TaskName) -> Self {
        Self {
            kl_step: match task {
                TaskName::Pusher => Linspace::new(0.6, 0.2),
                TaskName::Reacher | TaskName::Door | TaskName::Plug | TaskName::Hockey => {
                    Linspace::new(0.4, 0.2)
                }
            },
            min_step_mult: Linspace::new(0.01, 0.5),
            max_step_mult: Linspace::new(10.0, 5.0),
        }
    }
}

/// PILQR settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PilqrOptions {
    /// KL bounds and multipliers.
    pub bounds: StepBounds,
    /// `res_percent` rule: halve the multiplier above this residual ratio.
    pub ratio_dec: f64,
    /// `res_percent` rule: double it below this ratio.
    pub ratio_inc: f64,
    /// The update (LQR step, PI² step on the residual).
    pub update: PilqrParams,
}

/// LQR-FLM settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrFlmOptions {
    /// KL bounds and multipliers.
    pub bounds: StepBounds,
    /// The per-step LQR search.
    pub lqr: StepKlParams,
}

/// MDGPS settings (the `gps` crate's [`gps::MdgpsConfig`] without the dynamics fit, which is
/// `dynamics.fit`): the reference's `mjc_mdgps_example` (`kl_step` 1, the GMM policy prior with
/// the dynamics prior's 20 / 40 / 20) with the paper's reacher network (two hidden layers of
/// 32) and 4,000 Adam iterations per update, but the step rule `const` (the reference's
/// `laplace` with the example's `[0.5, 3]` shrank the step on the reacher and stalled the run
/// at about 0.15 m; `const` with `kl_step` 1 reached 0.057 m on the test set with seed 0, see
/// the `gps` crate docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdgpsOptions {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Seed of the network's initial weights.
    pub network_seed: u64,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// One update: Adam iterations, batch size, weight decay, base seed of the shuffles.
    pub train: gps::TrainConfig,
    /// Entropy regulariser of the policy variance.
    pub ent_reg: f64,
    /// Weight of every sample and step in the S-step (`init_pol_wt`).
    pub pol_wt: f64,
    /// The C-step (`kl_step` per time step, the trajectory-level search).
    pub c_step: gps::CStepParams,
    /// The step rule.
    pub step_adjust: gps::StepAdjustParams,
    /// The policy linearisation's prior.
    pub policy_prior: PolicyPriorOptions,
    /// Sample the network instead of the local controllers after the first iteration.
    pub sample_on_policy: bool,
    /// Reacher: after every iteration, run the network (mean action) on this many seeded test
    /// episodes (`reacher.test_seed`) and log the final distance (`network-test.csv`, the
    /// paper's Fig. 4 curve); 0 = off.
    pub test_episodes: usize,
}

impl Default for MdgpsOptions {
    fn default() -> Self {
        let d = gps::MdgpsConfig::default();
        Self {
            hidden: d.hidden,
            network_seed: d.network_seed,
            learning_rate: d.learning_rate,
            train: d.train,
            ent_reg: d.ent_reg,
            pol_wt: d.pol_wt,
            c_step: gps::CStepParams {
                kl_step: 1.0,
                ..d.c_step
            },
            step_adjust: gps::StepAdjustParams {
                rule: gps::StepRule::Const,
                min_step_mult: 0.5,
                max_step_mult: 3.0,
            },
            policy_prior: PolicyPriorOptions {
                kind: PolicyPriorKind::Gmm,
                strength: gps::DEFAULT_STRENGTH,
                gmm: gps::PolicyPriorGmmParams {
                    max_clusters: 20,
                    min_samples_per_cluster: 40,
                    max_samples: 20,
                    ..gps::PolicyPriorGmmParams::default()
                },
            },
            sample_on_policy: d.sample_on_policy,
            test_episodes: 0,
        }
    }
}

/// The policy linearisation's prior: one table holding both priors' settings, `kind` choosing
/// (so that a TOML file can override any key of the defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyPriorOptions {
    /// `gmm` (a GMM policy prior per condition, kept across iterations) or `constant`.
    pub kind: PolicyPriorKind,
    /// The constant prior's strength.
    pub strength: f64,
    /// The GMM prior's settings.
    pub gmm: gps::PolicyPriorGmmParams,
}

/// Which policy prior.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyPriorKind {
    /// The GMM policy prior.
    Gmm,
    /// The constant prior.
    Constant,
}

impl PolicyPriorOptions {
    /// The driver's prior setting.
    pub fn to_driver(&self) -> gps::PolicyPriorConfig {
        match self.kind {
            PolicyPriorKind::Gmm => gps::PolicyPriorConfig::Gmm(self.gmm.clone()),
            PolicyPriorKind::Constant => gps::PolicyPriorConfig::Constant {
                strength: self.strength,
            },
        }
    }
}

/// The PI² settings of the tasks' configs: dual temperature with ε = 1, covariance damping 10.
fn task_pi2(task: TaskName) -> Pi2Params {
    // The door's reference config halves the PI² KL threshold (docs/tasks.md §3.6).
    let kl_threshold = if task == TaskName::Door { 0.5 } else { 1.0 };
    Pi2Params {
        temperature: TemperatureRule::Dual { kl_threshold },
        covariance: CovarianceUpdate::Damped { damping: 10.0 },
        ..Pi2Params::default()
    }
}

/// Everything a run needs. `pilqr config` prints it with comments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The task.
    pub task: TaskName,
    /// The algorithm.
    pub algo: AlgoName,
    /// The physics backend.
    pub backend: BackendName,
    /// Conditions trained (indices; empty = all).
    pub conditions: Vec<usize>,
    /// Iterations.
    pub iterations: usize,
    /// Samples per condition and iteration.
    pub samples: usize,
    /// Seed of every random draw (sampling noise, EM initialisation).
    pub seed: u64,
    /// Rayon threads for the rollouts and the update's GMM (0 = one per core).
    pub threads: usize,
    /// Evaluation episodes of the final controller per condition (noise as in training).
    pub eval_samples: usize,
    /// Which side of the compatibility switches the defaults take (`lingauss::Fidelity`):
    /// `fixed` (the reference's bugs fixed) or `reference` (every switch as the reference).
    #[serde(default)]
    pub fidelity: Fidelity,
    /// Reacher settings (present for the reacher).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reacher: Option<ReacherOptions>,
    /// Pusher settings (present for the pusher).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pusher: Option<PusherOptions>,
    /// Door settings (present for the door).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub door: Option<DoorOptions>,
    /// Plug settings (present for the plug).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plug: Option<PlugOptions>,
    /// Hockey settings (present for hockey).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hockey: Option<HockeyOptions>,
    /// The dynamics model of PILQR and LQR-FLM.
    pub dynamics: DynamicsOptions,
    /// PILQR.
    pub pilqr: PilqrOptions,
    /// LQR-FLM.
    pub lqr_flm: LqrFlmOptions,
    /// PI².
    pub pi2: Pi2Params,
    /// MDGPS (present for the MDGPS algorithms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mdgps: Option<MdgpsOptions>,
}

impl RunConfig {
    /// The defaults for `task` and `algo`: the reference hyper-parameters (docs/tasks.md).
    pub fn defaults(task: TaskName, algo: AlgoName) -> Self {
        let pi2 = task_pi2(task);
        Self {
            task,
            algo,
            backend: BackendName::Ode,
            conditions: Vec::new(),
            iterations: match task {
                TaskName::Pusher | TaskName::Door => 20,
                TaskName::Reacher => 10,
                // The paper's 20-25 real-robot iterations, upper end (docs/tasks.md §4, §5).
                TaskName::Plug | TaskName::Hockey => 25,
            },
            samples: match task {
                TaskName::Pusher | TaskName::Door => 20,
                TaskName::Reacher => 3,
                // 10 rollouts per iteration, as on the real PR2.
                TaskName::Plug | TaskName::Hockey => 10,
            },
            seed: 0,
            threads: 0,
            eval_samples: 10,
            fidelity: Fidelity::Fixed,
            reacher: (task == TaskName::Reacher).then(ReacherOptions::default),
            pusher: (task == TaskName::Pusher).then(PusherOptions::default),
            door: (task == TaskName::Door).then(DoorOptions::default),
            plug: (task == TaskName::Plug).then(PlugOptions::default),
            hockey: (task == TaskName::Hockey).then(HockeyOptions::default),
            dynamics: DynamicsOptions::default(),
            pilqr: PilqrOptions {
                bounds: StepBounds::for_task(task),
                ratio_dec: 0.2,
                ratio_inc: 0.05,
                update: PilqrParams {
                    pi2: pi2.clone(),
                    ..PilqrParams::default()
                },
            },
            lqr_flm: LqrFlmOptions {
                bounds: StepBounds::for_task(task),
                lqr: StepKlParams::default(),
            },
            pi2,
            mdgps: algo.is_mdgps().then(|| MdgpsOptions {
                test_episodes: if task == TaskName::Reacher { 300 } else { 0 },
                ..MdgpsOptions::default()
            }),
        }
    }

    /// The task a TOML file's text names: its `task` key, else its one task table (`[reacher]`
    /// or `[pusher]`); `None` when it names none.
    pub fn task_named_in(text: &str) -> Result<Option<TaskName>> {
        let value: toml::Table = toml::from_str(text).context("malformed TOML")?;
        match value.get("task") {
            Some(toml::Value::String(s)) => Ok(Some(parse_enum::<TaskName>(s, "task")?)),
            Some(v) => bail!("`task` must be a string, found {v}"),
            None => Ok(task_table(&value)),
        }
    }

    /// This config with every compatibility switch set as `fidelity` says
    /// (`lingauss::Fidelity`): the GMM prior's EM stop and window, the fit's regularisation and
    /// `Φ0`, PILQR's and LQR-FLM's LQR searches and PD retries, PI²'s retry rule, ĉ's start and
    /// the pusher's log Hessian.
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.fidelity = fidelity;
        self.dynamics.prior = self.dynamics.prior.with_fidelity(fidelity);
        self.dynamics.fit = self.dynamics.fit.with_fidelity(fidelity);
        self.pilqr.update = self.pilqr.update.with_fidelity(fidelity);
        self.lqr_flm.lqr = self.lqr_flm.lqr.with_fidelity(fidelity);
        self.pi2 = self.pi2.with_fidelity(fidelity);
        if let Some(m) = &mut self.mdgps {
            m.c_step.search = m.c_step.search.clone().with_fidelity(fidelity);
            m.policy_prior.gmm = m.policy_prior.gmm.clone().with_fidelity(fidelity);
        }
        if let Some(p) = &mut self.pusher {
            p.log_hessian = match LogHessian::for_fidelity(fidelity) {
                LogHessian::Exact => Hessian::Exact,
                LogHessian::Reference => Hessian::Reference,
            };
        }
        self
    }

    /// Parses a TOML file's text; `task` and `algo` may be omitted when given here, and `task`
    /// also when the file has exactly one task table, `[reacher]` or `[pusher]` (the
    /// defaults of the pair fill every missing key, with the compatibility switches of the
    /// file's `fidelity`, [`RunConfig::with_fidelity`]). Unknown keys are errors.
    pub fn from_toml(text: &str, task: Option<TaskName>, algo: Option<AlgoName>) -> Result<Self> {
        let mut value: toml::Table = toml::from_str(text).context("malformed TOML")?;
        let pick = |value: &toml::Table, key: &str| -> Result<Option<String>> {
            match value.get(key) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(v) => bail!("`{key}` must be a string, found {v}"),
            }
        };
        // Without a `task` key, the task given here, else the one whose table the file has.
        let task = match (pick(&value, "task")?, task) {
            (Some(s), _) => parse_enum::<TaskName>(&s, "task")?,
            (None, Some(t)) => t,
            (None, None) => match task_table(&value) {
                Some(t) => t,
                None => bail!("the config names no `task` (reacher, pusher, door, plug or hockey)"),
            },
        };
        let algo = match (pick(&value, "algo")?, algo) {
            (Some(s), _) => parse_enum::<AlgoName>(&s, "algo")?,
            (None, Some(a)) => a,
            (None, None) => {
                bail!(
                    "the config names no `algo` (pilqr, lqr-flm, pi2, mdgps-lqr-flm, mdgps-pilqr or mdgps-pi2)"
                )
            }
        };
        let fidelity = match pick(&value, "fidelity")? {
            Some(s) => Fidelity::deserialize(toml::Value::String(s.clone())).map_err(|_| {
                anyhow::anyhow!("unknown fidelity `{s}` (expected fixed or reference)")
            })?,
            None => Fidelity::Fixed,
        };
        let defaults = toml::Table::try_from(Self::defaults(task, algo).with_fidelity(fidelity))?;
        merge(&mut value, &defaults);
        let config: Self = serde_path_to_error::deserialize(toml::Value::Table(value))
            .map_err(|e| anyhow::anyhow!("config key `{}`: {}", e.path(), e.inner()))?;
        config.validate()?;
        Ok(config)
    }

    /// Checks what the library crates do not: counts and the backend.
    pub fn validate(&self) -> Result<()> {
        if self.iterations == 0 {
            bail!("iterations must be at least 1");
        }
        if self.samples == 0 {
            bail!("samples must be at least 1");
        }
        if self.algo.is_mdgps() != self.mdgps.is_some() {
            bail!(
                "an [mdgps] table belongs to the MDGPS algorithms only (algo {})",
                self.algo.as_str()
            );
        }
        if let Some(m) = &self.mdgps {
            m.to_driver_config(&self.dynamics.fit)
                .validate()
                .context("invalid [mdgps] settings")?;
            if m.test_episodes > 0 && self.task != TaskName::Reacher {
                bail!("mdgps.test_episodes: only the reacher has a test set");
            }
        }
        let tables = [
            ("reacher", TaskName::Reacher, self.reacher.is_some()),
            ("pusher", TaskName::Pusher, self.pusher.is_some()),
            ("door", TaskName::Door, self.door.is_some()),
            ("plug", TaskName::Plug, self.plug.is_some()),
            ("hockey", TaskName::Hockey, self.hockey.is_some()),
        ];
        for (name, task, present) in tables {
            if present && task != self.task {
                bail!("a [{name}] table in a {} config", task_name(self.task));
            }
        }
        Ok(())
    }

    /// Builds the task.
    pub fn build_task(&self) -> Result<Task> {
        Ok(match self.task {
            TaskName::Reacher => {
                tasks::reacher::task(&self.reacher.clone().unwrap_or_default().to_task_config())?
            }
            TaskName::Pusher => {
                tasks::pusher::task(&self.pusher.clone().unwrap_or_default().to_task_config())?
            }
            TaskName::Door => {
                tasks::door::task(&self.door.clone().unwrap_or_default().to_task_config())?
            }
            TaskName::Plug => {
                tasks::plug::task(&self.plug.clone().unwrap_or_default().to_task_config())?
            }
            TaskName::Hockey => {
                tasks::hockey::task(&self.hockey.clone().unwrap_or_default().to_task_config())?
            }
        })
    }

    /// The conditions trained, checked against the task.
    pub fn condition_list(&self, task: &Task) -> Result<Vec<usize>> {
        if self.conditions.is_empty() {
            return Ok((0..task.conditions.len()).collect());
        }
        for &c in &self.conditions {
            task.condition(c)?;
        }
        Ok(self.conditions.clone())
    }

    /// The PILQR driver's settings for horizon `t_len`.
    pub fn pilqr_config(&self, t_len: usize) -> PilqrConfig {
        let o = &self.pilqr;
        PilqrConfig {
            base_kl_step: o.bounds.kl_step.values(t_len),
            step_adjust: StepAdjustParams {
                min_step_mult: o.bounds.min_step_mult.values(t_len),
                max_step_mult: o.bounds.max_step_mult.values(t_len),
                ratio_dec: o.ratio_dec,
                ratio_inc: o.ratio_inc,
                per_step: true,
            },
            update: o.update.clone(),
            fit: self.dynamics.fit.clone(),
            ..PilqrConfig::for_horizon(t_len)
        }
    }

    /// The MDGPS driver's settings for horizon `t_len` (`None` for the other algorithms):
    /// `[mdgps]` with the dynamics fit of `[dynamics]`, for MDGPS-PILQR the C-step of
    /// `[pilqr]` (bounds, `res_percent` rule, update), for MDGPS-PI² that of `[pi2]`.
    pub fn mdgps_config(&self, t_len: usize) -> Option<gps::MdgpsConfig> {
        let m = self.mdgps.as_ref()?;
        let mut c = m.to_driver_config(&self.dynamics.fit);
        match self.algo {
            AlgoName::MdgpsPilqr => {
                let p = self.pilqr_config(t_len);
                c.local_update = gps::LocalUpdate::Pilqr(Box::new(gps::PilqrCStep {
                    base_kl_step: p.base_kl_step,
                    step_adjust: Some(p.step_adjust),
                    update: p.update,
                }));
            }
            AlgoName::MdgpsPi2 => {
                c.local_update = gps::LocalUpdate::Pi2(Box::new(self.pi2.clone()))
            }
            _ => {}
        }
        Some(c)
    }

    /// The LQR-FLM driver's settings for horizon `t_len`.
    pub fn lqr_flm_config(&self, t_len: usize) -> LqrFlmConfig {
        let o = &self.lqr_flm;
        LqrFlmConfig {
            base_kl_step: o.bounds.kl_step.values(t_len),
            min_step_mult: o.bounds.min_step_mult.values(t_len),
            max_step_mult: o.bounds.max_step_mult.values(t_len),
            lqr: o.lqr.clone(),
            fit: self.dynamics.fit.clone(),
        }
    }

    /// The TOML text with a comment above each documented key.
    pub fn to_commented_toml(&self) -> Result<String> {
        let text = toml::to_string(self)?;
        let mut out = String::from(HEADER);
        let mut section = String::new();
        for line in text.lines() {
            let trimmed = line.trim();
            if trimmed.starts_with('[') {
                section = trimmed.trim_matches(['[', ']']).to_owned();
            } else if let Some((key, _)) = trimmed.split_once(" = ") {
                let path = if section.is_empty() {
                    key.to_owned()
                } else {
                    format!("{section}.{key}")
                };
                if let Some(doc) = doc_of(&path) {
                    out.push_str(&format!("# {doc}\n"));
                }
            }
            out.push_str(line);
            out.push('\n');
        }
        Ok(out)
    }
}

impl MdgpsOptions {
    /// The driver's settings, with the dynamics fit `fit`.
    pub fn to_driver_config(&self, fit: &FitParams) -> gps::MdgpsConfig {
        gps::MdgpsConfig {
            hidden: self.hidden.clone(),
            network_seed: self.network_seed,
            learning_rate: self.learning_rate,
            train: self.train.clone(),
            ent_reg: self.ent_reg,
            pol_wt: self.pol_wt,
            c_step: self.c_step.clone(),
            step_adjust: self.step_adjust,
            policy_prior: self.policy_prior.to_driver(),
            fit: fit.clone(),
            sample_on_policy: self.sample_on_policy,
            ..gps::MdgpsConfig::default()
        }
    }
}

/// The task's name in configs and on the command line.
pub fn task_name(task: TaskName) -> &'static str {
    match task {
        TaskName::Reacher => "reacher",
        TaskName::Pusher => "pusher",
        TaskName::Door => "door",
        TaskName::Plug => "plug",
        TaskName::Hockey => "hockey",
    }
}

/// The task whose table (`[reacher]` or `[pusher]`) a config has, when it has exactly one.
fn task_table(value: &toml::Table) -> Option<TaskName> {
    let mut found = [
        ("reacher", TaskName::Reacher),
        ("pusher", TaskName::Pusher),
        ("door", TaskName::Door),
        ("plug", TaskName::Plug),
        ("hockey", TaskName::Hockey),
    ]
    .into_iter()
    .filter(|(key, _)| value.contains_key(*key));
    match (found.next(), found.next()) {
        (Some((_, t)), None) => Some(t),
        _ => None,
    }
}

/// Fills every key of `defaults` missing in `value`, recursively.
fn merge(value: &mut toml::Table, defaults: &toml::Table) {
    for (k, d) in defaults {
        match (value.get_mut(k), d) {
            (None, _) => {
                value.insert(k.clone(), d.clone());
            }
            (Some(toml::Value::Table(v)), toml::Value::Table(d)) => merge(v, d),
            _ => {}
        }
    }
}

fn parse_enum<E: clap::ValueEnum>(s: &str, key: &str) -> Result<E> {
    E::from_str(s, false).map_err(|_| {
        let names: Vec<String> = E::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value().map(|p| p.get_name().to_owned()))
            .collect();
        anyhow::anyhow!(
            "unknown {key} `{s}` (expected one of: {})",
            names.join(", ")
        )
    })
}

const HEADER: &str = "\
# pilqr run configuration. Every key is shown with its default; delete what you do not change.
# Defaults are the reference hyper-parameters (docs/tasks.md §0.5 and the task's section).
";

/// Comments of the documented keys (dotted paths).
fn doc_of(path: &str) -> Option<&'static str> {
    Some(match path {
        "task" => "reacher | pusher | door | plug | hockey",
        "algo" => "pilqr | lqr-flm | pi2 | mdgps-lqr-flm | mdgps-pilqr | mdgps-pi2",
        "backend" => "ode | bullet",
        "conditions" => "condition indices to train; [] = all (pusher: 0-3, 0 is the hard strike-and-coast one)",
        "iterations" => "iterations of the algorithm",
        "samples" => "rollouts per condition and iteration (pusher 20, reacher 3 in the paper)",
        "seed" => "seeds every random draw: noise stream per (iteration, condition, sample), EM initialisation",
        "threads" => "rayon threads for the rollouts and the GMM prior's EM; 0 = one per core (results do not depend on it)",
        "eval_samples" => "rollouts of the final controller per condition, for the final metric",
        "fidelity" => "fixed (the reference's bugs fixed) | reference (every compatibility switch as the reference; sets the defaults of the switches below)",
        "reacher.targets" => "disk (Gym since 2019) | square (Gym <= 2018)",
        "reacher.train_conditions" => "training conditions (the paper: 16)",
        "reacher.train_seed" => "seed of the training conditions",
        "reacher.test_seed" => "seed of the test set (`pilqr eval`)",
        "reacher.torque_weight" => "wu of the torque penalty 1/2 wu |u|^2",
        "reacher.substeps" => "physics steps per 0.02 s control step (10: h = 0.002 s)",
        "pusher.cost_shape" => "log (the released config) | sqrt (the paper's Eq. 8)",
        "pusher.log_hessian" => "exact | reference (the reference's missing factor 2)",
        "pusher.init_layout" => "explicit | contiguous (init_lqr indices; contiguous = the reference)",
        "door.init_layout" => "explicit | contiguous (init_lqr indices; contiguous = the reference)",
        "door.substeps" => "physics steps per 0.05 s control step (25: h = 0.002 s)",
        "door.test_seed" => "seed of the test positions",
        "plug.substeps" => "physics steps per 0.05 s control step (25: h = 0.002 s)",
        "hockey.substeps" => "physics steps per 0.05 s control step (25: h = 0.002 s)",
        "hockey.start_at_strike" => "start at the pre-strike pose (the easier variant) instead of with the pan turned back 0.5 rad",
        "hockey.goal_offsets" => "lateral goal offsets in m, one condition each ([0]: the TVLG comparison; [-0.5, 0, 0.5]: the network's goal set)",
        "plug.conditions" => "single (one base position, the paper's comparison) | offsets (the reference's four base offsets, +-0.08 m)",
        "pusher.substeps" => "physics steps per 0.05 s control step (25: h = 0.002 s; both engines pass the MuJoCo tests down to 5)",
        "dynamics.model" => "gmm (regression under a GMM prior kept across iterations) | lr",
        "dynamics.prior.max_clusters" => "GMM clusters at most",
        "dynamics.prior.min_samples_per_cluster" => "points per cluster at least when choosing K",
        "dynamics.prior.max_samples" => "trajectories in the prior's window",
        "dynamics.prior.strength" => "prior strength (scales m and n0)",
        "dynamics.fit.regularization" => "added to the [x, u] block of the joint covariance",
        "pilqr.ratio_dec" => "res_percent rule: halve the step multiplier when the residual ratio exceeds this",
        "pilqr.ratio_inc" => "res_percent rule: double it below this",
        "pilqr.bounds.kl_step" => "base per-step KL bound, linear from t = 0 to t = T-1",
        "lqr_flm.bounds.kl_step" => "base per-step KL bound, linear from t = 0 to t = T-1",
        "mdgps.hidden" => "hidden layer widths of the global policy (the paper: 32, 32 for the reacher; 100, 100 for the door)",
        "mdgps.learning_rate" => "Adam's learning rate",
        "mdgps.test_episodes" => "reacher: the network on this many seeded test episodes after every iteration (network-test.csv, Fig. 4); 0 = off",
        "mdgps.sample_on_policy" => "sample the network instead of the local controllers after the first iteration",
        "mdgps.train.iterations" => "Adam iterations per network update",
        "mdgps.train.batch_size" => "minibatch size",
        "mdgps.c_step.kl_step" => "C-step KL bound per time step: sum_t KL(p || p_nn) <= kl_step * step_mult * T",
        "mdgps.policy_prior.kind" => "gmm (a GMM policy prior per condition, kept across iterations) | constant",
        "mdgps.policy_prior.strength" => "the constant prior's strength",
        "mdgps.step_adjust.rule" => "const (keep the step multiplier) | laplace (the reference's default) | mc",
        "mdgps.step_adjust.min_step_mult" => "lower bound of the step multiplier",
        "mdgps.step_adjust.max_step_mult" => "upper bound of the step multiplier",
        "pi2.min_temperature" => "lower bound of the dual's temperature",
        "pi2.max_retries" => "temperature increases at most per step on a singular covariance",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynfit::EmStop;
    use kl_lqr::{PdRetry, StepSearch};
    use pi2::RetryRule;

    /// `fidelity = "reference"` sets every switch's default to the reference's; a key given in
    /// the file still wins; `fixed` (the default) keeps the fixes.
    #[test]
    fn fidelity_sets_every_compatibility_switch() {
        let reference = RunConfig::from_toml(
            "task = \"pusher\"\nalgo = \"pilqr\"\nfidelity = \"reference\"\n",
            None,
            None,
        )
        .unwrap(); // ok: unit test
        let fixed =
            RunConfig::from_toml("task = \"pusher\"\nalgo = \"pilqr\"\n", None, None).unwrap(); // ok: unit test
        assert_eq!(
            fixed,
            RunConfig::defaults(TaskName::Pusher, AlgoName::Pilqr)
        );
        for (c, f) in [(&reference, Fidelity::Reference), (&fixed, Fidelity::Fixed)] {
            let r = f.is_reference();
            assert_eq!(c.fidelity, f);
            assert_eq!(c.dynamics.prior.em.stop == EmStop::Reference, r);
            assert_eq!(c.pilqr.update.lqr.search == StepSearch::Reference, r);
            assert_eq!(
                c.pilqr.update.lqr.pd.rule == PdRetry::ReferenceAccumulate,
                r
            );
            assert_eq!(c.lqr_flm.lqr.search == StepSearch::Reference, r);
            assert_eq!(c.pilqr.update.pi2.retry == RetryRule::Reference, r);
            assert_eq!(c.pi2.retry == RetryRule::Reference, r);
            assert_eq!(
                c.pusher.as_ref().map(|p| p.log_hessian),
                Some(if r {
                    Hessian::Reference
                } else {
                    Hessian::Exact
                })
            );
        }
        // The config round-trips, and a key in the file overrides the preset.
        let text = toml::to_string(&reference).unwrap(); // ok: unit test
        assert_eq!(RunConfig::from_toml(&text, None, None).unwrap(), reference); // ok: unit test
        let mixed = RunConfig::from_toml(
            "task = \"pusher\"\nalgo = \"pilqr\"\nfidelity = \"reference\"\n\
             [pusher]\nlog_hessian = \"exact\"\n",
            None,
            None,
        )
        .unwrap(); // ok: unit test
        assert_eq!(mixed.pusher.unwrap().log_hessian, Hessian::Exact); // ok: unit test
        assert_eq!(mixed.pi2.retry, RetryRule::Reference);
        assert!(
            RunConfig::from_toml("task = \"pusher\"\nfidelity = \"exactish\"\n", None, None)
                .is_err()
        );
    }

    /// The plug's defaults (25 × 10, one condition) and its `[plug]` table: the four offset
    /// conditions are one key away, and the table alone names the task.
    #[test]
    fn the_plug_table_selects_its_conditions() {
        let d = RunConfig::defaults(TaskName::Plug, AlgoName::Pilqr);
        assert_eq!((d.iterations, d.samples), (25, 10));
        assert_eq!(d.plug, Some(PlugOptions::default()));
        assert_eq!(d.build_task().unwrap().conditions.len(), 1); // ok: unit test
        let c = RunConfig::from_toml(
            "[plug]\nconditions = \"offsets\"\nsubsteps = 5\n",
            None,
            Some(AlgoName::LqrFlm),
        )
        .unwrap(); // ok: unit test
        assert_eq!(c.task, TaskName::Plug);
        let task = c.build_task().unwrap(); // ok: unit test
        assert_eq!(task.conditions.len(), 4);
        assert_eq!(task.conditions[0].model.scene().substeps, 5);
        assert!(doc_of("plug.conditions").is_some() && doc_of("plug.substeps").is_some());
    }

    /// A config without a `task` key takes the task of its one task table, never a default.
    #[test]
    fn a_task_table_names_the_task() {
        let c = RunConfig::from_toml(
            "[pusher]\ncost_shape = \"sqrt\"\n",
            None,
            Some(AlgoName::Pi2),
        )
        .unwrap(); // ok: unit test
        assert_eq!(c.task, TaskName::Pusher);
        assert_eq!(
            RunConfig::task_named_in("[pusher]\n").unwrap(), // ok: unit test
            Some(TaskName::Pusher)
        );
        assert_eq!(
            RunConfig::task_named_in("[pusher]\n[reacher]\n").unwrap(), // ok: unit test
            None
        ); // ok: unit test
        let e = RunConfig::from_toml("iterations = 3\n", None, Some(AlgoName::Pi2)).unwrap_err();
        assert!(e.to_string().contains("names no `task`"), "{e}");
    }
}
