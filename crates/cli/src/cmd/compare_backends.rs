//! `pilqr compare-backends`: the same actions, or the same policy and noise, on every physics
//! engine (and MuJoCo's stored trajectories where they exist), side by side: per-step state
//! differences against a reference, contact events and throughput (docs/engines.md §3.7).
//!
//! Inputs, one of:
//! * `--mujoco FILE`, a reference of `make mujoco-reference` (`crates/tasks/tests/data/mujoco/`):
//!   every sequence's controls are replayed on each engine from its initial state, and MuJoCo's
//!   joint positions are the reference;
//! * `--actions FILE` (`{"U": [T][dU]}`, as `pilqr rollout`) held from the condition's initial
//!   state, or a policy (`--policy`, else the task's initial controller) run closed loop with
//!   the exploration noise of `--seed` (the mean controller without it); the first engine (ODE)
//!   is the reference.
//!
//! Printed (and with `--out DIR` written as `compare-backends.md`, with the largest joint
//! difference per control step in `compare-backends.svg`): per engine and sequence, the largest
//! joint difference from the reference, the task metric of the final state, the first control
//! step with a contact and the number of steps in contact, episodes and physics steps per second
//! (best of `--repeats` runs, one thread), and for MuJoCo references the shares of the
//! tolerances the tests allow.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use nalgebra::Point3;
use physics::{Engine, JointState, World};
use physics_bullet::BulletEngine;
use physics_ode::OdeEngine;
use plot::{CurvePoint, Figure, Series};
use serde::Deserialize;
use tasks::yardstick::{self, MujocoReference, FREE_AT_1S, FREE_AT_END};
use tasks::{Condition, Task};

use crate::config::TaskName;
use crate::experiment::PolicySet;
use crate::output::{read_json, write_atomic};

/// Compare the physics engines on one condition.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// The condition to start from (with `--mujoco`: the reference's).
    #[arg(long, default_value_t = 0)]
    pub condition: usize,
    /// A MuJoCo reference file (`make mujoco-reference`): replay its sequences.
    #[arg(long, conflicts_with_all = ["actions", "policy"])]
    pub mujoco: Option<PathBuf>,
    /// Commanded actions `{"U": [T][dU]}`.
    #[arg(long, conflicts_with = "policy")]
    pub actions: Option<PathBuf>,
    /// A policy (lingauss JSON, or a run's policy.json); default the task's initial controller.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// With a policy: the exploration noise of this seed (stream of sample 0); default none.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Timed runs per engine and sequence (the best is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Hyper-parameters of the task (TOML; its `[reacher]`/`[pusher]` table is used).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write compare-backends.md and compare-backends.svg into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The actions file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Actions {
    #[serde(rename = "U")]
    u: Vec<Vec<f64>>,
}

/// What every engine runs.
enum Input {
    /// Controls held from an initial state (MuJoCo's sequences, or an actions file).
    Controls {
        name: String,
        initial: JointState,
        ctrl: Vec<Vec<f64>>,
        /// MuJoCo's joint positions after every control step, if this is a MuJoCo sequence.
        reference: Option<Vec<Vec<f64>>>,
        /// MuJoCo's block positions of a contact sequence.
        reference_block: Option<Vec<Point3<f64>>>,
    },
    /// A policy closed loop with fixed noise.
    Policy {
        policy: lingauss::LinGaussPolicy,
        noise: faer::Mat<f64>,
    },
}

/// One engine's run of one input.
struct Run {
    engine: &'static str,
    /// Joint positions after every control step (the first the initial state).
    q: Vec<Vec<f64>>,
    /// Contacts after every control step.
    contacts: Vec<usize>,
    /// The block's positions after every control step (replayed controls on the pusher).
    block: Option<Vec<Point3<f64>>>,
    /// The task metric of the final state (policy runs).
    metric: Option<f64>,
    /// Best wall time of one episode, s.
    seconds: f64,
    physics_steps: u64,
}

