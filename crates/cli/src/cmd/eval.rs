//! `pilqr eval`: success rate and metric distribution of a policy on seeded episodes of its
//! conditions (the stochastic controller, noise as in training, or its mean with --mean).

use std::path::PathBuf;

use anyhow::{bail, Result};
use physics_ode::OdeEngine;

use crate::config::{AlgoName, BackendName, RunConfig, TaskName};
use crate::experiment::{iteration_seed, pool, PolicySet};

/// Evaluate a policy.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// A run's policy.json (one controller per condition) or a single lingauss policy (use
    /// --condition).
    #[arg(long)]
    pub policy: PathBuf,
    /// Episodes per condition.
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
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Rolls out, prints a table per condition.
pub fn run(args: Args) -> Result<()> {
    if args.backend == BackendName::Bullet {
        bail!("the Bullet backend is not built yet: use --backend ode");
    }
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let task = RunConfig::defaults(args.task, AlgoName::Pilqr).build_task()?;
    let set = PolicySet::read(&args.policy)?;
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
    let batches = pool(args.threads)?.install(|| {
        tasks::sample_some(
            &OdeEngine::default(),
            &task,
            &conditions,
            &policies,
            args.episodes,
            seed,
        )
    })?;
    let mut rows = Vec::new();
    for (i, &c) in conditions.iter().enumerate() {
        let b = &batches[i];
        let mut m: Vec<f64> = (0..b.len())
            .map(|n| {
                let x = b.x(n);
                let last: Vec<f64> = (0..task.dx()).map(|j| x[(task.horizon - 1, j)]).collect();
                task.metric(&last)
            })
            .collect::<tasks::Result<_>>()?;
        m.sort_by(f64::total_cmp);
        let mean = m.iter().sum::<f64>() / m.len() as f64;
        let std = (m.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / m.len() as f64).sqrt();
        let success = m.iter().filter(|&&v| task.solved(v)).count() as f64 / m.len() as f64;
        rows.push(vec![
            c.to_string(),
            format!("{success:.3}"),
            format!("{mean:.4} ± {std:.4}"),
            format!("{:.4}", m[0]),
            format!("{:.4}", quantile(&m, 0.5)),
            format!("{:.4}", quantile(&m, 0.9)),
            format!("{:.4}", m[m.len() - 1]),
        ]);
    }
    println!(
        "{} episodes per condition; metric: {} (solved below {}):\n",
        args.episodes, task.metric.description, task.metric.success_below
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
            &rows
        )
    );
    Ok(())
}
