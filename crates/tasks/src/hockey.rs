//! Hockey (docs/tasks.md §4; the paper's real-PR2 task §6.2 and appendix 8.3.2, simulated):
//! the 7-DoF PR2 arm holds a stick and must hit a puck into a goal 1.4 m away.
//!
//! Model (§4): the arm of [`crate::pr2_arm`] with its shoulder pan at the world origin, every
//! arm and stick body gravity-compensated ([`physics::Body::gravcomp`] 1) while the puck falls
//! under the scene's gravity −[`GRAVITY`] along z. The stick is welded to the tool frame: a
//! shaft capsule of radius [`SHAFT_RADIUS`] from tool (0, 0, 0) to (0, 0, −0.8) (the
//! tool-frame body) and a blade box 0.20 × 0.02 × 0.06 m centred at tool (0.10, 0, −0.80) (a
//! body welded to it), density [`STICK_DENSITY`] (0.41 kg). The floor is the plane
//! z = [`FLOOR_Z`]; the puck is [`physics::puck::HOCKEY_PUCK`] on its slides and hinge
//! ([`physics::Puck::add`]), starting at rest at [`PUCK_START`] with its bottom the contact
//! margin above the floor (where a resting contact holds it). The puck rests on a *skid*, a
//! sphere at its centre whose radius is the half height (its bottom is the puck's), and its
//! collision cylinder (for the stick, the arm and the walls) stops [`RIM_LIFT`] short of the
//! bottom, so it never reaches the floor: the one floor contact lies under the centre, and
//! friction decelerates the puck by `μ g` against its velocity without a torque (Bullet's
//! cylinder–plane contact is a single point on the rim, which spins a sliding puck and sends
//! it in circles). The goal's three walls ([`goal_walls`]) are static boxes 0.10 m tall,
//! 0.02 m thick, around the interior x ∈ 0.65 + δ ± 0.19, y ∈ [1.20, 1.40]; δ is the
//! condition's lateral offset.
//!
//! Contacts (per-geom materials, the pair taking the larger of each coefficient): puck–floor
//! μ 0.15, plastic; puck–stick μ 0.3, restitution 0.5; puck–walls μ 0.3, restitution 0.3;
//! stick–floor μ 0.3 (restitution 0.5, the stick's); the arm's own geoms touch the puck and the
//! floor (μ 0.3, plastic); no self-collision ([`ROBOT`], [`PUCK`], [`FLOOR`], [`WALLS`] bits).
//! Physics step 0.002 s ([`SUBSTEPS`] per 0.05 s control step), `T` = [`HORIZON`].
//!
//! State: `q` and `q̇` of all 11 joints — the arm's 7, then the puck's (z, x, y, spin),
//! displacements from its start — and the five sites heel, toe, shaft top, puck centre, goal
//! target ([`HEEL`], [`TOE`], [`SHAFT_TOP`], [`PUCK_CENTRE`], [`GOAL_TARGET`]) with their
//! finite-difference velocities: dX = 22 + 30 = 52 (§4's 44 counts only the arm's joints; the
//! state convention §0.2 includes passive object joints). dU = 7.
//!
//! Cost (§4, the paper's Eq. 8 terms with linear ramps `r_t = (t+1)/T`):
//!
//! ```text
//! ℓ_t = 100·√(1e-5 + r_t²·|p_xy − g_xy|²)                        (ℓ_goal)
//!     + ½·0.1·r_t·|e_t|² + 1e-4·√(1e-5 + r_t²·|e_t|²)           (ℓ_arm)
//!     + ½ Σ_i (5e-3 / g_i) u_i²                                  (torque)
//! ```
//!
//! with `p` the puck centre, `g` the goal target, `e_t` the 9-D residual of the three stick
//! points from their positions at [`Q_STRIKE`] and `g_i` = [`PR2_GAINS`]; both point terms are
//! [`CostSites`] (the puck's Jacobian reaches its slides). Metric: the signed distance of the
//! puck centre from the goal interior in the plane at `t = T − 1` ([`MetricKind::OutsideBox`],
//! the interior a box about the goal-target site, so one metric serves every offset), scored
//! below 0. Initial controller: `init_lqr` as the reference's real-PR2 example (gains `1/g`,
//! `init_var` 1, stiffness 0.5, stiffness_vel 0.25, final_weight 50) on the arm's joints.
//!
//! Why contact-rich, and what LQR-FLM cannot model: the outcome is fixed by an impact of a few
//! milliseconds between blade and puck, after which the puck only slides under friction; the
//! puck cost is flat until the impact, and a small change of timing or blade angle sends the
//! puck elsewhere. A linear-Gaussian model fitted per time step across samples mixes samples
//! that hit the puck with samples that miss it, and the post-impact puck velocity is a
//! discontinuous function of the arm's state: the LQR step cannot see which way to move the
//! arm to steer the puck, which is where PILQR's model-free PI² step has to take over.

