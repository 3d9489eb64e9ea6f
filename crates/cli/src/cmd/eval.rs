//! `pilqr eval`: success rate and metric distribution of a policy on seeded episodes — of the
//! policy's own conditions (the stochastic controllers, noise as in training), or, for the
//! reacher with `--test-set`, of the seeded test set (docs/tasks.md §1.4: draws from the reset
//! distribution with the test seed), each test episode run by the controller of the training
//! condition whose target is nearest. A TVLG controller is only meant for its own condition, so
//! this measures how far the local controllers generalise. A run's `network.json` (MDGPS) is
//! the global policy: it runs every episode itself, on the conditions or the test set (the
//! paper's Fig. 4 figure), with its mean action (the reference's policy samples) or, with
//! `--noisy`, sampled with its variance.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::config::{AlgoName, BackendName, RunConfig, TaskName};
use crate::experiment::{iteration_seed, mean_std, network_rollouts, pool, rollouts, PolicySet};

/// Evaluate a policy.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// A run's policy.json (one controller per condition), a single lingauss policy (use
    /// --condition), or an MDGPS run's network.json (the global policy).
    #[arg(long)]
    pub policy: PathBuf,
    /// Episodes per condition (a network's mean action: one, it is deterministic).
    #[arg(long, default_value_t = 300)]
    pub episodes: usize,
    /// Conditions to evaluate [default: every condition in the policy file; 0 for a single
    /// policy].
    #[arg(long, value_parser = crate::cmd::parse_conditions)]
    pub condition: Option<crate::cmd::ConditionList>,
    /// Physics backend.
    #[arg(long, value_enum, default_value = "ode")]
    pub backend: BackendName,
    /// Seed of the episodes' noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Rollout threads, 0 = one per core.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Reacher: evaluate on `--episodes` test-set conditions (one episode each, the nearest
    /// training condition's controller) instead of the policy's own conditions.
    #[arg(long)]
    pub test_set: bool,
    /// A network policy: sample its actions with its variance instead of taking its mean.
    #[arg(long)]
    pub noisy: bool,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Rolls out, prints a table per condition.
pub fn run(args: Args) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let config = RunConfig::defaults(args.task, AlgoName::Pilqr);
    let task = config.build_task()?;
    let text = std::fs::read_to_string(&args.policy)
        .with_context(|| format!("cannot read {}", args.policy.display()))?;
    if let Ok(net) = gps::NetworkPolicy::from_json(&text) {
        return network(&args, &config, &task, &net);
    }
    let set = PolicySet::read(&args.policy)?;
    if args.test_set {
        return test_set(&args, &config, &task, &set);
    }
    let conditions = match &args.condition {
        Some(c) if !c.0.is_empty() => c.0.clone(),
        _ if set.conditions.is_empty() => vec![0],
        _ => set.conditions.clone(),
    };
    let policies = conditions
        .iter()
        .map(|&c| set.pick(c).cloned())
        .collect::<Result<Vec<_>>>()?;
    let seed = iteration_seed(args.seed, usize::MAX - 1);
    let batches = rollouts(
        &pool(args.threads)?,
        args.backend,
        &task,
        &conditions,
        &policies,
        args.episodes,
        seed,
    )?;
    let mut rows = Vec::new();
    for (i, &c) in conditions.iter().enumerate() {
        let metrics = final_metrics(&task, std::slice::from_ref(&batches[i]))?;
        rows.push(distribution_row(c.to_string(), &task, metrics));
    }
    print_table(
        &format!("{} episodes per condition", args.episodes),
        &task,
        &rows,
    );
    Ok(())
}

/// The task metric of every sample's final state, over all batches.
fn final_metrics(task: &tasks::Task, batches: &[lingauss::TrajectorySamples]) -> Result<Vec<f64>> {
    let mut m = Vec::new();
    for b in batches {
        m.extend(task.final_metrics(b)?);
    }
    Ok(m)
}

/// `label | success rate | mean ± std | min | median | 90 % | max`.
fn distribution_row(label: String, task: &tasks::Task, mut m: Vec<f64>) -> Vec<String> {
    m.sort_by(f64::total_cmp);
    let (mean, std) = mean_std(&m);
    let success = m.iter().filter(|&&v| task.solved(v)).count() as f64 / m.len() as f64;
    vec![
        label,
        format!("{success:.3}"),
        format!("{mean:.4} ± {std:.4}"),
        format!("{:.4}", m[0]),
        format!("{:.4}", quantile(&m, 0.5)),
        format!("{:.4}", quantile(&m, 0.9)),
        format!("{:.4}", m[m.len() - 1]),
    ]
}

