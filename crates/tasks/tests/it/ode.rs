//! The tasks on the ODE backend: the responses docs/tasks.md quotes from MuJoCo ([MJ], within 5 %),
//! rest under zero torque, sites read from the world against the kinematics, determinism of
//! the sampler across thread counts and world reuse, and the reference's convention of storing
//! unclamped actions.

use faer::Mat;
use physics::{Engine, JointState, World};
use physics_ode::OdeEngine;
use tasks::pusher::{self, PusherConfig};
use tasks::reacher::{self, ReacherConfig};
use tasks::{run, sample_conditions, Task};

fn reacher_task() -> Task {
    reacher::task(&ReacherConfig::default()).unwrap()
}

fn pusher_task() -> Task {
    pusher::task(&PusherConfig::default()).unwrap()
}

/// Holds `u` for `steps` control steps from rest at q = 0 and returns the joint state.
fn response(task: &Task, u: &[f64], steps: usize) -> JointState {
    let cond = &task.conditions[0];
    let mut world = OdeEngine::default().build(cond.model.scene()).unwrap();
    world
        .reset(&JointState::at_rest(vec![0.0; cond.model.nq()]))
        .unwrap();
    for _ in 0..steps {
        world.step(u).unwrap();
    }
    world.joint_state().clone()
}

fn within(got: f64, want: f64, rel: f64, what: &str) {
    assert!(
        (got - want).abs() <= rel * want.abs(),
        "{what}: {got} vs [MJ] {want} (tolerance {:.0} %)",
        rel * 100.0
    );
}

#[test]
fn reacher_one_step_response_matches_mujoco() {
    // docs/tasks.md §1.1: from rest, u = (1, 0) for one control step → q₀ = 0.0397, q̇₀ = 3.956
    // (MuJoCo's RK4). The velocity is integrator-insensitive; the angle of a first-order
    // integrator after n substeps from rest is (n+1)/n times the exact one: 10 % high at the
    // default 10 substeps, within 5 % at 40.
    let default = response(&reacher_task(), &[1.0, 0.0], 1);
    within(default.qd[0], 3.956, 0.05, "qd0 (10 substeps)");
    within(
        default.q[0],
        0.0397 * 1.1,
        0.01,
        "q0 (10 substeps) against the first-order bias",
    );
    assert!(
        default.q[1].abs() < 0.05 * 0.0397,
        "joint 1 nearly decoupled: {}",
        default.q[1]
    );
    let fine = ReacherConfig {
        substeps: 40,
        ..ReacherConfig::default()
    };
    let s = response(&reacher::task(&fine).unwrap(), &[1.0, 0.0], 1);
    within(s.q[0], 0.0397, 0.05, "q0 (40 substeps)");
    within(s.qd[0], 3.956, 0.05, "qd0 (40 substeps)");
}

#[test]
fn pusher_one_second_response_matches_mujoco() {
    // docs/tasks.md §2.1: from rest, u = (2, 0, 0, 0) for 1 s → q ≈ (0.885, −1.019, −0.269, 0).
    let s = response(&pusher_task(), &[2.0, 0.0, 0.0, 0.0], 20);
    within(s.q[0], 0.885, 0.05, "q0");
    within(s.q[1], -1.019, 0.05, "q1");
    within(s.q[2], -0.269, 0.05, "q2");
    assert!(s.q[3].abs() < 1e-6, "roll stays 0: {}", s.q[3]);
    assert!(
        s.q[4].abs() < 1e-12 && s.q[5].abs() < 1e-12,
        "block untouched: {:?}",
        &s.q[4..]
    );
}

#[test]
fn zero_torque_rollouts_stay_at_rest_with_exact_initial_sites() {
    let engine = OdeEngine::default();
    for task in [reacher_task(), pusher_task()] {
        for c in 0..task.conditions.len().min(4) {
            let cond = &task.conditions[c];
            let mut world = engine.build(cond.model.scene()).unwrap();
            let traj = run(&mut world, &cond.initial, task.horizon, |_, _, u| {
                u.fill(0.0)
            })
            .unwrap();
            let x0 = task.initial_state(c).unwrap();
            for t in 0..task.horizon {
                for j in 0..x0.len() {
                    let d = (traj.x[(t, j)] - x0[j]).abs();
                    let tol = if t == 0 { 1e-12 } else { 1e-9 };
                    assert!(
                        d <= tol,
                        "{} cond {c}: x[{t}][{j}] moved by {d:e}",
                        task.name
                    );
                }
            }
        }
    }
}

