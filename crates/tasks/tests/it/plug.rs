//! The power-plug insertion task (docs/tasks.md §5) in the model and on both engines: the
//! probed joint-space mass matrix against the model's, zero-torque rest, the sites at x₀, a
//! scripted insertion (IK targets tracked by a joint-space PD) that seats both prongs within
//! 5 mm, a misaligned push that the socket face stops, bit-identical repeats, and the task's
//! layout, controller, costs and metric.
//!
//! Physics of the checks: with zero gravity and zero torque nothing moves (the plug starts
//! half a metre from the socket, so nothing touches); the socket is static, and only the plug
//! collides with it, so a prong that misses its slot rests on the face.

use crate::support::{assert_real_pr2_controller, assert_repeats_bit_identical, state_at};
use cost::CostFunction;
use faer::Mat;
use nalgebra::{DMatrix, DVector, Point3, Vector3};
use physics::conformance::inertia_error;
use physics::{Engine, Model, World};
use tasks::plug::{
    self, PlugConditions, PlugConfig, BASE_OFFSETS, HOUSING_TOP, SEATED_WITHIN, SOCKET_TOP,
    TARGETS, TIP_LEFT, TIP_RIGHT,
};
use tasks::pr2_arm::PR2_GAINS;
use tasks::{Task, Trajectory};

macro_rules! on_engine {
    ($name:ident, $engine:expr) => {
        mod $name {
            #[test]
            fn probed_mass_matrix_is_the_models() {
                super::probed_mass_matrix(&$engine);
            }

            #[test]
            fn zero_torque_rest_stays_put() {
                super::zero_torque_rest(&$engine);
            }

            #[test]
            fn a_scripted_insertion_seats_both_prongs() {
                super::scripted_insertion(&$engine);
            }

            #[test]
            fn a_misaligned_push_is_stopped_by_the_socket_face() {
                super::misaligned_push(&$engine);
            }

            #[test]
            fn repeats_are_bit_identical() {
                super::repeats_are_bit_identical(&$engine);
            }
        }
    };
}

on_engine!(ode, physics_ode::OdeEngine::default());
on_engine!(bullet, physics_bullet::BulletEngine::default());

fn task() -> Task {
    plug::task(&PlugConfig::default()).unwrap()
}

/// A bent configuration inside every range (forearm and wrist roll are unlimited).
const BENT: [f64; 7] = [-0.6, 0.3, -1.0, -1.2, 2.5, -0.8, -3.0];

/// The engine's probed `M + A + h C` (docs/engines.md §3.1) at x₀ and at a bent configuration,
/// against the model's.
fn probed_mass_matrix<E: Engine>(engine: &E) {
    let mut scene = plug::scene([0.0; 3], 1);
    scene.actuators.clear();
    physics::conformance::motors(&mut scene);
    let mut world = engine.build(&scene).unwrap();
    let configs = [plug::initial_state().q, BENT.to_vec()];
    let worst = inertia_error(&mut world, &configs, 1e-4, true).unwrap();
    println!(
        "{}: plug probed mass matrix, max relative error {worst:.1e}",
        engine.name()
    );
    assert!(worst <= 1e-6, "{}: {worst:e}", engine.name());
}

fn zero_torque_rest<E: Engine>(engine: &E) {
    let task = plug::task(&PlugConfig {
        conditions: PlugConditions::Offsets,
        ..PlugConfig::default()
    })
    .unwrap();
    for (c, cond) in task.conditions.iter().enumerate() {
        let mut world = engine.build(cond.model.scene()).unwrap();
        let mut contacts = 0;
        let traj = tasks::run_observed(
            &mut world,
            &cond.initial,
            task.horizon,
            |_, _, u| u.fill(0.0),
            |_, w: &E::World| contacts += w.contact_count(),
        )
        .unwrap();
        let x0 = task.initial_state(c).unwrap();
        let worst = (0..task.horizon)
            .flat_map(|t| (0..task.dx()).map(move |j| (t, j)))
            .map(|(t, j)| (traj.x[(t, j)] - x0[j]).abs())
            .fold(0.0f64, f64::max);
        println!(
            "{}: condition {c}, zero torque, worst state change {worst:.1e}",
            engine.name()
        );
        assert!(worst < 1e-9, "{}: {worst:e}", engine.name());
        assert_eq!(contacts, 0);
    }
}

