//! The training loop shared by `train` and `compare`: sample every condition's controller on
//! the backend, cost the samples, run one iteration of the algorithm per condition (MDGPS: one
//! iteration over all conditions, `gps::Mdgps`), log, and checkpoint. Every random draw is seeded by `(seed, iteration, condition, sample)`, so a run
//! resumed from its last checkpoint gives the numbers of an uninterrupted one.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use dynfit::{ClusterInit, DynamicsPriorGmm};
use gps::{ConditionBatch, Mdgps, MdgpsReport, MdgpsState, NetworkPolicy};
use lingauss::{LinGaussPolicy, TrajectorySamples};
use physics_bullet::BulletEngine;
use physics_ode::OdeEngine;
use pilqr::{
    DynamicsModel, IterationReport, LqrFlm, LqrFlmState, Pi2Only, Pi2OnlyState, Pilqr, PilqrState,
    SampleBatch, TrajectoryOptimizer,
};
use serde::{Deserialize, Serialize};
use tasks::Task;

use crate::config::{AlgoName, BackendName, DynamicsKind, RunConfig};
use crate::output::{csv_opt, read_json, write_atomic, write_json};
use crate::progress::Progress;

/// A condition's optimiser.
pub enum Optimizer {
    /// PILQR.
    Pilqr(Box<Pilqr>),
    /// LQR-FLM.
    LqrFlm(Box<LqrFlm>),
    /// PI².
    Pi2(Box<Pi2Only>),
}

/// The serialisable state of an [`Optimizer`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "algo", rename_all = "kebab-case")]
pub enum OptimizerState {
    /// PILQR.
    Pilqr(PilqrState),
    /// LQR-FLM.
    LqrFlm(Box<LqrFlmState>),
    /// PI².
    Pi2(Pi2OnlyState),
}

impl Optimizer {
    /// A fresh optimiser of `config.algo` from `initial`.
    pub fn new(config: &RunConfig, initial: LinGaussPolicy) -> Result<Self> {
        let t_len = initial.horizon();
        Ok(match config.algo {
            AlgoName::Pilqr => Self::Pilqr(Box::new(Pilqr::new(
                initial,
                dynamics_model(config)?,
                config.pilqr_config(t_len),
            ))),
            AlgoName::LqrFlm => Self::LqrFlm(Box::new(LqrFlm::new(
                initial,
                dynamics_model(config)?,
                config.lqr_flm_config(t_len),
            ))),
            AlgoName::Pi2 => Self::Pi2(Box::new(Pi2Only::new(initial, config.pi2.clone()))),
            AlgoName::MdgpsLqrFlm | AlgoName::MdgpsPilqr | AlgoName::MdgpsPi2 => bail!(
                "{} trains every condition together and has no per-condition optimiser: use \
                 `pilqr train`",
                config.algo.as_str()
            ),
        })
    }

    /// Restores an optimiser; the state must be of `config.algo`.
    pub fn from_state(config: &RunConfig, state: OptimizerState) -> Result<Self> {
        Ok(match (config.algo, state) {
            (AlgoName::Pilqr, OptimizerState::Pilqr(s)) => {
                let t_len = s.policy.horizon();
                Self::Pilqr(Box::new(Pilqr::from_state(s, config.pilqr_config(t_len))?))
            }
            (AlgoName::LqrFlm, OptimizerState::LqrFlm(s)) => {
                let t_len = s.policy.horizon();
                Self::LqrFlm(Box::new(LqrFlm::from_state(
                    *s,
                    config.lqr_flm_config(t_len),
                )?))
            }
            (AlgoName::Pi2, OptimizerState::Pi2(s)) => {
                Self::Pi2(Box::new(Pi2Only::from_state(s, config.pi2.clone())))
            }
            (algo, _) => bail!("the saved state is not of algorithm {}", algo.as_str()),
        })
    }

    /// The state to save.
    pub fn state(&self) -> OptimizerState {
        match self {
            Self::Pilqr(o) => OptimizerState::Pilqr(o.state()),
            Self::LqrFlm(o) => OptimizerState::LqrFlm(Box::new(o.state())),
            Self::Pi2(o) => OptimizerState::Pi2(o.state()),
        }
    }