#[test]
fn samples_are_bit_identical_for_any_thread_count_and_seed_dependent() {
    let engine = OdeEngine::default();
    let task = pusher_task();
    let policies: Vec<_> = (0..4).map(|c| task.init_policy(c).unwrap()).collect();
    let draw = |threads: usize, seed: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sample_conditions(&engine, &task, &policies, 3, seed))
            .unwrap()
    };
    let one = draw(1, 5);
    let two = draw(2, 5);
    let same = |a: &Mat<f64>, b: &Mat<f64>| {
        a.nrows() == b.nrows()
            && (0..a.nrows())
                .all(|i| (0..a.ncols()).all(|j| a[(i, j)].to_bits() == b[(i, j)].to_bits()))
    };
    for c in 0..4 {
        for n in 0..3 {
            assert!(
                same(&one[c].x(n).to_owned(), &two[c].x(n).to_owned()),
                "cond {c} sample {n}: X differs"
            );
            assert!(
                same(&one[c].u(n).to_owned(), &two[c].u(n).to_owned()),
                "cond {c} sample {n}: U differs"
            );
        }
    }
    let other = draw(2, 6);
    assert!(
        !same(&one[0].u(0).to_owned(), &other[0].u(0).to_owned()),
        "the seed must matter"
    );
    // Different samples of one condition draw different noise.
    assert!(!same(&one[0].u(0).to_owned(), &one[0].u(1).to_owned()));
}

#[test]
fn a_reused_world_gives_the_same_rollout_as_a_fresh_one() {
    let engine = OdeEngine::default();
    let task = pusher_task();
    let cond = &task.conditions[2];
    let policy = task.init_policy(2).unwrap();
    let eps = tasks::noise(3, 2, 0, task.horizon, task.du());
    let mut fresh = engine.build(cond.model.scene()).unwrap();
    let a = tasks::rollout(&mut fresh, &cond.initial, &policy, eps.as_ref()).unwrap();
    // Run something else on the second world first.
    let mut used = engine.build(cond.model.scene()).unwrap();
    let other = tasks::noise(9, 2, 1, task.horizon, task.du());
    tasks::rollout(&mut used, &cond.initial, &policy, other.as_ref()).unwrap();
    let b = tasks::rollout(&mut used, &cond.initial, &policy, eps.as_ref()).unwrap();
    for t in 0..task.horizon {
        for j in 0..task.dx() {
            assert_eq!(a.x[(t, j)].to_bits(), b.x[(t, j)].to_bits(), "x[{t}][{j}]");
        }
    }
}

#[test]
fn unclamped_actions_are_recorded_and_the_last_is_never_executed() {
    let engine = OdeEngine::default();
    let task = pusher_task();
    let policies = vec![task.init_policy(0).unwrap()];
    let s = tasks::sample_some(&engine, &task, &[0], &policies, 2, 1).unwrap();
    let u = s[0].u(0);
    let beyond = (0..task.horizon)
        .flat_map(|t| (0..4).map(move |i| (t, i)))
        .filter(|&(t, i)| u[(t, i)].abs() > 2.0)
        .count();
    // Σ₀ ≈ 9.24·I against a ±2 N·m limit: many actions saturate (docs/tasks.md §2.5).
    assert!(beyond > 50, "only {beyond} of 400 actions beyond the limit");
    // Replaying the recorded actions (the simulator clamps them) reproduces the states.
    let cond = &task.conditions[0];
    let mut world = engine.build(cond.model.scene()).unwrap();
    let replay = run(&mut world, &cond.initial, task.horizon, |t, _, out| {
        for (i, v) in out.iter_mut().enumerate() {
            *v = u[(t, i)];
        }
    })
    .unwrap();
    let x = s[0].x(0);
    for t in 0..task.horizon {
        for j in 0..task.dx() {
            assert_eq!(
                replay.x[(t, j)].to_bits(),
                x[(t, j)].to_bits(),
                "x[{t}][{j}]"
            );
        }
    }
}

/// One step of joint-space semi-implicit Euler with implicit damping, the method docs/engines.md
/// §3.3 shows ODE's armature rows realise exactly:
/// `(M(q) + A + h C) q̇⁺ = (M(q) + A) q̇ + h (τ − b(q, q̇))`, `q⁺ = q + h q̇⁺`, with the Coriolis
/// and centrifugal bias `b_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k` from central
/// differences of the model's mass matrix (contact-free, gravity-free dynamics only).
fn oracle_step(model: &physics::Model, s: &mut JointState, tau: &[f64], h: f64) {
    let n = model.nq();
    let m = model.mass_matrix(&s.q).unwrap();
    let eps = 1e-6;
    let dm: Vec<nalgebra::DMatrix<f64>> = (0..n)
        .map(|k| {
            let (mut qp, mut qm) = (s.q.clone(), s.q.clone());
            qp[k] += eps;
            qm[k] -= eps;
            (model.mass_matrix(&qp).unwrap() - model.mass_matrix(&qm).unwrap()) / (2.0 * eps)
        })
        .collect();
    let qd = &s.qd;
    let mut rhs = nalgebra::DVector::zeros(n);
    for i in 0..n {
        let mut b = 0.0;
        for j in 0..n {
            for k in 0..n {
                b += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * qd[j] * qd[k];
            }
        }
        rhs[i] = (0..n).map(|j| m[(i, j)] * qd[j]).sum::<f64>() + h * (tau[i] - b);
    }
    let mut lhs = m.clone();
    for (j, (_, joint)) in model.joints().enumerate() {
        lhs[(j, j)] += h * joint.damping;
    }
    let qd_new = lhs.lu().solve(&rhs).unwrap();
    for i in 0..n {
        s.qd[i] = qd_new[i];
        s.q[i] += h * qd_new[i];
    }
}

