//! Power-plug insertion (docs/tasks.md §5; the paper's real-PR2 task §6.2, simulated on the
//! reference's `pr2_arm3d.xml` peg-insertion setup).
//!
//! Model (§5), zero gravity: the 7-DoF PR2 arm of [`crate::pr2_arm`] with its shoulder-pan body
//! at [`BASE`] plus the condition's offset, holding a plug welded to its tool frame: a housing
//! box 0.04 × 0.03 × 0.05 m centred at tool (0, 0, −0.035) and two flat prongs 0.0064 × 0.0020
//! × 0.016 m centred at tool (0, ±0.00635, −0.068), all of density [`PLUG_DENSITY`]. The socket
//! is a fixed block 0.08 × 0.08 × 0.04 m with its top face at z = −0.40, centred at
//! (0, 0.30), built from six static boxes around two slots 0.0084 × 0.0040 m, 0.020 m deep,
//! centred at (0, 0.30 ± 0.00635): 1 mm of clearance on every side of a prong. Only the plug
//! touches the socket (no arm geom collides, as in the reference), with Coulomb friction
//! μ = [`FRICTION`], no restitution, a contact margin of [`CONTACT_MARGIN`] and a contact time
//! constant of [`CONTACT_TIME_CONSTANT`] (stiffer than MuJoCo's default 0.02 s, so that a
//! pressed prong sinks well under a millimetre into the face). Physics step 0.002 s
//! ([`SUBSTEPS`] per 0.05 s control step, [`PlugConfig::substeps`]), `T = 100`.
//!
//! Sites and targets: the two prong tips (tool (0, ±0.00635, −0.076)) and the housing top
//! (tool (0, 0, −0.01)); seated, the housing rests on the face and the targets are
//! [`TARGETS`]: the tips at (0, 0.30 ± 0.00635, −0.416) (16 mm in, 4 mm above the slot
//! bottoms) and the housing top at (0, 0.30, −0.35).
//!
//! State (dX = 32): q (7), q̇ (7), the three plug points (9), their finite-difference
//! velocities (9). §5 asks for the points *relative to their targets*; the state layout
//! ([`crate::StateLayout`]) stores world positions, and the targets are fixed in the world, so
//! the state holds the world points and the cost subtracts the targets (the same information,
//! shifted by a constant). dU = 7.
//!
//! Cost (§5, the reference peg example's weights, sqrt shape), with `e_t` the 9-D residual of
//! the three points from their targets and `g` = [`pr2_arm::PR2_GAINS`]:
//!
//! ```text
//! ℓ_t = ½ Σ_i (1e-3 / g_i) u_i²  +  ½·10·|e_t|² + 0.1·√(1e-5 + |e_t|²)
//!       + [t = T−1] · 1.0·√(1e-5 + 100·|e_T|²)
//! ```
//!
//! the point terms as [`CostSites`] (derivatives through the site Jacobians onto the joint
//! angles, Gauss–Newton), the last one with the final-only ramp and final multiplier 10.
//! Metric: the larger of the two prong tips' distances from their targets at `t = T − 1`
//! ([`MetricKind::MaxSiteError`]), inserted below [`SEATED_WITHIN`] = 5 mm (≥ 11 mm engaged).
//! Conditions: the arm base at [`BASE`] (one condition, the paper's single-instance TVLG
//! comparison, [`PlugConditions::Single`]) or at the reference's four offsets
//! [`BASE_OFFSETS`] (±0.08, ±0.08, 0). Initial controller: `init_lqr` as the reference's
//! real-PR2 example (§4): gains `1/g`, `init_var` 1, stiffness 0.5, stiffness_vel 0.25,
//! final_weight 50.
//!
//! Why contact-rich, and what LQR-FLM cannot model: the episode passes through distinct
//! contact modes with stiff transitions — free motion, a prong landing on the socket face
//! (which stops the motion along z at once and adds friction against sliding), a prong
//! catching a slot edge, sliding down a slot with 1 mm of clearance, and jamming when the plug
//! tilts and friction locks the prongs against the slot walls. A linear-Gaussian dynamics model
//! fitted per time step across samples averages these modes (samples that enter the slots and
//! samples that hit the face at the same step), so its prediction is wrong for both near the
//! socket: the LQR step trusts the average and pushes towards a target the face blocks, which
//! is where the paper's LQR-FLM succeeds only 60 % of the time.

