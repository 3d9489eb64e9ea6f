//! Rollouts of TVLG policies with stored noise, and the seeded parallel sampler.
//!
//! The loop (docs/tasks.md §0.1): record `x₀`; for `t = 0…T−1` compute
//! `u_t = K_t x_t + k_t + U_tᵀ ε_t` (`U_t` the upper Cholesky factor of `Σ_t`, `ε_t ~ N(0, I)`),
//! store the **unclamped** `u_t`, and only if `t < T−1` step the world with it (the actuators
//! clamp it) and record `x_{t+1}`. Noise of sample `n` of condition `c` comes from its own
//! stream, ChaCha8 seeded with `seed` on stream `c·2³² + n`, so a batch is bit-identical for
//! any number of threads (worlds are reset exactly before every rollout).

use faer::{Col, Mat, MatRef};
use lingauss::{LinGaussPolicy, TrajectorySamples};
use physics::{Engine, JointState, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::error::{invalid, Result, TaskError};
use crate::layout::StateLayout;
use crate::task::Task;

/// One trajectory: states `X` (`T × dX`) and the actions `U` (`T × dU`) as commanded.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// States, row t = `x_t`.
    pub x: Mat<f64>,
    /// Commanded (unclamped) actions, row t = `u_t`.
    pub u: Mat<f64>,
}

/// A control step failed at step `t`.
#[derive(Debug)]
pub struct StepFailure {
    /// The control step.
    pub t: usize,
    /// Why.
    pub error: physics::PhysicsError,
}

/// The noise `ε` (`T × dU`, standard normal) of sample `n` of condition `c` under `seed`.
pub fn noise(seed: u64, condition: usize, sample: usize, horizon: usize, du: usize) -> Mat<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((condition as u64) << 32) | sample as u64);
    let mut e = Mat::zeros(horizon, du);
    for t in 0..horizon {
        for i in 0..du {
            e[(t, i)] = StandardNormal.sample(&mut rng);
        }
    }
    e
}

/// Runs `T` steps from `initial`, the action at step t given by `control(t, x_t, u_t)`.
pub fn run<W: World + ?Sized>(
    world: &mut W,
    initial: &JointState,
    horizon: usize,
    control: impl FnMut(usize, &[f64], &mut [f64]),
) -> std::result::Result<Trajectory, StepFailure> {
    run_observed(world, initial, horizon, control, |_, _| {})
}

/// [`run`], and `observe(t, world)` after the reset (`t = 0`) and after every step (the world
/// then holds `x_t`): contact counts, body poses, anything the state vector does not carry.
pub fn run_observed<W: World + ?Sized>(
    world: &mut W,
    initial: &JointState,
    horizon: usize,
    mut control: impl FnMut(usize, &[f64], &mut [f64]),
    mut observe: impl FnMut(usize, &W),
) -> std::result::Result<Trajectory, StepFailure> {
    let model = world.model();
    let layout = StateLayout::of(model);
    let (dx, du, ns) = (layout.dx(), model.nu(), model.scene().sites.len());
    let dt = model.scene().control_period();
    let fail = |t| move |error| StepFailure { t, error };
    world.reset(initial).map_err(fail(0))?;
    let mut x = Mat::zeros(horizon, dx);
    let mut u = Mat::zeros(horizon, du);
    let mut xt = vec![0.0; dx];
    let mut ut = vec![0.0; du];
    let mut sites: Vec<_> = (0..ns).map(|s| world.site_position(s)).collect();
    let mut prev = sites.clone();
    layout.write(world.joint_state(), &sites, None, dt, &mut xt);
    observe(0, world);
    for t in 0..horizon {
        for (j, &v) in xt.iter().enumerate() {
            x[(t, j)] = v;
        }
        control(t, &xt, &mut ut);
        for (i, &v) in ut.iter().enumerate() {
            u[(t, i)] = v;
        }
        if t + 1 < horizon {
            world.step(&ut).map_err(fail(t))?;
            std::mem::swap(&mut prev, &mut sites);
            for (s, p) in sites.iter_mut().enumerate() {
                *p = world.site_position(s);
            }
            layout.write(world.joint_state(), &sites, Some(&prev), dt, &mut xt);
            observe(t + 1, world);
        }
    }
    Ok(Trajectory { x, u })
}

/// One rollout of `policy` with the stored noise `eps` (`T × dU`).
pub fn rollout<W: World + ?Sized>(
    world: &mut W,
    initial: &JointState,
    policy: &LinGaussPolicy,
    eps: MatRef<'_, f64>,
) -> std::result::Result<Trajectory, StepFailure> {
    rollout_observed(world, initial, policy, eps, |_, _| {})
}

