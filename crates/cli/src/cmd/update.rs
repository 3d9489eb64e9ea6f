//! `pilqr update`: one iteration of an algorithm on samples logged elsewhere — the real-robot
//! workflow. The samples (lingauss JSON: `X`, `U`, `noise`) must come from the current
//! controller; the cost derivatives along them come from a file or from a task's cost; the
//! dynamics prior, step multipliers and η warm starts are carried across calls in the state file.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use dynfit::ClusterInit;
use lingauss::{CostDerivatives, StackedCostDerivativesJson, TrajectorySamples};
use pilqr::SampleBatch;

use crate::config::{AlgoName, RunConfig, TaskName};
use crate::experiment::{iteration_seed, Optimizer, OptimizerState, PolicySet};
use crate::output::{read_json, write_json};

/// Apply one offline iteration.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The algorithm.
    #[arg(long, value_enum, default_value = "pilqr")]
    pub algo: AlgoName,
    /// Samples of the current controller: `{"X": [N][T][dX], "U": [N][T][dU], "noise": [N][T][dU]}`.
    #[arg(long)]
    pub samples: PathBuf,
    /// The controller the samples came from (a lingauss policy, or a run's policy.json with
    /// --condition).
    #[arg(long)]
    pub policy: PathBuf,
    /// The algorithm's state across calls; created on the first call, updated on every call.
    #[arg(long)]
    pub state: PathBuf,
    /// Where to write the new controller (lingauss policy JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Cost derivatives along the samples (`{"l": [N][T], "lx": [N][T][dX], …}`); or give
    /// --task to use a task's cost.
    #[arg(long)]
    pub cost_derivatives: Option<PathBuf>,
    /// Evaluate this task's cost on the samples (they must be in its state layout).
    #[arg(long, value_enum)]
    pub task: Option<TaskName>,
    /// The task condition (its cost, and the policy in a policy set) [default: 0].
    #[arg(long, default_value_t = 0)]
    pub condition: usize,
    /// Hyper-parameters (TOML, see `pilqr config`) [default: the task's, else docs/tasks.md §0.5].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the GMM prior's EM initialisation (mixed with the iteration count).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Runs the update and writes the new controller and the state.
pub fn run(args: Args) -> Result<()> {
    let samples: TrajectorySamples = read_json(&args.samples)?;
    let policy = PolicySet::read(&args.policy)?.pick(args.condition)?.clone();
    let (n, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
    if (t_len, dx, du) != (policy.horizon(), policy.dx(), policy.du()) {
        bail!(
            "the samples have T = {t_len}, dX = {dx}, dU = {du} but the policy has T = {}, dX = {}, dU = {}",
            policy.horizon(),
            policy.dx(),
            policy.du()
        );
    }
    if !samples.has_noise() && args.algo != AlgoName::LqrFlm {
        bail!(
            "{}: {} needs the stored noise of every sample (`noise`)",
            args.samples.display(),
            args.algo.as_str()
        );
    }
    let config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            // The task of --task, else of the config (its `task` key or task table), else, for a
            // cost from --cost-derivatives, the generic defaults (the reacher's).
            let task = match args.task {
                Some(t) => t,
                None => RunConfig::task_named_in(&text)
                    .with_context(|| format!("invalid config {}", path.display()))?
                    .unwrap_or(TaskName::Reacher),
            };
            let mut config = RunConfig::from_toml(&text, Some(task), Some(args.algo))
                .with_context(|| format!("invalid config {}", path.display()))?;
            // The file's `task` and `algo` keys must not silently override the flags.
            if let Some(task) = args.task.filter(|&t| t != config.task) {
                let name = |t: TaskName| format!("{t:?}").to_lowercase();
                bail!(
                    "{} is a config for task {} but --task is {}",
                    path.display(),
                    name(config.task),
                    name(task)
                );
            }
            config.algo = args.algo;
            config
        }
        None => RunConfig::defaults(args.task.unwrap_or(TaskName::Reacher), args.algo),
    };
    let derivs = cost_derivatives(&args, &config, &samples)?;
    if derivs.len() != n || derivs.iter().any(|d| d.horizon() != t_len) {
        bail!("the cost derivatives do not match the samples (N = {n}, T = {t_len})");
    }
    let mut optimizer = if args.state.exists() {
        let state: OptimizerState = read_json(&args.state)?;
        let opt = Optimizer::from_state(&config, state).with_context(|| {
            format!(
                "{} does not fit --algo {}",
                args.state.display(),
                args.algo.as_str()
            )
        })?;
        if !same_policy(opt.policy(), &policy) {
            bail!(
                "{} is not the controller {} expects the samples from: sample with the policy written by the last update",
                args.policy.display(),
                args.state.display()
            );
        }
        opt
    } else {
        Optimizer::new(&config, policy)?
    };
    let iteration = match optimizer.state() {
        OptimizerState::Pilqr(s) => s.iteration,
        OptimizerState::LqrFlm(s) => s.iteration,
        OptimizerState::Pi2(s) => s.iteration,
    };
    let batch = SampleBatch {
        samples: &samples,
        derivs: &derivs,
    };
    let report = optimizer.driver().iterate(
        &batch,
        &ClusterInit::Seeded(iteration_seed(args.seed, iteration)),
    )?;
    write_json(&args.out, optimizer.policy())?;
    write_json(&args.state, &optimizer.state())?;
    // PI² reports no KL (an empty list, whose f64 sum is −0.0).
    let kl = if report.kl_per_t.is_empty() {
        "n/a".to_owned()
    } else {
        format!("{:.4}", report.kl_per_t.iter().sum::<f64>())
    };
    println!(
        "iteration {}: sampled cost {:.6} ± {:.6}, predicted {:.6}, KL {kl}; wrote {} and {}",
        report.iteration,
        report.sampled_cost_mean,
        report.sampled_cost_std,
        report.predicted_cost,
        args.out.display(),
        args.state.display()
    );
    Ok(())
}

fn cost_derivatives(
    args: &Args,
    config: &RunConfig,
    samples: &TrajectorySamples,
) -> Result<Vec<CostDerivatives>> {
    if let Some(path) = &args.cost_derivatives {
        let stacked: StackedCostDerivativesJson = read_json(path)?;
        return stacked
            .into_per_sample()
            .with_context(|| format!("{}", path.display()));
    }
    if args.task.is_none() {
        bail!("give the cost derivatives along the samples (--cost-derivatives FILE) or a task whose cost to use (--task)");
    }
    let task = config.build_task()?;
    if samples.dx() != task.dx() || samples.du() != task.du() {
        bail!(
            "the samples have dX = {}, dU = {} but task {} has dX = {}, dU = {}",
            samples.dx(),
            samples.du(),
            task.name,
            task.dx(),
            task.du()
        );
    }
    Ok(task.cost_derivatives(args.condition, samples)?)
}

fn same_policy(a: &lingauss::LinGaussPolicy, b: &lingauss::LinGaussPolicy) -> bool {
    (a.horizon(), a.dx(), a.du()) == (b.horizon(), b.dx(), b.du())
        && (0..a.horizon()).all(|t| {
            let eq = |x: faer::MatRef<'_, f64>, y: faer::MatRef<'_, f64>| {
                (0..x.nrows()).all(|i| (0..x.ncols()).all(|j| x[(i, j)] == y[(i, j)]))
            };
            eq(a.gain(t), b.gain(t))
                && eq(a.covar(t), b.covar(t))
                && (0..a.du()).all(|i| a.offset(t)[i] == b.offset(t)[i])
        })
}
