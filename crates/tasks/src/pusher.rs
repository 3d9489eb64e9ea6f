//! The gripper pusher (docs/tasks.md §2; the reference's `3link_gripper_pusher.xml` and
//! `mjc_gripper_pusher_pilqr/hyperparams.py`).
//!
//! Model (§2.1), all motion in the x–z plane, zero gravity: three capsule links of 0.4 m
//! (r 0.06, 1.6286 kg) on hinges about y (the first unlimited, the others within
//! [−2.3213, 2.3]), a U-shaped gripper (three capsules r 0.04, 1.44765 kg) rolling about the
//! forearm axis x within [−3.3213, 3.3]; every arm joint has armature 0.04 and damping 0.5;
//! four motors of gear 1 clamped to ±2 N·m. A 0.1 m block slides frictionlessly in the plane on
//! two slides (z, then x), damping 0.07 each, effective mass 0.04 kg on both axes (MuJoCo:
//! 1e-8 kg plus armature 0.04 on each slide). Here the z slide carries a 0.02 kg carriage and
//! the x slide the 0.02 kg block with armature 0.02, so the joint-space mass is exactly
//! `diag(0.04, 0.04)` without a near-massless body. The goal is a world-fixed site.
//! Contacts: frictionless, MuJoCo's default soft contact; the arm (and the static palm) touch
//! only the block (robot self-collision is off, §0.6-5). Physics step 0.002 s, 25 substeps per
//! 0.05 s control step, `T = 100`.
//!
//! State (§2.3, dX = 36): arm angles (4), block z and x displacements (2), their velocities (6),
//! left tip, right tip, block site (centre + 0.025·(1,1,1)), goal site (goal centre +
//! 0.05·(1,1,1)), and the four points' finite-difference velocities. dU = 4.
//!
//! Cost (§2.4): `4 ℓ_goal + ℓ_touch + ℓ_roll` with `ℓ_goal` the log shape (α = 10, β = 0.1,
//! γ = 1e-5, quadratic ramp) on `block site − (goal centre + 0.05·(1,1,1))`, `ℓ_touch` the same
//! shape without ramp on `½(left + right) − block site`, `ℓ_roll = ½·10·q₄²`. The paper's
//! variant ([`PusherCostShape::Sqrt`]) uses the sqrt shape for both site terms. Metric (§2.7):
//! planar distance of block centre and goal centre at `T − 1`, solved below 0.10 m.
//! Initial controller (§2.5): `init_lqr` with gains 1, `init_var` 10, actuated positions
//! `q₀…q₃` and velocities `q̇₀…q̇₃` (or the reference's contiguous layout, [`InitLayout`]).

use std::sync::Arc;

use cost::{CostConfig, CostState, LogHessian, Loss, Ramp};
use kl_lqr::InitLqrParams;
use nalgebra::{Isometry3, Point3, Vector3};
use physics::{Actuator, Body, Geom, Inertial, Joint, JointState, Model, Scene, Shape, Site};

use crate::error::Result;
use crate::fk_cost::CostSites;
use crate::layout::InitLayout;
use crate::task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};

/// The control period `dt`, s.
pub const CONTROL_PERIOD: f64 = 0.05;
/// Default physics steps per control step ([`PusherConfig::substeps`]): h = 0.002 s.
pub const SUBSTEPS: usize = 25;
/// Episode length.
pub const HORIZON: usize = 100;

/// Block centre `(x, z)` and goal centre `(x, z)` of the four conditions (§2.2).
pub const CONDITIONS: [([f64; 2], [f64; 2]); 4] = [
    ([0.65, -0.90], [1.60, -0.25]),
    ([1.00, 0.45], [0.20, 1.00]),
    ([0.90, 0.90], [1.25, 0.40]),
    ([0.50, 0.90], [-0.40, 0.75]),
];

/// The block site's offset from the block centre and the goal site's from the goal centre.
const BLOCK_SITE: f64 = 0.025;
const GOAL_SITE: f64 = 0.05;

/// Loss shape of the two site terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PusherCostShape {
    /// The released config: log shape (the reference's `CostFK` default).
    #[default]
    Log,
    /// The paper's appendix 8.3.1: sqrt shape (Eq. 8).
    Sqrt,
}

