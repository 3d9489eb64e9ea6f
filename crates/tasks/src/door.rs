//! Door opening (docs/tasks.md §3; the reference's `pr2_arm3d_door.xml` and
//! `mjc_door_opening_pilqr/hyperparams.py`).
//!
//! Model (§3.1), zero gravity: a PR2-like 6-DoF arm — shoulder pan (z), shoulder lift (y),
//! upper-arm roll (x), elbow flex (y), wrist flex (y), wrist roll (x, within ±0.04 rad, damping
//! 10: practically locked) — carrying a palm, a finger and a hook (a 0.15 m capsule hanging from
//! the finger tip). Every joint has armature 0.04 (the wrist's inertia is mostly armature) and
//! its own damping; masses, centres of mass and inertias are MuJoCo's, transcribed. A 48 kg door
//! (1.0 × 0.04 × 1.2 m) turns on a vertical hinge (range [−2, 0], damping 5, armature 0.04;
//! negative angles swing it towards the robot) that starts exactly at its closed limit 0; its
//! handle is a bar on two stand-offs leaving a 0.15 × 0.085 m gap for the hook. Six motors of
//! gear 1 clamped to ±100 N·m; the door has none. Contacts: frictionless, MuJoCo's default soft
//! contact, between the forearm, wrist, palm, finger and hook on one side and the door slab and
//! handle on the other (no robot self-collision). Physics step 0.002 s, 25 substeps per 0.05 s
//! control step, `T = 100`.
//!
//! State (§3.3, dX = 38): arm angles (6), hinge angle, their velocities (7), hook top, hook
//! bottom, above-handle and handle sites, and the four points' finite-difference velocities.
//! dU = 6.
//!
//! Cost (§3.4): `0.1 ℓ_torque + 5 ℓ_hinge + ℓ_waypoint` with `ℓ_torque = ½ Σ_i (5e-5/g_i) u_i²`
//! (`g` = [`PR2_GAINS`]), `ℓ_hinge = ½ ((t+1)/T)² (θ + 1)²` and the reference's linear-waypoint
//! term ([`CostLinearWaypoints`], sqrt shape, α = 1, β = 0.1, γ = 1e-5) on hook bottom −
//! above-handle for `t < 25`, then on (hook top − above-handle, hook bottom − handle).
//! Metric (§3.7): the minimum hinge angle over the episode ([`MetricKind::EpisodeMinimum`],
//! [`Task::episode_metric`]), opened below −0.5 rad ([`OPENED_AT`], [`Task::solved`]). Conditions (§3.2): four arm-base offsets at the corners of a
//! 10 cm square ([`TRAINING_OFFSETS`]) and seeded uniform test offsets inside it
//! ([`test_offsets`]). Initial controller (§3.5): `init_lqr` with gains `1/g`, `init_var` 10.

use std::sync::Arc;

use cost::{CostAction, CostConfig, CostLinearWaypoints, CostState, Loss, Ramp, WaypointSegment};
use kl_lqr::InitLqrParams;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use physics::{Actuator, Body, Geom, Inertial, Joint, JointState, Model, Scene, Shape, Site};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::inertia;
use crate::layout::InitLayout;
use crate::layout::StateLayout;
use crate::pr2_arm;
use crate::task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};

pub mod opening;

/// The control period `dt`, s.
pub const CONTROL_PERIOD: f64 = 0.05;
/// Default physics steps per control step ([`DoorConfig::substeps`]): h = 0.002 s.
pub const SUBSTEPS: usize = 25;
/// Episode length.
pub const HORIZON: usize = 100;

