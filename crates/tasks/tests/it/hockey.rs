//! The hockey task (docs/tasks.md §4) in the model and on both engines: the pre-strike pose's
//! geometry, the probed joint-space mass matrix against the model's, zero-torque rest, a
//! scripted strike that sends the puck into the goal, the sliding puck's friction,
//! bit-identical repeats, and the task's layout, controller, costs and metric.
//!
//! Physics of the checks: the arm and stick are gravity-compensated, so with zero torque the
//! arm stays where it is; the puck starts resting on the floor at the contact margin, so it
//! stays too; after the strike the puck slides on the floor with μ = 0.15 and decelerates by
//! `μ g` until it stops or meets a wall.

use crate::support::{assert_real_pr2_controller, assert_repeats_bit_identical, state_at};
use cost::CostFunction;
use faer::Mat;
use nalgebra::{DVector, Vector3};
use physics::conformance::inertia_error;
use physics::puck::HOCKEY_PUCK;
use physics::{Engine, World};
use tasks::hockey::{
    self, HockeyConfig, GOAL_OFFSETS, GOAL_TARGET, HEEL, NQ, PUCK_CENTRE, PUCK_JOINT, Q_STRIKE,
    SHAFT_TOP, TOE,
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
            fn a_scripted_strike_scores() {
                super::scripted_strike(&$engine);
            }

            #[test]
            fn the_sliding_puck_decelerates_by_its_friction() {
                super::sliding_puck(&$engine);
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
    hockey::task(&HockeyConfig::default()).unwrap()
}

/// The engine's probed `M + A + h C` (docs/engines.md §3.1) at x₀ and at the strike pose (the
/// puck's joints included), against the model's.
fn probed_mass_matrix<E: Engine>(engine: &E) {
    // Without gravity and floor: the probe pushes every joint, the puck's included, freely.
    let mut scene = hockey::scene(0.0, 1);
    scene.gravity = Vector3::zeros();
    scene.static_geoms.clear();
    scene.actuators.clear();
    physics::conformance::motors(&mut scene);
    let mut world = engine.build(&scene).unwrap();
    let configs = [
        hockey::initial_state(false).q,
        hockey::initial_state(true).q,
    ];
    let worst = inertia_error(&mut world, &configs, 1e-4, true).unwrap();
    println!(
        "{}: hockey probed mass matrix, max relative error {worst:.1e}",
        engine.name()
    );
    assert!(worst <= 1e-6, "{}: {worst:e}", engine.name());
}

fn zero_torque_rest<E: Engine>(engine: &E) {
    let task = task();
    let cond = &task.conditions[0];
    let mut world = engine.build(cond.model.scene()).unwrap();
    let traj = tasks::run(&mut world, &cond.initial, task.horizon, |_, _, u| {
        u.fill(0.0)
    })
    .unwrap();
    let x0 = task.initial_state(0).unwrap();
    let l = task.layout();
    let arm = (0..task.horizon)
        .flat_map(|t| (0..7).chain(NQ..NQ + 7).map(move |j| (t, j)))
        .map(|(t, j)| (traj.x[(t, j)] - x0[j]).abs())
        .fold(0.0f64, f64::max);
    // The puck: at most a sag into the soft contact in z, nothing in the plane.
    let puck_z = (0..task.horizon)
        .map(|t| (traj.x[(t, PUCK_JOINT)]).abs())
        .fold(0.0f64, f64::max);
    let puck_xy = (0..task.horizon)
        .flat_map(|t| [1, 2, 3].map(|k| traj.x[(t, PUCK_JOINT + k)].abs()))
        .fold(0.0f64, f64::max);
    let last = task.horizon - 1;
    let centre_z = traj.x[(last, l.site(PUCK_CENTRE).start + 2)];
    println!(
        "{}: zero torque, worst arm change {arm:.1e}, puck z {puck_z:.1e} m, in-plane {puck_xy:.1e}, \
         final centre z {centre_z:.5} m",
        engine.name()
    );
    assert!(arm < 1e-9, "{}: {arm:e}", engine.name());
    assert!(puck_z < 1e-3, "{}: puck z moved {puck_z}", engine.name());
    assert!(puck_xy < 1e-9, "{}: {puck_xy:e}", engine.name());
    // Resting on the floor: the bottom within a millimetre of the floor plus the margin.
    let rest = hockey::FLOOR_Z + HOCKEY_PUCK.half_height + cond.model.scene().contact.margin;
    assert!((centre_z - rest).abs() < 1e-3, "{centre_z} vs {rest}");
}

// ---------------------------------------------------------------------------------------------
// The pre-strike pose
// ---------------------------------------------------------------------------------------------

#[test]
fn the_strike_pose_holds_the_blade_behind_the_puck_just_above_the_floor() {
    let task = task();
    let model = &task.conditions[0].model;
    let [heel, toe, top] = hockey::strike_points(model).unwrap();
    println!("at q_strike: heel {heel:?}, toe {toe:?}, shaft top {top:?}");
    let near = |p: Vector3<f64>, want: [f64; 3]| (p - Vector3::from(want)).norm();
    assert!(near(heel, [0.55, -0.30, -0.86]) < 0.005, "heel {heel}");
    assert!(near(toe, [0.75, -0.30, -0.86]) < 0.005, "toe {toe}");
    // Shaft vertical: its top straight above the heel, 0.8 m up.
    assert!(near(top - heel, [0.0, 0.0, 0.8]) < 0.005, "{}", top - heel);
    let tool = model.scene().body_index("r_gripper_tool_frame").unwrap();
    let mut poses = Vec::new();
    model
        .body_poses(&hockey::initial_state(true).q, &mut poses)
        .unwrap();
    let r = poses[tool].rotation;
    // The blade's face normal (tool ±y) along world ±y, its length (tool x) along world x, the
    // shaft (tool z) vertical.
    let face = r * Vector3::y();
    assert!(
        face.y.abs() > (2f64.to_radians()).cos(),
        "face normal {face}"
    );
    assert!((r * Vector3::z()).z > (2f64.to_radians()).cos());
    // The blade's lowest corner 1 cm above the floor (±3 mm), its face 5 cm behind the puck.
    let corners = (0..8).map(|k| {
        let s = |b: usize| if k >> b & 1 == 1 { 1.0 } else { -1.0 };
        let c = Vector3::from(hockey::BLADE_CENTRE)
            + Vector3::new(
                s(0) * hockey::BLADE_HALF[0],
                s(1) * hockey::BLADE_HALF[1],
                s(2) * hockey::BLADE_HALF[2],
            );
        poses[tool] * nalgebra::Point3::from(c)
    });
    let (low, front) = corners.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, f), p| {
        (l.min(p.z), f.max(p.y))
    });
    let clearance = low - hockey::FLOOR_Z;
    let gap = (hockey::PUCK_START[1] - HOCKEY_PUCK.radius) - front;
    println!("blade clearance {clearance:.4} m, gap to the puck {gap:.4} m");
    assert!((clearance - 0.01).abs() < 0.003, "{clearance}");
    assert!((gap - 0.05).abs() < 0.005, "{gap}");
    // x₀ turns the pan back by 0.5 rad: the same clearance, the blade rotated about the
    // vertical shoulder axis through the origin.
    let x0 = task.initial_state(0).unwrap();
    let l = task.layout();
    let h0 = Vector3::from_row_slice(&x0[l.site(HEEL)]);
    let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -hockey::PAN_BACK);
    assert!((h0 - rot * heel).norm() < 1e-12);
}

