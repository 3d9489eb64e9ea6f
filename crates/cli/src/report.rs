//! Curves and tables of runs (`curve.svg`, `curve.png`, `table.md`).

use std::path::Path;

use anyhow::{Context, Result};
use plot::{CurvePoint, Figure, Series};

use crate::experiment::{LogRow, Run, Summary};

/// Mean and std of the per-iteration metric (averaged over conditions) against episodes per
/// condition, and the final evaluation as the last point.
pub fn metric_curve(log: &[LogRow], summary: &Summary) -> Vec<(f64, f64)> {
    let iterations = log.iter().map(|r| r.iteration + 1).max().unwrap_or(0);
    let mut points: Vec<(f64, f64)> = (0..iterations)
        .map(|it| {
            let rows: Vec<&LogRow> = log.iter().filter(|r| r.iteration == it).collect();
            let episodes = rows.first().map_or(0, |r| episodes_before(r));
            let m = rows.iter().map(|r| r.metric_mean).sum::<f64>() / rows.len() as f64;
            (episodes as f64, m)
        })
        .collect();
    let final_metric = summary
        .conditions
        .iter()
        .map(|c| c.final_metric)
        .sum::<f64>()
        / summary.conditions.len().max(1) as f64;
    points.push((summary.episodes_per_condition as f64, final_metric));
    points
}

/// Training episodes of the row's condition before its iteration (every iteration samples the
/// same number, and a row counts its own in).
fn episodes_before(r: &LogRow) -> usize {
    r.episodes - r.episodes / (r.iteration + 1)
}

/// `curve.svg` / `curve.png` of one run: per condition, the batch's metric mean ± std against
/// the episodes sampled before it, then the final evaluation.
pub fn write_run_curves(run: &Run, summary: &Summary) -> Result<()> {
    let mut series = Vec::new();
    for c in &summary.conditions {
        let mut points: Vec<CurvePoint> = run
            .log
            .iter()
            .filter(|r| r.condition == c.condition)
            .map(|r| CurvePoint {
                x: episodes_before(r) as f64,
                mean: r.metric_mean,
                std: r.metric_std,
            })
            .collect();
        points.push(CurvePoint {
            x: summary.episodes_per_condition as f64,
            mean: c.final_metric,
            std: c.final_metric_std,
        });
        series.push(Series {
            name: format!("condition {}", c.condition),
            points,
        });
    }
    let fig = Figure {
        title: format!("{} on {}", summary.algo, summary.task),
        x_label: "episodes per condition".to_owned(),
        y_label: summary.metric.clone(),
        series,
        log_y: false,
        threshold: Some((summary.success_below, "success".to_owned())),
    };
    write_figure(&fig, &run.out)
}

/// Writes `curve.svg` and `curve.png` into `dir`.
pub fn write_figure(fig: &Figure, dir: &Path) -> Result<()> {
    plot::write_svg(fig, &dir.join("curve.svg")).context("cannot draw curve.svg")?;
    plot::write_png(fig, &dir.join("curve.png")).context("cannot draw curve.png")
}