    /// The driver behind the common trait.
    pub fn driver(&mut self) -> &mut dyn TrajectoryOptimizer {
        match self {
            Self::Pilqr(o) => o.as_mut(),
            Self::LqrFlm(o) => o.as_mut(),
            Self::Pi2(o) => o.as_mut(),
        }
    }

    /// The controller to sample next.
    pub fn policy(&self) -> &LinGaussPolicy {
        match self {
            Self::Pilqr(o) => o.policy(),
            Self::LqrFlm(o) => o.policy(),
            Self::Pi2(o) => o.policy(),
        }
    }
}

fn dynamics_model(config: &RunConfig) -> Result<DynamicsModel> {
    Ok(match config.dynamics.model {
        DynamicsKind::Lr => DynamicsModel::Lr,
        DynamicsKind::Gmm => DynamicsModel::GmmPrior(Box::new(DynamicsPriorGmm::new(
            config.dynamics.prior.clone(),
        )?)),
    })
}

/// One row of `log.csv`: an iteration of one condition, from the samples of the controller the
/// iteration started with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// Iteration (0-based).
    pub iteration: usize,
    /// Condition index.
    pub condition: usize,
    /// Episodes of this condition sampled so far, including this iteration's.
    pub episodes: usize,
    /// Mean over samples of the total cost.
    pub cost_mean: f64,
    /// Standard deviation of the total cost.
    pub cost_std: f64,
    /// Mean task metric of the samples' final states.
    pub metric_mean: f64,
    /// Its standard deviation.
    pub metric_std: f64,
    /// Fraction of samples that solve the task.
    pub success_rate: f64,
    /// Expected cost of the new controller under the fitted model (PI²: the sampled mean).
    pub predicted_cost: f64,
    /// KL of the new controller from the old, summed over steps (absent for PI², whose
    /// driver does not measure it).
    pub kl: Option<f64>,
    /// Mean LQR dual over steps (PI²: mean temperature).
    pub eta: f64,
    /// Mean step multiplier over steps.
    pub step_mult: f64,
    /// The residual rule's ratio (PILQR from the second iteration).
    pub residual_ratio: Option<f64>,
    /// Seconds since the start of the run (not part of the reproducible numbers).
    pub wall_time: f64,
}

const CSV_HEADER: &str = "iteration,condition,episodes,cost_mean,cost_std,metric_mean,metric_std,success_rate,predicted_cost,kl,eta,step_mult,residual_ratio,wall_time\n";

impl LogRow {
    fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{:.3}\n",
            self.iteration,
            self.condition,
            self.episodes,
            self.cost_mean,
            self.cost_std,
            self.metric_mean,
            self.metric_std,
            self.success_rate,
            self.predicted_cost,
            csv_opt(self.kl),
            self.eta,
            self.step_mult,
            csv_opt(self.residual_ratio),
            self.wall_time
        )
    }
}

/// Seconds spent in each stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Rollouts on the physics backend.
    pub simulation: f64,
    /// Cost evaluation of the samples.
    pub cost: f64,
    /// Dynamics fit and cost expansion.
    pub dynamics_fit: f64,
    /// The algorithm's update (everything of an iteration after the fit).
    pub update: f64,
}

/// What `checkpoint.json` holds: everything the next iteration needs.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// The run's resolved configuration.
    pub config: RunConfig,
    /// Iterations completed.
    pub iterations_done: usize,
    /// The conditions trained.
    pub conditions: Vec<usize>,
    /// Per condition, the optimiser after the last completed iteration.
    pub optimizers: Vec<OptimizerState>,
    /// Every log row so far.
    pub log: Vec<LogRow>,
    /// Time spent so far.
    pub timing: Timing,
    /// The MDGPS driver after the last completed iteration (MDGPS runs; `optimizers` is then
    /// empty).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mdgps: Option<MdgpsState>,
    /// The network's test-set rows so far (MDGPS runs with `mdgps.test_episodes`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub network_test: Vec<TestRow>,
    /// The MDGPS driver's report of every iteration so far (`mdgps-reports.json`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mdgps_reports: Vec<MdgpsReport>,
}

