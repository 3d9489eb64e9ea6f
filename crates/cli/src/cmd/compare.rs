//! `pilqr compare`: the paper's comparison (Fig. 3) — every algorithm with the same budget,
//! seeds and initial controller; one plot of the task metric against episodes (mean ± std over
//! seeds) and a Markdown table of the final metrics.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plot::{CurvePoint, Figure, Series};
use serde::{Deserialize, Serialize};

use crate::cmd::train::train_run;
use crate::cmd::RunFlags;
use crate::config::{AlgoName, RunConfig, TaskName};
use crate::experiment::{mean_std, Checkpoint, LogRow, Run, Summary};
use crate::output::{read_json, write_atomic, write_json};
use crate::provenance;
use crate::report::{self, metric_curve, write_figure};

/// Run the comparison.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// Algorithms, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "pilqr,lqr-flm,pi2"
    )]
    pub algos: Vec<AlgoName>,
    /// Seeds per algorithm: seed, seed + 1, … (the `--seed` flag is the first).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    #[command(flatten)]
    pub flags: RunFlags,
    /// Output folder [default: runs/compare-TASK]; each run goes to ALGO-seedK inside it, and
    /// an interrupted comparison continues where it stopped.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// One finished run of a comparison.
pub struct Finished {
    /// Its algorithm.
    pub algo: AlgoName,
    /// Its seed.
    pub seed: u64,
    /// Its `summary.json`.
    pub summary: Summary,
    /// The metric against episodes per condition ([`metric_curve`]).
    pub curve: Vec<(f64, f64)>,
    /// Its folder.
    pub dir: PathBuf,
    /// Why it stopped early, if it did.
    pub failure: Option<Failure>,
}

/// Runs (or continues) every algorithm × seed, then writes `curve.svg`, `curve.png`, `table.md`.
pub fn run(args: Args) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/compare-{}",
            crate::config::task_name(args.task)
        ))
    });
    let mut configs = Vec::new();
    for &algo in &args.algos {
        for k in 0..args.seeds {
            let mut config = args.flags.resolve(Some(args.task), Some(algo))?;
            config.seed += k;
            if args.flags.condition.is_none()
                && args.flags.config.is_none()
                && args.task == TaskName::Pusher
            {
                // The paper's Fig. 3: one condition, the hardest (block beyond reach).
                config.conditions = vec![0];
            }
            configs.push(config);
        }
    }
    let finished = run_configs(&configs, &out, "", args.quiet, true)?;
    let (fig, table) = tabulate(args.task, &args.algos, args.seeds, &finished);
    write_figure(&fig, &out)?;
    write_atomic(&out.join("table.md"), table.as_bytes())?;
    println!("{table}");
    println!(
        "wrote {} (curve.svg, curve.png, table.md; one folder per run)",
        out.display()
    );
    Ok(())
}

/// Why a run stopped before its last iteration (`failure.json` in its folder).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    /// The iteration (0-based) that failed; the run's controllers are those before it.
    pub iteration: usize,
    /// The error, with its causes.
    pub error: String,
}

/// Trains every configuration into `out/ALGO-seedK` (`K` = its seed), continuing a run that an
/// earlier invocation left unfinished and reusing one it finished; progress lines start with
/// `prefix`. With `train` false nothing is trained: only the runs an earlier invocation
/// finished (or recorded as failed) are returned.
///
/// A run whose training fails (the method breaking down, e.g. PI²'s weights collapsing, or the
/// simulator diverging) is a result, not the end of the comparison: its last checkpoint's
/// controllers are evaluated, the error is kept in `failure.json`, and later invocations reuse
/// it rather than failing again (delete the folder to retry). Errors before training (a bad
/// configuration, unreadable files) and of the evaluation still end the comparison.
pub fn run_configs(
    configs: &[RunConfig],
    out: &Path,
    prefix: &str,
    quiet: bool,
    train: bool,
) -> Result<Vec<Finished>> {
    if train {
        std::fs::create_dir_all(out)?;
    }
    let mut finished = Vec::new();
    for (i, config) in configs.iter().enumerate() {
        let algo = config.algo;
        let dir = out.join(format!("{}-seed{}", algo.as_str(), config.seed));
        let label = format!(
            "{prefix}{} seed {} ({}/{})",
            algo.as_str(),
            config.seed,
            i + 1,
            configs.len()
        );
        let (summary, log, failure) = match reuse(config, &dir)? {
            Some(done) => done,
            None if train => train_or_stop(config, &dir, label, quiet)?,
            None => continue,
        };
        let curve = metric_curve(&log, &summary);
        finished.push(Finished {
            algo,
            seed: config.seed,
            summary,
            curve,
            dir,
            failure,
        });
    }
    Ok(finished)
}

/// A run's summary, log and failure.
type Outcome = (Summary, Vec<LogRow>, Option<Failure>);

/// The outcome of the run in `dir` if an earlier invocation finished it for `config`'s
/// iterations or recorded its failure.
fn reuse(config: &RunConfig, dir: &Path) -> Result<Option<Outcome>> {
    let (ck, summary_path, failure_path) = (
        dir.join("checkpoint.json"),
        dir.join("summary.json"),
        dir.join("failure.json"),
    );
    if !(ck.exists() && summary_path.exists()) {
        return Ok(None);
    }
    let done: Checkpoint = read_json(&ck)?;
    let failure: Option<Failure> = if failure_path.exists() {
        Some(read_json(&failure_path)?)
    } else {
        None
    };
    if failure.is_none() && done.iterations_done < config.iterations {
        return Ok(None);
    }
    Ok(Some((read_json(&summary_path)?, done.log, failure)))
}