use std::sync::Arc;

use cost::{CostAction, CostConfig, Loss, Ramp};
use nalgebra::{Isometry3, Point3, Vector3};
use physics::puck::HOCKEY_PUCK;
use physics::{Body, ContactParams, Geom, JointState, Model, Scene, Shape, Site};

use crate::error::{invalid, Result};
use crate::fk_cost::{CostSites, SiteResidual};
use crate::inertia;
use crate::pr2_arm::{self, ArmGeoms, Tool, ARM_DOF, PR2_GAINS};
use crate::task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};

/// The control period `dt`, s.
pub const CONTROL_PERIOD: f64 = 0.05;
/// Default physics steps per control step ([`HockeyConfig::substeps`]): h = 0.002 s.
pub const SUBSTEPS: usize = 25;
/// Episode length.
pub const HORIZON: usize = 100;
/// Gravity on the puck, m/s² (along −z; the arm and stick are compensated).
pub const GRAVITY: f64 = 9.81;
/// Joints of the model: the arm's 7 and the puck's 4.
pub const NQ: usize = ARM_DOF + 4;
/// Model index of the puck's first joint (its z slide; then x, y, spin).
pub const PUCK_JOINT: usize = ARM_DOF;

/// The pre-strike pose (§4): shaft vertical, blade bottom 1 cm above the floor, blade face
/// normal +y, 5 cm behind the puck. The stick points here are ℓ_arm's targets.
pub const Q_STRIKE: [f64; ARM_DOF] = [-1.189, -0.401, -2.228, -1.995, 2.535, -0.915, -0.556];
/// How far x₀'s shoulder pan is turned back from [`Q_STRIKE`], rad.
pub const PAN_BACK: f64 = 0.5;

/// Radius of the stick's shaft, m.
pub const SHAFT_RADIUS: f64 = 0.015;
/// Length of the shaft (tool z from 0 down to −0.8), m.
pub const SHAFT_LENGTH: f64 = 0.8;
/// Half extents of the blade (tool x, y, z), m.
pub const BLADE_HALF: [f64; 3] = [0.10, 0.01, 0.03];
/// The blade's centre in the tool frame, m.
pub const BLADE_CENTRE: [f64; 3] = [0.10, 0.0, -0.80];
/// Density of the stick, kg/m³.
pub const STICK_DENSITY: f64 = 500.0;
/// The stick's points in the tool frame: heel, toe, shaft top.
pub const STICK_POINTS: [[f64; 3]; 3] = [[0.0, 0.0, -0.8], [0.2, 0.0, -0.8], [0.0, 0.0, 0.0]];

/// Site index of the blade's heel.
pub const HEEL: usize = 0;
/// Site index of the blade's toe.
pub const TOE: usize = 1;
/// Site index of the shaft's top.
pub const SHAFT_TOP: usize = 2;
/// Site index of the puck's centre.
pub const PUCK_CENTRE: usize = 3;
/// Site index of the goal target (fixed in the world).
pub const GOAL_TARGET: usize = 4;

/// Height of the floor plane, m.
pub const FLOOR_Z: f64 = -0.90;
/// The puck centre's start in the plane, m.
pub const PUCK_START: [f64; 2] = [0.65, -0.20];