/// Pusher settings (defaults = the released config with the log-Hessian fixed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PusherConfig {
    /// Shape of the site terms.
    pub shape: PusherCostShape,
    /// The log shape's Hessian: exact (default) or the reference's (docs/reference.md §13 row 4).
    pub log_hessian: LogHessian,
    /// The initial controller's index layout (the arm's 4 angles and their velocities).
    pub init_layout: InitLayout,
    /// Physics steps per 0.05 s control step. Default 25 (h = 0.002 s). Both backends stay
    /// within the MuJoCo yardstick's tolerances up to 5 (h = 0.01 s, 63 % of the contact-free
    /// budget; docs/engines.md §3.7), five times fewer steps per episode.
    pub substeps: usize,
}

impl Default for PusherConfig {
    fn default() -> Self {
        Self {
            shape: PusherCostShape::default(),
            log_hessian: LogHessian::default(),
            init_layout: InitLayout::default(),
            substeps: SUBSTEPS,
        }
    }
}

fn capsule(a: [f64; 3], b: [f64; 3], r: f64) -> Geom {
    // The arm and the palm touch only the block: arm bits 1, block bits 2.
    Geom::capsule_between(Point3::from(a), Point3::from(b), r).with_collision(1, 2)
}

/// The scene with the block centre at `block` and the goal site for the goal centre at `goal`
/// (both `(x, z)`), `substeps` physics steps per control step.
pub fn scene(block: [f64; 2], goal: [f64; 2], substeps: usize) -> Scene {
    let mut s = Scene::new("pusher", CONTROL_PERIOD / substeps as f64, substeps);
    s.static_geoms
        .push(capsule([0.0, -0.1, 0.0], [0.0, 0.1, 0.0], 0.12));
    let link_inertial = || {
        Inertial::diagonal(
            1.6286,
            Vector3::new(0.2, 0.0, 0.0),
            Vector3::new(0.0028338, 0.033008, 0.033008),
        )
    };
    let arm_joint =
        |name: &str, axis: Vector3<f64>| Joint::hinge(name, axis).with_damping_armature(0.5, 0.04);
    let mut parent = None;
    for (k, name) in ["proximal_j_1", "distal_j_1", "distal_j_2"]
        .iter()
        .enumerate()
    {
        let joint = arm_joint(name, Vector3::y());
        let joint = if k == 0 {
            joint
        } else {
            joint.with_range(-2.3213, 2.3)
        };
        let pose = if k == 0 {
            Isometry3::identity()
        } else {
            Isometry3::translation(0.4, 0.0, 0.0)
        };
        parent = Some(
            s.add_body(
                Body::new(format!("link{}", k + 1), parent, pose, link_inertial())
                    .with_joint(joint)
                    .with_geom(capsule([0.0; 3], [0.4, 0.0, 0.0], 0.06)),
            ),
        );
    }
    let gripper = s.add_body(
        Body::new(
            "gripper",
            parent,
            Isometry3::translation(0.4, 0.0, 0.0),
            Inertial::diagonal(
                1.44765,
                Vector3::new(0.05278, 0.0, 0.0),
                Vector3::new(0.043182, 0.05065, 0.0085878),
            ),
        )
        .with_joint(arm_joint("distal_j_3", Vector3::x()).with_range(-3.3213, 3.3))
        .with_geom(capsule([0.0, 0.0, -0.2], [0.0, 0.0, 0.2], 0.04))
        .with_geom(capsule([0.0, 0.0, -0.2], [0.2, 0.0, -0.2], 0.04))
        .with_geom(capsule([0.0, 0.0, 0.2], [0.2, 0.0, 0.2], 0.04)),
    );
    let half = 0.05;
    let box_inertia = |m: f64| Vector3::repeat(m * (2.0 * half) * (2.0 * half) / 6.0);
    let carriage = s.add_body(
        Body::new(
            "block_carriage",
            None,
            Isometry3::translation(block[0], 0.0, block[1]),
            Inertial::diagonal(0.02, Vector3::zeros(), box_inertia(0.02)),
        )
        .with_joint(
            Joint::slide("obj_slidez", Vector3::z())
                .with_range(-10.3213, 10.3)
                .with_damping_armature(0.07, 0.0),
        ),
    );
    let block_body = s.add_body(
        Body::new(
            "block",
            Some(carriage),
            Isometry3::identity(),
            Inertial::diagonal(0.02, Vector3::zeros(), box_inertia(0.02)),
        )
        .with_joint(
            Joint::slide("obj_slidex", Vector3::x())
                .with_range(-10.3213, 10.3)
                .with_damping_armature(0.07, 0.02),
        )
        .with_geom(
            Geom::new(
                Shape::Box {
                    half_extents: Vector3::repeat(half),
                },
                Isometry3::identity(),
            )
            .with_collision(2, 1),
        ),
    );
    let site = |name: &str, body, pos: [f64; 3]| Site {
        name: name.into(),
        body,
        pos: Point3::from(pos),
    };
    s.sites
        .push(site("tip arml", Some(gripper), [0.1, 0.0, -0.2]));
    s.sites
        .push(site("tip armr", Some(gripper), [0.1, 0.0, 0.2]));
    s.sites
        .push(site("obj_pos", Some(block_body), [BLOCK_SITE; 3]));
    s.sites.push(site(
        "goal_pos",
        None,
        [goal[0] + GOAL_SITE, GOAL_SITE, goal[1] + GOAL_SITE],
    ));
    for (j, name) in ["proximal_j_1", "distal_j_1", "distal_j_2", "distal_j_3"]
        .iter()
        .enumerate()
    {
        s.actuators.push(Actuator {
            name: (*name).into(),
            joint: j,
            gear: 1.0,
            ctrl_range: Some((-2.0, 2.0)),
        });
    }
    s
}

