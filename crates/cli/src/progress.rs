//! Progress of a run: an indicatif bar (iterations, episodes, ETA) on a terminal, plain log lines
//! otherwise (CI, pipes).

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

use crate::experiment::LogRow;

/// Reports iterations as they finish.
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    quiet: bool,
}

impl Progress {
    /// A reporter for a run labelled `label` of `iterations` iterations, `done` already done.
    pub fn new(label: &str, iterations: usize, done: usize, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stdout().is_terminal()).then(|| {
            let bar = ProgressBar::new(iterations as u64).with_position(done as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} iterations  {msg}  ETA {eta}",
                )
                .expect("static template") // ok: a constant, checked by the tests
                .progress_chars("=> "),
            );
            bar.set_prefix(label.to_owned());
            bar
        });
        Self {
            bar,
            label: label.to_owned(),
            quiet,
        }
    }

    /// One condition's row of an iteration.
    pub fn row(&mut self, row: &LogRow, iterations: usize) {
        let kl = row
            .kl
            .map_or_else(String::new, |kl| format!(" | KL {kl:.3}"));
        let text = format!(
            "cond {} | episodes {} | cost {:.4} ± {:.4} | metric {:.4}{kl}",
            row.condition, row.episodes, row.cost_mean, row.cost_std, row.metric_mean
        );
        match &self.bar {
            Some(bar) => bar.set_message(text),
            None if !self.quiet => println!(
                "{}: iteration {}/{} {text}",
                self.label,
                row.iteration + 1,
                iterations
            ),
            None => {}
        }
    }

    /// An iteration has finished.
    pub fn iteration_done(&mut self) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
    }

    /// The run has finished.
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish();
        }
    }
}
