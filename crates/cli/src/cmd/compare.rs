//! `pilqr compare`: the paper's comparison (Fig. 3) — every algorithm with the same budget,
//! seeds and initial controller; one plot of the task metric against episodes (mean ± std over
//! seeds) and a Markdown table of the final metrics.

use std::path::PathBuf;

use anyhow::Result;
use plot::{CurvePoint, Figure, Series};

use crate::cmd::train::train_run;
use crate::cmd::RunFlags;
use crate::config::{AlgoName, TaskName};
use crate::experiment::{mean_std, Checkpoint, Run, Summary};
use crate::output::{read_json, write_atomic};
use crate::report::{metric_curve, write_figure};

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

/// One finished run of the comparison.
struct Finished {
    algo: AlgoName,
    summary: Summary,
    curve: Vec<(f64, f64)>,
}

/// Runs (or continues) every algorithm × seed, then writes `curve.svg`, `curve.png`, `table.md`.
pub fn run(args: Args) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/compare-{}",
            crate::config::task_name(args.task)
        ))
    });
    std::fs::create_dir_all(&out)?;
    let mut finished = Vec::new();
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
            let dir = out.join(format!("{}-seed{}", algo.as_str(), config.seed));
            let ck = dir.join("checkpoint.json");
            let summary_path = dir.join("summary.json");
            let label = format!("{} seed {}", algo.as_str(), config.seed);
            let (summary, log) = if summary_path.exists() && ck.exists() {
                let done: Checkpoint = read_json(&ck)?;
                if done.iterations_done >= config.iterations {
                    (read_json::<Summary>(&summary_path)?, done.log)
                } else {
                    let mut run = Run::resume(&dir, Some(config.iterations))?;
                    let s = train_run(&mut run, label, args.quiet)?;
                    (s, run.log)
                }
            } else if ck.exists() {
                let mut run = Run::resume(&dir, Some(config.iterations))?;
                let s = train_run(&mut run, label, args.quiet)?;
                (s, run.log)
            } else {
                let mut run = Run::start(config, &dir)?;
                let s = train_run(&mut run, label, args.quiet)?;
                (s, run.log)
            };
            let curve = metric_curve(&log, &summary);
            finished.push(Finished {
                algo,
                summary,
                curve,
            });
        }
    }
    let (fig, table) = tabulate(&args, &finished);
    write_figure(&fig, &out)?;
    write_atomic(&out.join("table.md"), table.as_bytes())?;
    println!("{table}");
    println!(
        "wrote {} (curve.svg, curve.png, table.md; one folder per run)",
        out.display()
    );
    Ok(())
}

/// The figure (one series per algorithm, mean ± std over seeds) and the Markdown table.
fn tabulate(args: &Args, runs: &[Finished]) -> (Figure, String) {
    let mut series = Vec::new();
    let mut rows = Vec::new();
    let (mut metric, mut threshold) = (String::new(), 0.0);
    for &algo in &args.algos {
        let mine: Vec<&Finished> = runs.iter().filter(|f| f.algo == algo).collect();
        let Some(first) = mine.first() else { continue };
        metric.clone_from(&first.summary.metric);
        threshold = first.summary.success_below;
        let n_points = mine.iter().map(|f| f.curve.len()).min().unwrap_or(0);
        let points = (0..n_points)
            .map(|i| {
                let ys: Vec<f64> = mine.iter().map(|f| f.curve[i].1).collect();
                let (mean, std) = mean_std(&ys);
                CurvePoint {
                    x: first.curve[i].0,
                    mean,
                    std,
                }
            })
            .collect();
        series.push(Series {
            name: algo.as_str().to_owned(),
            points,
        });
        let finals: Vec<f64> = mine
            .iter()
            .map(|f| {
                let c = &f.summary.conditions;
                c.iter().map(|c| c.final_metric).sum::<f64>() / c.len() as f64
            })
            .collect();
        let (m, s) = mean_std(&finals);
        let solved = mine
            .iter()
            .filter(|f| f.summary.conditions.iter().all(|c| c.solved))
            .count();
        let success: Vec<f64> = mine
            .iter()
            .flat_map(|f| f.summary.conditions.iter().map(|c| c.success_rate))
            .collect();
        let wall: f64 = mine
            .iter()
            .map(|f| {
                let t = &f.summary.timing;
                t.simulation + t.cost + t.dynamics_fit + t.update
            })
            .sum::<f64>()
            / mine.len() as f64;
        rows.push(vec![
            algo.as_str().to_owned(),
            format!("{m:.4} ± {s:.4}"),
            format!("{solved}/{}", mine.len()),
            format!("{:.2}", mean_std(&success).0),
            first.summary.episodes_per_condition.to_string(),
            format!("{wall:.1}"),
        ]);
    }
    let fig = Figure {
        title: format!(
            "{}: {} over {} seeds",
            crate::config::task_name(args.task),
            metric,
            args.seeds
        ),
        x_label: "episodes per condition".to_owned(),
        y_label: metric.clone(),
        series,
        log_y: false,
        threshold: Some((threshold, "success".to_owned())),
    };
    let headers = [
        "algorithm",
        "final metric (mean ± std over seeds)",
        "seeds solved",
        "success rate",
        "episodes per condition",
        "wall time per run (s)",
    ];
    let table = format!(
        "Metric: {metric}, of evaluation rollouts of the final controllers (solved below {threshold}).\n\n{}",
        plot::markdown_table(&headers, &rows)
    );
    (fig, table)
}