fn run_input<E: Engine>(
    engine: &E,
    task: &Task,
    cond: &Condition,
    input: &Input,
    repeats: usize,
) -> Result<Run> {
    let mut world = engine.build(cond.model.scene())?;
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let run = match input {
            Input::Controls { initial, ctrl, .. } => {
                let r = yardstick::replay(&mut world, initial, ctrl)
                    .map_err(|f| failed(engine.name(), f))?;
                (r.q, r.contacts, r.block, None)
            }
            Input::Policy { policy, noise } => {
                let (mut q, mut contacts) = (Vec::new(), Vec::new());
                let traj = tasks::rollout_observed(
                    &mut world,
                    &cond.initial,
                    policy,
                    noise.as_ref(),
                    |_, w: &E::World| {
                        q.push(w.joint_state().q.clone());
                        contacts.push(w.contact_count());
                    },
                )
                .map_err(|f| failed(engine.name(), f))?;
                let last = traj.x.nrows() - 1;
                let x_last: Vec<f64> = (0..traj.x.ncols()).map(|j| traj.x[(last, j)]).collect();
                (q, contacts, None, Some(task.metric(&x_last)?))
            }
        };
        best = best.min(start.elapsed().as_secs_f64());
        out = Some((run, world.physics_steps()));
    }
    let ((q, contacts, block, metric), steps) = out.context("no run")?;
    Ok(Run {
        engine: engine.name(),
        q,
        contacts,
        block,
        metric,
        seconds: best,
        physics_steps: steps,
    })
}

/// A contact sequence's block outcome against MuJoCo's: displacement and direction errors and
/// the first control step that moves the block.
fn contact_shares(mujoco: &[Point3<f64>], ours: Option<&[Point3<f64>]>) -> String {
    let (mj_first, mj_d) = yardstick::block_outcome(mujoco);
    let Some(ours) = ours else {
        return "no block".into();
    };
    let (first, d) = yardstick::block_outcome(ours);
    let steps = match (first, mj_first) {
        (Some(a), Some(b)) => format!("{:+}", a as i64 - b as i64),
        _ => "—".into(),
    };
    format!(
        "block {:+.1} %, {:.2}°, first motion {steps} steps",
        100.0 * (d.norm() - mj_d.norm()) / mj_d.norm(),
        d.angle(&mj_d).to_degrees()
    )
}

/// A failed episode as an error naming the engine and the step.
fn failed(engine: &str, f: tasks::StepFailure) -> anyhow::Error {
    anyhow::anyhow!(
        "{engine}: the simulation failed at step {}: {}",
        f.t,
        f.error
    )
}

/// The largest absolute joint difference per control step.
fn differences(reference: &[Vec<f64>], q: &[Vec<f64>]) -> Vec<f64> {
    reference
        .iter()
        .zip(q)
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        })
        .collect()
}

fn inputs(args: &Args, task: &Task) -> Result<Vec<Input>> {
    if let Some(path) = &args.mujoco {
        let r = MujocoReference::read(path)?;
        if r.task != task.name || r.condition != args.condition {
            bail!(
                "{}: a reference of {} condition {}, not {} condition {} (give --task and --condition to match)",
                path.display(),
                r.task,
                r.condition,
                task.name,
                args.condition
            );
        }
        let h = task.condition(args.condition)?.model.scene().timestep;
        if (r.timestep - h).abs() > 1e-12 * h {
            eprintln!(
                "note: MuJoCo ran h = {} s, the scene steps h = {h} s: the differences include the step's",
                r.timestep
            );
        }
        return Ok(r
            .sequences
            .iter()
            .map(|s| Input::Controls {
                name: format!("{} (MuJoCo {} {})", s.name, r.mujoco_version, r.integrator),
                initial: s.initial(),
                ctrl: s.ctrl.clone(),
                reference: Some(s.q.clone()),
                reference_block: if s.is_contact() { s.block() } else { None },
            })
            .collect());
    }
    let cond = task.condition(args.condition)?;
    let (t_len, du) = (task.horizon, task.du());
    if let Some(path) = &args.actions {
        let a: Actions = read_json(path)?;
        if a.u.len() != t_len || a.u.iter().any(|r| r.len() != du) {
            bail!(
                "{}: U must be {t_len} rows of {du} actions for task {}",
                path.display(),
                task.name
            );
        }
        // U[T−1] is never executed (the rollout convention).
        return Ok(vec![Input::Controls {
            name: path.display().to_string(),
            initial: cond.initial.clone(),
            ctrl: a.u[..t_len - 1].to_vec(),
            reference: None,
            reference_block: None,
        }]);
    }
    let policy = match &args.policy {
        Some(path) => PolicySet::read(path)?.pick(args.condition)?.clone(),
        None => task.init_policy(args.condition)?,
    };
    if (policy.horizon(), policy.dx(), policy.du()) != (t_len, task.dx(), du) {
        bail!(
            "the policy's shape does not fit task {} (T = {t_len}, dX = {}, dU = {du})",
            task.name,
            task.dx()
        );
    }
    let noise = match args.seed {
        Some(s) => tasks::noise(s, args.condition, 0, t_len, du),
        None => faer::Mat::zeros(t_len, du),
    };
    Ok(vec![Input::Policy { policy, noise }])
}

