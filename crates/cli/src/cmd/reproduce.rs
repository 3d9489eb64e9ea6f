//! `pilqr reproduce` (`make reproduce`): the paper's comparisons on every task and engine at
//! the paper's budgets, and `docs/RESULTS.md` generated from them.
//!
//! Every task runs PILQR, LQR-FLM and PI² (the reacher also the MDGPS variants) from one
//! configuration per task — the task's defaults, shared by all algorithms — on every backend,
//! over 5 seeds. Each run lives in `RUNS/TASK-BACKEND/ALGO-seedK` and is reused or continued
//! by the next invocation, so an interrupted reproduction resumes where it stopped.
//! `RESULTS.md` is rewritten after every task and backend: the commit, the CPU, the compute
//! time, the configurations, per task a table with every seed, the learning curves, and each
//! claim of the paper (docs/tasks.md §7) set against the measured numbers.
//!
//! `--quick` (`make reproduce QUICK=1`) runs 1 seed, 3 iterations and one engine into a
//! separate folder: an end-to-end check of the pipeline, not a result.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::ValueEnum;

use crate::cmd::compare::{
    figure, final_metric, run_configs, stopped_runs, success_rate, wall_time, Finished,
};
use crate::config::{task_name, AlgoName, BackendName, RunConfig, TaskName};
use crate::experiment::mean_std;
use crate::output::write_atomic;
use crate::provenance;

/// Reproduce the paper's comparisons and write `RESULTS.md`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A test-sized budget: 1 seed, 3 iterations, the ODE backend only, into
    /// `runs/reproduce-quick` (its `RESULTS.md` included), never over `docs/`.
    #[arg(long)]
    pub quick: bool,
    /// Tasks, comma-separated [default: every task].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub tasks: Option<Vec<TaskName>>,
    /// Physics backends, comma-separated [default: ode,bullet; --quick: ode].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub backends: Option<Vec<BackendName>>,
    /// Seeds per algorithm: 0, 1, … [default: 5; --quick: 1].
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Iterations [default: each task's (the paper's budget); --quick: 3].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Samples per condition and iteration [default: each task's (the paper's budget)].
    #[arg(long)]
    pub samples: Option<usize>,
    /// Threads for the rollouts and the update, 0 = one per core [default: 0]. Results do not
    /// depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Folder of the runs [default: runs/reproduce; --quick: runs/reproduce-quick].
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Folder of `RESULTS.md` and its `results/` (figures, configurations) [default: docs;
    /// --quick: the runs folder].
    #[arg(long)]
    pub docs: Option<PathBuf>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
    /// Train nothing: write `RESULTS.md` from the runs that are finished (or recorded as
    /// failed), naming the ones still missing.
    #[arg(long)]
    pub report_only: bool,
}

/// The budget and scope of one reproduction, resolved from [`Args`].
struct Plan {
    tasks: Vec<TaskName>,
    backends: Vec<BackendName>,
    seeds: u64,
    iterations: Option<usize>,
    samples: Option<usize>,
    threads: usize,
    runs: PathBuf,
    docs: PathBuf,
    quick: bool,
    quiet: bool,
    report_only: bool,
}

impl Args {
    fn plan(self) -> Plan {
        let runs = self.runs.unwrap_or_else(|| {
            PathBuf::from(if self.quick {
                "runs/reproduce-quick"
            } else {
                "runs/reproduce"
            })
        });
        let docs = self.docs.unwrap_or_else(|| {
            if self.quick {
                runs.clone()
            } else {
                PathBuf::from("docs")
            }
        });
        Plan {
            tasks: self
                .tasks
                .unwrap_or_else(|| TaskName::value_variants().to_vec()),
            backends: self.backends.unwrap_or_else(|| {
                if self.quick {
                    vec![BackendName::Ode]
                } else {
                    BackendName::value_variants().to_vec()
                }
            }),
            seeds: self.seeds.unwrap_or(if self.quick { 1 } else { 5 }),
            iterations: self.iterations.or(self.quick.then_some(3)),
            samples: self.samples,
            threads: self.threads,
            runs,
            docs,
            quick: self.quick,
            quiet: self.quiet,
            report_only: self.report_only,
        }
    }
}

