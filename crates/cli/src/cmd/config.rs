//! `pilqr config`: print the full default configuration.

use anyhow::Result;

use crate::config::{AlgoName, RunConfig, TaskName};

/// Print the full default configuration of a task and algorithm.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// The algorithm.
    #[arg(long, value_enum, default_value = "pilqr")]
    pub algo: AlgoName,
}

/// Prints the commented TOML.
pub fn run(args: Args) -> Result<()> {
    print!(
        "{}",
        RunConfig::defaults(args.task, args.algo).to_commented_toml()?
    );
    Ok(())
}