fn print_table(what: &str, task: &tasks::Task, rows: &[Vec<String>]) {
    println!(
        "{what}; metric: {} (solved below {}):\n",
        task.metric.description, task.metric.success_below
    );
    println!(
        "{}",
        plot::markdown_table(
            &[
                "condition",
                "success rate",
                "mean ± std",
                "min",
                "median",
                "90 %",
                "max"
            ],
            rows
        )
    );
}

/// The reacher's test set, each episode run by the nearest training condition's controller.
fn test_set(args: &Args, config: &RunConfig, train: &tasks::Task, set: &PolicySet) -> Result<()> {
    if args.task != TaskName::Reacher {
        bail!("--test-set exists for the reacher only (the pusher has its 4 conditions)");
    }
    if set.conditions.is_empty() {
        bail!("--test-set needs a run's policy.json (controllers with their training conditions)");
    }
    let options = config.reacher.clone().unwrap_or_default().to_task_config();
    let test = tasks::reacher::test_task(&options, args.episodes)?;
    let target = |task: &tasks::Task, c: usize| -> Result<[f64; 2]> {
        let x0 = task.initial_state(c)?;
        let r = task.layout().site(1);
        Ok([x0[r.start], x0[r.start + 1]])
    };
    let trained = set
        .conditions
        .iter()
        .map(|&c| target(train, c))
        .collect::<Result<Vec<_>>>()?;
    let mut policies = Vec::with_capacity(args.episodes);
    for j in 0..args.episodes {
        let g = target(&test, j)?;
        let d = |i: usize| (trained[i][0] - g[0]).hypot(trained[i][1] - g[1]);
        let nearest = (1..trained.len()).fold(0, |best, i| if d(i) < d(best) { i } else { best });
        policies.push(set.policies[nearest].clone());
    }
    let conditions: Vec<usize> = (0..args.episodes).collect();
    let seed = iteration_seed(args.seed, usize::MAX - 2);
    let batches = rollouts(
        &pool(args.threads)?,
        args.backend,
        &test,
        &conditions,
        &policies,
        1,
        seed,
    )?;
    let row = distribution_row(
        "test set".to_owned(),
        &test,
        final_metrics(&test, &batches)?,
    );
    print_table(
        &format!(
            "{} test episodes (seed {}), nearest training condition's controller",
            args.episodes, options.test_seed
        ),
        &test,
        &[row],
    );
    Ok(())
}

/// The global policy on its conditions (every condition of the task unless --condition) or on
/// the test set, every episode run by the network itself.
fn network(
    args: &Args,
    config: &RunConfig,
    train: &tasks::Task,
    net: &gps::NetworkPolicy,
) -> Result<()> {
    let how = if args.noisy {
        "sampled with its variance"
    } else {
        "mean action"
    };
    let threads = pool(args.threads)?;
    if args.test_set {
        if args.task != TaskName::Reacher {
            bail!("--test-set exists for the reacher only (the pusher has its 4 conditions)");
        }
        let options = config.reacher.clone().unwrap_or_default().to_task_config();
        let test = tasks::reacher::test_task(&options, args.episodes)?;
        let conditions: Vec<usize> = (0..args.episodes).collect();
        let seed = iteration_seed(args.seed, usize::MAX - 2);
        let batches = network_rollouts(
            &threads,
            args.backend,
            &test,
            &conditions,
            net,
            1,
            seed,
            args.noisy,
        )?;
        let row = distribution_row(
            "test set".to_owned(),
            &test,
            final_metrics(&test, &batches)?,
        );
        print_table(
            &format!(
                "{} test episodes (seed {}), the network policy ({how})",
                args.episodes, options.test_seed
            ),
            &test,
            &[row],
        );
        return Ok(());
    }
    let conditions = match &args.condition {
        Some(c) if !c.0.is_empty() => c.0.clone(),
        _ => (0..train.conditions.len()).collect(),
    };
    let seed = iteration_seed(args.seed, usize::MAX - 1);
    // The mean action is deterministic: one episode per condition says everything.
    let episodes = if args.noisy { args.episodes } else { 1 };
    let batches = network_rollouts(
        &threads,
        args.backend,
        train,
        &conditions,
        net,
        episodes,
        seed,
        args.noisy,
    )?;
    let mut rows = Vec::new();
    for (i, &c) in conditions.iter().enumerate() {
        let metrics = final_metrics(train, std::slice::from_ref(&batches[i]))?;
        rows.push(distribution_row(c.to_string(), train, metrics));
    }
    print_table(
        &format!("{episodes} episode(s) per condition, the network policy ({how})"),
        train,
        &rows,
    );
    Ok(())
}