/// The algorithms compared on `task`: the three TVLG methods, and on the reacher (the paper's
/// Fig. 4) the MDGPS variants with their network.
fn algorithms(task: TaskName) -> Vec<AlgoName> {
    let mut algos = vec![AlgoName::Pilqr, AlgoName::LqrFlm, AlgoName::Pi2];
    if task == TaskName::Reacher {
        algos.extend([
            AlgoName::MdgpsLqrFlm,
            AlgoName::MdgpsPilqr,
            AlgoName::MdgpsPi2,
        ]);
    }
    algos
}

/// What a claim of the paper predicts about one algorithm's runs.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Every condition solved (mean metric of the evaluation rollouts below the threshold) in
    /// every seed.
    SolvesAll,
    /// Fewer condition-seeds solved than this algorithm solves.
    FewerSolvedThan(AlgoName),
    /// Success rate of the evaluation rollouts (over conditions and seeds) at least this.
    SuccessAtLeast(f64),
    /// Success rate at most this.
    SuccessAtMost(f64),
    /// Success rate within `tolerance` of `rate`.
    SuccessNear { rate: f64, tolerance: f64 },
    /// The network's mean metric on the test episodes (mean over seeds) at most this.
    NetworkMetricAtMost(f64),
    /// The network's mean test metric above this algorithm's.
    NetworkWorseThan(AlgoName),
}

/// One claim of the paper (docs/tasks.md §7) about one algorithm on one task.
struct Claim {
    algo: AlgoName,
    paper: &'static str,
    expect: Expect,
}

/// The paper's claims per task (docs/tasks.md §7).
fn claims(task: TaskName) -> Vec<Claim> {
    let claim = |algo, paper, expect| Claim {
        algo,
        paper,
        expect,
    };
    match task {
        TaskName::Reacher => vec![
            claim(
                AlgoName::MdgpsPilqr,
                "the network matches DDPG's and TRPO's final distance with 25× / 150× fewer episodes (Fig. 4; the issue's target: ≤ 0.03 m on the 300 test episodes)",
                Expect::NetworkMetricAtMost(0.03),
            ),
            claim(
                AlgoName::MdgpsLqrFlm,
                "about as good as MDGPS-PILQR on the reacher (Fig. 4)",
                Expect::NetworkMetricAtMost(0.03),
            ),
            claim(
                AlgoName::MdgpsPi2,
                "noticeably worse than MDGPS-PILQR (Fig. 4)",
                Expect::NetworkWorseThan(AlgoName::MdgpsPilqr),
            ),
        ],
        TaskName::Pusher => vec![
            claim(
                AlgoName::Pilqr,
                "solves all four conditions with 400 episodes per condition (Figs. 3, 10)",
                Expect::SolvesAll,
            ),
            claim(
                AlgoName::LqrFlm,
                "significantly worse than PILQR on the two harder conditions",
                Expect::FewerSolvedThan(AlgoName::Pilqr),
            ),
            claim(
                AlgoName::Pi2,
                "significantly worse than PILQR on the two harder conditions",
                Expect::FewerSolvedThan(AlgoName::Pilqr),
            ),
        ],
        TaskName::Door => vec![
            claim(
                AlgoName::Pilqr,
                "opens the door from all four positions",
                Expect::SolvesAll,
            ),
            claim(
                AlgoName::LqrFlm,
                "reaches the handle but does not open the door",
                Expect::SuccessAtMost(0.0),
            ),
            claim(
                AlgoName::Pi2,
                "fails, even with 10× the samples",
                Expect::SuccessAtMost(0.0),
            ),
        ],
        TaskName::Hockey => vec![
            claim(
                AlgoName::Pilqr,
                "learns to score consistently (Fig. 6; here: success rate ≥ 0.9)",
                Expect::SuccessAtLeast(0.9),
            ),
            claim(
                AlgoName::LqrFlm,
                "hits the puck occasionally but not towards the goal",
                Expect::SuccessAtMost(0.0),
            ),
            claim(
                AlgoName::Pi2,
                "never hits the puck (here: never scores)",
                Expect::SuccessAtMost(0.0),
            ),
        ],
        TaskName::Plug => vec![
            claim(
                AlgoName::Pilqr,
                "inserts the plug on every rollout at convergence",
                Expect::SuccessAtLeast(1.0),
            ),
            claim(
                AlgoName::LqrFlm,
                "inserts it on 60 % of the rollouts at convergence (here: within ±20 points)",
                Expect::SuccessNear {
                    rate: 0.6,
                    tolerance: 0.2,
                },
            ),
            claim(
                AlgoName::Pi2,
                "never reaches the socket",
                Expect::SuccessAtMost(0.0),
            ),
        ],
    }
}

