//! The reacher (docs/tasks.md §1): Gymnasium's 2-DoF planar arm, armature-dominated, no contacts.
//!
//! Model (§1.1): two capsule links of 0.1 m (mass 0.035605 kg, COM at mid-link,
//! `I_com = diag(1.738e-6, 3.918e-5, 3.918e-5)`), hinges about z with damping 1 and
//! armature 1 kg·m² (joint 0 unlimited, joint 1 within ±3 rad), a fingertip sphere
//! (0.0041888 kg) welded at 0.11 m on link 1, two motors of gear 200 clamped to ±1. The target
//! is a world-fixed site per condition. Physics step 0.002 s, 10 substeps per 0.02 s control
//! step (§0.6-1; [`ReacherConfig::substeps`]), `T = 50`. No geom collides.
//!
//! State (§1.4, dX = 16): `q (2) | q̇ (2) | fingertip xyz | target xyz | both points'
//! finite-difference velocities (6, the target's always 0)`; dU = 2.
//!
//! Cost: `1·√(1e-5 + ‖p_tip − p_target‖²) + ½·1e-3·‖u‖²` (paper Eq. 8 with α = 0, β = 1; the
//! torque weight is this project's choice, §1.4). Conditions: arm angles `U(−0.1, 0.1)` each,
//! zero velocities, targets uniform on the disk of radius 0.2 (rejection from the square) or,
//! with [`TargetDistribution::Square`], on the square as Gym ≤ 2018 drew them (§1.2). Metric:
//! final tip–target distance, solved below 0.02 m. Initial controller: `init_lqr` with gains
//! 100, `init_var` 1 (§1.4).

use std::f64::consts::PI;
use std::sync::Arc;

use cost::{CostAction, CostConfig, Loss};
use kl_lqr::{ActuatedIndices, InitLqrParams};
use nalgebra::{Isometry3, Point3, Vector3};
use physics::{Actuator, Body, Geom, Inertial, Joint, JointState, Model, Scene, Shape, Site};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::fk_cost::CostSites;
use crate::task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};

/// Control period, s.
pub const CONTROL_PERIOD: f64 = 0.02;
/// Default physics steps per control step (h = 0.002 s, docs/tasks.md §0.6-1).
pub const SUBSTEPS: usize = 10;
/// Episode length.
pub const HORIZON: usize = 50;

/// How targets are drawn (docs/tasks.md §1.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TargetDistribution {
    /// Uniform on the disk of radius 0.2 (Gym since 2019).
    #[default]
    Disk,
    /// Uniform on the square `[−0.2, 0.2]²` (Gym ≤ 2018, whose rejection test was `< 2`).
    Square,
}

/// Reacher settings with the defaults of docs/tasks.md §1.4.
#[derive(Clone, Debug, PartialEq)]
pub struct ReacherConfig {
    /// Target distribution. Default [`TargetDistribution::Disk`].
    pub targets: TargetDistribution,
    /// Number of training conditions. Default 16 (paper §6.1).
    pub train_conditions: usize,
    /// Seed of the training conditions. Default 16.
    pub train_seed: u64,
    /// Seed of the test set (a different stream). Default 300.
    pub test_seed: u64,
    /// Weight `wu` of the torque penalty `½ wu ‖u‖²`. Default 1e-3.
    pub torque_weight: f64,
    /// Physics steps per 0.02 s control step. Default 10 (h = 0.002 s). The integrator is
    /// first order: from rest under a constant torque the angle after `n` substeps is
    /// `(n+1)/n` times the exact one, so a one-control-step response is 10 % high at the
    /// default and 2.5 % high at 40 substeps; velocities are within 1 % at either.
    pub substeps: usize,
}

impl Default for ReacherConfig {
    fn default() -> Self {
        Self {
            targets: TargetDistribution::Disk,
            train_conditions: 16,
            train_seed: 16,
            test_seed: 300,
            torque_weight: 1e-3,
            substeps: SUBSTEPS,
        }
    }
}

/// One condition's draw: arm angles and target position (x, y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReacherDraw {
    /// Initial joint angles, rad.
    pub q: [f64; 2],
    /// Target position in the plane, m.
    pub target: [f64; 2],
}

/// `n` draws from the Gym reset distribution with a fixed seed.
pub fn draws(n: usize, seed: u64, targets: TargetDistribution) -> Vec<ReacherDraw> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q = [rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)];
            let target = loop {
                let g: [f64; 2] = [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)];
                if targets == TargetDistribution::Square || g[0].hypot(g[1]) < 0.2 {
                    break g;
                }
            };
            ReacherDraw { q, target }
        })
        .collect()
}