/// One row of `network-test.csv`: the network (mean action) on the reacher's seeded test set
/// after an iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestRow {
    /// Iteration (0-based) after which the network was tested.
    pub iteration: usize,
    /// Training episodes so far, over all conditions.
    pub episodes: usize,
    /// Test episodes.
    pub test_episodes: usize,
    /// Mean final task metric.
    pub metric_mean: f64,
    /// Its standard deviation.
    pub metric_std: f64,
    /// Fraction solved.
    pub success_rate: f64,
}

const TEST_CSV_HEADER: &str =
    "iteration,episodes,test_episodes,metric_mean,metric_std,success_rate\n";

/// The controllers of a run, one per trained condition (`policy.json`, `policy-NNN.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySet {
    /// Task name.
    pub task: String,
    /// Condition indices, one per policy.
    pub conditions: Vec<usize>,
    /// The TVLG controllers (lingauss JSON form).
    pub policies: Vec<LinGaussPolicy>,
}

impl PolicySet {
    /// The policy of `condition`.
    pub fn for_condition(&self, condition: usize) -> Result<&LinGaussPolicy> {
        self.conditions
            .iter()
            .position(|&c| c == condition)
            .map(|i| &self.policies[i])
            .with_context(|| {
                format!(
                    "the policy file has no controller for condition {condition} (it has {:?})",
                    self.conditions
                )
            })
    }

    /// Reads a policy set, or a single lingauss policy (then valid for every condition).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        if let Ok(set) = serde_json::from_str::<PolicySet>(&text) {
            return Ok(set);
        }
        let policy: LinGaussPolicy = read_json(path)?;
        Ok(Self {
            task: String::new(),
            conditions: Vec::new(),
            policies: vec![policy],
        })
    }

    /// The policy for `condition`, accepting a single bare policy for any condition.
    pub fn pick(&self, condition: usize) -> Result<&LinGaussPolicy> {
        if self.conditions.is_empty() && self.policies.len() == 1 {
            Ok(&self.policies[0])
        } else {
            self.for_condition(condition)
        }
    }
}

/// Final per-condition result of a run (`summary.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ConditionSummary {
    /// Condition index.
    pub condition: usize,
    /// Mean final task metric of the evaluation rollouts of the final controller.
    pub final_metric: f64,
    /// Its standard deviation.
    pub final_metric_std: f64,
    /// Whether the mean metric solves the task.
    pub solved: bool,
    /// Fraction of evaluation rollouts that solve it.
    pub success_rate: f64,
    /// Mean total cost of the evaluation rollouts.
    pub final_cost: f64,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Task name.
    pub task: String,
    /// Algorithm.
    pub algo: String,
    /// The metric's meaning.
    pub metric: String,
    /// Success threshold of the metric.
    pub success_below: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Training episodes per condition.
    pub episodes_per_condition: usize,
    /// Per condition.
    pub conditions: Vec<ConditionSummary>,
    /// Seconds per stage.
    pub timing: Timing,
    /// MDGPS on the reacher: the final network on the test set (mean action).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network_test: Option<TestRow>,
}

/// Deterministic 64-bit mixing (splitmix64).
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The sampling seed of iteration `it` (each (condition, sample) then has its own stream).
pub fn iteration_seed(seed: u64, it: usize) -> u64 {
    mix(seed ^ mix((it as u64).wrapping_add(1)))
}

fn em_seed(seed: u64, it: usize, condition: usize) -> u64 {
    mix(iteration_seed(seed, it) ^ mix(condition as u64 + 0x5EED))
}

/// Statistics of a batch: total costs and final metrics.
pub struct BatchStats {
    /// Mean and std of the total cost.
    pub cost: (f64, f64),
    /// Mean and std of the final metric.
    pub metric: (f64, f64),
    /// Fraction solved.
    pub success_rate: f64,
}

