//! One module per subcommand: its arguments and a `run` that calls the library crates.

pub mod compare;
pub mod compare_backends;
pub mod config;
pub mod eval;
pub mod reproduce;
pub mod rollout;
pub mod train;
pub mod update;

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::config::{AlgoName, BackendName, RunConfig, TaskName};

/// `--condition N|N,M,…|all`: the listed conditions, empty for all.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConditionList(pub Vec<usize>);

/// Parses a [`ConditionList`].
pub fn parse_conditions(s: &str) -> Result<ConditionList, String> {
    if s == "all" {
        return Ok(ConditionList(Vec::new()));
    }
    s.split(',')
        .map(|p| {
            p.trim()
                .parse::<usize>()
                .map_err(|_| format!("`{p}` is not a condition index or `all`"))
        })
        .collect::<Result<_, _>>()
        .map(ConditionList)
}

/// The options `train` and `compare` share: a config file and the flags that override it.
#[derive(clap::Args, Debug, Clone)]
pub struct RunFlags {
    /// A run configuration (TOML; see `pilqr config`). Flags given here override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Physics backend [default: ode].
    #[arg(long, value_enum)]
    pub backend: Option<BackendName>,
    /// Conditions: an index, a comma-separated list or `all` [default: all; compare on the
    /// pusher: 0, the hard one].
    #[arg(long, value_parser = parse_conditions)]
    pub condition: Option<ConditionList>,
    /// Iterations [default: the task's: reacher 10, pusher and door 20, plug and hockey 25].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Samples per condition and iteration [default: reacher 3, pusher and door 20, plug and
    /// hockey 10].
    #[arg(long)]
    pub samples: Option<usize>,
    /// Seed of every random draw [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Threads for the rollouts and the update (the GMM prior's EM), 0 = one per core
    /// [default: 0]. Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// A run configuration file, for `task` and `algo` unless the file names them.
fn read_config(
    path: &std::path::Path,
    task: Option<TaskName>,
    algo: Option<AlgoName>,
) -> Result<RunConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    RunConfig::from_toml(&text, task, algo)
        .with_context(|| format!("invalid config {}", path.display()))
}

/// The task settings of the commands that run a task without training it (`rollout`,
/// `compare-backends`): from a config file (its `[reacher]` / `[pusher]` table) or the
/// defaults.
pub fn task_config(path: Option<&std::path::Path>, task: TaskName) -> Result<RunConfig> {
    match path {
        Some(path) => read_config(path, Some(task), Some(AlgoName::Pilqr)),
        None => Ok(RunConfig::defaults(task, AlgoName::Pilqr)),
    }
}

impl RunFlags {
    /// The resolved configuration for `task` (required unless the config file names one) and
    /// `algo`.
    pub fn resolve(&self, task: Option<TaskName>, algo: Option<AlgoName>) -> Result<RunConfig> {
        let mut config = match &self.config {
            Some(path) => read_config(path, task, algo)?,
            None => {
                let Some(task) = task else {
                    bail!(
                        "name a task with --task (reacher, pusher, door, plug or hockey) or give \
                         --config"
                    );
                };
                RunConfig::defaults(task, algo.unwrap_or(AlgoName::Pilqr))
            }
        };
        if let (Some(t), Some(path)) = (task, &self.config) {
            if t != config.task {
                bail!(
                    "{} is a config for task {:?} but --task is {t:?}",
                    path.display(),
                    config.task
                );
            }
        }
        if let Some(t) = task {
            config.task = t;
        }
        if let Some(a) = algo {
            config.algo = a;
        }
        if let Some(b) = self.backend {
            config.backend = b;
        }
        if let Some(c) = &self.condition {
            config.conditions = c.0.clone();
        }
        if let Some(n) = self.iterations {
            config.iterations = n;
        }
        if let Some(n) = self.samples {
            config.samples = n;
        }
        if let Some(s) = self.seed {
            config.seed = s;
        }
        if let Some(t) = self.threads {
            config.threads = t;
        }
        config.validate()?;
        Ok(config)
    }
}
