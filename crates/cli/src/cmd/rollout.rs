//! `pilqr rollout`: run an action sequence or a policy from a condition and write the state
//! trajectory, so a model can be checked against another simulator.
//!
//! Actions file: `{"U": [[…dU…] × T]}`, commanded (unclamped) actions; `U[t]` is held over the
//! substeps from `X[t]` to `X[t+1]` and `U[T−1]` is never executed (the reference's
//! convention). Output: `{"X": [[…dX…] × T], "U_applied": [[…dU…] × T]}` in the task's state
//! layout, `X[0]` the condition's initial state, `U_applied` the actions after the actuators'
//! clamping.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use physics::{Engine, World};
use physics_bullet::BulletEngine;
use physics_ode::OdeEngine;
use serde::{Deserialize, Serialize};

use crate::config::{BackendName, TaskName};
use crate::experiment::PolicySet;
use crate::output::{read_json, write_json};

/// Run actions or a policy.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The task.
    #[arg(long, value_enum)]
    pub task: TaskName,
    /// Physics backend.
    #[arg(long, value_enum, default_value = "ode")]
    pub backend: BackendName,
    /// The condition to start from.
    #[arg(long, default_value_t = 0)]
    pub condition: usize,
    /// Commanded actions `{"U": [T][dU]}`.
    #[arg(long, conflicts_with = "policy", required_unless_present = "policy")]
    pub actions: Option<PathBuf>,
    /// A policy (lingauss JSON, or a run's policy.json).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// With --policy: draw the exploration noise of this seed (stream of sample 0) instead of
    /// running the mean controller.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Hyper-parameters of the task (TOML; its `[reacher]`/`[pusher]` table is used).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
}

/// The actions file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Actions {
    #[serde(rename = "U")]
    u: Vec<Vec<f64>>,
}

/// The output file.
#[derive(Debug, Serialize)]
struct States {
    #[serde(rename = "X")]
    x: Vec<Vec<f64>>,
    #[serde(rename = "U_applied")]
    u_applied: Vec<Vec<f64>>,
}

/// Runs the rollout and writes the states.
pub fn run(args: Args) -> Result<()> {
    let config = super::task_config(args.config.as_deref(), args.task)?;
    let task = config.build_task()?;
    let cond = task.condition(args.condition)?;
    let (t_len, du) = (task.horizon, task.du());
    let scene = cond.model.scene();
    let mut world: Box<dyn World> = match args.backend {
        BackendName::Ode => Box::new(OdeEngine::default().build(scene)?),
        BackendName::Bullet => Box::new(BulletEngine::default().build(scene)?),
    };
    let traj = if let Some(path) = &args.actions {
        let a: Actions = read_json(path)?;
        if a.u.len() != t_len {
            bail!(
                "{}: U has {} rows, task {} needs T = {t_len}",
                path.display(),
                a.u.len(),
                task.name
            );
        }
        if let Some((t, row)) = a.u.iter().enumerate().find(|(_, r)| r.len() != du) {
            bail!(
                "{}: U[{t}] has {} entries, task {} needs dU = {du}",
                path.display(),
                row.len(),
                task.name
            );
        }
        tasks::run(&mut *world, &cond.initial, t_len, |t, _, u| {
            u.copy_from_slice(&a.u[t])
        })
    } else {
        let path = args.policy.as_ref().context("give --actions or --policy")?;
        let set = PolicySet::read(path)?;
        let policy = set.pick(args.condition)?;
        if (policy.horizon(), policy.dx(), policy.du()) != (t_len, task.dx(), du) {
            bail!(
                "{}: the policy has T = {}, dX = {}, dU = {}; task {} needs {t_len}, {}, {du}",
                path.display(),
                policy.horizon(),
                policy.dx(),
                policy.du(),
                task.name,
                task.dx()
            );
        }
        let noise = match args.seed {
            Some(s) => tasks::noise(s, args.condition, 0, t_len, du),
            None => faer::Mat::zeros(t_len, du),
        };
        tasks::rollout(&mut *world, &cond.initial, policy, noise.as_ref())
    }
    .map_err(|f| anyhow::anyhow!("the simulation failed at step {}: {}", f.t, f.error))?;
    let rows = |m: &faer::Mat<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|t| (0..m.ncols()).map(|j| m[(t, j)]).collect())
            .collect()
    };
    let u_applied = rows(&traj.u)
        .iter()
        .map(|u| cond.model.applied_controls(u))
        .collect::<physics::Result<Vec<_>>>()?;
    write_json(
        &args.out,
        &States {
            x: rows(&traj.x),
            u_applied,
        },
    )?;
    println!(
        "wrote {} ({t_len} states of dX = {})",
        args.out.display(),
        task.dx()
    );
    Ok(())
}