/// Mean and standard deviation (divisor `n`) of a non-empty slice.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Costs and metrics of one condition's samples.
pub fn batch_stats(task: &Task, samples: &TrajectorySamples, totals: &[f64]) -> Result<BatchStats> {
    let metrics = task.final_metrics(samples)?;
    let solved = metrics.iter().filter(|&&m| task.solved(m)).count();
    Ok(BatchStats {
        cost: mean_std(totals),
        metric: mean_std(&metrics),
        success_rate: solved as f64 / metrics.len() as f64,
    })
}

/// A running (or resumed) training run writing into `out`.
pub struct Run {
    /// Configuration.
    pub config: RunConfig,
    /// The task.
    pub task: Task,
    /// Output folder.
    pub out: PathBuf,
    /// Conditions trained.
    pub conditions: Vec<usize>,
    optimizers: Vec<Optimizer>,
    /// The MDGPS driver (MDGPS runs, whose `optimizers` are empty).
    mdgps: Option<Box<Mdgps>>,
    /// The reacher's test set the network is run on after every iteration, if asked for.
    test_task: Option<Task>,
    /// The network's test-set rows so far.
    pub network_test: Vec<TestRow>,
    /// The MDGPS driver's reports so far.
    mdgps_reports: Vec<MdgpsReport>,
    /// Log rows so far.
    pub log: Vec<LogRow>,
    /// Time so far.
    pub timing: Timing,
    iterations_done: usize,
    pool: rayon::ThreadPool,
}

impl Run {
    /// Starts a new run in `out` (created; it must not hold a checkpoint already).
    pub fn start(config: RunConfig, out: &Path) -> Result<Self> {
        config.validate()?;
        let task = config.build_task()?;
        let conditions = config.condition_list(&task)?;
        if out.join("checkpoint.json").exists() {
            bail!(
                "{} already holds a run: continue it with --resume or choose another --out",
                out.display()
            );
        }
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        let (optimizers, mdgps) = if let Some(m) = config.mdgps_config(task.horizon) {
            let initial = conditions
                .iter()
                .map(|&c| Ok(task.init_policy(c)?))
                .collect::<Result<Vec<_>>>()?;
            let dynamics = conditions
                .iter()
                .map(|_| dynamics_model(&config))
                .collect::<Result<Vec<_>>>()?;
            let alg = Mdgps::new(m, initial, dynamics, task.dx())?;
            (Vec::new(), Some(Box::new(alg)))
        } else {
            let optimizers = conditions
                .iter()
                .map(|&c| Optimizer::new(&config, task.init_policy(c)?))
                .collect::<Result<Vec<_>>>()?;
            (optimizers, None)
        };
        let test_task = test_task(&config)?;
        let text = config.to_commented_toml()?;
        write_atomic(&out.join("config.toml"), text.as_bytes())?;
        let pool = pool(config.threads)?;
        let run = Self {
            config,
            task,
            out: out.to_owned(),
            conditions,
            optimizers,
            mdgps,
            test_task,
            network_test: Vec::new(),
            mdgps_reports: Vec::new(),
            log: Vec::new(),
            timing: Timing::default(),
            iterations_done: 0,
            pool,
        };
        // A checkpoint before the first iteration: a run killed at any point can be resumed.
        run.save()?;
        Ok(run)
    }

    /// Continues the run in `out` from its `checkpoint.json`; `iterations` may extend it.
    pub fn resume(out: &Path, iterations: Option<usize>) -> Result<Self> {
        let ck: Checkpoint = read_json(&out.join("checkpoint.json"))
            .with_context(|| format!("cannot resume the run in {}", out.display()))?;
        let mut config = ck.config;
        if let Some(n) = iterations {
            config.iterations = n;
        }
        config.validate()?;
        let task = config.build_task()?;
        let optimizers = ck
            .optimizers
            .into_iter()
            .map(|s| Optimizer::from_state(&config, s))
            .collect::<Result<Vec<_>>>()?;
        let mdgps = match (config.mdgps_config(task.horizon), ck.mdgps) {
            (Some(m), Some(state)) => Some(Box::new(Mdgps::from_state(m, state)?)),
            (None, None) => None,
            _ => bail!("the checkpoint's MDGPS state does not fit its algorithm"),
        };
        let test_task = test_task(&config)?;
        let pool = pool(config.threads)?;
        Ok(Self {
            config,
            task,
            out: out.to_owned(),
            conditions: ck.conditions,
            optimizers,
            mdgps,
            test_task,
            network_test: ck.network_test,
            mdgps_reports: ck.mdgps_reports,
            log: ck.log,
            timing: ck.timing,
            iterations_done: ck.iterations_done,
            pool,
        })
    }