// ---------------------------------------------------------------------------------------------
// The scripted strike
// ---------------------------------------------------------------------------------------------

/// Natural frequency of the joint-space PD, rad/s.
const OMEGA: f64 = 12.0;

/// A rest-to-rest move of one joint from `from` to `to` starting at `start` (s): accelerated
/// at `accel` up to `speed`, coasting, braked at `accel` (a triangle when too short to reach
/// `speed`).
#[derive(Clone, Copy, Debug)]
struct Move {
    from: f64,
    to: f64,
    start: f64,
    speed: f64,
    accel: f64,
}

impl Move {
    /// The target angle, velocity and acceleration at `time`.
    fn at(&self, time: f64) -> (f64, f64, f64) {
        let dist = (self.to - self.from).abs();
        let sign = (self.to - self.from).signum();
        let a = self.accel;
        let w = self.speed.min((a * dist).sqrt());
        let t_acc = w / a;
        let d_acc = 0.5 * a * t_acc * t_acc;
        let t_coast = (dist - 2.0 * d_acc) / w;
        let tau = time - self.start;
        let (d, v, acc) = if tau <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if tau < t_acc {
            (0.5 * a * tau * tau, a * tau, a)
        } else if tau < t_acc + t_coast {
            (d_acc + w * (tau - t_acc), w, 0.0)
        } else if tau < 2.0 * t_acc + t_coast {
            let s = tau - t_acc - t_coast;
            (dist - d_acc + w * s - 0.5 * a * s * s, w - a * s, -a)
        } else {
            (dist, 0.0, 0.0)
        };
        (self.from + sign * d, sign * v, sign * acc)
    }
}