// ---------------------------------------------------------------------------------------------
// The scripted insertion
// ---------------------------------------------------------------------------------------------

/// Phase times, s: reach a pose with the tips 2 cm above the face by 2 s, hold it until 2.5 s
/// (the PD settles), lower it into the slots until 3.7 s, then hold to the end (5 s).
const REACHED: f64 = 2.0;
const SETTLED: f64 = 2.5;
const LOWERED: f64 = 3.7;
/// Height of the approach pose above the seated one, m (tips 2 cm above the face).
const ABOVE: f64 = 0.036;
/// Natural frequency of the joint-space PD, rad/s.
const OMEGA: f64 = 12.0;

/// Damped least-squares IK of the arm for world-frame site targets, warm-started at `q`,
/// limited joints kept inside their ranges.
fn ik(model: &Model, q: &mut [f64], targets: &[(usize, Point3<f64>)]) {
    let ranges: Vec<Option<(f64, f64)>> = model.joints().map(|(_, j)| j.range).collect();
    let n = q.len();
    for _ in 0..20 {
        let k = model.site_jacobians(q).unwrap();
        let mut e = DVector::zeros(3 * targets.len());
        let mut jac = DMatrix::zeros(3 * targets.len(), n);
        for (r, (s, p)) in targets.iter().enumerate() {
            let d = p - k.positions[*s];
            for a in 0..3 {
                e[3 * r + a] = d[a];
                for j in 0..n {
                    jac[(3 * r + a, j)] = k.jacobians[*s][(a, j)];
                }
            }
        }
        let lhs = jac.transpose() * &jac + DMatrix::identity(n, n) * 1e-4;
        let dq = lhs.lu().solve(&(jac.transpose() * e)).unwrap();
        let shrink = (dq.amax() / 0.1).max(1.0);
        for j in 0..n {
            q[j] += dq[j] / shrink;
            if let Some((lo, hi)) = ranges[j] {
                q[j] = q[j].clamp(lo + 0.01, hi - 0.01);
            }
        }
    }
}

/// Drives condition 0 for one episode: the three plug points are interpolated from where they
/// start to the approach pose above the socket, then lowered onto `targets` (the seated pose,
/// or a shifted one); IK gives the joint target at every control step and a joint-space PD
/// through the model's mass matrix with the joints' damping compensated,
/// `u = M(q)(ω²(q* − q) − 2ω q̇) + C q̇`, tracks it. Returns the trajectory and the contact
/// count after every step.
fn drive<W: World + ?Sized>(
    world: &mut W,
    task: &Task,
    targets: [[f64; 3]; 3],
) -> (Trajectory, Vec<usize>) {
    let cond = &task.conditions[0];
    let model = cond.model.clone();
    let start = model.site_positions(&cond.initial.q).unwrap();
    let seated = targets.map(Point3::from);
    let above = seated.map(|p| p + Vector3::new(0.0, 0.0, ABOVE));
    let damping: Vec<f64> = model.joints().map(|(_, j)| j.damping).collect();
    let mut q_target = cond.initial.q.clone();
    let mut contacts = Vec::new();
    let dt = task.dt();
    let traj = tasks::run_observed(
        world,
        &cond.initial,
        task.horizon,
        |t, x, u| {
            let time = t as f64 * dt;
            let goal: Vec<(usize, Point3<f64>)> = (0..3)
                .map(|s| {
                    let (a, b, f) = if time < REACHED {
                        (start[s], above[s], time / REACHED)
                    } else {
                        (above[s], seated[s], (time - SETTLED) / (LOWERED - SETTLED))
                    };
                    (s, a + (b - a) * f.clamp(0.0, 1.0))
                })
                .collect();
            ik(&model, &mut q_target, &goal);
            let m = model.mass_matrix(&x[..7]).unwrap();
            let acc = DVector::from_fn(7, |j, _| {
                OMEGA * OMEGA * (q_target[j] - x[j]) - 2.0 * OMEGA * x[7 + j]
            });
            u.copy_from_slice((m * acc).as_slice());
            for j in 0..7 {
                u[j] += damping[j] * x[7 + j];
            }
        },
        |_, w: &W| contacts.push(w.contact_count()),
    )
    .unwrap();
    (traj, contacts)
}

