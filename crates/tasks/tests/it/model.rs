//! Engine-independent checks of the task definitions against docs/tasks.md: dimensions, the
//! joint-space mass matrices quoted from MuJoCo ([MJ], within 2 %), initial site positions,
//! the initial controllers' quoted gains, condition draws, metrics, and the forward-kinematics
//! cost's gradient against finite differences through the kinematics.

use faer::Mat;
use nalgebra::Point3;
use tasks::pusher::{self, PusherConfig};
use tasks::reacher::{self, ReacherConfig, TargetDistribution};
use tasks::InitLayout;
use tasks::{CostSites, StateLayout, Task};

fn assert_matrix_close(got: &nalgebra::DMatrix<f64>, want: &[&[f64]], rel: f64, what: &str) {
    let scale = want
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, row) in want.iter().enumerate() {
        for (j, &w) in row.iter().enumerate() {
            let g = got[(i, j)];
            assert!(
                (g - w).abs() <= rel * scale,
                "{what}[{i},{j}] = {g}, [MJ] {w}"
            );
        }
    }
}

#[test]
fn reacher_mass_matrix_matches_mujoco() {
    let task = reacher::task(&ReacherConfig::default()).unwrap();
    let m = task.conditions[0].model.mass_matrix(&[0.0, 0.0]).unwrap();
    // docs/engines.md §3.1: M(0) + A = [[1.001153, 0.000403], [0.000403, 1.000179]].
    assert_matrix_close(
        &m,
        &[&[1.001153, 0.000403], &[0.000403, 1.000179]],
        2e-6,
        "M",
    );
}

#[test]
fn pusher_mass_matrix_matches_mujoco() {
    let task = pusher::task(&PusherConfig::default()).unwrap();
    let m = task.conditions[0].model.mass_matrix(&[0.0; 6]).unwrap();
    let want: [&[f64]; 6] = [
        &[4.7417, 2.8358, 1.2305, 0.0, 0.0, 0.0],
        &[2.8358, 1.8609, 0.8381, 0.0, 0.0, 0.0],
        &[1.2305, 0.8381, 0.4856, 0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0832, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.04, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.04],
    ];
    assert_matrix_close(&m, &want, 1e-4, "M");
    for i in 0..6 {
        assert!(
            (m[(i, i)] - want[i][i]).abs() <= 0.02 * want[i][i],
            "M[{i},{i}] within 2 %"
        );
    }
}

#[test]
fn dimensions_follow_the_task_specification() {
    let r = reacher::task(&ReacherConfig::default()).unwrap();
    assert_eq!(
        (r.dx(), r.du(), r.horizon, r.conditions.len()),
        (16, 2, 50, 16)
    );
    assert!((r.dt() - 0.02).abs() < 1e-15);
    let p = pusher::task(&PusherConfig::default()).unwrap();
    assert_eq!(
        (p.dx(), p.du(), p.horizon, p.conditions.len()),
        (36, 4, 100, 4)
    );
    assert!((p.dt() - 0.05).abs() < 1e-15);
    let l = p.layout();
    assert_eq!(
        (l.site(0), l.site(3), l.site_velocity(0)),
        (12..15, 21..24, 24..27)
    );
}

#[test]
fn initial_sites_are_exact() {
    let p = pusher::task(&PusherConfig::default()).unwrap();
    for (c, &(block, goal)) in pusher::CONDITIONS.iter().enumerate() {
        let x0 = p.initial_state(c).unwrap();
        let l = p.layout();
        let close = |r: std::ops::Range<usize>, want: [f64; 3]| {
            for (k, i) in r.enumerate() {
                assert!(
                    (x0[i] - want[k]).abs() < 1e-15,
                    "cond {c} x0[{i}] = {} vs {}",
                    x0[i],
                    want[k]
                );
            }
        };
        close(l.site(0), [1.3, 0.0, -0.2]);
        close(l.site(1), [1.3, 0.0, 0.2]);
        close(l.site(2), [block[0] + 0.025, 0.025, block[1] + 0.025]);
        close(l.site(3), [goal[0] + 0.05, 0.05, goal[1] + 0.05]);
        close(l.site_velocity(0), [0.0; 3]);
        let metric = p.metric(&x0).unwrap();
        let want = (block[0] - goal[0]).hypot(block[1] - goal[1]);
        assert!(
            (metric - want).abs() < 1e-12,
            "cond {c}: metric {metric} vs {want}"
        );
        assert!(!p.solved(metric));
    }
    let r = reacher::task(&ReacherConfig::default()).unwrap();
    let x0 = r.initial_state(0).unwrap();
    let q = &r.conditions[0].initial.q;
    let tip = [
        0.1 * q[0].cos() + 0.11 * (q[0] + q[1]).cos(),
        0.1 * q[0].sin() + 0.11 * (q[0] + q[1]).sin(),
        0.01,
    ];
    for k in 0..3 {
        assert!((x0[4 + k] - tip[k]).abs() < 1e-15);
    }
}

fn policy_gain(task: &Task, t: usize, i: usize, j: usize) -> f64 {
    task.init_policy(0).unwrap().gain(t)[(i, j)]
}