/// The four-condition pusher task.
pub fn task(config: &PusherConfig) -> Result<Task> {
    let loss = match config.shape {
        PusherCostShape::Log => Loss::logl2(0.1, 10.0, 1e-5, config.log_hessian),
        PusherCostShape::Sqrt => Loss::l1l2(0.1, 10.0, 1e-5),
    };
    let conditions = CONDITIONS
        .iter()
        .map(|&(block, goal)| {
            let model = Arc::new(Model::new(scene(block, goal, config.substeps))?);
            let goal_target = Vector3::new(goal[0], 0.0, goal[1]) + Vector3::repeat(GOAL_SITE);
            let to_goal: CostTerm = Arc::new(
                CostSites::new(model.clone(), vec![(2, 1.0)], goal_target, loss)?
                    .with_ramp(Ramp::Quadratic),
            );
            let touch: CostTerm = Arc::new(CostSites::new(
                model.clone(),
                vec![(0, 0.5), (1, 0.5), (2, -1.0)],
                Vector3::zeros(),
                loss,
            )?);
            let roll: CostTerm = Arc::new(CostConfig::State(CostState {
                indices: Some(vec![3]),
                target: vec![0.0],
                wp: vec![1.0],
                ramp: Ramp::Constant,
                wp_final_multiplier: 1.0,
                loss: Loss::l1l2(0.0, 10.0, 1e-5),
            }));
            Ok(Condition {
                initial: JointState::at_rest(vec![0.0; model.nq()]),
                model,
                cost: TaskCost {
                    terms: vec![(4.0, to_goal), (1.0, touch), (1.0, roll)],
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    // The arm's angles are x[0..4], their velocities x[6..10] (after the block's two slides).
    let indices = config.init_layout.actuated(4, 6);
    let task = Task {
        name: "pusher".into(),
        horizon: HORIZON,
        conditions,
        init: InitLqrParams {
            init_var: 10.0,
            init_gains: vec![1.0; 4],
            init_acc: vec![0.0; 4],
            indices: Some(indices),
            ..InitLqrParams::default()
        },
        metric: Metric {
            description: "final planar block-goal distance, m",
            kind: MetricKind::SiteDistance {
                a: (2, Vector3::repeat(BLOCK_SITE)),
                b: (3, Vector3::repeat(GOAL_SITE)),
                axes: [true, false, true],
            },
            success_below: 0.10,
        },
    };
    task.validate()?;
    Ok(task)
}