    /// Iterations completed.
    pub fn iterations_done(&self) -> usize {
        self.iterations_done
    }

    /// The current controllers (MDGPS: the local ones).
    pub fn policies(&self) -> PolicySet {
        let policies = match &self.mdgps {
            Some(alg) => alg.local_policies().to_vec(),
            None => self.optimizers.iter().map(|o| o.policy().clone()).collect(),
        };
        PolicySet {
            task: self.task.name.clone(),
            conditions: self.conditions.clone(),
            policies,
        }
    }

    /// The global policy of an MDGPS run.
    pub fn network(&self) -> Option<&NetworkPolicy> {
        self.mdgps.as_deref().map(Mdgps::network)
    }

    /// Runs the remaining iterations, checkpointing after each.
    pub fn train(&mut self, progress: &mut Progress) -> Result<()> {
        // Wall time continues from the checkpoint's (an `Instant` cannot reach before boot).
        let start = (Instant::now(), self.log.last().map_or(0.0, |r| r.wall_time));
        while self.iterations_done < self.config.iterations {
            if self.mdgps.is_some() {
                self.mdgps_iteration(progress, start)?;
                continue;
            }
            let it = self.iterations_done;
            let policies: Vec<LinGaussPolicy> =
                self.optimizers.iter().map(|o| o.policy().clone()).collect();
            let t0 = Instant::now();
            let seed = iteration_seed(self.config.seed, it);
            let batches = rollouts(
                &self.pool,
                self.config.backend,
                &self.task,
                &self.conditions,
                &policies,
                self.config.samples,
                seed,
            )?;
            self.timing.simulation += t0.elapsed().as_secs_f64();
            for (i, &c) in self.conditions.iter().enumerate() {
                let t1 = Instant::now();
                let derivs = self.task.cost_derivatives(c, &batches[i])?;
                let totals: Vec<f64> = derivs.iter().map(|d| d.l().iter().sum()).collect();
                let stats = batch_stats(&self.task, &batches[i], &totals)?;
                self.timing.cost += t1.elapsed().as_secs_f64();
                let batch = SampleBatch {
                    samples: &batches[i],
                    derivs: &derivs,
                };
                let t2 = Instant::now();
                // On the run's pool, so that the update's parallel parts (the GMM's EM) use
                // `threads` too; their results do not depend on it.
                let init = ClusterInit::Seeded(em_seed(self.config.seed, it, c));
                let optimizer = &mut self.optimizers[i];
                let report = self
                    .pool
                    .install(|| optimizer.driver().iterate(&batch, &init))
                    .with_context(|| format!("iteration {it}, condition {c}"))?;
                let elapsed = t2.elapsed().as_secs_f64();
                self.timing.dynamics_fit += report.fit_seconds;
                self.timing.update += elapsed - report.fit_seconds;
                let row = log_row(
                    it,
                    c,
                    (it + 1) * self.config.samples,
                    &stats,
                    &report,
                    start,
                );
                progress.row(&row, self.config.iterations);
                self.log.push(row);
            }
            self.iterations_done += 1;
            self.save()?;
            progress.iteration_done();
        }
        Ok(())
    }