/// The arm's initial joint angles (pan, lift, upper-arm roll, elbow, wrist flex, wrist roll);
/// the hinge starts at 0 and everything at rest (§3.2).
pub const INITIAL_ARM: [f64; 6] = [0.0, 0.5, 0.0, -0.6, -0.2, 0.0];
/// The arm-base offsets of the four training conditions (added to the shoulder-pan body):
/// the corners of a 10 cm square in the ground plane.
pub const TRAINING_OFFSETS: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.1, 0.0],
    [0.1, 0.0, 0.0],
    [0.1, 0.1, 0.0],
];
/// The PR2 gains `g` of the reference config: torque weights `5e-5/g`, `init_lqr` gains `1/g`
/// (the 7-DoF arm's [`pr2_arm::PR2_GAINS`] without the forearm roll, which this arm lacks).
pub const PR2_GAINS: [f64; 6] = {
    let g = pr2_arm::PR2_GAINS;
    [g[0], g[1], g[2], g[3], g[5], g[6]]
};

/// Joint index of the door hinge (after the six arm joints).
pub const HINGE: usize = 6;
/// Site index of the hook's top (the finger tip).
pub const HOOK_TOP: usize = 0;
/// Site index of the hook's bottom end.
pub const HOOK_BOTTOM: usize = 1;
/// Site index of the point 3 cm above the handle (moves with the door).
pub const ABOVE_HANDLE: usize = 2;
/// Site index of the point 8 cm below the handle (moves with the door).
pub const HANDLE: usize = 3;

/// The hinge angle the cost pulls towards, rad.
pub const HINGE_TARGET: f64 = -1.0;
/// An episode opened the door when its minimum hinge angle is at most this, rad.
pub const OPENED_AT: f64 = -0.5;
/// End of the first waypoint segment as a fraction of `T` (`ceil(100 · 0.25) = 25`).
pub const WAYPOINT_SWITCH: f64 = 0.25;

/// The door body's placement: world (0.35, 0.5, 0.3), turned 0.2 rad about z.
const DOOR_POS: [f64; 3] = [0.35, 0.5, 0.3];
const DOOR_YAW: f64 = 0.2;
/// The shoulder-pan body's placement before the condition's offset.
const BASE_POS: [f64; 3] = [0.35, -0.35, 0.5];
/// Box density of the handle (MuJoCo's default 1000 kg/m³).
const DENSITY: f64 = 1000.0;

/// Door settings (defaults = the reference config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoorConfig {
    /// The initial controller's index layout: [`InitLayout::Explicit`] takes the arm angles
    /// `x[0..6]` and their velocities `x[7..13]`; [`InitLayout::Contiguous`] the reference's
    /// `x[0..6]`, `x[6..12]` (the hinge angle and five arm velocities, §0.4).
    pub init_layout: InitLayout,
    /// Physics steps per 0.05 s control step. Default 25 (h = 0.002 s).
    pub substeps: usize,
    /// Seed of the test positions ([`test_offsets`]). Default 100.
    pub test_seed: u64,
}

impl Default for DoorConfig {
    fn default() -> Self {
        Self {
            init_layout: InitLayout::default(),
            substeps: SUBSTEPS,
            test_seed: 100,
        }
    }
}

/// `n` arm-base offsets uniform on the training square `[0, 0.1] × [0, 0.1]`, z = 0, drawn
/// with ChaCha8 from `seed` (the paper's 100 random test positions, §3.2).
pub fn test_offsets(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| [rng.random_range(0.0..0.1), rng.random_range(0.0..0.1), 0.0])
        .collect()
}

fn rot_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

fn diag(mass: f64, com: [f64; 3], i: [f64; 3]) -> Inertial {
    Inertial::diagonal(mass, Vector3::from(com), Vector3::from(i))
}

/// An arm geom: touches the door only (arm bits 1/2, door bits 2/1: no self-collision).
fn arm_capsule(a: [f64; 3], b: [f64; 3], r: f64) -> Geom {
    Geom::capsule_between(Point3::from(a), Point3::from(b), r).with_collision(1, 2)
}

fn door_box(half: [f64; 3]) -> Geom {
    Geom::new(
        Shape::Box {
            half_extents: Vector3::from(half),
        },
        Isometry3::identity(),
    )
    .with_collision(2, 1)
}