/// Starts or continues the run in `dir` and trains it to `config`'s iterations; if training
/// fails, evaluates the last checkpoint's controllers (an iteration that fails part-way may
/// have updated some conditions in memory) and records the failure.
fn train_or_stop(config: &RunConfig, dir: &Path, label: String, quiet: bool) -> Result<Outcome> {
    let mut run = if dir.join("checkpoint.json").exists() {
        Run::resume(dir, Some(config.iterations))?
    } else {
        Run::start(config.clone(), dir)?
    };
    let from = run.iterations_done();
    let outcome = match train_run(&mut run, label.clone(), quiet) {
        Ok(summary) => (summary, run.log, None),
        Err(e) => {
            let failure = Failure {
                iteration: run.iterations_done(),
                error: crate::output::error_text(&e),
            };
            eprintln!(
                "{label}: stopped at iteration {}: {}",
                failure.iteration, failure.error
            );
            let mut last = Run::resume(dir, None)?;
            let summary = last.finish()?;
            report::write_run_curves(&last, &summary)?;
            write_json(&dir.join("failure.json"), &failure)?;
            (summary, last.log, Some(failure))
        }
    };
    provenance::record(dir, from, outcome.0.iterations)?;
    Ok(outcome)
}

/// Mean and std over seeds of the per-seed mean (over conditions) of each condition's final
/// metric.
pub fn final_metric(runs: &[&Finished]) -> (f64, f64) {
    let finals: Vec<f64> = runs
        .iter()
        .map(|f| {
            let c = &f.summary.conditions;
            c.iter().map(|c| c.final_metric).sum::<f64>() / c.len() as f64
        })
        .collect();
    mean_std(&finals)
}

/// Mean over seeds and conditions of the evaluation rollouts' success rate.
pub fn success_rate(runs: &[&Finished]) -> f64 {
    let success: Vec<f64> = runs
        .iter()
        .flat_map(|f| f.summary.conditions.iter().map(|c| c.success_rate))
        .collect();
    mean_std(&success).0
}

/// Mean wall time of a run's stages (simulation, cost, fit, update), s.
pub fn wall_time(runs: &[&Finished]) -> f64 {
    runs.iter()
        .map(|f| {
            let t = &f.summary.timing;
            t.simulation + t.cost + t.dynamics_fit + t.update
        })
        .sum::<f64>()
        / runs.len().max(1) as f64
}

/// The learning curves: the metric against episodes per condition, one series per algorithm,
/// mean ± std over its seeds, titled `title` (the metric's meaning is appended).
pub fn figure(title: &str, algos: &[AlgoName], runs: &[Finished]) -> Figure {
    let mut series = Vec::new();
    let (mut metric, mut threshold) = (String::new(), 0.0);
    for &algo in algos {
        let mine: Vec<&Finished> = runs.iter().filter(|f| f.algo == algo).collect();
        let Some(first) = mine.first() else { continue };
        metric.clone_from(&first.summary.metric);
        threshold = first.summary.success_below;
        let n_points = mine.iter().map(|f| f.curve.len()).min().unwrap_or(0);
        let points = (0..n_points)
            .map(|i| {
                let ys: Vec<f64> = mine.iter().map(|f| f.curve[i].1).collect();
                CurvePoint::from_samples(first.curve[i].0, &ys)
            })
            .collect();
        series.push(Series::new(algo.as_str(), points));
    }
    Figure {
        title: format!("{title}: {metric}"),
        x_label: "episodes per condition".to_owned(),
        y_label: metric,
        series,
        log_y: false,
        threshold: Some((threshold, "success".to_owned())),
    }
}

/// The figure ([`figure`]) and the Markdown table.
pub fn tabulate(
    task: TaskName,
    algos: &[AlgoName],
    seeds: u64,
    runs: &[Finished],
) -> (Figure, String) {
    let fig = figure(
        &format!("{} over {seeds} seeds", crate::config::task_name(task)),
        algos,
        runs,
    );
    let mut rows = Vec::new();
    for &algo in algos {
        let mine: Vec<&Finished> = runs.iter().filter(|f| f.algo == algo).collect();
        let Some(first) = mine.first() else { continue };
        let (m, s) = final_metric(&mine);
        let solved = mine
            .iter()
            .filter(|f| f.summary.conditions.iter().all(|c| c.solved))
            .count();
        let wall = wall_time(&mine);
        rows.push(vec![
            algo.as_str().to_owned(),
            format!("{m:.4} ± {s:.4}"),
            format!("{solved}/{}", mine.len()),
            format!("{:.2}", success_rate(&mine)),
            first.summary.episodes_per_condition.to_string(),
            format!("{wall:.1}"),
        ]);
    }
    let headers = [
        "algorithm",
        "final metric (mean ± std over seeds)",
        "seeds solved",
        "success rate",
        "episodes per condition",
        "wall time per run (s)",
    ];
    let (metric, threshold) = (&fig.y_label, fig.threshold.as_ref().map_or(0.0, |t| t.0));
    let table = format!(
        "Metric: {metric}, of evaluation rollouts of the final controllers (solved below {threshold}).\n\n{}{}",
        plot::markdown_table(&headers, &rows),
        stopped_runs(runs)
    );
    (fig, table)
}

/// A Markdown list of the runs that stopped early (empty if none): which run, at which
/// iteration, why; their rows count the controllers they had.
pub fn stopped_runs(runs: &[Finished]) -> String {
    let mut out = String::new();
    for f in runs {
        if let Some(failure) = &f.failure {
            if out.is_empty() {
                out.push_str(
                    "\nRuns that stopped early (evaluated with the controllers they had):\n\n",
                );
            }
            out.push_str(&format!(
                "- {} seed {}: stopped at iteration {}: {}\n",
                f.algo.as_str(),
                f.seed,
                failure.iteration,
                failure.error
            ));
        }
    }
    out
}