#[test]
fn reacher_on_ode_follows_joint_space_semi_implicit_euler() {
    // The armature (1 kg·m², ≈ 1000× the links' own inertia) must sit on the diagonal of the
    // joint-space mass matrix only: folding it into the links would be ≈ 1 rad off in 0.5 s.
    let task = reacher_task();
    let cond = &task.conditions[3];
    let model = &cond.model;
    let mut world = OdeEngine::default().build(model.scene()).unwrap();
    world.reset(&cond.initial).unwrap();
    let mut oracle = cond.initial.clone();
    let h = model.scene().timestep;
    let mut worst = 0.0f64;
    let mut tau = vec![0.0; 2];
    for t in 0..task.horizon {
        let ctrl = [
            0.8 * (0.3 * t as f64).sin(),
            -0.05 * (0.5 * t as f64 + 1.0).cos(),
        ];
        world.step(&ctrl).unwrap();
        model.joint_forces(&ctrl, &mut tau).unwrap();
        for _ in 0..model.scene().substeps {
            oracle_step(model, &mut oracle, &tau, h);
        }
        for j in 0..2 {
            worst = worst.max((world.joint_state().q[j] - oracle.q[j]).abs());
        }
        // The oracle has no joint limits: the torques keep joint 1 well inside ±3 rad.
        assert!(
            oracle.q[1].abs() < 2.5,
            "t {t}: joint 1 at {} rad",
            oracle.q[1]
        );
    }
    eprintln!(
        "worst joint difference ODE vs joint-space semi-implicit Euler over 1 s: {worst:e} rad"
    );
    assert!(worst < 2e-4, "{worst}");
}

#[test]
fn a_sweeping_arm_pushes_the_block_frictionlessly_in_the_plane() {
    // Condition 2's block sits at (0.9, 0.9), 1.27 m from the base: a negative torque on the
    // shoulder swings the arm from +x towards +z through it, the elbows held straight by PD.
    let task = pusher_task();
    let cond = &task.conditions[2];
    let mut world = OdeEngine::default().build(cond.model.scene()).unwrap();
    world.reset(&cond.initial).unwrap();
    let layout = task.layout();
    let (mut touched_at, mut max_contacts) = (None, 0);
    for t in 0..60 {
        let s = world.joint_state();
        let pd = |j: usize| -20.0 * s.q[j] - 2.0 * s.qd[j];
        let ctrl = [-1.0, pd(1), pd(2), pd(3)];
        world.step(&ctrl).unwrap();
        let s = world.joint_state();
        max_contacts = max_contacts.max(world.contact_count());
        if touched_at.is_none() && (s.q[4].abs() > 1e-9 || s.q[5].abs() > 1e-9) {
            touched_at = Some(t);
            assert!(
                world.contact_count() > 0,
                "the block moved without a contact at step {t}"
            );
        }
    }
    let t0 = touched_at.expect("the arm never reached the block");
    assert!(
        t0 > 2,
        "the block moved before the arm could reach it (step {t0})"
    );
    let s = world.joint_state();
    let moved = s.q[4].hypot(s.q[5]);
    assert!(moved > 0.1, "block displacement {moved} m after the sweep");
    // Frictionless, in-plane: the block site keeps y = 0.025 and the block never rotates.
    let site = world.site_position(2);
    assert!(
        (site.y - 0.025).abs() < 1e-9,
        "block left the plane: y = {}",
        site.y
    );
    let block = cond.model.scene().body_index("block").unwrap();
    assert!(world.body_pose(block).rotation.angle() < 1e-9);
    // Contacts push, never pull: the block ends farther from the base than it started.
    let start = layout.site(2);
    let x0 = task.initial_state(2).unwrap();
    let r0 = x0[start.start].hypot(x0[start.start + 2]);
    assert!(site.x.hypot(site.z) > r0, "block pulled inwards");
    eprintln!("first contact at control step {t0}, block moved {moved:.3} m, up to {max_contacts} contacts");
}