/// The strike of the tests, on the shoulder pan (every other joint held at [`Q_STRIKE`]): a
/// wind-up from x₀'s pan to `wind` by 1 s, then a swing at `speed` (rad/s) through the strike
/// pose to rest `follow` past it.
#[derive(Clone, Copy, Debug)]
struct Swing {
    wind: f64,
    speed: f64,
    accel: f64,
    follow: f64,
}

/// The script of the tests.
const SWING: Swing = Swing {
    wind: -2.1,
    speed: 4.2,
    accel: 12.0,
    follow: 1.0,
};

/// When the swing starts, s.
const SWING_START: f64 = 1.2;

impl Swing {
    /// The pan's target angle, velocity and acceleration at `time`, from `pan0`.
    fn pan(&self, pan0: f64, time: f64) -> (f64, f64, f64) {
        let (from, to, start, speed, accel) = if time < SWING_START {
            (pan0, self.wind, 0.1, 1.0, 4.0)
        } else {
            let stop = Q_STRIKE[0] + self.follow;
            (self.wind, stop, SWING_START, self.speed, self.accel)
        };
        Move {
            from,
            to,
            start,
            speed,
            accel,
        }
        .at(time)
    }
}

/// Drives condition 0 for one episode: the joint targets of `swing` tracked by a computed-torque
/// PD through the model's mass matrix with the joints' damping compensated,
/// `u = M(q)(q̈* + ω²(q* − q) + 2ω(q̇* − q̇)) + C q̇` (the arm's block of `M`: the puck is a
/// separate tree). Returns the trajectory.
fn drive<W: World + ?Sized>(world: &mut W, task: &Task, swing: Swing) -> Trajectory {
    let cond = &task.conditions[0];
    let model = cond.model.clone();
    let damping: Vec<f64> = model.joints().map(|(_, j)| j.damping).collect();
    let pan0 = cond.initial.q[0];
    let dt = task.dt();
    tasks::run(world, &cond.initial, task.horizon, |t, x, u| {
        let (pan, pan_v, pan_a) = swing.pan(pan0, t as f64 * dt);
        let mut target = Q_STRIKE;
        target[0] = pan;
        let m = model.mass_matrix(&x[..NQ]).unwrap();
        let acc = DVector::from_fn(7, |j, _| {
            let (v, a) = if j == 0 { (pan_v, pan_a) } else { (0.0, 0.0) };
            a + OMEGA * OMEGA * (target[j] - x[j]) + 2.0 * OMEGA * (v - x[NQ + j])
        });
        let tau = m.view((0, 0), (7, 7)) * acc;
        for j in 0..7 {
            u[j] = tau[j] + damping[j] * x[NQ + j];
        }
    })
    .unwrap()
}

/// The puck centre (x, y) in state row `t`.
fn puck_xy(task: &Task, traj: &Trajectory, t: usize) -> [f64; 2] {
    let r = task.layout().site(PUCK_CENTRE);
    [traj.x[(t, r.start)], traj.x[(t, r.start + 1)]]
}