    /// One MDGPS iteration over all conditions: sample the local controllers (or the network,
    /// on-policy), cost, [`Mdgps::iterate`], log a row per condition, checkpoint.
    fn mdgps_iteration(&mut self, progress: &mut Progress, start: (Instant, f64)) -> Result<()> {
        let it = self.iterations_done;
        let Some(alg) = self.mdgps.as_deref_mut() else {
            bail!("not an MDGPS run");
        };
        let t0 = Instant::now();
        let seed = iteration_seed(self.config.seed, it);
        let (backend, samples) = (self.config.backend, self.config.samples);
        let batches = if alg.samples_from_network() {
            let net = alg.network();
            network_rollouts(
                &self.pool,
                backend,
                &self.task,
                &self.conditions,
                net,
                samples,
                seed,
                true,
            )?
        } else {
            let local = alg.local_policies();
            rollouts(
                &self.pool,
                backend,
                &self.task,
                &self.conditions,
                local,
                samples,
                seed,
            )?
        };
        self.timing.simulation += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut derivs = Vec::with_capacity(batches.len());
        let mut stats = Vec::with_capacity(batches.len());
        for (i, &c) in self.conditions.iter().enumerate() {
            let d = self.task.cost_derivatives(c, &batches[i])?;
            let totals: Vec<f64> = d.iter().map(|d| d.l().iter().sum()).collect();
            stats.push(batch_stats(&self.task, &batches[i], &totals)?);
            derivs.push(d);
        }
        let obs: Vec<_> = batches.iter().map(gps::state_rows).collect();
        self.timing.cost += t1.elapsed().as_secs_f64();
        let input: Vec<ConditionBatch<'_>> = (0..batches.len())
            .map(|i| ConditionBatch::new(&batches[i], &derivs[i], obs[i].as_ref()))
            .collect();
        let inits: Vec<ClusterInit> = self
            .conditions
            .iter()
            .map(|&c| ClusterInit::Seeded(em_seed(self.config.seed, it, c)))
            .collect();
        let t2 = Instant::now();
        let report = self
            .pool
            .install(|| alg.iterate(&input, &inits))
            .with_context(|| format!("MDGPS iteration {it}"))?;
        let elapsed = t2.elapsed().as_secs_f64();
        if std::env::var_os("MDGPS_DEBUG").is_some() {
            eprintln!("{}", serde_json::to_string(&report)?);
        }
        self.timing.dynamics_fit += report.fit_seconds;
        self.timing.update += elapsed - report.fit_seconds;
        for (i, &c) in self.conditions.iter().enumerate() {
            let r = &report.conditions[i];
            let s = &stats[i];
            let row = LogRow {
                iteration: it,
                condition: c,
                episodes: (it + 1) * samples,
                cost_mean: s.cost.0,
                cost_std: s.cost.1,
                metric_mean: s.metric.0,
                metric_std: s.metric.1,
                success_rate: s.success_rate,
                predicted_cost: r.predicted_cost,
                kl: Some(r.kl),
                eta: r.eta,
                step_mult: r.step_mult,
                residual_ratio: r.residual_ratio,
                wall_time: start.1 + start.0.elapsed().as_secs_f64(),
            };
            progress.row(&row, self.config.iterations);
            self.log.push(row);
        }
        self.mdgps_reports.push(report);
        if let (Some(test), Some(alg)) = (&self.test_task, self.mdgps.as_deref()) {
            let t3 = Instant::now();
            let n = test.conditions.len();
            let conditions: Vec<usize> = (0..n).collect();
            let seed = iteration_seed(self.config.seed, usize::MAX - 2);
            let b = network_rollouts(
                &self.pool,
                backend,
                test,
                &conditions,
                alg.network(),
                1,
                seed,
                false,
            )?;
            let mut metrics = Vec::with_capacity(n);
            for s in &b {
                metrics.extend(test.final_metrics(s)?);
            }
            let solved = metrics.iter().filter(|&&m| test.solved(m)).count();
            let (mean, std) = mean_std(&metrics);
            self.network_test.push(TestRow {
                iteration: it,
                episodes: (it + 1) * samples * self.conditions.len(),
                test_episodes: n,
                metric_mean: mean,
                metric_std: std,
                success_rate: solved as f64 / n as f64,
            });
            self.timing.simulation += t3.elapsed().as_secs_f64();
        }
        self.iterations_done += 1;
        self.save()?;
        progress.iteration_done();
        Ok(())
    }