impl Claim {
    /// Whether the runs of the claim's algorithm agree with it, and the measured figure in
    /// words; `all` holds the runs of every algorithm on the same task and engine.
    fn check(&self, all: &[Finished]) -> (bool, String) {
        let runs: Vec<&Finished> = all.iter().filter(|f| f.algo == self.algo).collect();
        let rate = success_rate(&runs);
        let (solved, total) = solved_condition_seeds(&runs);
        let solved_text = format!("{solved} of {total} condition-seeds solved");
        match self.expect {
            Expect::SolvesAll => (total > 0 && solved == total, solved_text),
            Expect::FewerSolvedThan(other) => {
                let theirs: Vec<&Finished> = all.iter().filter(|f| f.algo == other).collect();
                let (their_solved, their_total) = solved_condition_seeds(&theirs);
                (
                    solved * their_total < their_solved * total,
                    format!(
                        "{solved_text}, {} {their_solved} of {their_total}",
                        other.as_str()
                    ),
                )
            }
            Expect::SuccessAtLeast(r) => (rate >= r, format!("success rate {rate:.2}")),
            Expect::SuccessAtMost(r) => (rate <= r, format!("success rate {rate:.2}")),
            Expect::SuccessNear { rate: r, tolerance } => (
                (rate - r).abs() <= tolerance,
                format!("success rate {rate:.2}"),
            ),
            Expect::NetworkMetricAtMost(limit) => match network_metric(&runs) {
                Some((m, s)) => (m <= limit, format!("network test metric {m:.4} ± {s:.4}")),
                None => (false, "no network test recorded".to_owned()),
            },
            Expect::NetworkWorseThan(other) => {
                let theirs: Vec<&Finished> = all.iter().filter(|f| f.algo == other).collect();
                match (network_metric(&runs), network_metric(&theirs)) {
                    (Some((m, s)), Some((o, _))) => (
                        m > o,
                        format!(
                            "network test metric {m:.4} ± {s:.4}, {} {o:.4}",
                            other.as_str()
                        ),
                    ),
                    _ => (false, "no network test recorded".to_owned()),
                }
            }
        }
    }
}

/// Mean and std over seeds of the network's test metric, `None` unless every run has one.
fn network_metric(runs: &[&Finished]) -> Option<(f64, f64)> {
    let tests: Vec<f64> = runs
        .iter()
        .filter_map(|f| f.summary.network_test.as_ref().map(|t| t.metric_mean))
        .collect();
    (!tests.is_empty() && tests.len() == runs.len()).then(|| mean_std(&tests))
}

/// Condition-seed pairs solved, and their number.
fn solved_condition_seeds(runs: &[&Finished]) -> (usize, usize) {
    let conditions = runs.iter().flat_map(|f| &f.summary.conditions);
    let total = conditions.clone().count();
    (conditions.filter(|c| c.solved).count(), total)
}