fn scripted_strike<E: Engine>(engine: &E) {
    let task = task();
    let mut world = engine.build(task.conditions[0].model.scene()).unwrap();
    let traj = drive(&mut world, &task, SWING);
    let last = task.horizon - 1;
    // The puck's in-plane speed: zero until the blade reaches it.
    let speed = |t: usize| {
        let v = |k: usize| traj.x[(t, NQ + PUCK_JOINT + k)];
        v(1).hypot(v(2))
    };
    let hit = (0..task.horizon)
        .position(|t| speed(t) > 1e-3)
        .expect("the puck is hit");
    let top = (0..task.horizon).map(speed).fold(0.0f64, f64::max);
    let end = puck_xy(&task, &traj, last);
    let metric = task.episode_metric(traj.x.as_ref()).unwrap();
    println!(
        "{}: scripted strike, puck first moves at step {hit}, top speed {top:.3} m/s, final \
         centre ({:.4}, {:.4}) m, speed {:.1e} m/s, metric {metric:.4} m",
        engine.name(),
        end[0],
        end[1],
        speed(last)
    );
    // The pan reaches the puck after about 0.55 rad of its swing: not before the swing starts.
    assert!(hit as f64 * task.dt() > SWING_START, "{hit}");
    assert!(end[1] - hockey::PUCK_START[1] > 1.0, "{end:?}");
    assert!(task.solved(metric), "{}: {metric}", engine.name());
    // At rest in the goal: the score is final.
    assert!(speed(last) < 1e-6, "{}", speed(last));
    // A soft swing hits the puck too, but it stops short of the goal mouth: no score.
    let soft = drive(
        &mut world,
        &task,
        Swing {
            speed: 1.5,
            ..SWING
        },
    );
    let end = puck_xy(&task, &soft, last);
    let metric = task.episode_metric(soft.x.as_ref()).unwrap();
    println!(
        "{}: soft strike, final centre ({:.4}, {:.4}) m, metric {metric:.4} m",
        engine.name(),
        end[0],
        end[1]
    );
    assert!(end[1] - hockey::PUCK_START[1] > 0.1, "{end:?}");
    assert!(
        end[1] < hockey::GOAL_MOUTH_Y && !task.solved(metric),
        "{metric}"
    );
}

/// Launch speed of the sliding check, m/s (it stops short of the goal mouth).
const LAUNCH: f64 = 2.0;

/// The puck launched along +y from its start at [`LAUNCH`] (a reset with that velocity, the
/// arm at x₀ with zero torque): it decelerates by `μ g` and stops after `v²/(2 μ g)`, straight.
fn sliding_puck<E: Engine>(engine: &E) {
    let task = task();
    let cond = &task.conditions[0];
    let mut world = engine.build(cond.model.scene()).unwrap();
    let mut state = cond.initial.clone();
    state.qd[PUCK_JOINT + 2] = LAUNCH;
    world.reset(&state).unwrap();
    let dt = task.dt();
    let (mut v_early, mut v_late, mut drift) = (f64::NAN, f64::NAN, 0.0f64);
    let mut stopped = None;
    for n in 1..=40 {
        world.step(&[0.0; 7]).unwrap();
        let s = world.joint_state();
        drift = drift
            .max(s.q[PUCK_JOINT + 1].abs())
            .max(s.q[PUCK_JOINT + 3].abs());
        match n {
            2 => v_early = s.qd[PUCK_JOINT + 2],
            10 => v_late = s.qd[PUCK_JOINT + 2],
            _ => {}
        }
        if stopped.is_none() && s.qd[PUCK_JOINT + 2] <= 1e-9 {
            stopped = Some(n);
        }
    }
    let mu_g = hockey::PUCK_FRICTION * hockey::GRAVITY;
    let decel = (v_early - v_late) / (8.0 * dt);
    let dist = world.joint_state().q[PUCK_JOINT + 2];
    let want = LAUNCH * LAUNCH / (2.0 * mu_g);
    println!(
        "{}: puck launched at {LAUNCH} m/s: deceleration {decel:.4} m/s² (μ g {mu_g:.4}), slid \
         {dist:.4} m (v²/(2μg) {want:.4}), stopped at step {stopped:?}, drift {drift:.1e}",
        engine.name()
    );
    assert!((decel / mu_g - 1.0).abs() < 0.01, "{decel}");
    assert!((dist / want - 1.0).abs() < 0.01, "{dist}");
    assert!(drift < 1e-6, "{}: drift {drift:e}", engine.name());
    // It stops (and stays) before the goal mouth.
    let t_stop = LAUNCH / mu_g;
    assert!(stopped.is_some_and(|n| (n as f64 * dt - t_stop).abs() < 2.0 * dt));
    assert!(hockey::PUCK_START[1] + dist < hockey::GOAL_MOUTH_Y);
    assert!(world.joint_state().qd[PUCK_JOINT + 2].abs() < 1e-6);
}

fn repeats_are_bit_identical<E: Engine>(engine: &E) {
    let task = task();
    assert_repeats_bit_identical(engine, &task, |w| drive(w, &task, SWING));
}

