//! `pilqr train`: train one algorithm on a task, writing `runs/NAME/`.

use std::path::PathBuf;

use anyhow::Result;

use crate::cmd::RunFlags;
use crate::config::{AlgoName, TaskName};
use crate::experiment::{Run, Summary};
use crate::progress::Progress;
use crate::report;

/// Train controllers on a task.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task [required unless --config or --resume names it].
    #[arg(long, value_enum)]
    pub task: Option<TaskName>,
    /// The algorithm [default: pilqr].
    #[arg(long, value_enum)]
    pub algo: Option<AlgoName>,
    #[command(flatten)]
    pub flags: RunFlags,
    /// Output folder: config.toml, log.csv, curve.svg/png, summary.json, policy-NNN.json,
    /// policy.json, checkpoint.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its last checkpoint (bit-identical to an uninterrupted
    /// run); --iterations may extend it, other settings come from the checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// Trains, evaluates, plots and prints where the files are.
pub fn run(args: Args) -> Result<()> {
    let mut run = if args.resume {
        Run::resume(&args.out, args.flags.iterations)?
    } else {
        Run::start(args.flags.resolve(args.task, args.algo)?, &args.out)?
    };
    let summary = train_run(&mut run, args.config_label(), args.quiet)?;
    if !args.quiet {
        for c in &summary.conditions {
            println!(
                "condition {}: {} {:.4} ± {:.4} ({}), success rate {:.2}",
                c.condition,
                summary.metric,
                c.final_metric,
                c.final_metric_std,
                if c.solved { "solved" } else { "not solved" },
                c.success_rate
            );
        }
        if let Some(t) = &summary.network_test {
            println!(
                "network on {} test episodes: {} {:.4} ± {:.4}, success rate {:.2}",
                t.test_episodes, summary.metric, t.metric_mean, t.metric_std, t.success_rate
            );
        }
        println!("wrote {}", args.out.display());
    }
    Ok(())
}

impl Args {
    fn config_label(&self) -> String {
        self.out
            .file_name()
            .map_or_else(|| "run".to_owned(), |n| n.to_string_lossy().into_owned())
    }
}

/// Runs the remaining iterations of `run`, evaluates, writes the summary and the curves.
pub fn train_run(run: &mut Run, label: String, quiet: bool) -> Result<Summary> {
    let mut progress = Progress::new(&label, run.config.iterations, run.iterations_done(), quiet);
    run.train(&mut progress)?;
    progress.finish();
    let summary = run.finish()?;
    report::write_run_curves(run, &summary)?;
    Ok(summary)
}