/// [`rollout`] with an observer, as [`run_observed`].
pub fn rollout_observed<W: World + ?Sized>(
    world: &mut W,
    initial: &JointState,
    policy: &LinGaussPolicy,
    eps: MatRef<'_, f64>,
    observe: impl FnMut(usize, &W),
) -> std::result::Result<Trajectory, StepFailure> {
    let mut xc = Col::zeros(policy.dx());
    let mut uc = Col::zeros(policy.du());
    let control = |t: usize, x: &[f64], u: &mut [f64]| {
        for (j, &v) in x.iter().enumerate() {
            xc[j] = v;
        }
        policy.act_into(t, xc.as_ref(), eps.row(t).transpose(), uc.as_mut());
        for (i, v) in u.iter_mut().enumerate() {
            *v = uc[i];
        }
    };
    run_observed(world, initial, policy.horizon(), control, observe)
}

/// `samples` rollouts of `policies[c]` for every condition `c`, rayon-parallel across all
/// (condition, sample) pairs, each with its own noise stream ([`noise`]). Returns one sample
/// set per condition (with the noise stored). Fails on a policy whose shape does not match
/// the task, a world that cannot be built, or a rollout that fails (naming condition, sample
/// and step).
pub fn sample_conditions<E: Engine>(
    engine: &E,
    task: &Task,
    policies: &[LinGaussPolicy],
    samples: usize,
    seed: u64,
) -> Result<Vec<TrajectorySamples>> {
    let conditions: Vec<usize> = (0..task.conditions.len()).collect();
    sample_some(engine, task, &conditions, policies, samples, seed)
}

/// [`sample_conditions`] for the listed conditions only (`policies[i]` for `conditions[i]`).
pub fn sample_some<E: Engine>(
    engine: &E,
    task: &Task,
    conditions: &[usize],
    policies: &[LinGaussPolicy],
    samples: usize,
    seed: u64,
) -> Result<Vec<TrajectorySamples>> {
    if policies.len() != conditions.len() {
        return Err(invalid(
            "policies",
            format!(
                "{} policies for {} conditions",
                policies.len(),
                conditions.len()
            ),
        ));
    }
    if samples == 0 {
        return Err(invalid("samples", "need at least one sample per condition"));
    }
    let (t_len, dx, du) = (task.horizon, task.dx(), task.du());
    for (i, p) in policies.iter().enumerate() {
        task.condition(conditions[i])?;
        if (p.horizon(), p.dx(), p.du()) != (t_len, dx, du) {
            return Err(invalid(
                format!("policies[{i}]"),
                format!(
                    "has T = {}, dX = {}, dU = {}; task {} needs {t_len}, {dx}, {du}",
                    p.horizon(),
                    p.dx(),
                    p.du(),
                    task.name
                ),
            ));
        }
    }
    sample_some_with(
        engine,
        task,
        conditions,
        samples,
        seed,
        |world, initial, i, eps| rollout(world, initial, &policies[i], eps),
    )
}

/// [`sample_some`] with any controller: `run_one(world, initial, i, eps)` runs one episode of
/// `conditions[i]` from `initial` with the stored noise `eps` (`T × dU`, from [`noise`]),
/// e.g. [`run`] with a closure around a global policy. The same parallel schedule, noise
/// streams and errors as [`sample_some`] (the caller checks its controller's sizes); the noise
/// is stored with the samples.
pub fn sample_some_with<E, F>(
    engine: &E,
    task: &Task,
    conditions: &[usize],
    samples: usize,
    seed: u64,
    run_one: F,
) -> Result<Vec<TrajectorySamples>>
where
    E: Engine,
    F: Fn(
            &mut E::World,
            &JointState,
            usize,
            MatRef<'_, f64>,
        ) -> std::result::Result<Trajectory, StepFailure>
        + Sync,
{
    if samples == 0 {
        return Err(invalid("samples", "need at least one sample per condition"));
    }
    for &c in conditions {
        task.condition(c)?;
    }
    let (t_len, du) = (task.horizon, task.du());
    let jobs: Vec<(usize, usize)> = (0..conditions.len())
        .flat_map(|i| (0..samples).map(move |n| (i, n)))
        .collect();
    let results: Vec<Result<(Trajectory, Mat<f64>)>> = jobs
        .par_iter()
        .map_init(
            || -> Vec<Option<E::World>> { (0..conditions.len()).map(|_| None).collect() },
            |worlds, &(i, n)| {
                let c = conditions[i];
                let cond = &task.conditions[c];
                let world = match &mut worlds[i] {
                    Some(w) => w,
                    slot => slot.insert(engine.build(cond.model.scene())?),
                };
                let eps = noise(seed, c, n, t_len, du);
                let traj = run_one(world, &cond.initial, i, eps.as_ref()).map_err(|f| {
                    TaskError::Rollout {
                        condition: c,
                        sample: n,
                        t: f.t,
                        source: f.error,
                    }
                })?;
                Ok((traj, eps))
            },
        )
        .collect();
    let mut out = Vec::with_capacity(conditions.len());
    let mut it = results.into_iter();
    for _ in 0..conditions.len() {
        let (mut xs, mut us, mut es) = (Vec::new(), Vec::new(), Vec::new());
        for r in it.by_ref().take(samples) {
            let (traj, eps) = r?;
            xs.push(traj.x);
            us.push(traj.u);
            es.push(eps);
        }
        out.push(TrajectorySamples::new(xs, us, Some(es), None)?);
    }
    Ok(out)
}