#[test]
fn initial_controllers_have_the_quoted_gains() {
    // docs/tasks.md §1.4: K_pos ≈ −0.45, K_vel ≈ −0.37, Σ₀ ≈ 0.26·I.
    let r = reacher::task(&ReacherConfig::default()).unwrap();
    let pol = r.init_policy(0).unwrap();
    assert!(
        (pol.gain(0)[(0, 0)] + 0.45).abs() < 0.01,
        "{}",
        pol.gain(0)[(0, 0)]
    );
    assert!(
        (pol.gain(0)[(0, 2)] + 0.37).abs() < 0.01,
        "{}",
        pol.gain(0)[(0, 2)]
    );
    assert!(
        (pol.covar(0)[(0, 0)] - 0.26).abs() < 0.01,
        "{}",
        pol.covar(0)[(0, 0)]
    );
    // §2.5 (the reference's contiguous layout): K_pos ≈ −0.96, "velocity" gains ≈ −1.52,
    // Σ₀ ≈ 9.24·I, Σ_{T−1} = 10·I.
    let cfg = PusherConfig {
        init_layout: InitLayout::Contiguous,
        ..PusherConfig::default()
    };
    let p = pusher::task(&cfg).unwrap();
    assert!((policy_gain(&p, 0, 0, 0) + 0.96).abs() < 0.01);
    assert!((policy_gain(&p, 0, 0, 4) + 1.52).abs() < 0.01);
    let pol = p.init_policy(0).unwrap();
    assert!((pol.covar(0)[(0, 0)] - 9.24).abs() < 0.01);
    assert!((pol.covar(99)[(0, 0)] - 10.0).abs() < 1e-9);
    // The explicit layout puts the velocity gains on the arm's velocities instead.
    let p = pusher::task(&PusherConfig::default()).unwrap();
    assert!((policy_gain(&p, 0, 0, 6) + 1.52).abs() < 0.01);
    assert_eq!(policy_gain(&p, 0, 0, 4), 0.0);
}

#[test]
fn reacher_conditions_are_seeded_draws_from_the_gym_distribution() {
    let cfg = ReacherConfig::default();
    let a = reacher::draws(300, cfg.test_seed, TargetDistribution::Disk);
    assert_eq!(
        a,
        reacher::draws(300, cfg.test_seed, TargetDistribution::Disk)
    );
    assert_ne!(
        a[..16],
        reacher::draws(16, cfg.train_seed, TargetDistribution::Disk)[..]
    );
    assert!(a.iter().all(|d| d.target[0].hypot(d.target[1]) < 0.2));
    assert!(a.iter().all(|d| d.q.iter().all(|q| q.abs() < 0.1)));
    // The square rule puts about 1 − π/4 ≈ 21 % of the targets outside the disk.
    let sq = reacher::draws(2000, 1, TargetDistribution::Square);
    let outside = sq
        .iter()
        .filter(|d| d.target[0].hypot(d.target[1]) >= 0.2)
        .count() as f64
        / 2000.0;
    assert!(
        (outside - (1.0 - std::f64::consts::FRAC_PI_4)).abs() < 0.03,
        "{outside}"
    );
    let rings = reacher::ring_draws();
    assert_eq!(rings.len(), 16);
    assert!((rings[0].target[0].hypot(rings[0].target[1]) - 0.08).abs() < 1e-15);
    assert!((rings[8].target[0] - 0.16).abs() < 1e-15);
}

/// Writes a state consistent with the kinematics at `q` (sites by FK), velocities zero.
fn state_at(task: &Task, q: &[f64]) -> Vec<f64> {
    let cond = &task.conditions[0];
    let sites: Vec<Point3<f64>> = cond.model.site_positions(q).unwrap();
    let layout = StateLayout::of(&cond.model);
    let mut x = vec![0.0; layout.dx()];
    let js = physics::JointState::at_rest(q.to_vec());
    layout.write(&js, &sites, None, 0.05, &mut x);
    x
}

fn cost_at(task: &Task, q: &[f64], t_len: usize) -> (f64, Vec<f64>) {
    use cost::CostFunction;
    let x = state_at(task, q);
    let xs = Mat::from_fn(t_len, x.len(), |_, j| x[j]);
    let us = Mat::zeros(t_len, task.du());
    let d = task.conditions[0]
        .cost
        .eval(xs.as_ref(), us.as_ref())
        .unwrap();
    let t = t_len - 1;
    (
        d.l()[t],
        (0..task.layout().nq).map(|j| d.lx(t)[j]).collect(),
    )
}

#[test]
fn fk_cost_gradient_matches_finite_differences_through_the_kinematics() {
    for task in [
        pusher::task(&PusherConfig::default()).unwrap(),
        pusher::task(&PusherConfig {
            shape: pusher::PusherCostShape::Sqrt,
            ..Default::default()
        })
        .unwrap(),
        reacher::task(&ReacherConfig::default()).unwrap(),
    ] {
        let nq = task.layout().nq;
        let q: Vec<f64> = (0..nq).map(|j| 0.3 - 0.17 * j as f64).collect();
        let (_, grad) = cost_at(&task, &q, 3);
        let eps = 1e-6;
        for j in 0..nq {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += eps;
            qm[j] -= eps;
            let fd = (cost_at(&task, &qp, 3).0 - cost_at(&task, &qm, 3).0) / (2.0 * eps);
            assert!(
                (fd - grad[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                "{}: d l/d q[{j}] = {} vs finite difference {fd}",
                task.name,
                grad[j]
            );
        }
    }
}

#[test]
fn fk_cost_rejects_unknown_sites_and_wrong_state_sizes() {
    use cost::CostFunction;
    let task = reacher::task(&ReacherConfig::default()).unwrap();
    let model = task.conditions[0].model.clone();
    assert!(CostSites::new(
        model.clone(),
        vec![(2, 1.0)],
        nalgebra::Vector3::zeros(),
        cost::Loss::default()
    )
    .is_err());
    let term = CostSites::new(
        model,
        vec![(0, 1.0)],
        nalgebra::Vector3::zeros(),
        cost::Loss::default(),
    )
    .unwrap();
    assert!(term
        .eval(Mat::zeros(2, 15).as_ref(), Mat::zeros(2, 2).as_ref())
        .is_err());
}