/// The goal's centre line x (before the condition's offset δ), m.
pub const GOAL_X: f64 = 0.65;
/// The y of the goal mouth, m (1.40 m from the puck's start).
pub const GOAL_MOUTH_Y: f64 = 1.20;
/// Depth of the goal interior (mouth to the back wall's inner face), m.
pub const GOAL_DEPTH: f64 = 0.20;
/// Half width of the goal interior (to the side walls' inner faces), m.
pub const GOAL_HALF_WIDTH: f64 = 0.19;
/// Thickness of the goal walls, m.
pub const WALL_THICKNESS: f64 = 0.02;
/// Height of the goal walls above the floor, m.
pub const WALL_HEIGHT: f64 = 0.10;
/// The NN goal set's lateral offsets δ, m (0.5 m apart).
pub const GOAL_OFFSETS: [f64; 3] = [-0.5, 0.0, 0.5];

/// How far the puck's collision cylinder stops short of its bottom, m (the skid below it
/// carries the puck on the floor).
pub const RIM_LIFT: f64 = 0.002;
/// Coulomb friction of the puck (and the floor): puck–floor μ.
pub const PUCK_FRICTION: f64 = 0.15;
/// Coulomb friction of the stick, the arm and the scene.
pub const STICK_FRICTION: f64 = 0.3;
/// Restitution of the stick (puck–stick).
pub const STICK_RESTITUTION: f64 = 0.5;
/// Coulomb friction of the goal walls.
pub const WALL_FRICTION: f64 = 0.3;
/// Restitution of the goal walls (puck–walls).
pub const WALL_RESTITUTION: f64 = 0.3;

/// Collision bit of the arm and stick (they touch the puck and the floor).
pub const ROBOT: u32 = 1;
/// Collision bit of the puck (it touches everything else; only its skid reaches the floor).
pub const PUCK: u32 = 2;
/// Collision bit of the floor (it touches the robot and the puck).
pub const FLOOR: u32 = 4;
/// Collision bit of the goal walls (they touch the puck only).
pub const WALLS: u32 = 8;

/// Hockey settings.
#[derive(Clone, Debug, PartialEq)]
pub struct HockeyConfig {
    /// Physics steps per 0.05 s control step. Default [`SUBSTEPS`] (h = 0.002 s).
    pub substeps: usize,
    /// Start at [`Q_STRIKE`] instead of the pan turned back by [`PAN_BACK`] (the easier
    /// variant). Default `false`.
    pub start_at_strike: bool,
    /// The goal offsets δ, one condition each. Default `[0]` (the TVLG comparison);
    /// [`GOAL_OFFSETS`] is the NN goal set.
    pub goal_offsets: Vec<f64>,
}

impl Default for HockeyConfig {
    fn default() -> Self {
        Self {
            substeps: SUBSTEPS,
            start_at_strike: false,
            goal_offsets: vec![0.0],
        }
    }
}

/// The puck centre's start, world frame: on [`PUCK_START`], its bottom the contact margin
/// above the floor.
pub fn puck_start(contact: &ContactParams) -> Vector3<f64> {
    let [x, y] = PUCK_START;
    Vector3::new(x, y, FLOOR_Z + HOCKEY_PUCK.half_height + contact.margin)
}

/// The goal target (the interior's centre at the puck centre's height) for offset `delta`.
pub fn goal_target(delta: f64, contact: &ContactParams) -> Vector3<f64> {
    Vector3::new(
        GOAL_X + delta,
        GOAL_MOUTH_Y + 0.5 * GOAL_DEPTH,
        puck_start(contact).z,
    )
}

/// The goal interior in the plane for offset `delta`: `(lower, upper)` corners (x, y).
pub fn goal_interior(delta: f64) -> ([f64; 2], [f64; 2]) {
    let x = GOAL_X + delta;
    (
        [x - GOAL_HALF_WIDTH, GOAL_MOUTH_Y],
        [x + GOAL_HALF_WIDTH, GOAL_MOUTH_Y + GOAL_DEPTH],
    )
}