/// A part of the handle: a box of density 1000 centred at `centre` (door frame), welded to
/// the door, with the box's own mass and inertia.
fn handle_part(name: &str, door: usize, centre: [f64; 3], half: [f64; 3]) -> Body {
    Body::new(
        name,
        Some(door),
        at(centre[0], centre[1], centre[2]),
        inertia::solid_box(DENSITY, half),
    )
    .with_geom(door_box(half))
}

/// The scene with the arm base moved by `offset` (world frame) and `substeps` physics steps
/// per control step. Only the reference's colliding geoms are modelled; its visual geoms (the
/// shoulder capsules and "eyes", the upper arm, the elbow capsule, the door frame) carry no
/// dynamics here, since inertias are explicit (§0.6-7).
pub fn scene(offset: [f64; 3], substeps: usize) -> Scene {
    let mut s = Scene::new("door", CONTROL_PERIOD / substeps as f64, substeps);
    let joint = |name: &str, axis: Vector3<f64>, range: (f64, f64), damping: f64| {
        Joint::hinge(name, axis)
            .with_range(range.0, range.1)
            .with_damping_armature(damping, pr2_arm::ARMATURE)
    };
    let pan = s.add_body(
        Body::new(
            "r_shoulder_pan_link",
            None,
            at(
                BASE_POS[0] + offset[0],
                BASE_POS[1] + offset[1],
                BASE_POS[2] + offset[2],
            ),
            pr2_arm::SHOULDER_PAN.inertial(),
        )
        .with_joint(joint(
            "r_shoulder_pan_joint",
            Vector3::z(),
            pr2_arm::PAN_RANGE,
            1.0,
        )),
    );
    let lift = s.add_body(
        Body::new(
            "r_shoulder_lift_link",
            Some(pan),
            Isometry3::from_parts(
                Translation3::new(0.1, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.13),
            ),
            pr2_arm::SHOULDER_LIFT.inertial(),
        )
        .with_joint(joint(
            "r_shoulder_lift_joint",
            Vector3::y(),
            pr2_arm::LIFT_RANGE,
            10.0,
        )),
    );
    let upper_roll = s.add_body(
        Body::new(
            "r_upper_arm_roll_link",
            Some(lift),
            Isometry3::identity(),
            pr2_arm::ROLL.inertial(),
        )
        .with_joint(joint(
            "r_upper_arm_roll_joint",
            Vector3::x(),
            pr2_arm::UPPER_ROLL_RANGE,
            0.1,
        )),
    );
    let upper_arm = s.add_body(Body::new(
        "r_upper_arm_link",
        Some(upper_roll),
        Isometry3::identity(),
        pr2_arm::UPPER_ARM.inertial(),
    ));
    let elbow = s.add_body(
        Body::new(
            "r_elbow_flex_link",
            Some(upper_arm),
            at(0.4, 0.0, 0.0),
            pr2_arm::ELBOW.inertial(),
        )
        .with_joint(joint(
            "r_elbow_flex_joint",
            Vector3::y(),
            pr2_arm::ELBOW_RANGE,
            1.0,
        )),
    );
    let forearm_roll = s.add_body(
        Body::new(
            "r_forearm_roll_link",
            Some(elbow),
            Isometry3::from_parts(Translation3::identity(), rot_z(0.8)),
            pr2_arm::ROLL.inertial(),
        )
        .with_geom(arm_capsule([-0.1, 0.0, 0.0], [0.1, 0.0, 0.0], 0.02)),
    );
    let forearm = s.add_body(
        Body::new(
            "r_forearm_link",
            Some(forearm_roll),
            Isometry3::identity(),
            pr2_arm::FOREARM.inertial(),
        )
        .with_geom(arm_capsule([0.0; 3], [0.321, 0.0, 0.0], 0.05)),
    );
    let wrist_flex = s.add_body(
        Body::new(
            "r_wrist_flex_link",
            Some(forearm),
            at(0.321, 0.0, 0.0),
            pr2_arm::WRIST_FLEX.inertial(),
        )
        .with_joint(joint(
            "r_wrist_flex_joint",
            Vector3::y(),
            pr2_arm::WRIST_FLEX_RANGE,
            0.1,
        ))
        .with_geom(arm_capsule([0.0, -0.02, 0.0], [0.0, 0.02, 0.0], 0.01)),
    );
    let wrist_roll = s.add_body(
        Body::new(
            "r_wrist_roll_link",
            Some(wrist_flex),
            Isometry3::from_parts(Translation3::identity(), rot_z(0.2)),
            pr2_arm::WRIST_ROLL.inertial(),
        )
        .with_joint(joint(
            "r_wrist_roll_joint",
            Vector3::x(),
            (-0.04, 0.04),
            10.0,
        ))
        .with_geom(arm_capsule([-0.02, 0.0, 0.0], [0.02, 0.0, 0.0], 0.01)),
    );
    let palm = s.add_body(
        Body::new(
            "r_gripper_palm_link",
            Some(wrist_roll),
            Isometry3::identity(),
            pr2_arm::PALM.inertial(),
        )
        .with_geom(arm_capsule([0.05, 0.0, -0.02], [0.05, 0.0, 0.02], 0.05)),
    );
    let finger = s.add_body(
        Body::new(
            "r_gripper_l_finger_link",
            Some(palm),
            at(0.08, 0.0, 0.0),
            diag(0.12017, [0.075, 0.0, 0.0], [1.32e-5, 2.975e-4, 2.975e-4]),
        )
        .with_geom(arm_capsule([0.0; 3], [0.15, 0.0, 0.0], 0.015)),
    );
    let hook = s.add_body(
        Body::new(
            "r_gripper_l_finger_tip_link",
            Some(finger),
            at(0.15, 0.0, 0.0),
            diag(0.12017, [0.0, 0.0, -0.075], [2.975e-4, 2.975e-4, 1.32e-5]),
        )
        .with_geom(arm_capsule([0.0; 3], [0.0, 0.0, -0.15], 0.015)),
    );
    let mut hinge = Joint::hinge("door_hinge", Vector3::z())
        .with_range(-2.0, 0.0)
        .with_damping_armature(5.0, 0.04);
    hinge.anchor = Point3::new(-0.5, 0.0, 0.0);
    let door = s.add_body(
        Body::new(
            "door",
            None,
            Isometry3::from_parts(Translation3::from(Vector3::from(DOOR_POS)), rot_z(DOOR_YAW)),
            diag(48.0, [0.0; 3], [5.7664, 9.76, 4.0064]),
        )
        .with_joint(hinge)
        .with_geom(door_box([0.5, 0.02, 0.6])),
    );
    // The handle (door frame, robot side −y): two stand-offs and the bar, 0.896 kg in all.
    for (name, centre, half) in [
        ("handle_left", [0.23, -0.05, -0.05], [0.02, 0.08, 0.02]),
        ("handle_right", [0.42, -0.05, -0.05], [0.02, 0.08, 0.02]),
        ("handle_center", [0.325, -0.125, -0.05], [0.12, 0.02, 0.02]),
    ] {
        s.add_body(handle_part(name, door, centre, half));
    }
    let site = |name: &str, body, pos: [f64; 3]| Site {
        name: name.into(),
        body: Some(body),
        pos: Point3::from(pos),
    };
    s.sites.push(site("link_top", hook, [0.0; 3]));
    s.sites.push(site("link_bottom", hook, [0.0, 0.0, -0.15]));
    s.sites
        .push(site("above_handle", door, [0.325, -0.05, 0.0]));
    s.sites.push(site("handle", door, [0.325, -0.05, -0.15]));
    for (j, name) in [
        "r_shoulder_pan_joint",
        "r_shoulder_lift_joint",
        "r_upper_arm_roll_joint",
        "r_elbow_flex_joint",
        "r_wrist_flex_joint",
        "r_wrist_roll_joint",
    ]
    .iter()
    .enumerate()
    {
        s.actuators.push(Actuator {
            name: (*name).into(),
            joint: j,
            gear: 1.0,
            ctrl_range: Some((-pr2_arm::TORQUE_LIMIT, pr2_arm::TORQUE_LIMIT)),
        });
    }
    s
}

