//! The door task (docs/tasks.md §3) in the model and on both engines: the joint-space
//! mass matrix against MuJoCo's `M(x₀)` ([MJ]) in the model and probed in each engine's world,
//! the door resting shut against its closed limit, site positions, a PD-driven sequence that
//! drops the hook into the handle gap and pulls the door open past −0.5 rad (the contact
//! sequence whose outcome is checked), bit-identical repeats, and the task's costs, controller
//! and metrics.
//!
//! Physics of the checks: with zero gravity and zero torque nothing moves (the arm starts clear
//! of the door); the hinge starts at its upper (closed) limit, so a door swinging shut stops
//! there; the door can only turn while an arm geom presses on the handle or slab (frictionless
//! contacts), so the hinge stays exactly at 0 until the first contact.

use crate::support::{assert_repeats_bit_identical, state_at};
use cost::CostFunction;
use faer::Mat;
use nalgebra::Point3;
use physics::conformance::inertia_error;
use physics::{Engine, World};
use tasks::door::opening::{door_frame, ScriptedOpening, PULL};
use tasks::door::{self, DoorConfig, ABOVE_HANDLE, HANDLE, HINGE, HOOK_BOTTOM, HOOK_TOP};
use tasks::InitLayout;
use tasks::{Task, Trajectory};