/// Distance of a site from its target in state row `t`.
fn tip_error(task: &Task, traj: &Trajectory, t: usize, s: usize) -> f64 {
    let r = task.layout().site(s);
    let p = Vector3::new(
        traj.x[(t, r.start)],
        traj.x[(t, r.start + 1)],
        traj.x[(t, r.start + 2)],
    );
    (p - Vector3::from(TARGETS[s])).norm()
}

fn scripted_insertion<E: Engine>(engine: &E) {
    let task = task();
    let mut world = engine.build(task.conditions[0].model.scene()).unwrap();
    let (traj, contacts) = drive(&mut world, &task, TARGETS);
    let last = task.horizon - 1;
    let errors = [TIP_LEFT, TIP_RIGHT, HOUSING_TOP].map(|s| tip_error(&task, &traj, last, s));
    let metric = task.episode_metric(traj.x.as_ref()).unwrap();
    let first_contact = contacts.iter().position(|&c| c > 0);
    println!(
        "{}: scripted insertion, final errors (left tip, right tip, housing top) {:.2e} {:.2e} {:.2e} m, \
         metric {metric:.2e} m, first contact at step {first_contact:?}, {} contacts at the end",
        engine.name(),
        errors[0],
        errors[1],
        errors[2],
        contacts[last]
    );
    assert_eq!(metric, errors[0].max(errors[1]));
    assert!(task.solved(metric), "{}: {metric}", engine.name());
    // The prongs are in their slots: below the face, inside the slot's cross-section.
    let l = task.layout();
    for s in [TIP_LEFT, TIP_RIGHT] {
        let r = l.site(s);
        let (x, y, z) = (
            traj.x[(last, r.start)],
            traj.x[(last, r.start + 1)],
            traj.x[(last, r.start + 2)],
        );
        assert!(
            z < SOCKET_TOP - 0.011,
            "{}: tip {s} at z {z}",
            engine.name()
        );
        assert!(x.abs() < plug::SLOT_HALF[0], "tip {s} x {x}");
        assert!(
            (y - TARGETS[s][1]).abs() < plug::SLOT_HALF[1],
            "tip {s} y {y}"
        );
    }
    // Nothing touches before the descent; at the end the housing rests on the face.
    let settled = (SETTLED / task.dt()) as usize;
    assert!(contacts[..settled].iter().all(|&c| c == 0));
    assert!(contacts[last] > 0, "seated on the face");
}