/// The goal's three walls `(centre, half extents)`, world frame, for offset `delta`: the back
/// wall (0.42 m long) behind the interior, the two side walls (0.20 m) beside it.
pub fn goal_walls(delta: f64) -> [([f64; 3], [f64; 3]); 3] {
    let ([x0, y0], [x1, y1]) = goal_interior(delta);
    let (t, z) = (0.5 * WALL_THICKNESS, FLOOR_Z + 0.5 * WALL_HEIGHT);
    let hz = 0.5 * WALL_HEIGHT;
    let (xc, yc) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * (x1 - x0), 0.5 * (y1 - y0));
    [
        ([xc, y1 + t, z], [hx + 2.0 * t, t, hz]),
        ([x0 - t, yc, z], [t, hy, hz]),
        ([x1 + t, yc, z], [t, hy, hz]),
    ]
}

/// The stick's shaft, the tool-frame body (the blade is welded to it by [`scene`]).
fn shaft() -> Tool {
    let (top, bottom) = (Point3::origin(), Point3::new(0.0, 0.0, -SHAFT_LENGTH));
    Tool {
        inertial: inertia::capsule(STICK_DENSITY, top, bottom, SHAFT_RADIUS),
        geoms: vec![stick_geom(Geom::capsule_between(top, bottom, SHAFT_RADIUS))],
    }
}

/// A stick geom's bits and material.
fn stick_geom(g: Geom) -> Geom {
    g.with_collision(ROBOT, PUCK | FLOOR)
        .with_friction(STICK_FRICTION)
        .with_restitution(STICK_RESTITUTION)
}

/// The scene with the goal at lateral offset `delta` and `substeps` physics steps per
/// control step.
pub fn scene(delta: f64, substeps: usize) -> Scene {
    let mut s = Scene::new("hockey", CONTROL_PERIOD / substeps as f64, substeps);
    s.gravity = Vector3::new(0.0, 0.0, -GRAVITY);
    s.contact = ContactParams {
        friction: Some(STICK_FRICTION),
        ..ContactParams::default()
    };
    let arm = pr2_arm::add_arm(
        &mut s,
        Vector3::zeros(),
        shaft(),
        ArmGeoms::Colliding(ROBOT, PUCK | FLOOR),
    );
    s.add_body(
        Body::new(
            "blade",
            Some(arm.tool),
            Isometry3::translation(BLADE_CENTRE[0], BLADE_CENTRE[1], BLADE_CENTRE[2]),
            inertia::solid_box(STICK_DENSITY, BLADE_HALF),
        )
        .with_geom(stick_geom(Geom::new(
            Shape::Box {
                half_extents: Vector3::from(BLADE_HALF),
            },
            Isometry3::identity(),
        ))),
    );
    for b in &mut s.bodies[arm.base..] {
        b.gravcomp = 1.0;
    }
    let puck_geom = |shape: Shape, z: f64| {
        Geom::new(shape, Isometry3::translation(0.0, 0.0, z))
            .with_collision(PUCK, ROBOT | FLOOR | WALLS)
            .with_friction(PUCK_FRICTION)
            .with_restitution(0.0)
    };
    let hh = HOCKEY_PUCK.half_height;
    let rim = puck_geom(
        Shape::Cylinder {
            radius: HOCKEY_PUCK.radius,
            half_length: hh - 0.5 * RIM_LIFT,
        },
        0.5 * RIM_LIFT,
    );
    let skid = puck_geom(Shape::Sphere { radius: hh }, 0.0);
    let start = puck_start(&s.contact);
    let puck = HOCKEY_PUCK.add(&mut s, start, vec![rim, skid]);
    for (name, pos) in ["heel", "toe", "shaft_top"].into_iter().zip(STICK_POINTS) {
        s.sites.push(Site {
            name: name.into(),
            body: Some(arm.tool),
            pos: Point3::from(pos),
        });
    }
    s.sites.push(Site {
        name: "puck_centre".into(),
        body: Some(puck),
        pos: Point3::origin(),
    });
    s.sites.push(Site {
        name: "goal_target".into(),
        body: None,
        pos: Point3::from(goal_target(delta, &s.contact)),
    });
    s.static_geoms.push(
        Geom::new(Shape::Plane, Isometry3::translation(0.0, 0.0, FLOOR_Z))
            .with_collision(FLOOR, ROBOT | PUCK)
            .with_friction(PUCK_FRICTION)
            .with_restitution(0.0),
    );
    for (c, h) in goal_walls(delta) {
        s.static_geoms.push(
            Geom::new(
                Shape::Box {
                    half_extents: Vector3::from(h),
                },
                Isometry3::translation(c[0], c[1], c[2]),
            )
            .with_collision(WALLS, PUCK)
            .with_friction(WALL_FRICTION)
            .with_restitution(WALL_RESTITUTION),
        );
    }
    s
}