/// The configuration every algorithm of `task` shares (the task's defaults), the MDGPS table
/// added for the MDGPS algorithms.
fn shared_config(task: TaskName, algo: AlgoName) -> RunConfig {
    let mut config = RunConfig::defaults(task, AlgoName::Pilqr);
    config.algo = algo;
    if algo.is_mdgps() {
        config.mdgps = RunConfig::defaults(task, algo).mdgps;
    }
    config
}

/// Everything one task on one backend produced.
struct TaskResult {
    task: TaskName,
    backend: BackendName,
    runs: Vec<Finished>,
    /// Runs of the plan not finished yet (`--report-only`).
    missing: usize,
}

/// Runs the plan, rewriting `RESULTS.md` after every task and backend.
pub fn run(args: Args) -> Result<()> {
    let plan = args.plan();
    let started = Instant::now();
    let results_dir = plan.docs.join("results");
    std::fs::create_dir_all(&results_dir)
        .with_context(|| format!("cannot create {}", results_dir.display()))?;
    let mut done: Vec<TaskResult> = Vec::new();
    for &task in &plan.tasks {
        for algo in [AlgoName::Pilqr, AlgoName::MdgpsPilqr] {
            if algorithms(task).contains(&algo) {
                let config = plan.resolve(task, algo, BackendName::Ode, 0)?;
                let path = results_dir.join(config_file(task, algo));
                write_atomic(&path, config.to_commented_toml()?.as_bytes())?;
            }
        }
        for &backend in &plan.backends {
            let mut configs = Vec::new();
            for algo in algorithms(task) {
                for seed in 0..plan.seeds {
                    configs.push(plan.resolve(task, algo, backend, seed)?);
                }
            }
            let group = format!("{}-{}", task_name(task), value_name(backend));
            let out = plan.runs.join(&group);
            let train = !plan.report_only;
            let runs = run_configs(&configs, &out, &format!("{group}: "), plan.quiet, train)?;
            if runs.is_empty() {
                continue;
            }
            let result = TaskResult {
                task,
                backend,
                missing: configs.len() - runs.len(),
                runs,
            };
            let title = format!(
                "{} on {}, {} seed(s)",
                task_name(task),
                value_name(backend),
                plan.seeds
            );
            plot::write_svg(
                &figure(&title, &algorithms(task), &result.runs),
                &results_dir.join(format!("{}-{}.svg", task_name(task), value_name(backend))),
            )
            .context("cannot draw a results figure")?;
            done.push(result);
            let text = results_markdown(&plan, &done, started.elapsed().as_secs_f64())?;
            write_atomic(&plan.docs.join("RESULTS.md"), text.as_bytes())?;
        }
    }
    // Also when nothing ran (`--report-only` before any run finished): every task "not run yet".
    let text = results_markdown(&plan, &done, started.elapsed().as_secs_f64())?;
    write_atomic(&plan.docs.join("RESULTS.md"), text.as_bytes())?;
    println!("wrote {}", plan.docs.join("RESULTS.md").display());
    Ok(())
}

impl Plan {
    /// The configuration of one run.
    fn resolve(
        &self,
        task: TaskName,
        algo: AlgoName,
        backend: BackendName,
        seed: u64,
    ) -> Result<RunConfig> {
        let mut config = shared_config(task, algo);
        config.backend = backend;
        config.seed = seed;
        config.threads = self.threads;
        if let Some(n) = self.iterations {
            config.iterations = n;
        }
        if let Some(n) = self.samples {
            config.samples = n;
        }
        config.validate()?;
        Ok(config)
    }
}

/// The file name of a task's shared configuration (the MDGPS algorithms' with their table).
fn config_file(task: TaskName, algo: AlgoName) -> String {
    if algo.is_mdgps() {
        format!("{}-mdgps.toml", task_name(task))
    } else {
        format!("{}.toml", task_name(task))
    }
}