/// Runs the comparison and prints (and writes) the report.
pub fn run(args: Args) -> Result<()> {
    let config = super::task_config(args.config.as_deref(), args.task)?;
    let task = config.build_task()?;
    let cond = task.condition(args.condition)?;
    let dt = task.dt();
    let mut md = format!(
        "# Backends compared: {} condition {}\n\nPhysics step {} s, {} per control step; times are one thread, best of {}.\n",
        task.name,
        args.condition,
        cond.model.scene().timestep,
        cond.model.scene().substeps,
        args.repeats.max(1)
    );
    let mut figure = Figure::new(
        format!(
            "{} condition {}: engines against the reference",
            task.name, args.condition
        ),
        "control step",
        "largest joint difference (rad or m)",
    );
    for (k, input) in inputs(&args, &task)?.iter().enumerate() {
        let runs = vec![
            run_input(&OdeEngine::default(), &task, cond, input, args.repeats)?,
            run_input(&BulletEngine::default(), &task, cond, input, args.repeats)?,
        ];
        let (title, reference, reference_name) = match input {
            Input::Controls {
                name,
                reference: Some(q),
                ..
            } => (name.clone(), q.clone(), "MuJoCo".to_string()),
            Input::Controls { name, .. } => {
                (name.clone(), runs[0].q.clone(), runs[0].engine.to_string())
            }
            Input::Policy { .. } => (
                match args.seed {
                    Some(s) => format!("policy, noise of seed {s}"),
                    None => "policy, mean controller".into(),
                },
                runs[0].q.clone(),
                runs[0].engine.to_string(),
            ),
        };
        let mut rows = Vec::new();
        for r in &runs {
            let diff = differences(&reference, &r.q);
            let (t_max, d_max) =
                diff.iter().enumerate().fold(
                    (0, 0.0),
                    |acc, (t, &d)| if d > acc.1 { (t, d) } else { acc },
                );
            let mujoco_share = match input {
                Input::Controls {
                    reference_block: Some(mj_block),
                    ..
                } => contact_shares(mj_block, r.block.as_deref()),
                Input::Controls {
                    reference: Some(mj),
                    ..
                } => {
                    let n1 = ((1.0 / dt).round() as usize).min(mj.len() - 1);
                    let (_, e1, b1) = yardstick::worst_joint(mj, &r.q, n1, FREE_AT_1S);
                    let (_, ee, be) = yardstick::worst_joint(mj, &r.q, mj.len() - 1, FREE_AT_END);
                    format!("{:.1} % / {:.1} %", 100.0 * e1 / b1, 100.0 * ee / be)
                }
                _ => "—".into(),
            };
            let first = r.contacts.iter().position(|&c| c > 0);
            let in_contact = r.contacts.iter().filter(|&&c| c > 0).count();
            rows.push(vec![
                r.engine.to_string(),
                format!("{d_max:.3e} (step {t_max})"),
                mujoco_share,
                r.metric.map_or("—".into(), |m| format!("{m:.4}")),
                first.map_or("none".into(), |t| t.to_string()),
                in_contact.to_string(),
                format!("{:.2}", 1e3 * r.seconds),
                format!("{:.0} k", r.physics_steps as f64 / r.seconds / 1e3),
            ]);
            if r.engine != reference_name {
                let points = diff
                    .iter()
                    .enumerate()
                    .map(|(t, &d)| CurvePoint::new(t as f64, d, f64::NAN))
                    .collect();
                figure = figure.with_series(Series::new(
                    format!("{} vs {reference_name}: {title}", r.engine),
                    points,
                ));
            }
        }
        let table = plot::markdown_table(
            &[
                "engine",
                &format!("largest joint difference from {reference_name}"),
                "against MuJoCo: contact-free tolerance used at 1 s / end, or the block's outcome",
                "final metric",
                "first contact step",
                "steps in contact",
                "ms per episode",
                "physics steps/s",
            ],
            &rows,
        );
        md.push_str(&format!("\n## {}. {title}\n\n{table}\n", k + 1));
    }
    println!("{md}");
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        write_atomic(&dir.join("compare-backends.md"), md.as_bytes())?;
        plot::write_svg(&figure, &dir.join("compare-backends.svg"))?;
        println!("wrote {}", dir.join("compare-backends.md").display());
    }
    Ok(())
}