fn misaligned_push<E: Engine>(engine: &E) {
    let task = task();
    let mut world = engine.build(task.conditions[0].model.scene()).unwrap();
    let l = task.layout();
    // Every point 4 mm sideways along y (each prong's near face lands 1 mm beside its slot),
    // or 3 mm along x (each prong overhangs its slot's far edge by 1 mm).
    for (dx, dy) in [(0.0, 0.004), (0.003, 0.0)] {
        let shifted = TARGETS.map(|p| [p[0] + dx, p[1] + dy, p[2]]);
        let (traj, contacts) = drive(&mut world, &task, shifted);
        let lowest = (0..task.horizon)
            .flat_map(|t| [TIP_LEFT, TIP_RIGHT].map(|s| traj.x[(t, l.site(s).start + 2)]))
            .fold(f64::INFINITY, f64::min);
        let metric = task.episode_metric(traj.x.as_ref()).unwrap();
        println!(
            "{}: push shifted by ({dx}, {dy}), lowest tip {:.2e} m above the face, final metric \
             {metric:.4} m, {} contacts at the end",
            engine.name(),
            lowest - SOCKET_TOP,
            contacts[task.horizon - 1]
        );
        assert!(
            lowest > SOCKET_TOP - 5e-4,
            "{}: a tip reached {lowest} (face at {SOCKET_TOP})",
            engine.name()
        );
        assert!(
            contacts[task.horizon - 1] > 0,
            "the prongs rest on the face"
        );
        assert!(!task.solved(metric) && metric > 0.015, "{metric}");
    }
}

fn repeats_are_bit_identical<E: Engine>(engine: &E) {
    let task = task();
    assert_repeats_bit_identical(engine, &task, |w| drive(w, &task, TARGETS).0);
}

// ---------------------------------------------------------------------------------------------
// The task: layout, sites, controller, costs, metric, conditions
// ---------------------------------------------------------------------------------------------

#[test]
fn dimensions_and_layout_follow_the_specification() {
    let task = task();
    assert_eq!(
        (task.dx(), task.du(), task.horizon, task.conditions.len()),
        (32, 7, 100, 1)
    );
    assert!((task.dt() - 0.05).abs() < 1e-15);
    let scene = task.conditions[0].model.scene();
    assert!((scene.timestep - 0.002).abs() < 1e-15);
    assert_eq!(scene.gravity, Vector3::zeros());
    let l = task.layout();
    assert_eq!((l.q(), l.qd()), (0..7, 7..14));
    assert_eq!(
        (l.site(TIP_LEFT), l.site(TIP_RIGHT), l.site(HOUSING_TOP)),
        (14..17, 17..20, 20..23)
    );
    assert_eq!(l.site_velocity(0), 23..26);
    let x0 = task.initial_state(0).unwrap();
    assert_eq!(&x0[..7], &plug::INITIAL_ARM);
    assert!(x0[7..14].iter().all(|&v| v == 0.0));
    let names: Vec<&str> = scene.sites.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["prong_tip_left", "prong_tip_right", "housing_top"]);
    assert_eq!(scene.contact.friction, Some(0.3));
    assert_eq!(scene.contact.restitution, 0.0);
    assert!(scene
        .actuators
        .iter()
        .all(|a| a.ctrl_range == Some((-100.0, 100.0))));
    let mjcf = physics::mjcf::to_mjcf(scene, physics::mjcf::MjcfIntegrator::Rk4).unwrap();
    assert!(mjcf.contains("r_forearm_roll_joint") && mjcf.contains("prong_tip_left"));
    // The four offset conditions move only the base.
    let four = plug::task(&PlugConfig {
        conditions: PlugConditions::Offsets,
        ..PlugConfig::default()
    })
    .unwrap();
    assert_eq!(four.conditions.len(), 4);
    for (c, off) in BASE_OFFSETS.iter().enumerate() {
        let xc = four.initial_state(c).unwrap();
        for s in 0..3 {
            for (k, i) in l.site(s).enumerate() {
                assert!((xc[i] - x0[i] - off[k]).abs() < 1e-12);
            }
        }
    }
}