/// A value's command-line name.
fn value_name<E: ValueEnum>(value: E) -> String {
    value
        .to_possible_value()
        .map_or_else(String::new, |v| v.get_name().to_owned())
}

/// The (commit, CPU) pairs that trained `runs` and how many stints each trained, in order
/// of first appearance; a run without provenance counts as unknown.
fn stints(runs: &[&Finished]) -> Result<Vec<((String, String), usize)>> {
    let mut out: Vec<((String, String), usize)> = Vec::new();
    for f in runs {
        let mut recorded = provenance::read(&f.dir)?;
        if recorded.is_empty() {
            recorded.push(provenance::Stint {
                commit: "unknown".to_owned(),
                cpu: "unknown CPU".to_owned(),
                from_iteration: 0,
                to_iteration: f.summary.iterations,
            });
        }
        for s in recorded {
            let key = (s.commit, s.cpu);
            match out.iter_mut().find(|(k, _)| *k == key) {
                Some((_, n)) => *n += 1,
                None => out.push((key, 1)),
            }
        }
    }
    Ok(out)
}

/// `RESULTS.md`.
fn results_markdown(plan: &Plan, done: &[TaskResult], elapsed: f64) -> Result<String> {
    let mut md = String::new();
    let runs: Vec<&Finished> = done.iter().flat_map(|r| &r.runs).collect();
    let compute = runs.iter().map(|f| wall_time(&[f])).sum::<f64>();
    let _ = writeln!(md, "# Results: the paper's comparisons on our tasks\n");
    let _ = writeln!(
        md,
        "Generated by `make reproduce` (`pilqr reproduce`); never edited by hand.\n"
    );
    if plan.quick {
        let _ = writeln!(
            md,
            "**QUICK budget** (seeds: {}, iterations: {}): a check that the pipeline runs end to end, not a result.\n",
            plan.seeds,
            plan.iterations.map_or_else(|| "the tasks'".to_owned(), |n| n.to_string())
        );
    }
    let _ = writeln!(
        md,
        "- written by commit `{}` on {}",
        provenance::commit(),
        provenance::cpu()
    );
    let _ = writeln!(md, "- the runs were trained by:");
    for ((commit, cpu), n) in stints(&runs)? {
        let _ = writeln!(
            md,
            "  - commit `{commit}` on {cpu}: {n} run(s) or parts of runs"
        );
    }
    let invocation = if plan.report_only {
        "this file was written with `--report-only`, from runs trained earlier".to_owned()
    } else {
        format!(
            "this invocation {:.1} min wall (runs an earlier invocation finished are reused)",
            elapsed / 60.0
        )
    };
    let _ = writeln!(
        md,
        "- compute: {} runs, {:.1} min of training (each run's simulation, cost, fit and update, summed; evaluation excluded); {invocation}",
        runs.len(),
        compute / 60.0,
    );
    let _ = writeln!(
        md,
        "- seeds 0…{} for every algorithm; one configuration per task, shared by all algorithms (`results/TASK.toml`; the MDGPS algorithms add their `[mdgps]` table, `results/TASK-mdgps.toml`); each run is in `{}/TASK-BACKEND/ALGO-seedK`\n",
        plan.seeds.saturating_sub(1),
        plan.runs.display()
    );
    let _ = writeln!(md, "## The paper's claims\n");
    let mut rows = Vec::new();
    for r in done {
        for claim in claims(r.task) {
            if !r.runs.iter().any(|f| f.algo == claim.algo) {
                continue;
            }
            let (agrees, mut measured) = claim.check(&r.runs);
            if r.missing > 0 {
                measured.push_str(&format!(
                    " (so far: {} of {} runs of this task and engine)",
                    r.runs.len(),
                    r.runs.len() + r.missing
                ));
            }
            rows.push(vec![
                task_name(r.task).to_owned(),
                value_name(r.backend),
                claim.algo.as_str().to_owned(),
                claim.paper.to_owned(),
                measured,
                if agrees { "agrees" } else { "**differs**" }.to_owned(),
            ]);
        }
    }
    md.push_str(&plot::markdown_table(
        &["task", "engine", "algorithm", "paper", "here", "verdict"],
        &rows,
    ));
    md.push('\n');
    for &task in &plan.tasks {
        let _ = writeln!(md, "## {}\n", task_name(task));
        let mine: Vec<&TaskResult> = done.iter().filter(|r| r.task == task).collect();
        if mine.is_empty() {
            let _ = writeln!(md, "Not run yet.\n");
            continue;
        }
        let _ = writeln!(
            md,
            "Configuration: [`results/{0}`](results/{0}).\n",
            config_file(task, AlgoName::Pilqr)
        );
        for r in mine {
            md.push_str(&task_section(r));
        }
    }
    Ok(md)
}