use std::sync::Arc;

use cost::{CostAction, CostConfig, Loss, Ramp};
use nalgebra::{Isometry3, Point3, Vector3};
use physics::{Body, ContactParams, Geom, JointState, Model, Scene, Shape, Site};

use crate::error::Result;
use crate::fk_cost::{CostSites, SiteResidual};
use crate::inertia;
use crate::pr2_arm::{self, ArmGeoms, Tool, ARM_DOF, PR2_GAINS};
use crate::task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};

/// The control period `dt`, s.
pub const CONTROL_PERIOD: f64 = 0.05;
/// Default physics steps per control step ([`PlugConfig::substeps`]): h = 0.002 s.
pub const SUBSTEPS: usize = 25;
/// Episode length.
pub const HORIZON: usize = 100;

/// The shoulder-pan body's position before the condition's offset.
pub const BASE: [f64; 3] = [0.0, -0.188, 0.0];
/// The reference peg example's four base offsets (added to the shoulder-pan body).
pub const BASE_OFFSETS: [[f64; 3]; 4] = [
    [0.08, 0.08, 0.0],
    [0.08, -0.08, 0.0],
    [-0.08, -0.08, 0.0],
    [-0.08, 0.08, 0.0],
];
/// The arm's initial joint angles (the reference peg pose), at rest.
pub const INITIAL_ARM: [f64; ARM_DOF] = [0.1, 0.1, -1.54, -1.7, 1.54, -0.2, 0.0];

/// Site index of the prong tip at tool +y.
pub const TIP_LEFT: usize = 0;
/// Site index of the prong tip at tool −y.
pub const TIP_RIGHT: usize = 1;
/// Site index of the housing top.
pub const HOUSING_TOP: usize = 2;

/// Half the prong spacing (NEMA-like 12.7 mm between prong centres), m.
pub const PRONG_OFFSET: f64 = 0.00635;
/// Half extents of a prong (x, y, z), m.
pub const PRONG_HALF: [f64; 3] = [0.0032, 0.0010, 0.008];
/// A prong's centre in the tool frame (z), m.
pub const PRONG_Z: f64 = -0.068;
/// Half extents of the housing, m, centred at tool (0, 0, [`HOUSING_Z`]).
pub const HOUSING_HALF: [f64; 3] = [0.02, 0.015, 0.025];
/// The housing's centre in the tool frame (z), m.
pub const HOUSING_Z: f64 = -0.035;
/// Density of the plug, kg/m³.
pub const PLUG_DENSITY: f64 = 1000.0;

/// The socket's centre (x, y) in the world, m.
pub const SOCKET_CENTRE: [f64; 2] = [0.0, 0.30];
/// Height of the socket's top face, m.
pub const SOCKET_TOP: f64 = -0.40;
/// Half width of the square socket block, m.
pub const SOCKET_HALF: f64 = 0.04;
/// The socket block's height, m.
pub const SOCKET_HEIGHT: f64 = 0.04;
/// Half extents of a slot in x and y, m (1 mm wider than a prong on every side).
pub const SLOT_HALF: [f64; 2] = [0.0042, 0.0020];
/// Depth of the slots, m.
pub const SLOT_DEPTH: f64 = 0.020;

/// The targets of the three sites (prong tips, housing top) with the plug seated, world frame.
pub const TARGETS: [[f64; 3]; 3] = [
    [0.0, 0.30 + PRONG_OFFSET, -0.416],
    [0.0, 0.30 - PRONG_OFFSET, -0.416],
    [0.0, 0.30, -0.35],
];
/// Inserted when both prong tips end within this of their targets, m.
pub const SEATED_WITHIN: f64 = 0.005;