/// The initial joint state: the arm at [`Q_STRIKE`] (with the pan turned back by
/// [`PAN_BACK`] unless `start_at_strike`), the puck's joints at zero, all at rest.
pub fn initial_state(start_at_strike: bool) -> JointState {
    let mut q = vec![0.0; NQ];
    q[..ARM_DOF].copy_from_slice(&Q_STRIKE);
    if !start_at_strike {
        q[0] -= PAN_BACK;
    }
    JointState::at_rest(q)
}

/// The three stick points' world positions at [`Q_STRIKE`] (ℓ_arm's targets).
pub fn strike_points(model: &Model) -> Result<[Vector3<f64>; 3]> {
    let sites = model.site_positions(&initial_state(true).q)?;
    Ok([HEEL, TOE, SHAFT_TOP].map(|s| sites[s].coords))
}

/// The hockey task with one condition per goal offset of `config`.
pub fn task(config: &HockeyConfig) -> Result<Task> {
    let initial = initial_state(config.start_at_strike);
    if config.goal_offsets.is_empty() {
        return Err(invalid("HockeyConfig.goal_offsets", "is empty"));
    }
    if let Some(d) = config.goal_offsets.iter().find(|d| !d.is_finite()) {
        return Err(invalid(
            "HockeyConfig.goal_offsets",
            format!("{d} is not finite"),
        ));
    }
    let conditions = config
        .goal_offsets
        .iter()
        .map(|&delta| {
            let model = Arc::new(Model::new(scene(delta, config.substeps))?);
            let target = goal_target(delta, &model.scene().contact);
            let torque: CostTerm = Arc::new(CostConfig::Action(CostAction {
                wu: PR2_GAINS.iter().map(|g| 5e-3 / g).collect(),
            }));
            let mut goal = CostSites::new(
                model.clone(),
                vec![(PUCK_CENTRE, 1.0)],
                target,
                Loss::l1l2(1.0, 0.0, 1e-5),
            )?
            .with_ramp(Ramp::Linear);
            goal.wp = [1.0, 1.0, 0.0];
            let residuals = [HEEL, TOE, SHAFT_TOP]
                .into_iter()
                .zip(strike_points(&model)?)
                .map(|(s, target)| SiteResidual {
                    points: vec![(s, 1.0)],
                    target,
                })
                .collect();
            let arm = CostSites::stacked(model.clone(), residuals, Loss::l1l2(1e-4, 0.1, 1e-5))?
                .with_ramp(Ramp::Linear);
            let terms: Vec<(f64, CostTerm)> =
                vec![(100.0, Arc::new(goal)), (1.0, Arc::new(arm)), (1.0, torque)];
            Ok(Condition {
                initial: initial.clone(),
                model,
                cost: TaskCost { terms },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let task = Task {
        name: "hockey".into(),
        horizon: HORIZON,
        conditions,
        init: pr2_arm::real_pr2_init(NQ),
        metric: Metric {
            description: "signed distance of the final puck centre from the goal interior, m",
            kind: MetricKind::OutsideBox {
                site: PUCK_CENTRE,
                centre: GOAL_TARGET,
                half: Vector3::new(GOAL_HALF_WIDTH, 0.5 * GOAL_DEPTH, 0.0),
                axes: [true, true, false],
            },
            success_below: 0.0,
        },
    };
    task.validate()?;
    Ok(task)
}