    /// Writes the checkpoint, the log and the current policies (`policy-NNN.json`; MDGPS also
    /// `network-NNN.json`).
    fn save(&self) -> Result<()> {
        let n = self.iterations_done;
        write_json(
            &self.out.join(format!("policy-{n:03}.json")),
            &self.policies(),
        )?;
        if let Some(net) = self.network() {
            write_json(&self.out.join(format!("network-{n:03}.json")), net)?;
        }
        if self.mdgps.is_some() {
            write_json(&self.out.join("mdgps-reports.json"), &self.mdgps_reports)?;
        }
        if self.test_task.is_some() {
            let mut csv = String::from(TEST_CSV_HEADER);
            for r in &self.network_test {
                csv.push_str(&format!(
                    "{},{},{},{},{},{}\n",
                    r.iteration,
                    r.episodes,
                    r.test_episodes,
                    r.metric_mean,
                    r.metric_std,
                    r.success_rate
                ));
            }
            write_atomic(&self.out.join("network-test.csv"), csv.as_bytes())?;
        }
        let mut csv = String::from(CSV_HEADER);
        for row in &self.log {
            csv.push_str(&row.csv());
        }
        write_atomic(&self.out.join("log.csv"), csv.as_bytes())?;
        let ck = Checkpoint {
            config: self.config.clone(),
            iterations_done: n,
            conditions: self.conditions.clone(),
            optimizers: self.optimizers.iter().map(Optimizer::state).collect(),
            log: self.log.clone(),
            timing: self.timing.clone(),
            mdgps: self.mdgps.as_deref().map(|m| m.state().clone()),
            network_test: self.network_test.clone(),
            mdgps_reports: self.mdgps_reports.clone(),
        };
        write_json(&self.out.join("checkpoint.json"), &ck)
    }

    /// Evaluates the final controllers (`eval_samples` rollouts each, noise as in training;
    /// MDGPS: the network, one noise-free rollout per condition, as the reference's policy
    /// samples) and writes `policy.json` (MDGPS: also `network.json`) and `summary.json`.
    pub fn finish(&mut self) -> Result<Summary> {
        let policies = self.policies();
        let seed = iteration_seed(self.config.seed, usize::MAX);
        let t0 = Instant::now();
        let n_eval = self.config.eval_samples.max(1);
        let (backend, task, conditions) = (self.config.backend, &self.task, &self.conditions);
        let batches = match self.network() {
            Some(net) => {
                network_rollouts(&self.pool, backend, task, conditions, net, 1, seed, false)?
            }
            None => rollouts(
                &self.pool,
                backend,
                task,
                conditions,
                &policies.policies,
                n_eval,
                seed,
            )?,
        };
        self.timing.simulation += t0.elapsed().as_secs_f64();
        let mut conditions = Vec::new();
        for (i, &c) in self.conditions.iter().enumerate() {
            let derivs = self.task.cost_derivatives(c, &batches[i])?;
            let totals: Vec<f64> = derivs.iter().map(|d| d.l().iter().sum()).collect();
            let s = batch_stats(&self.task, &batches[i], &totals)?;
            conditions.push(ConditionSummary {
                condition: c,
                final_metric: s.metric.0,
                final_metric_std: s.metric.1,
                solved: self.task.solved(s.metric.0),
                success_rate: s.success_rate,
                final_cost: s.cost.0,
            });
        }
        let summary = Summary {
            task: self.task.name.clone(),
            algo: self.config.algo.as_str().to_owned(),
            metric: self.task.metric.description.to_owned(),
            success_below: self.task.metric.success_below,
            iterations: self.iterations_done,
            episodes_per_condition: self.iterations_done * self.config.samples,
            conditions,
            timing: self.timing.clone(),
            network_test: self.network_test.last().cloned(),
        };
        write_json(&self.out.join("policy.json"), &policies)?;
        if let Some(net) = self.network() {
            write_json(&self.out.join("network.json"), net)?;
        }
        write_json(&self.out.join("summary.json"), &summary)?;
        Ok(summary)
    }
}

fn log_row(
    it: usize,
    c: usize,
    episodes: usize,
    s: &BatchStats,
    r: &IterationReport,
    (start, offset): (Instant, f64),
) -> LogRow {
    let mean = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let eta = if r.eta.is_empty() { &r.pi2_eta } else { &r.eta };
    LogRow {
        iteration: it,
        condition: c,
        episodes,
        cost_mean: s.cost.0,
        cost_std: s.cost.1,
        metric_mean: s.metric.0,
        metric_std: s.metric.1,
        success_rate: s.success_rate,
        predicted_cost: r.predicted_cost,
        kl: (!r.kl_per_t.is_empty()).then(|| r.kl_per_t.iter().sum()),
        eta: mean(eta),
        step_mult: mean(&r.step_mult),
        residual_ratio: r.residual_ratio,
        wall_time: offset + start.elapsed().as_secs_f64(),
    }
}