/// Coulomb friction between plug and socket.
pub const FRICTION: f64 = 0.3;
/// Contact margin, m (every geom grows by half of it in both engines: small against the 1 mm
/// clearance).
pub const CONTACT_MARGIN: f64 = 2e-4;
/// Contact time constant, s (MuJoCo `solref`, critically damped).
pub const CONTACT_TIME_CONSTANT: f64 = 0.01;

/// Which arm-base positions are conditions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PlugConditions {
    /// One condition, the base at [`BASE`] (the paper's single-instance comparison).
    #[default]
    Single,
    /// Four conditions, the base at [`BASE`] plus each of [`BASE_OFFSETS`].
    Offsets,
}

impl PlugConditions {
    /// The base offsets of the conditions.
    pub fn offsets(self) -> Vec<[f64; 3]> {
        match self {
            Self::Single => vec![[0.0; 3]],
            Self::Offsets => BASE_OFFSETS.to_vec(),
        }
    }
}

/// Plug settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlugConfig {
    /// Physics steps per 0.05 s control step. Default [`SUBSTEPS`] (h = 0.002 s).
    pub substeps: usize,
    /// The conditions. Default one.
    pub conditions: PlugConditions,
}

impl Default for PlugConfig {
    fn default() -> Self {
        Self {
            substeps: SUBSTEPS,
            conditions: PlugConditions::default(),
        }
    }
}

/// The plug welded to the tool frame: the housing is the tool-frame body, the prongs are
/// welded to it (added by [`scene`]).
fn housing() -> Tool {
    Tool {
        inertial: inertia::solid_box_at(PLUG_DENSITY, HOUSING_HALF, [0.0, 0.0, HOUSING_Z]),
        geoms: vec![plug_box(HOUSING_HALF, [0.0, 0.0, HOUSING_Z])],
    }
}

/// A plug geom: touches the socket only (plug bits 1/2, socket bits 2/1).
fn plug_box(half: [f64; 3], centre: [f64; 3]) -> Geom {
    Geom::new(
        Shape::Box {
            half_extents: Vector3::from(half),
        },
        Isometry3::translation(centre[0], centre[1], centre[2]),
    )
    .with_collision(1, 2)
}

/// The socket's static boxes `(centre, half extents)`, world frame: the bottom slab under the
/// slots, and around the slots (|x| ≤ 0.0042, y = 0.30 ± 0.00635 ± 0.002) two side blocks and
/// three blocks of the middle strip.
pub fn socket_boxes() -> Vec<([f64; 3], [f64; 3])> {
    let [cx, cy] = SOCKET_CENTRE;
    let s = SOCKET_HALF;
    let [sx, sy] = SLOT_HALF;
    let slab = 0.5 * (SOCKET_HEIGHT - SLOT_DEPTH);
    let bottom = SOCKET_TOP - SOCKET_HEIGHT;
    let layer_z = SOCKET_TOP - 0.5 * SLOT_DEPTH;
    let half_z = 0.5 * SLOT_DEPTH;
    let side = 0.5 * (s - sx);
    // The middle strip's y intervals (relative to the centre) between and beside the slots.
    let inner = PRONG_OFFSET - sy;
    let outer = PRONG_OFFSET + sy;
    let strip = |lo: f64, hi: f64| {
        (
            [cx, cy + 0.5 * (lo + hi), layer_z],
            [sx, 0.5 * (hi - lo), half_z],
        )
    };
    vec![
        ([cx, cy, bottom + slab], [s, s, slab]),
        ([cx - sx - side, cy, layer_z], [side, s, half_z]),
        ([cx + sx + side, cy, layer_z], [side, s, half_z]),
        strip(-s, -outer),
        strip(-inner, inner),
        strip(outer, s),
    ]
}