// ---------------------------------------------------------------------------------------------
// The task: layout, model, controller, costs, metric, conditions
// ---------------------------------------------------------------------------------------------

#[test]
fn dimensions_and_layout_follow_the_specification() {
    let task = task();
    assert_eq!(
        (task.dx(), task.du(), task.horizon, task.conditions.len()),
        (52, 7, 100, 1)
    );
    assert!((task.dt() - 0.05).abs() < 1e-15);
    let scene = task.conditions[0].model.scene();
    assert!((scene.timestep - 0.002).abs() < 1e-15);
    assert_eq!(scene.gravity, Vector3::new(0.0, 0.0, -9.81));
    let l = task.layout();
    assert_eq!((l.q(), l.qd(), NQ, PUCK_JOINT), (0..11, 11..22, 11, 7));
    let sites = [HEEL, TOE, SHAFT_TOP, PUCK_CENTRE, GOAL_TARGET];
    assert_eq!(sites.map(|s| l.site(s).start), [22, 25, 28, 31, 34]);
    assert_eq!(l.site_velocity(HEEL), 37..40);
    let names: Vec<&str> = scene.sites.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        ["heel", "toe", "shaft_top", "puck_centre", "goal_target"]
    );
    let joints: Vec<&str> = task.conditions[0]
        .model
        .joints()
        .map(|(_, j)| j.name.as_str())
        .collect();
    assert_eq!(&joints[7..], ["z", "x", "y", "spin"]);
    // Every arm and stick body is gravity-free, the puck's bodies feel gravity.
    let puck_first = scene.body_index("carriage-z").unwrap();
    assert!(scene.bodies[..puck_first].iter().all(|b| b.gravcomp == 1.0));
    assert!(scene.bodies[puck_first..].iter().all(|b| b.gravcomp == 0.0));
    assert!(scene
        .actuators
        .iter()
        .all(|a| a.ctrl_range == Some((-100.0, 100.0))));
    // x₀: q_strike with the pan 0.5 rad back, the puck's joints at zero, at rest; the goal
    // target at (0.65, 1.30) at the puck centre's height.
    let x0 = task.initial_state(0).unwrap();
    let mut q0 = Q_STRIKE;
    q0[0] -= 0.5;
    assert_eq!(&x0[..7], &q0);
    assert!(x0[7..22].iter().all(|&v| v == 0.0));
    let puck = &x0[l.site(PUCK_CENTRE)];
    let goal = &x0[l.site(GOAL_TARGET)];
    let rest = hockey::FLOOR_Z + HOCKEY_PUCK.half_height + scene.contact.margin;
    assert_eq!(puck, [0.65, -0.20, rest]);
    assert_eq!(goal, [0.65, 1.30, rest]);
    assert!(
        (puck[1] + 1.4 - hockey::GOAL_MOUTH_Y).abs() < 1e-12,
        "1.4 m to the mouth"
    );
    let mjcf = physics::mjcf::to_mjcf(scene, physics::mjcf::MjcfIntegrator::Rk4).unwrap();
    assert!(mjcf.contains("gravcomp") && mjcf.contains("puck_centre"));
    // The easier variant starts at q_strike.
    let easy = hockey::task(&HockeyConfig {
        start_at_strike: true,
        ..HockeyConfig::default()
    })
    .unwrap();
    assert_eq!(&easy.initial_state(0).unwrap()[..7], &Q_STRIKE);
}

/// The stick's 0.41 kg and centre of mass tool (0.029, 0, −0.517) (docs/tasks.md §4), from
/// the shaft (the tool-frame body) and the welded blade.
#[test]
fn the_stick_weighs_what_its_density_gives() {
    let scene = hockey::scene(0.0, 25);
    let tool = scene.body_index("r_gripper_tool_frame").unwrap();
    let blade = scene.body_index("blade").unwrap();
    assert_eq!(scene.bodies[blade].parent, Some(tool));
    let parts = [
        (&scene.bodies[tool].inertial, Vector3::zeros()),
        (
            &scene.bodies[blade].inertial,
            scene.bodies[blade].pose.translation.vector,
        ),
    ];
    let mass: f64 = parts.iter().map(|(i, _)| i.mass).sum();
    let com = parts
        .iter()
        .map(|(i, at)| i.mass * (at + i.com))
        .sum::<Vector3<f64>>()
        / mass;
    println!("stick: {mass:.4} kg, centre of mass {com:?}");
    // Blade 0.2 × 0.02 × 0.06 m, shaft a capsule of r 0.015 and length 0.8, density 500.
    let blade_mass = 500.0 * 0.2 * 0.02 * 0.06;
    let r: f64 = 0.015;
    let shaft = 500.0 * std::f64::consts::PI * r * r * (0.8 + 4.0 * r / 3.0);
    assert!((mass - blade_mass - shaft).abs() < 1e-12);
    assert!((mass - 0.41).abs() < 0.005, "{mass}");
    assert!(
        (com - Vector3::new(0.029, 0.0, -0.517)).norm() < 0.001,
        "{com}"
    );
}