/// One task on one backend: the table over algorithms, every seed's final metric, the figure.
fn task_section(r: &TaskResult) -> String {
    let mut md = String::new();
    let name = format!("{}-{}", task_name(r.task), value_name(r.backend));
    let Some(first) = r.runs.first() else {
        return md;
    };
    let _ = writeln!(
        md,
        "### {} on {}\n\nMetric: {}, of the final controllers' evaluation rollouts (success below {}); {} training episodes per condition (fewer for a run that stopped early).\n",
        task_name(r.task),
        value_name(r.backend),
        first.summary.metric,
        first.summary.success_below,
        r.runs
            .iter()
            .map(|f| f.summary.episodes_per_condition)
            .max()
            .unwrap_or(0)
    );
    if r.missing > 0 {
        let _ = writeln!(
            md,
            "**{} of {} runs not finished yet**: the table and the claims cover the {} finished.\n",
            r.missing,
            r.missing + r.runs.len(),
            r.runs.len()
        );
    }
    let mut rows = Vec::new();
    for algo in algorithms(r.task) {
        let mine: Vec<&Finished> = r.runs.iter().filter(|f| f.algo == algo).collect();
        if mine.is_empty() {
            continue;
        }
        let (m, s) = final_metric(&mine);
        let (solved, total) = solved_condition_seeds(&mine);
        let per_seed: Vec<String> = mine
            .iter()
            .map(|f| {
                let c = &f.summary.conditions;
                let mean = c.iter().map(|c| c.final_metric).sum::<f64>() / c.len() as f64;
                let net = f
                    .summary
                    .network_test
                    .as_ref()
                    .map_or_else(String::new, |t| format!(" (network {:.4})", t.metric_mean));
                let stopped = f.failure.as_ref().map_or_else(String::new, |e| {
                    format!(" (stopped at iteration {})", e.iteration)
                });
                format!("{mean:.4}{net}{stopped}")
            })
            .collect();
        rows.push(vec![
            algo.as_str().to_owned(),
            format!("{m:.4} ± {s:.4}"),
            format!("{solved}/{total}"),
            format!("{:.2}", success_rate(&mine)),
            per_seed.join(", "),
            format!("{:.1}", wall_time(&mine)),
        ]);
    }
    md.push_str(&plot::markdown_table(
        &[
            "algorithm",
            "final metric (mean ± std over seeds)",
            "condition-seeds solved",
            "success rate",
            "per seed (0, 1, …)",
            "training time per run (s)",
        ],
        &rows,
    ));
    md.push_str(&per_condition_table(r));
    md.push_str(&stopped_runs(&r.runs));
    let _ = writeln!(md, "\n![{name}](results/{name}.svg)\n");
    md
}

/// Tasks with up to this many conditions get a table per condition.
const PER_CONDITION_MAX: usize = 4;