/// The initial joint state: [`INITIAL_ARM`], the hinge closed at 0, at rest.
pub fn initial_state() -> JointState {
    let mut q = INITIAL_ARM.to_vec();
    q.push(0.0);
    JointState::at_rest(q)
}

/// A door task over the given arm-base offsets (one condition each); its metric is the minimum
/// hinge angle over the episode, opened below −0.5 rad (docs/tasks.md §3.7).
pub fn task_from_offsets(config: &DoorConfig, offsets: &[[f64; 3]]) -> Result<Task> {
    let conditions = offsets
        .iter()
        .map(|&offset| {
            let model = Arc::new(Model::new(scene(offset, config.substeps))?);
            let layout = StateLayout::of(&model);
            let torque: CostTerm = Arc::new(CostConfig::Action(CostAction {
                wu: PR2_GAINS.iter().map(|g| 5e-5 / g).collect(),
            }));
            let hinge: CostTerm = Arc::new(CostConfig::State(CostState {
                indices: Some(vec![HINGE]),
                target: vec![HINGE_TARGET],
                wp: vec![1.0],
                ramp: Ramp::Quadratic,
                wp_final_multiplier: 1.0,
                loss: Loss::default(),
            }));
            let waypoint: CostTerm = Arc::new(CostLinearWaypoints::new(
                vec![
                    WaypointSegment {
                        end: WAYPOINT_SWITCH,
                        rows: site_differences(&layout, &[(HOOK_BOTTOM, ABOVE_HANDLE)]),
                    },
                    WaypointSegment {
                        end: 1.0,
                        rows: site_differences(
                            &layout,
                            &[(HOOK_TOP, ABOVE_HANDLE), (HOOK_BOTTOM, HANDLE)],
                        ),
                    },
                ],
                Loss::l1l2(0.1, 1.0, 1e-5),
                layout.dx(),
            )?);
            Ok(Condition {
                initial: initial_state(),
                model,
                cost: TaskCost {
                    terms: vec![(0.1, torque), (5.0, hinge), (1.0, waypoint)],
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    // The arm's angles are x[0..6], their velocities x[7..13] (after the door's hinge).
    let indices = config.init_layout.actuated(6, 7);
    let task = Task {
        name: "door".into(),
        horizon: HORIZON,
        conditions,
        init: InitLqrParams {
            init_var: 10.0,
            init_gains: PR2_GAINS.iter().map(|g| 1.0 / g).collect(),
            init_acc: vec![0.0; 6],
            indices: Some(indices),
            ..InitLqrParams::default()
        },
        metric: Metric {
            description: "minimum hinge angle over the episode, rad",
            kind: MetricKind::EpisodeMinimum { index: HINGE },
            success_below: OPENED_AT,
        },
    };
    task.validate()?;
    Ok(task)
}

/// The four-condition training task.
pub fn task(config: &DoorConfig) -> Result<Task> {
    task_from_offsets(config, &TRAINING_OFFSETS)
}

/// The test set: `episodes` seeded positions inside the training square (100 in the paper).
pub fn test_task(config: &DoorConfig, episodes: usize) -> Result<Task> {
    task_from_offsets(config, &test_offsets(episodes, config.test_seed))
}

/// The rows of `p_a − p_b` for each `(a, b)` site pair, as sparse rows over the state (3 per
/// pair, x, y, z).
fn site_differences(layout: &StateLayout, pairs: &[(usize, usize)]) -> Vec<Vec<(usize, f64)>> {
    pairs
        .iter()
        .flat_map(|&(a, b)| {
            let (ra, rb) = (layout.site(a), layout.site(b));
            ra.zip(rb).map(|(i, j)| vec![(i, 1.0), (j, -1.0)])
        })
        .collect()
}