/// `samples` rollouts per condition of `conditions` under `policies` on `backend`, in parallel on
/// `pool` (the numbers do not depend on the pool's size), one [`TrajectorySamples`] per
/// condition.
pub fn rollouts(
    pool: &rayon::ThreadPool,
    backend: BackendName,
    task: &Task,
    conditions: &[usize],
    policies: &[LinGaussPolicy],
    samples: usize,
    seed: u64,
) -> Result<Vec<TrajectorySamples>> {
    Ok(pool.install(|| match backend {
        BackendName::Ode => tasks::sample_some(
            &OdeEngine::default(),
            task,
            conditions,
            policies,
            samples,
            seed,
        ),
        BackendName::Bullet => tasks::sample_some(
            &BulletEngine::default(),
            task,
            conditions,
            policies,
            samples,
            seed,
        ),
    })?)
}

/// `samples` rollouts per condition of `conditions` under the network policy `net` on
/// `backend` (its observation is the state), in parallel on `pool` with the seeded noise
/// streams of [`rollouts`]: `u = û(x) + diag(√var)·ε` when `noisy`, the mean action `û(x)`
/// otherwise (the noise is stored either way).
#[allow(clippy::too_many_arguments)]
pub fn network_rollouts(
    pool: &rayon::ThreadPool,
    backend: BackendName,
    task: &Task,
    conditions: &[usize],
    net: &NetworkPolicy,
    samples: usize,
    seed: u64,
    noisy: bool,
) -> Result<Vec<TrajectorySamples>> {
    let (d_in, d_out) = (net.net().input_dim(), net.net().output_dim());
    if (d_in, d_out) != (task.dx(), task.du()) {
        bail!(
            "the network maps {d_in} observations to {d_out} actions; task {} has dX = {}, dU = {}",
            task.name,
            task.dx(),
            task.du()
        );
    }
    let t_len = task.horizon;
    let zero = faer::Mat::<f64>::zeros(t_len, d_out);
    fn run_net<W: physics::World + ?Sized>(
        world: &mut W,
        x0: &physics::JointState,
        t_len: usize,
        net: &NetworkPolicy,
        eps: faer::MatRef<'_, f64>,
    ) -> std::result::Result<tasks::Trajectory, tasks::StepFailure> {
        // The sizes are checked above: a failure here gives NaN actions, which the world
        // rejects with its own error.
        let mut control = net.state_feedback(eps).ok();
        tasks::run(world, x0, t_len, |t, x, u| match control.as_mut() {
            Some(c) => c(t, x, u),
            None => u.fill(f64::NAN),
        })
    }
    Ok(pool.install(|| match backend {
        BackendName::Ode => tasks::sample_some_with(
            &OdeEngine::default(),
            task,
            conditions,
            samples,
            seed,
            |w, x0, _, eps| run_net(w, x0, t_len, net, if noisy { eps } else { zero.as_ref() }),
        ),
        BackendName::Bullet => tasks::sample_some_with(
            &BulletEngine::default(),
            task,
            conditions,
            samples,
            seed,
            |w, x0, _, eps| run_net(w, x0, t_len, net, if noisy { eps } else { zero.as_ref() }),
        ),
    })?)
}

/// The reacher's test set of an MDGPS run with `mdgps.test_episodes > 0`.
fn test_task(config: &RunConfig) -> Result<Option<Task>> {
    let n = config.mdgps.as_ref().map_or(0, |m| m.test_episodes);
    if n == 0 {
        return Ok(None);
    }
    let options = config.reacher.clone().unwrap_or_default().to_task_config();
    Ok(Some(tasks::reacher::test_task(&options, n)?))
}

/// A rayon pool of `threads` threads (0 = one per core).
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")
}