/// The socket's slots: 1 mm of clearance on every side of a prong, 20 mm deep; the boxes tile
/// the 0.08 × 0.08 × 0.04 block minus the two slots (volumes add up).
#[test]
fn the_socket_leaves_two_slots_with_a_millimetre_of_clearance() {
    let boxes = plug::socket_boxes();
    let volume: f64 = boxes.iter().map(|(_, h)| 8.0 * h[0] * h[1] * h[2]).sum();
    let slot = 2.0 * plug::SLOT_HALF[0] * 2.0 * plug::SLOT_HALF[1] * plug::SLOT_DEPTH;
    let block = 0.08 * 0.08 * 0.04;
    assert!((volume - (block - 2.0 * slot)).abs() < 1e-12, "{volume}");
    for (p, half) in [(0, 0), (1, 1)].map(|(a, b)| (plug::SLOT_HALF[a], plug::PRONG_HALF[b])) {
        assert!((p - half - 0.001).abs() < 1e-12);
    }
    // A point at a slot's centre line lies in no box; a point beside it lies in one.
    let inside = |q: [f64; 3]| {
        boxes
            .iter()
            .filter(|(c, h)| (0..3).all(|k| (q[k] - c[k]).abs() < h[k]))
            .count()
    };
    for s in [TIP_LEFT, TIP_RIGHT] {
        let y = TARGETS[s][1];
        assert_eq!(inside([0.0, y, -0.41]), 0);
        assert_eq!(inside([0.0, y, -0.425]), 1, "the slot bottom");
        assert_eq!(inside([0.0, y + 0.003, -0.41]), 1);
        assert_eq!(inside([0.005, y, -0.41]), 1);
    }
    assert_eq!(inside([0.0, 0.30, -0.41]), 1, "between the slots");
}

#[test]
fn initial_sites_are_about_half_a_metre_from_their_targets() {
    let task = task();
    let cond = &task.conditions[0];
    let l = task.layout();
    let x0 = task.initial_state(0).unwrap();
    // The sites sit on the tool frame, (0.18, 0, 0) beyond the palm.
    let tool = cond
        .model
        .scene()
        .body_index("r_gripper_tool_frame")
        .unwrap();
    let mut poses = Vec::new();
    cond.model.body_poses(&cond.initial.q, &mut poses).unwrap();
    let local = [
        [0.0, 0.00635, -0.076],
        [0.0, -0.00635, -0.076],
        [0.0, 0.0, -0.01],
    ];
    for (s, p) in local.iter().enumerate() {
        let want = poses[tool] * Point3::from(*p);
        for (k, i) in l.site(s).enumerate() {
            assert!((x0[i] - want[k]).abs() < 1e-12);
        }
        assert!(l.site_velocity(s).all(|i| x0[i] == 0.0));
    }
    let palm = cond
        .model
        .scene()
        .body_index("r_gripper_palm_link")
        .unwrap();
    let offset = poses[palm].inverse() * poses[tool];
    assert!((offset.translation.vector - Vector3::new(0.18, 0.0, 0.0)).norm() < 1e-12);
    for s in [TIP_LEFT, TIP_RIGHT] {
        let p = Vector3::from_row_slice(&x0[l.site(s)]);
        let d = (p - Vector3::from(TARGETS[s])).norm();
        println!("tip {s}: {d:.4} m from its target");
        assert!((0.45..0.6).contains(&d), "{d}");
    }
    // Prongs point roughly down: the tool's z axis is within 20° of world up.
    let up = poses[tool].rotation * Vector3::z();
    assert!(up.z > 20f64.to_radians().cos(), "{up}");
    // x₀'s metric is the worse tip's distance: not inserted.
    let m = task.metric(&x0).unwrap();
    assert!(m > 0.45 && !task.solved(m));
}

#[test]
fn initial_controller_follows_the_real_pr2_settings() {
    assert_real_pr2_controller(&task(), 7);
}