/// The deterministic debugging set (§1.4): arm at rest at `q = 0`, targets on two rings of 8,
/// radius 0.08 m at 22.5° + k·45° and 0.16 m at k·45°.
pub fn ring_draws() -> Vec<ReacherDraw> {
    let ring = |r: f64, phase: f64| {
        (0..8).map(move |k| {
            let a = phase + k as f64 * PI / 4.0;
            ReacherDraw {
                q: [0.0, 0.0],
                target: [r * a.cos(), r * a.sin()],
            }
        })
    };
    ring(0.08, PI / 8.0).chain(ring(0.16, 0.0)).collect()
}

/// The scene with the target at `(x, y, 0.01)` and `substeps` physics steps per control step.
pub fn scene(target: [f64; 2], substeps: usize) -> Scene {
    let mut s = Scene::new("reacher", CONTROL_PERIOD / substeps as f64, substeps);
    s.gravity = Vector3::new(0.0, 0.0, -9.81);
    let link_inertial = || {
        Inertial::diagonal(
            0.035605,
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(1.738e-6, 3.918e-5, 3.918e-5),
        )
    };
    let link_geom = || {
        Geom::capsule_between(Point3::origin(), Point3::new(0.1, 0.0, 0.0), 0.01)
            .with_collision(0, 0)
    };
    let joint = |name: &str| Joint::hinge(name, Vector3::z()).with_damping_armature(1.0, 1.0);
    let link0 = s.add_body(
        Body::new(
            "body0",
            None,
            Isometry3::translation(0.0, 0.0, 0.01),
            link_inertial(),
        )
        .with_joint(joint("joint0"))
        .with_geom(link_geom()),
    );
    let link1 = s.add_body(
        Body::new(
            "body1",
            Some(link0),
            Isometry3::translation(0.1, 0.0, 0.0),
            link_inertial(),
        )
        .with_joint(joint("joint1").with_range(-3.0, 3.0))
        .with_geom(link_geom()),
    );
    let (m_tip, r_tip) = (0.0041888, 0.01);
    let i_tip = 0.4 * m_tip * r_tip * r_tip;
    let tip = s.add_body(
        Body::new(
            "fingertip",
            Some(link1),
            Isometry3::translation(0.11, 0.0, 0.0),
            Inertial::diagonal(m_tip, Vector3::zeros(), Vector3::repeat(i_tip)),
        )
        .with_geom(
            Geom::new(Shape::Sphere { radius: r_tip }, Isometry3::identity()).with_collision(0, 0),
        ),
    );
    s.sites.push(Site {
        name: "fingertip".into(),
        body: Some(tip),
        pos: Point3::origin(),
    });
    s.sites.push(Site {
        name: "target".into(),
        body: None,
        pos: Point3::new(target[0], target[1], 0.01),
    });
    for (j, name) in ["joint0", "joint1"].iter().enumerate() {
        s.actuators.push(Actuator {
            name: (*name).into(),
            joint: j,
            gear: 200.0,
            ctrl_range: Some((-1.0, 1.0)),
        });
    }
    s
}

/// A reacher task over the given draws.
pub fn task_from_draws(config: &ReacherConfig, draws: &[ReacherDraw]) -> Result<Task> {
    let conditions = draws
        .iter()
        .map(|d| {
            let model = Arc::new(Model::new(scene(d.target, config.substeps))?);
            let distance: CostTerm = Arc::new(CostSites::new(
                model.clone(),
                vec![(0, 1.0), (1, -1.0)],
                Vector3::zeros(),
                Loss::l1l2(1.0, 0.0, 1e-5),
            )?);
            let torque: CostTerm = Arc::new(CostConfig::Action(CostAction {
                wu: vec![config.torque_weight; 2],
            }));
            Ok(Condition {
                model,
                initial: JointState::at_rest(d.q.to_vec()),
                cost: TaskCost {
                    terms: vec![(1.0, distance), (1.0, torque)],
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let task = Task {
        name: "reacher".into(),
        horizon: HORIZON,
        conditions,
        init: InitLqrParams {
            init_gains: vec![100.0; 2],
            indices: Some(ActuatedIndices {
                positions: vec![0, 1],
                velocities: vec![2, 3],
            }),
            ..InitLqrParams::default()
        },
        metric: Metric {
            description: "final fingertip-target distance, m",
            kind: MetricKind::SiteDistance {
                a: (0, Vector3::zeros()),
                b: (1, Vector3::zeros()),
                axes: [true; 3],
            },
            success_below: 0.02,
        },
    };
    task.validate()?;
    Ok(task)
}

/// The training task: `train_conditions` seeded draws.
pub fn task(config: &ReacherConfig) -> Result<Task> {
    let d = draws(config.train_conditions, config.train_seed, config.targets);
    task_from_draws(config, &d)
}

/// The test set: `episodes` draws from the test seed (300 in the paper).
pub fn test_task(config: &ReacherConfig, episodes: usize) -> Result<Task> {
    let d = draws(episodes, config.test_seed, config.targets);
    task_from_draws(config, &d)
}