macro_rules! on_engine {
    ($name:ident, $engine:expr) => {
        mod $name {
            #[test]
            fn probed_mass_matrix_is_the_models() {
                super::probed_mass_matrix(&$engine);
            }

            #[test]
            fn zero_torque_rest_keeps_the_door_shut() {
                super::zero_torque_rest(&$engine);
            }

            #[test]
            fn a_door_swinging_shut_stops_at_its_closed_limit() {
                super::closing_door_stops_at_the_limit(&$engine);
            }

            #[test]
            fn the_hook_catches_the_handle_and_pulls_the_door_open() {
                super::scripted_opening(&$engine);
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
    door::task(&DoorConfig::default()).unwrap()
}

/// MuJoCo's `M(x₀)` of condition 0 (docs/tasks.md §3.1, order pan, lift, roll, elbow, wrist flex,
/// wrist roll, hinge).
const M_MJ: [[f64; 7]; 7] = [
    [3.1186, 0.0627, -0.3142, -0.0358, -0.0043, 0.0077, 0.0],
    [0.0627, 1.9057, -0.3937, 0.3531, 0.0543, 0.0036, 0.0],
    [-0.3142, -0.3937, 0.2647, -0.1214, -0.0257, -0.0023, 0.0],
    [-0.0358, 0.3531, -0.1214, 0.1847, 0.0271, 0.0017, 0.0],
    [-0.0043, 0.0543, -0.0257, 0.0271, 0.0535, 0.0005, 0.0],
    [0.0077, 0.0036, -0.0023, 0.0017, 0.0005, 0.0424, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 16.6712],
];

#[test]
fn mass_matrix_matches_mujoco() {
    let task = task();
    let cond = &task.conditions[0];
    let m = cond.model.mass_matrix(&cond.initial.q).unwrap();
    let scale = 16.6712;
    let mut worst: f64 = 0.0;
    for i in 0..7 {
        for j in 0..7 {
            let e = (m[(i, j)] - M_MJ[i][j]).abs();
            worst = worst.max(e / scale);
            // The [MJ] values are rounded to 1e-4: half a unit of rounding plus the
            // transcribed inertias' own rounding.
            assert!(
                e <= 1e-4 * scale,
                "M[{i},{j}] = {} vs [MJ] {}",
                m[(i, j)],
                M_MJ[i][j]
            );
        }
        let d = (m[(i, i)] - M_MJ[i][i]).abs() / M_MJ[i][i];
        assert!(
            d <= 0.02,
            "M[{i},{i}] = {} vs [MJ] {} ({d:.1e})",
            m[(i, i)],
            M_MJ[i][i]
        );
    }
    println!("door M(x0) against [MJ]: max |ΔM| / max |M| = {worst:.1e}\n{m:.5}");
    // The other conditions only move the base: the same matrix.
    for c in &task.conditions[1..] {
        let mc = c.model.mass_matrix(&c.initial.q).unwrap();
        assert!((mc - &m).abs().max() < 1e-12);
    }
}

/// The engine's probed `M + A + h C` (docs/engines.md §3.1) at `x₀` and at a bent
/// configuration, against the model's. The probe pushes every joint negative (scale < 0): the
/// hinge starts at its upper limit, which a positive push would hit.
fn probed_mass_matrix<E: Engine>(engine: &E) {
    let mut scene = door::scene(door::TRAINING_OFFSETS[0], 1);
    scene.actuators.clear();
    physics::conformance::motors(&mut scene);
    let mut world = engine.build(&scene).unwrap();
    let configs = [
        door::initial_state().q,
        vec![-0.6, 0.3, -1.0, -1.2, -0.8, 0.02, -0.3],
    ];
    let worst = inertia_error(&mut world, &configs, -1e-4, true).unwrap();
    println!(
        "{}: door probed mass matrix, max relative error {worst:.1e}",
        engine.name()
    );
    assert!(worst <= 1e-6, "{}: {worst:e}", engine.name());
}

#[test]
fn initial_sites_match_mujoco_and_follow_the_base() {
    let task = task();
    let l = task.layout();
    let x0 = task.initial_state(0).unwrap();
    // docs/tasks.md §3.2 (MuJoCo), condition 0.
    let want = [
        (HOOK_TOP, [1.1484, 0.0706, 0.4776]),
        (HOOK_BOTTOM, [1.2022, 0.0920, 0.3392]),
        (ABOVE_HANDLE, [0.6785, 0.5156, 0.3000]),
        (HANDLE, [0.6785, 0.5156, 0.1500]),
    ];
    for (s, p) in want {
        for (k, i) in l.site(s).enumerate() {
            assert!(
                (x0[i] - p[k]).abs() < 1e-4,
                "site {s}[{k}] = {} vs [MJ] {}",
                x0[i],
                p[k]
            );
        }
        assert!(l.site_velocity(s).all(|i| x0[i] == 0.0));
    }
    // The hook tip starts ≈ 0.68 m from the above-handle point.
    let d = (0..3)
        .map(|k| x0[l.site(HOOK_BOTTOM).start + k] - x0[l.site(ABOVE_HANDLE).start + k])
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    assert!((d - 0.68).abs() < 0.01, "{d}");
    for (c, off) in door::TRAINING_OFFSETS.iter().enumerate() {
        let xc = task.initial_state(c).unwrap();
        for s in [HOOK_TOP, HOOK_BOTTOM] {
            for (k, i) in l.site(s).enumerate() {
                assert!((xc[i] - x0[i] - off[k]).abs() < 1e-12);
            }
        }
        for i in l.site(ABOVE_HANDLE).start..l.site(HANDLE).end {
            assert_eq!(xc[i], x0[i]);
        }
    }
}

fn zero_torque_rest<E: Engine>(engine: &E) {
    let task = task();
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
        // The world's reset state and sites are the model's x₀.
        let x0 = task.initial_state(c).unwrap();
        let xc = traj.x.row(0);
        assert!((0..task.dx()).all(|j| (xc[j] - x0[j]).abs() < 1e-12));
        let worst = (0..task.horizon)
            .flat_map(|t| (0..task.dx()).map(move |j| (t, j)))
            .map(|(t, j)| (traj.x[(t, j)] - xc[j]).abs())
            .fold(0.0f64, f64::max);
        println!(
            "{}: zero torque, worst state change {worst:.1e}",
            engine.name()
        );
        assert!(worst < 1e-9, "{}: {worst:e}", engine.name());
        assert_eq!(contacts, 0);
        let hinge = traj.x[(task.horizon - 1, HINGE)];
        assert!(hinge.abs() < 1e-12, "the door stays shut: {hinge}");
    }
}

/// A door swinging shut at 1 rad/s stops at its closed limit. Bullet's limit row ends the step
/// exactly on the bound; ODE's hinge stop throws the door back open at about 16 % of its impact
/// speed (apparently the stop's error correction of the overshoot, which acts on the velocity).
fn closing_door_stops_at_the_limit<E: Engine>(engine: &E) {
    let task = task();
    let cond = &task.conditions[0];
    let mut world = engine.build(cond.model.scene()).unwrap();
    let mut state = cond.initial.clone();
    state.q[HINGE] = -0.05;
    state.qd[HINGE] = 1.0;
    world.reset(&state).unwrap();
    let (mut most_closed, mut rebound) = (f64::NEG_INFINITY, 0.0f64);
    for _ in 0..20 {
        world.step(&[0.0; 6]).unwrap();
        let s = world.joint_state();
        most_closed = most_closed.max(s.q[HINGE]);
        rebound = rebound.max(-s.qd[HINGE]);
    }
    println!(
        "{}: door swinging shut at 1 rad/s: furthest {most_closed:.2e} rad, rebound {rebound:.3} rad/s",
        engine.name()
    );
    assert!(most_closed < 5e-3, "{}: {most_closed}", engine.name());
    assert!(rebound < 0.2, "{}: rebound {rebound}", engine.name());
}

// ---------------------------------------------------------------------------------------------
// The PD-driven opening
// ---------------------------------------------------------------------------------------------

/// Drives condition 0 for one episode with the scripted opening
/// ([`door::opening::ScriptedOpening`]). Returns the trajectory and the contact count after
/// every step.
fn drive<W: World + ?Sized>(world: &mut W, task: &Task) -> (Trajectory, Vec<usize>) {
    let cond = &task.conditions[0];
    let mut script = ScriptedOpening::new(cond.model.clone(), &cond.initial).unwrap();
    let mut contacts = Vec::new();
    let traj = tasks::run_observed(
        world,
        &cond.initial,
        task.horizon,
        |t, x, u| script.control(t, &x[..7], &x[7..14], u).unwrap(),
        |_, w: &W| contacts.push(w.contact_count()),
    )
    .unwrap();
    (traj, contacts)
}

fn scripted_opening<E: Engine>(engine: &E) {
    let task = task();
    let model = task.conditions[0].model.clone();
    let mut world = engine.build(model.scene()).unwrap();
    let (traj, contacts) = drive(&mut world, &task);
    let min = task.episode_metric(traj.x.as_ref()).unwrap();
    let first_contact = contacts.iter().position(|&c| c > 0).unwrap();
    let first_motion = (0..task.horizon)
        .find(|&t| traj.x[(t, HINGE)] < -1e-9)
        .unwrap();
    let opened_at = (0..task.horizon)
        .find(|&t| task.solved(traj.x[(t, HINGE)]))
        .unwrap_or(task.horizon);
    println!(
        "{}: scripted opening, min hinge angle {min:.3} rad, first contact at step {first_contact}, \
         door moves from step {first_motion}, −0.5 rad at step {opened_at}, {} contacts in all",
        engine.name(),
        contacts.iter().sum::<usize>()
    );
    assert!(task.solved(min), "{}: min hinge angle {min}", engine.name());
    assert!(
        first_motion >= first_contact,
        "the door moves only once touched"
    );
    // When the pull starts the hook bottom hangs in the gap, below the bar.
    let t_pull = (PULL / task.dt()).round() as usize;
    let l = task.layout();
    let row: Vec<f64> = (0..task.dx()).map(|j| traj.x[(t_pull, j)]).collect();
    let hook = door_frame(&model, &row[..7]).unwrap().inverse()
        * Point3::from_slice(&row[l.site(HOOK_BOTTOM)]);
    println!(
        "{}: hook bottom in the door frame at the pull: {hook:.3}",
        engine.name()
    );
    assert!((0.25..0.40).contains(&hook.x) && (-0.105..-0.02).contains(&hook.y));
    assert!(hook.z < -0.07, "below the bar: {}", hook.z);
    // The world's sites stay on the model's kinematics at the reported angles.
    let mut drift: f64 = 0.0;
    for t in 0..task.horizon {
        let q: Vec<f64> = (0..7).map(|j| traj.x[(t, j)]).collect();
        for (s, p) in model.site_positions(&q).unwrap().iter().enumerate() {
            for (k, i) in l.site(s).enumerate() {
                drift = drift.max((traj.x[(t, i)] - p[k]).abs());
            }
        }
    }
    println!(
        "{}: site drift from the model's kinematics {drift:.1e} m",
        engine.name()
    );
    assert!(drift < 1e-3, "{drift}");
}

#[test]
fn the_scripted_opening_rejects_what_is_not_a_door() {
    let task = task();
    let cond = &task.conditions[0];
    let reacher = tasks::reacher::task(&tasks::reacher::ReacherConfig::default()).unwrap();
    let other = &reacher.conditions[0];
    assert!(ScriptedOpening::new(other.model.clone(), &other.initial).is_err());
    let mut short = cond.initial.clone();
    short.q.pop();
    assert!(ScriptedOpening::new(cond.model.clone(), &short).is_err());
    let script = ScriptedOpening::new(cond.model.clone(), &cond.initial).unwrap();
    for margin in [0.0, f64::NAN, f64::INFINITY] {
        assert!(
            script.clone().with_joint_margin(margin).is_err(),
            "{margin}"
        );
    }
    let mut script = script.with_joint_margin(0.1).unwrap();
    let (q, qd) = (&cond.initial.q, &cond.initial.qd);
    assert!(script.control(0, &q[..6], qd, &mut [0.0; 6]).is_err());
    assert!(script.control(0, q, qd, &mut [0.0; 7]).is_err());
    // At the start the target is where the hook is: no torque. Half-way to the gap (0.4 s)
    // the arm is pulled towards it.
    let mut u = [1.0; 6];
    script.control(0, q, qd, &mut u).unwrap();
    assert!(u.iter().all(|&v| v.abs() < 1e-9), "{u:?}");
    script.control(8, q, qd, &mut u).unwrap();
    assert!(
        u.iter().all(|v| v.is_finite()) && u.iter().any(|&v| v.abs() > 1.0),
        "{u:?}"
    );
}

/// A wider joint margin keeps the script's joint targets (hence, with the PD's small
/// overshoot, the joints) clear of the limits; the yardstick's hook sequence uses 0.1 rad.
#[test]
fn a_joint_margin_keeps_the_script_clear_of_the_limits() {
    let task = task();
    let cond = &task.conditions[0];
    let model = cond.model.clone();
    let ranges: Vec<(f64, f64)> = model.joints().map(|(_, j)| j.range.unwrap()).collect();
    let engine = physics_ode::OdeEngine::default();
    let closest = |margin: f64| {
        let mut script = ScriptedOpening::new(model.clone(), &cond.initial)
            .unwrap()
            .with_joint_margin(margin)
            .unwrap();
        let mut world = engine.build(model.scene()).unwrap();
        let mut closest = f64::INFINITY;
        tasks::run_observed(
            &mut world,
            &cond.initial,
            20,
            |t, x, u| script.control(t, &x[..7], &x[7..14], u).unwrap(),
            |_, w: &physics_ode::OdeWorld| {
                let q = &w.joint_state().q;
                for j in 0..5 {
                    closest = closest.min(q[j] - ranges[j].0).min(ranges[j].1 - q[j]);
                }
            },
        )
        .unwrap();
        closest
    };
    let (tight, wide) = (closest(door::opening::JOINT_MARGIN), closest(0.1));
    println!("reach phase, closest approach to a limit: margin 0.01 → {tight:.3}, 0.1 → {wide:.3}");
    assert!(
        tight < 0.05,
        "the default script reaches near the wrist-flex limit: {tight}"
    );
    assert!(wide > 0.05, "{wide}");
}

fn repeats_are_bit_identical<E: Engine>(engine: &E) {
    let task = task();
    assert_repeats_bit_identical(engine, &task, |w| drive(w, &task).0);
}

// ---------------------------------------------------------------------------------------------
// The task: layout, controller, costs, metrics, conditions
// ---------------------------------------------------------------------------------------------

#[test]
fn dimensions_and_layout_follow_the_specification() {
    let task = task();
    assert_eq!(
        (task.dx(), task.du(), task.horizon, task.conditions.len()),
        (38, 6, 100, 4)
    );
    assert!((task.dt() - 0.05).abs() < 1e-15);
    let l = task.layout();
    assert_eq!((l.q(), l.qd()), (0..7, 7..14));
    assert_eq!(
        (
            l.site(HOOK_TOP),
            l.site(HOOK_BOTTOM),
            l.site(ABOVE_HANDLE),
            l.site(HANDLE)
        ),
        (14..17, 17..20, 20..23, 23..26)
    );
    assert_eq!(l.site_velocity(0), 26..29);
    let x0 = task.initial_state(0).unwrap();
    assert_eq!(&x0[..7], &[0.0, 0.5, 0.0, -0.6, -0.2, 0.0, 0.0]);
    assert!(x0[7..14].iter().all(|&v| v == 0.0));
    // The scene is expressible as MuJoCo XML (the yardstick's input).
    let mjcf = physics::mjcf::to_mjcf(
        task.conditions[0].model.scene(),
        physics::mjcf::MjcfIntegrator::Rk4,
    )
    .unwrap();
    assert!(mjcf.contains("door_hinge") && mjcf.contains("link_bottom"));
    let names: Vec<&str> = task.conditions[0]
        .model
        .scene()
        .sites
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(names, ["link_top", "link_bottom", "above_handle", "handle"]);
}

#[test]
fn initial_controller_has_the_quoted_gains() {
    // docs/tasks.md §3.5: position gains ≈ −0.96 … −0.81, Σ₀ ≈ (9.6, 9.3, 8.7, 9.0, 7.4, 6.5),
    // Σ_{T−1} = 10·I.
    let pol = task().init_policy(0).unwrap();
    let sigma0 = [9.6, 9.3, 8.7, 9.0, 7.4, 6.5];
    for i in 0..6 {
        let k = pol.gain(0)[(i, i)];
        assert!((-0.97..=-0.80).contains(&k), "K[{i},{i}] = {k}");
        assert!(
            (pol.covar(0)[(i, i)] - sigma0[i]).abs() < 0.06,
            "Σ₀[{i}] = {}",
            pol.covar(0)[(i, i)]
        );
        assert!((pol.covar(99)[(i, i)] - 10.0).abs() < 1e-9);
        // Explicit layout: the velocity gains act on the arm velocities x[7..13].
        assert!(pol.gain(0)[(i, 7 + i)] < 0.0);
        assert_eq!(pol.gain(0)[(i, HINGE)], 0.0);
    }
    let cfg = DoorConfig {
        init_layout: InitLayout::Contiguous,
        ..DoorConfig::default()
    };
    let pol = door::task(&cfg).unwrap().init_policy(0).unwrap();
    // The reference's layout takes x[6..12] (hinge angle and five arm velocities).
    assert!(pol.gain(0)[(0, HINGE)] < 0.0);
    assert_eq!(pol.gain(0)[(0, 7)], 0.0);
}

#[test]
fn cost_terms_evaluate_as_specified() {
    let task = task();
    let model = task.conditions[0].model.clone();
    let l = task.layout();
    let mut q = door::initial_state().q;
    q[HINGE] = -0.3;
    let x = state_at(&model, &q);
    let u = [3.0, -2.0, 1.0, 0.5, -0.25, 0.1];
    let (t_len, dx) = (task.horizon, task.dx());
    let xs = Mat::from_fn(t_len, dx, |_, j| x[j]);
    let us = Mat::from_fn(t_len, 6, |_, i| u[i]);
    let d = task.conditions[0]
        .cost
        .eval(xs.as_ref(), us.as_ref())
        .unwrap();
    let site = |s: usize| nalgebra::Vector3::from_row_slice(&x[l.site(s)]);
    let sqrt_loss = |r2: f64| 0.5 * r2 + 0.1 * (1e-5 + r2).sqrt();
    let torque: f64 = (0..6)
        .map(|i| 0.5 * 5e-5 / door::PR2_GAINS[i] * u[i] * u[i])
        .sum();
    let early = (site(HOOK_BOTTOM) - site(ABOVE_HANDLE)).norm_squared();
    let late = (site(HOOK_TOP) - site(ABOVE_HANDLE)).norm_squared()
        + (site(HOOK_BOTTOM) - site(HANDLE)).norm_squared();
    for t in [0, 24, 25, 99] {
        let r = ((t + 1) as f64 / 100.0).powi(2);
        let hinge = 0.5 * r * (-0.3f64 + 1.0).powi(2);
        let wp = if t < 25 {
            sqrt_loss(early)
        } else {
            sqrt_loss(late)
        };
        let want = 0.1 * torque + 5.0 * hinge + wp;
        assert!(
            (d.l()[t] - want).abs() < 1e-12 * want,
            "t {t}: {} vs {want}",
            d.l()[t]
        );
    }
    // The waypoint term's derivatives sit on the site entries of the state, the hinge term's
    // on the hinge angle, the torque term's on u.
    assert!((0..6).all(|j| d.lx(30)[j] == 0.0));
    assert!(d.lx(30)[HINGE] > 0.0, "opening lowers the cost");
    assert!(d.lx(30)[l.site(HOOK_TOP).start] != 0.0);
    assert_eq!(
        d.lx(10)[l.site(HOOK_TOP).start],
        0.0,
        "the hook top enters at t = 25"
    );
    assert!(d.lu(0)[0] > 0.0);
}

#[test]
fn sampled_costs_and_metrics_evaluate() {
    let task = task();
    let policies: Vec<_> = [0, 3].map(|c| task.init_policy(c).unwrap()).into();
    let engine = physics_ode::OdeEngine::default();
    let samples = tasks::sample_some(&engine, &task, &[0, 3], &policies, 2, 5).unwrap();
    for (k, s) in samples.iter().enumerate() {
        let c = [0, 3][k];
        let derivs = task.cost_derivatives(c, s).unwrap();
        assert_eq!(derivs.len(), 2);
        assert!(derivs
            .iter()
            .all(|d| d.l().iter().all(|v| v.is_finite() && *v > 0.0)));
        // The initial controller holds the start pose: the door stays shut.
        let min = task.final_metrics(s).unwrap();
        assert_eq!(min.len(), 2);
        assert!(
            min.iter().all(|&m| m.abs() < 1e-12 && !task.solved(m)),
            "{min:?}"
        );
    }
    assert!(task.solved(-0.5001) && !task.solved(-0.4999));
    assert!(task.episode_metric(Mat::zeros(3, 6).as_ref()).is_err());
    assert!(task.episode_metric(Mat::zeros(0, 38).as_ref()).is_err());
    // The metric of a one-state episode is its hinge angle: 0 at the start, shut.
    let x0 = task.initial_state(0).unwrap();
    assert_eq!(task.metric(&x0).unwrap(), x0[HINGE]);
    assert_eq!(x0[HINGE], 0.0);
}

#[test]
fn test_positions_are_seeded_draws_inside_the_training_square() {
    let cfg = DoorConfig::default();
    let a = door::test_offsets(100, cfg.test_seed);
    assert_eq!(a, door::test_offsets(100, cfg.test_seed));
    assert_ne!(a, door::test_offsets(100, cfg.test_seed + 1));
    assert!(a
        .iter()
        .all(|o| (0.0..0.1).contains(&o[0]) && (0.0..0.1).contains(&o[1]) && o[2] == 0.0));
    let mean = a.iter().map(|o| o[0] + o[1]).sum::<f64>() / 200.0;
    assert!((mean - 0.05).abs() < 0.01, "{mean}");
    let test = door::test_task(&cfg, 100).unwrap();
    assert_eq!(test.conditions.len(), 100);
    let l = test.layout();
    let x = test.initial_state(7).unwrap();
    let x0 = task().initial_state(0).unwrap();
    for (k, i) in l.site(HOOK_TOP).enumerate() {
        assert!((x[i] - x0[i] - a[7][k]).abs() < 1e-12);
    }
}