#[test]
fn cost_terms_evaluate_as_specified() {
    let task = task();
    let model = task.conditions[0].model.clone();
    let l = task.layout();
    let q = [0.2, 0.3, -1.2, -1.5, 1.0, -0.4, 0.5];
    let x = state_at(&model, &q);
    let u = [3.0, -2.0, 1.0, 0.5, -0.25, 0.1, 0.2];
    let (t_len, dx) = (task.horizon, task.dx());
    let xs = Mat::from_fn(t_len, dx, |_, j| x[j]);
    let us = Mat::from_fn(t_len, 7, |_, i| u[i]);
    let cost = &task.conditions[0].cost;
    let d = cost.eval(xs.as_ref(), us.as_ref()).unwrap();
    let e2: f64 = (0..3)
        .map(|s| {
            (Vector3::from_row_slice(&x[l.site(s)]) - Vector3::from(TARGETS[s])).norm_squared()
        })
        .sum();
    let torque: f64 = (0..7)
        .map(|i| 0.5 * 1e-3 / PR2_GAINS[i] * u[i] * u[i])
        .sum();
    let step = 0.5 * 10.0 * e2 + 0.1 * (1e-5 + e2).sqrt();
    // The final term's root keeps its floor √γ where the final-only ramp zeroes its weights.
    let last = |t: usize| (1e-5 + if t == 99 { 100.0 * e2 } else { 0.0 }).sqrt();
    for t in [0, 50, 98, 99] {
        let want = torque + step + last(t);
        assert!(
            (d.l()[t] - want).abs() < 1e-12 * want,
            "t {t}: {} vs {want}",
            d.l()[t]
        );
    }
    // The point terms reach the joint angles through the site Jacobians: lx[q] is the gradient
    // of the cost of the kinematically consistent state (central differences in q), nothing
    // sits on the site entries.
    let eps = 1e-6;
    for t in [50, 99] {
        for j in 0..7 {
            let at = |h: f64| {
                let mut qh = q;
                qh[j] += h;
                let xh = state_at(&model, &qh);
                let xs = Mat::from_fn(t_len, dx, |_, k| xh[k]);
                cost.eval(xs.as_ref(), us.as_ref()).unwrap().l()[t]
            };
            let fd = (at(eps) - at(-eps)) / (2.0 * eps);
            assert!(
                (fd - d.lx(t)[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "t {t} q{j}: {fd} vs {}",
                d.lx(t)[j]
            );
        }
        assert!((7..dx).all(|j| d.lx(t)[j] == 0.0));
    }
    assert!((0..7).all(|i| (d.lu(0)[i] - 1e-3 / PR2_GAINS[i] * u[i]).abs() < 1e-15));
    // Seated exactly (the targets as the state's sites), only the torque and the root floors
    // remain.
    let mut seated = x.clone();
    for s in 0..3 {
        seated[l.site(s)].copy_from_slice(&TARGETS[s]);
    }
    let xs = Mat::from_fn(t_len, dx, |_, j| seated[j]);
    let d = cost.eval(xs.as_ref(), us.as_ref()).unwrap();
    let floor = 1.1 * 1e-5f64.sqrt();
    assert!((d.l()[0] - torque - floor).abs() < 1e-15);
    assert!((d.l()[99] - torque - floor).abs() < 1e-15);
    assert_eq!(task.metric(&seated).unwrap(), 0.0);
    assert!(task.solved(task.metric(&seated).unwrap()));
    let mut off = seated;
    off[l.site(TIP_RIGHT).start + 2] += 1.01 * SEATED_WITHIN;
    assert!(!task.solved(task.metric(&off).unwrap()));
}

#[test]
fn sampled_costs_and_metrics_evaluate() {
    let task = task();
    let policy = task.init_policy(0).unwrap();
    let engine = physics_ode::OdeEngine::default();
    let samples = tasks::sample_some(&engine, &task, &[0], &[policy], 2, 5).unwrap();
    let derivs = task.cost_derivatives(0, &samples[0]).unwrap();
    assert!(derivs
        .iter()
        .all(|d| d.l().iter().all(|v| v.is_finite() && *v > 0.0)));
    // The initial controller holds the start pose: the tips stay half a metre away.
    let m = task.final_metrics(&samples[0]).unwrap();
    assert!(m.iter().all(|&v| v > 0.4 && !task.solved(v)), "{m:?}");
}