/// The scene with the arm base moved by `offset` (world frame) and `substeps` physics steps
/// per control step.
pub fn scene(offset: [f64; 3], substeps: usize) -> Scene {
    let mut s = Scene::new("plug", CONTROL_PERIOD / substeps as f64, substeps);
    s.contact = ContactParams {
        time_constant: CONTACT_TIME_CONSTANT,
        friction: Some(FRICTION),
        restitution: 0.0,
        margin: CONTACT_MARGIN,
        ..ContactParams::default()
    };
    let base = Vector3::from(BASE) + Vector3::from(offset);
    let arm = pr2_arm::add_arm(&mut s, base, housing(), ArmGeoms::Visual);
    for (name, side) in [("prong_left", 1.0), ("prong_right", -1.0)] {
        let centre = [0.0, side * PRONG_OFFSET, PRONG_Z];
        s.add_body(
            Body::new(
                name,
                Some(arm.tool),
                Isometry3::translation(centre[0], centre[1], centre[2]),
                inertia::solid_box(PLUG_DENSITY, PRONG_HALF),
            )
            .with_geom(plug_box(PRONG_HALF, [0.0; 3])),
        );
    }
    let tip = PRONG_Z - PRONG_HALF[2];
    let top = HOUSING_Z + HOUSING_HALF[2];
    for (name, pos) in [
        ("prong_tip_left", [0.0, PRONG_OFFSET, tip]),
        ("prong_tip_right", [0.0, -PRONG_OFFSET, tip]),
        ("housing_top", [0.0, 0.0, top]),
    ] {
        s.sites.push(Site {
            name: name.into(),
            body: Some(arm.tool),
            pos: Point3::from(pos),
        });
    }
    for (centre, half) in socket_boxes() {
        let mut g = plug_box(half, centre);
        (g.contype, g.conaffinity) = (2, 1);
        s.static_geoms.push(g);
    }
    s
}

/// The initial joint state: [`INITIAL_ARM`] at rest.
pub fn initial_state() -> JointState {
    JointState::at_rest(INITIAL_ARM.to_vec())
}

/// The three site residuals from their targets (9-D when stacked).
fn residuals() -> Vec<SiteResidual> {
    [TIP_LEFT, TIP_RIGHT, HOUSING_TOP]
        .into_iter()
        .map(|s| SiteResidual {
            points: vec![(s, 1.0)],
            target: Vector3::from(TARGETS[s]),
        })
        .collect()
}

/// The plug task over the given arm-base offsets (one condition each).
pub fn task_from_offsets(config: &PlugConfig, offsets: &[[f64; 3]]) -> Result<Task> {
    let conditions = offsets
        .iter()
        .map(|&offset| {
            let model = Arc::new(Model::new(scene(offset, config.substeps))?);
            let torque: CostTerm = Arc::new(CostConfig::Action(CostAction {
                wu: PR2_GAINS.iter().map(|g| 1e-3 / g).collect(),
            }));
            let points: CostTerm = Arc::new(CostSites::stacked(
                model.clone(),
                residuals(),
                Loss::l1l2(0.1, 10.0, 1e-5),
            )?);
            let last: CostTerm = Arc::new(
                CostSites::stacked(model.clone(), residuals(), Loss::l1l2(1.0, 0.0, 1e-5))?
                    .with_ramp(Ramp::FinalOnly)
                    .with_final_multiplier(10.0),
            );
            Ok(Condition {
                initial: initial_state(),
                model,
                cost: TaskCost {
                    terms: vec![(1.0, torque), (1.0, points), (1.0, last)],
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let task = Task {
        name: "plug".into(),
        horizon: HORIZON,
        conditions,
        init: pr2_arm::real_pr2_init(ARM_DOF),
        metric: Metric {
            description: "largest final prong-tip distance from its target, m",
            kind: MetricKind::MaxSiteError {
                targets: [TIP_LEFT, TIP_RIGHT]
                    .map(|s| (s, Vector3::from(TARGETS[s])))
                    .into(),
            },
            success_below: SEATED_WITHIN,
        },
    };
    task.validate()?;
    Ok(task)
}

/// The plug task with the configured conditions.
pub fn task(config: &PlugConfig) -> Result<Task> {
    task_from_offsets(config, &config.conditions.offsets())
}