/// The three walls of docs/tasks.md §4 (back wall 0.42 m long centred (0.65 + δ, 1.41), side
/// walls 0.20 m centred (0.65 + δ ± 0.20, 1.30), 0.10 m tall, 0.02 m thick) for each δ of the
/// network's goal set, and one condition per δ.
#[test]
fn the_goal_walls_enclose_the_interior_for_every_offset() {
    let config = HockeyConfig {
        goal_offsets: GOAL_OFFSETS.to_vec(),
        ..HockeyConfig::default()
    };
    let task = hockey::task(&config).unwrap();
    assert_eq!(task.conditions.len(), 3);
    let l = task.layout();
    for (c, &delta) in GOAL_OFFSETS.iter().enumerate() {
        let x = 0.65 + delta;
        let want = [
            ([x, 1.41, -0.85], [0.21, 0.01, 0.05]),
            ([x - 0.20, 1.30, -0.85], [0.01, 0.10, 0.05]),
            ([x + 0.20, 1.30, -0.85], [0.01, 0.10, 0.05]),
        ];
        for ((centre, half), (wc, wh)) in hockey::goal_walls(delta).into_iter().zip(want) {
            for k in 0..3 {
                assert!((centre[k] - wc[k]).abs() < 1e-12, "δ {delta}: {centre:?}");
                assert!((half[k] - wh[k]).abs() < 1e-12, "δ {delta}: {half:?}");
            }
        }
        let scene = task.conditions[c].model.scene();
        assert_eq!(scene.static_geoms.len(), 4, "floor and three walls");
        let x0 = task.initial_state(c).unwrap();
        assert!((x0[l.site(GOAL_TARGET).start] - x).abs() < 1e-12);
        // The arm, the puck and x₀ do not depend on the goal.
        let goal = l.site(GOAL_TARGET).start;
        assert_eq!(&x0[..goal], &task.initial_state(1).unwrap()[..goal]);
    }
    for bad in [vec![], vec![f64::NAN]] {
        let config = HockeyConfig {
            goal_offsets: bad,
            ..HockeyConfig::default()
        };
        assert!(hockey::task(&config).is_err());
    }
    let no_steps = HockeyConfig {
        substeps: 0,
        ..HockeyConfig::default()
    };
    assert!(hockey::task(&no_steps).is_err());
}

#[test]
fn initial_controller_follows_the_real_pr2_settings() {
    assert_real_pr2_controller(&task(), NQ);
}