/// Per algorithm and condition: the final metric's mean ± std over seeds and the seeds that
/// solved it (for tasks of 2 to [`PER_CONDITION_MAX`] conditions; empty otherwise).
fn per_condition_table(r: &TaskResult) -> String {
    let Some(first) = r.runs.first() else {
        return String::new();
    };
    let conditions: Vec<usize> = first
        .summary
        .conditions
        .iter()
        .map(|c| c.condition)
        .collect();
    if !(2..=PER_CONDITION_MAX).contains(&conditions.len()) {
        return String::new();
    }
    let mut rows = Vec::new();
    for algo in algorithms(r.task) {
        let mine: Vec<&Finished> = r.runs.iter().filter(|f| f.algo == algo).collect();
        if mine.is_empty() {
            continue;
        }
        let mut row = vec![algo.as_str().to_owned()];
        for &c in &conditions {
            let of_c: Vec<_> = mine
                .iter()
                .filter_map(|f| f.summary.conditions.iter().find(|s| s.condition == c))
                .collect();
            let metrics: Vec<f64> = of_c.iter().map(|s| s.final_metric).collect();
            let (m, sd) = mean_std(&metrics);
            let solved = of_c.iter().filter(|s| s.solved).count();
            row.push(format!("{m:.3} ± {sd:.3} ({solved}/{})", of_c.len()));
        }
        rows.push(row);
    }
    let mut headers = vec!["per condition: mean ± std (seeds solved)".to_owned()];
    headers.extend(conditions.iter().map(|c| format!("condition {c}")));
    let headers: Vec<&str> = headers.iter().map(String::as_str).collect();
    format!("\n{}", plot::markdown_table(&headers, &rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::{ConditionSummary, Summary, TestRow, Timing};

    /// A finished run of `algo` whose conditions are solved as `solved` says, with success
    /// rate `rate` each and an optional network test metric.
    fn run(algo: AlgoName, solved: &[bool], rate: f64, network: Option<f64>) -> Finished {
        let conditions = solved
            .iter()
            .enumerate()
            .map(|(condition, &solved)| ConditionSummary {
                condition,
                final_metric: if solved { 0.05 } else { 0.5 },
                final_metric_std: 0.0,
                solved,
                success_rate: rate,
                final_cost: 1.0,
            })
            .collect();
        let network_test = network.map(|metric_mean| TestRow {
            iteration: 0,
            episodes: 1,
            test_episodes: 1,
            metric_mean,
            metric_std: 0.0,
            success_rate: 0.0,
        });
        Finished {
            algo,
            seed: 0,
            summary: Summary {
                task: "t".into(),
                algo: algo.as_str().into(),
                metric: "m".into(),
                success_below: 0.1,
                iterations: 1,
                episodes_per_condition: 1,
                conditions,
                timing: Timing::default(),
                network_test,
            },
            curve: Vec::new(),
            dir: PathBuf::new(),
            failure: None,
        }
    }

    fn claim(algo: AlgoName, expect: Expect) -> Claim {
        Claim {
            algo,
            paper: "",
            expect,
        }
    }

    #[test]
    fn solves_all_needs_every_condition_of_every_seed() {
        let c = claim(AlgoName::Pilqr, Expect::SolvesAll);
        let all = [true; 4];
        let runs = vec![
            run(AlgoName::Pilqr, &all, 1.0, None),
            run(AlgoName::Pilqr, &all, 1.0, None),
        ];
        assert_eq!(
            c.check(&runs),
            (true, "8 of 8 condition-seeds solved".into())
        );
        let runs = vec![
            run(AlgoName::Pilqr, &all, 1.0, None),
            run(AlgoName::Pilqr, &[true, true, false, true], 1.0, None),
            // Another algorithm's runs do not count.
            run(AlgoName::Pi2, &[false; 4], 0.0, None),
        ];
        assert_eq!(
            c.check(&runs),
            (false, "7 of 8 condition-seeds solved".into())
        );
        assert!(!c.check(&[]).0, "no run cannot agree");
    }

    #[test]
    fn fewer_solved_compares_fractions_with_the_other_algorithm() {
        let c = claim(AlgoName::LqrFlm, Expect::FewerSolvedThan(AlgoName::Pilqr));
        let runs = vec![
            run(AlgoName::Pilqr, &[true, true, false, false], 1.0, None),
            run(AlgoName::LqrFlm, &[true, false, false, false], 1.0, None),
        ];
        let (agrees, text) = c.check(&runs);
        assert!(agrees, "{text}");
        assert_eq!(text, "1 of 4 condition-seeds solved, pilqr 2 of 4");
        // Equally bad is not worse.
        let runs = vec![
            run(AlgoName::Pilqr, &[false; 4], 0.0, None),
            run(AlgoName::LqrFlm, &[false; 4], 0.0, None),
        ];
        assert!(!c.check(&runs).0);
    }

    #[test]
    fn success_and_network_thresholds() {
        let at_most = claim(AlgoName::Pi2, Expect::SuccessAtMost(0.0));
        assert!(at_most.check(&[run(AlgoName::Pi2, &[false], 0.0, None)]).0);
        let (agrees, text) = at_most.check(&[run(AlgoName::Pi2, &[false], 0.1, None)]);
        assert!(!agrees);
        assert_eq!(text, "success rate 0.10");
        let net = claim(AlgoName::MdgpsPilqr, Expect::NetworkMetricAtMost(0.03));
        let runs = vec![
            run(AlgoName::MdgpsPilqr, &[false], 0.0, Some(0.02)),
            run(AlgoName::MdgpsPilqr, &[false], 0.0, Some(0.03)),
        ];
        assert_eq!(
            net.check(&runs),
            (true, "network test metric 0.0250 ± 0.0050".into())
        );
        let runs = vec![
            run(AlgoName::MdgpsPilqr, &[false], 0.0, Some(0.02)),
            run(AlgoName::MdgpsPilqr, &[false], 0.0, None),
        ];
        assert_eq!(net.check(&runs), (false, "no network test recorded".into()));
    }

    #[test]
    fn success_near_and_network_comparisons() {
        let near = claim(
            AlgoName::LqrFlm,
            Expect::SuccessNear {
                rate: 0.6,
                tolerance: 0.2,
            },
        );
        assert!(near.check(&[run(AlgoName::LqrFlm, &[true], 0.5, None)]).0);
        assert!(!near.check(&[run(AlgoName::LqrFlm, &[false], 0.0, None)]).0);
        let all = claim(AlgoName::Pilqr, Expect::SuccessAtLeast(1.0));
        assert!(all.check(&[run(AlgoName::Pilqr, &[true], 1.0, None)]).0);
        assert!(!all.check(&[run(AlgoName::Pilqr, &[true], 0.9, None)]).0);
        let worse = claim(
            AlgoName::MdgpsPi2,
            Expect::NetworkWorseThan(AlgoName::MdgpsPilqr),
        );
        let runs = vec![
            run(AlgoName::MdgpsPilqr, &[false], 0.0, Some(0.05)),
            run(AlgoName::MdgpsPi2, &[false], 0.0, Some(0.2)),
        ];
        assert_eq!(
            worse.check(&runs),
            (
                true,
                "network test metric 0.2000 ± 0.0000, mdgps-pilqr 0.0500".into()
            )
        );
        let runs = vec![
            run(AlgoName::MdgpsPilqr, &[false], 0.0, Some(0.3)),
            run(AlgoName::MdgpsPi2, &[false], 0.0, Some(0.2)),
        ];
        assert!(!worse.check(&runs).0);
        assert!(!worse.check(&runs[1..]).0, "nothing to compare with");
    }

    #[test]
    fn every_task_has_claims_and_its_algorithms_run_them() {
        for &task in TaskName::value_variants() {
            let claims = claims(task);
            assert!(!claims.is_empty(), "{task:?}");
            for c in claims {
                assert!(algorithms(task).contains(&c.algo), "{task:?} {:?}", c.algo);
            }
        }
    }
}