#[test]
fn cost_terms_evaluate_as_specified() {
    let task = task();
    let model = task.conditions[0].model.clone();
    let l = task.layout();
    // The arm off its strike pose, the puck 0.3 m along x and 0.9 m along y from its start.
    let q = [
        -1.0, -0.3, -2.0, -1.8, 2.3, -0.8, -0.4, 0.001, 0.3, 0.9, 0.7,
    ];
    let x = state_at(&model, &q);
    let u = [3.0, -2.0, 1.0, 0.5, -0.25, 0.1, 0.2];
    let (t_len, dx) = (task.horizon, task.dx());
    let xs = Mat::from_fn(t_len, dx, |_, j| x[j]);
    let us = Mat::from_fn(t_len, 7, |_, i| u[i]);
    let cost = &task.conditions[0].cost;
    let d = cost.eval(xs.as_ref(), us.as_ref()).unwrap();
    let site = |s: usize| Vector3::from_row_slice(&x[l.site(s)]);
    // The puck centre is (0.95, 0.70) in the plane: 0.3 and 0.6 m from the target (0.65, 1.30).
    let goal2 = (site(PUCK_CENTRE) - site(GOAL_TARGET)).xy().norm_squared();
    assert!((goal2 - (0.09 + 0.36)).abs() < 1e-12, "{goal2}");
    let strike = model
        .site_positions(&hockey::initial_state(true).q)
        .unwrap();
    let e2: f64 = [HEEL, TOE, SHAFT_TOP]
        .iter()
        .map(|&s| (site(s) - strike[s].coords).norm_squared())
        .sum();
    let torque: f64 = (0..7)
        .map(|i| 0.5 * 5e-3 / PR2_GAINS[i] * u[i] * u[i])
        .sum();
    for t in [0, 50, 98, 99] {
        let r = (t + 1) as f64 / t_len as f64;
        let goal = 100.0 * (1e-5 + r * r * goal2).sqrt();
        let arm = 0.5 * 0.1 * r * e2 + 1e-4 * (1e-5 + r * r * e2).sqrt();
        let want = goal + arm + torque;
        assert!(
            (d.l()[t] - want).abs() < 1e-12 * want,
            "t {t}: {} vs {want}",
            d.l()[t]
        );
    }
    // Both point terms reach the joints through the site Jacobians (the goal term the puck's
    // slides): lx[q] is the gradient of the cost of the kinematically consistent state.
    let eps = 1e-6;
    for t in [50, 99] {
        for j in 0..NQ {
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
        assert!((NQ..dx).all(|j| d.lx(t)[j] == 0.0));
    }
    // The goal term's gradient on the puck's y slide at the last step: 100 · r² d_y / √(…).
    let r = 1.0;
    let gy = 100.0 * r * r * (-0.6) / (1e-5 + r * r * goal2).sqrt();
    assert!(
        (d.lx(99)[PUCK_JOINT + 2] - gy).abs() < 1e-9,
        "{}",
        d.lx(99)[PUCK_JOINT + 2]
    );
    assert!((0..7).all(|i| (d.lu(0)[i] - 5e-3 / PR2_GAINS[i] * u[i]).abs() < 1e-15));
}

/// The metric: the signed distance of the puck centre from the goal interior (x within
/// ±0.19 m of the goal target, y within ±0.10 m), height ignored, scored below 0 — for the
/// goal of every condition.
#[test]
fn the_metric_scores_the_puck_inside_the_goal_interior() {
    let task = hockey::task(&HockeyConfig {
        goal_offsets: GOAL_OFFSETS.to_vec(),
        ..HockeyConfig::default()
    })
    .unwrap();
    let l = task.layout();
    for (c, &delta) in GOAL_OFFSETS.iter().enumerate() {
        let x0 = task.initial_state(c).unwrap();
        let at = |px: f64, py: f64, dz: f64| {
            let mut x = x0.clone();
            let r = l.site(PUCK_CENTRE);
            x[r.start] = 0.65 + delta + px;
            x[r.start + 1] = 1.30 + py;
            x[r.start + 2] += dz;
            task.metric(&x).unwrap()
        };
        let cases = [
            // Inside: minus the distance to the nearest wall face.
            ((0.0, 0.0), -0.10),
            ((0.10, -0.05), -0.05),
            ((-0.18, 0.02), -0.01),
            // Outside: the distance to the interior.
            ((0.0, -0.30), 0.20),
            ((0.25, 0.20), (0.06f64 * 0.06 + 0.10 * 0.10).sqrt()),
            ((-0.22, 0.0), 0.03),
        ];
        for ((px, py), want) in cases {
            for dz in [0.0, 0.5] {
                let m = at(px, py, dz);
                assert!(
                    (m - want).abs() < 1e-12,
                    "δ {delta} ({px}, {py}): {m} vs {want}"
                );
                assert_eq!(task.solved(m), want < 0.0);
            }
        }
        // At x₀ the puck is 1.4 m short of the mouth, and |δ| − 0.19 beside the interior.
        let m0 = task.metric(&x0).unwrap();
        let beside = (delta.abs() - 0.19).max(0.0);
        assert!((m0 - beside.hypot(1.4)).abs() < 1e-12, "δ {delta}: {m0}");
        assert!(!task.solved(m0));
    }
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
    // The initial controller holds x₀, 0.35 m of arc behind the puck: the puck stays 1.4 m
    // short of the goal mouth.
    let m = task.final_metrics(&samples[0]).unwrap();
    assert!(m.iter().all(|&v| (v - 1.4).abs() < 1e-3), "{m:?}");
}
