//! The 7-DoF PR2 right arm of the reference's `pr2_arm3d.xml` (docs/tasks.md §4, "Arm"), built
//! into any [`Scene`] with a pluggable tool in its tool frame (the plug of §5, the hockey
//! stick of §4), and the link mass properties it shares with the door's 6-DoF arm (§3.1).
//!
//! Chain (positions in the parent frame, no fixed pre-rotations; every joint has armature
//! [`ARMATURE`]):
//!
//! | body | placement | joint: axis, range rad, damping |
//! | --- | --- | --- |
//! | shoulder pan | the base position | z, [`PAN_RANGE`], 10 |
//! | shoulder lift | (0.1, 0, 0) | y, [`LIFT_RANGE`], 10 |
//! | upper-arm roll | (0, 0, 0) | x, [`UPPER_ROLL_RANGE`], 0.1 |
//! | upper arm | (0, 0, 0), welded | — |
//! | elbow flex | (0.4, 0, 0) | y, [`ELBOW_RANGE`], 1 |
//! | forearm roll | (0, 0, 0) | x, unlimited, 0.1 |
//! | forearm | (0, 0, 0), welded | — |
//! | wrist flex | (0.321, 0, 0) | y, [`WRIST_FLEX_RANGE`], 0.1 |
//! | wrist roll | (0, 0, 0) | x, unlimited, 0.1 |
//! | palm | (0, 0, 0), welded | — |
//! | tool frame | (0.18, 0, 0) in the palm, welded | — (carries the [`Tool`]) |
//! | fingers | (0.07691, ±0.03, 0) in the palm, welded | — (capsule to (0.09137, ±0.00495, 0), r 0.01) |
//! | finger tips | (0.09137, ±0.00495, 0) in the finger, welded | — (capsule to (0.09137, 0, 0), r 0.01) |
//!
//! Link masses, centres of mass and inertias up to the palm are MuJoCo's for the reference's
//! geoms (density 1000), transcribed ([`LinkInertia`]; the door's arm has the same links);
//! the four finger segments are [`crate::inertia::capsule`]s (≈ 0.033 kg each). Seven torque
//! motors of gear 1 clamped to ±[`TORQUE_LIMIT`] N·m, in joint order. In the reference no arm
//! geom collides; [`ArmGeoms::Colliding`] adds the reference's arm geoms with given collision
//! bits (a task whose arm touches an object).

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use physics::{Actuator, Body, Geom, Inertial, Joint, Scene, Shape};

use crate::inertia;
use crate::layout::InitLayout;

/// Joints (and motors) of the arm.
pub const ARM_DOF: usize = 7;
/// The PR2 gains `g` of the reference's 7-DoF configs (pan, lift, upper-arm roll, elbow,
/// forearm roll, wrist flex, wrist roll): torque weights `w/g`, `init_lqr` gains `1/g`.
pub const PR2_GAINS: [f64; ARM_DOF] = [3.09, 1.08, 0.393, 0.674, 0.111, 0.152, 0.098];
/// Motor limit, N·m.
pub const TORQUE_LIMIT: f64 = 100.0;
/// Armature of every arm joint, kg·m².
pub const ARMATURE: f64 = 0.04;
/// The tool frame's position in the palm.
pub const TOOL_OFFSET: [f64; 3] = [0.18, 0.0, 0.0];

/// The shoulder pan's range, rad.
pub const PAN_RANGE: (f64, f64) = (-2.2854, 1.714602);
/// The shoulder lift's range, rad (the lower bound −0.5236 as the reference writes π/6).
#[allow(clippy::approx_constant)]
pub const LIFT_RANGE: (f64, f64) = (-0.5236, 1.3963);
/// The upper-arm roll's range, rad.
pub const UPPER_ROLL_RANGE: (f64, f64) = (-3.9, 0.8);
/// The elbow flex's range, rad.
pub const ELBOW_RANGE: (f64, f64) = (-2.3213, 0.0);
/// The wrist flex's range, rad.
pub const WRIST_FLEX_RANGE: (f64, f64) = (-2.094, 0.0);

/// MuJoCo's mass properties of one PR2 link (its geoms at density 1000), body frame: the
/// inertia tensor has the diagonal `diag` and, for the shoulder pan, one off-diagonal `yz`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkInertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, body frame, m.
    pub com: [f64; 3],
    /// `(I_xx, I_yy, I_zz)` about the centre of mass, kg·m².
    pub diag: [f64; 3],
    /// `I_yz = I_zy`, kg·m².
    pub yz: f64,
}

impl LinkInertia {
    const fn new(mass: f64, com: [f64; 3], diag: [f64; 3]) -> Self {
        Self {
            mass,
            com,
            diag,
            yz: 0.0,
        }
    }

    /// The scene's inertial.
    pub fn inertial(&self) -> Inertial {
        let [xx, yy, zz] = self.diag;
        Inertial {
            mass: self.mass,
            com: Vector3::from(self.com),
            inertia: Matrix3::new(
                xx, 0.0, 0.0, //
                0.0, yy, self.yz, //
                0.0, self.yz, zz,
            ),
        }
    }
}

/// Shoulder pan link (capsule z −0.4→0.2 r 0.1 and four "eye" spheres).
pub const SHOULDER_PAN: LinkInertia = LinkInertia {
    yz: -0.0207,
    ..LinkInertia::new(24.312, [0.0, 0.00299, -0.08429], [1.2146, 1.2149, 0.12095])
};
/// Shoulder lift link (capsule y ±0.1 r 0.1).
pub const SHOULDER_LIFT: LinkInertia =
    LinkInertia::new(10.472, [0.0; 3], [0.12671, 0.048171, 0.12671]);
/// Upper-arm roll and forearm roll links (capsule x ±0.1 r 0.02).
pub const ROLL: LinkInertia = LinkInertia::new(0.28484, [0.0; 3], [5.56e-5, 1.2536e-3, 1.2536e-3]);
/// Upper arm (capsule x 0→0.4 r 0.06).
pub const UPPER_ARM: LinkInertia =
    LinkInertia::new(5.4287, [0.2, 0.0, 0.0], [0.0094459, 0.11003, 0.11003]);
/// Elbow flex link (capsule y ±0.02 r 0.06).
pub const ELBOW: LinkInertia =
    LinkInertia::new(1.3572, [0.0; 3], [0.0029466, 0.0021172, 0.0029466]);
/// Forearm (capsule x 0→0.321 r 0.05).
pub const FOREARM: LinkInertia =
    LinkInertia::new(3.0447, [0.1605, 0.0, 0.0], [0.003675, 0.040387, 0.040387]);
/// Wrist flex link (capsule y ±0.02 r 0.01).
pub const WRIST_FLEX: LinkInertia =
    LinkInertia::new(0.016755, [0.0; 3], [4.46e-6, 7.96e-7, 4.46e-6]);
/// Wrist roll link (capsule x ±0.02 r 0.01).
pub const WRIST_ROLL: LinkInertia =
    LinkInertia::new(0.016755, [0.0; 3], [7.96e-7, 4.46e-6, 4.46e-6]);
/// Palm (capsule (0.05, 0, ±0.02) r 0.05).
pub const PALM: LinkInertia =
    LinkInertia::new(0.83776, [0.05, 0.0, 0.0], [0.001364, 0.001364, 0.0009163]);

/// What the tool frame carries: the tool-frame body's mass properties and geoms (tool frame
/// coordinates). Further parts can be welded to [`ArmIndices::tool`] by the task.
#[derive(Clone, Debug, PartialEq)]
pub struct Tool {
    /// Mass properties of the tool-frame body (must have positive mass).
    pub inertial: Inertial,
    /// Its collision geometry.
    pub geoms: Vec<Geom>,
}

/// Which of the reference's arm geoms the scene gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmGeoms {
    /// None: in `pr2_arm3d.xml` no arm geom collides, and the inertias are explicit.
    Visual,
    /// All of them (link capsules, shoulder "eyes", palm, finger segments) with these collision
    /// bits `(contype, conaffinity)`. Bullet keeps one set of bits per rigid body: the wrist's
    /// welded group (wrist roll, palm, fingers, tool) must then share the tool's bits.
    Colliding(u32, u32),
}

/// Where the arm landed in the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArmIndices {
    /// The shoulder-pan body (the arm's root).
    pub base: usize,
    /// The palm body.
    pub palm: usize,
    /// The tool-frame body.
    pub tool: usize,
    /// Model index of the shoulder-pan joint; the arm's joints are the next [`ARM_DOF`].
    pub first_joint: usize,
    /// Index of the shoulder pan's motor; the arm's motors are the next [`ARM_DOF`].
    pub first_actuator: usize,
}

/// The initial controller of GPS's real-PR2 example (docs/tasks.md §4, §5): `init_lqr` with
/// gains `1/g` ([`PR2_GAINS`]), `init_var` 1, stiffness 0.5, stiffness_vel 0.25, final weight
/// 50, on the arm's angles `x[0..7]` and their velocities from `x[velocities]` on.
pub fn real_pr2_init(velocities: usize) -> kl_lqr::InitLqrParams {
    kl_lqr::InitLqrParams {
        init_var: 1.0,
        stiffness: 0.5,
        stiffness_vel: 0.25,
        final_weight: 50.0,
        init_gains: PR2_GAINS.iter().map(|g| 1.0 / g).collect(),
        init_acc: vec![0.0; ARM_DOF],
        indices: Some(InitLayout::Explicit.actuated(ARM_DOF, velocities)),
    }
}

/// Adds the arm with its shoulder-pan body at `base` (world frame), `tool` in its tool frame,
/// the given geoms, and its seven motors, to `scene`.
pub fn add_arm(scene: &mut Scene, base: Vector3<f64>, tool: Tool, geoms: ArmGeoms) -> ArmIndices {
    let first_joint = scene.bodies.iter().filter(|b| b.joint.is_some()).count();
    let first_actuator = scene.actuators.len();
    let capsule = |a: [f64; 3], b: [f64; 3], r: f64| match geoms {
        ArmGeoms::Visual => None,
        ArmGeoms::Colliding(t, c) => {
            Some(Geom::capsule_between(Point3::from(a), Point3::from(b), r).with_collision(t, c))
        }
    };
    let joint = |name: &str, axis: Vector3<f64>, range: Option<(f64, f64)>, damping: f64| {
        let j = Joint::hinge(name, axis).with_damping_armature(damping, ARMATURE);
        match range {
            Some((lo, hi)) => j.with_range(lo, hi),
            None => j,
        }
    };
    let add = |scene: &mut Scene, body: Body, shapes: Vec<Option<Geom>>| {
        let body = shapes.into_iter().flatten().fold(body, Body::with_geom);
        scene.add_body(body)
    };
    let eyes = [
        ([-0.06, 0.05, 0.2], 0.05),
        ([0.06, 0.05, 0.2], 0.05),
        ([-0.06, 0.09, 0.2], 0.03),
        ([0.06, 0.09, 0.2], 0.03),
    ]
    .map(|(p, r)| match geoms {
        ArmGeoms::Visual => None,
        ArmGeoms::Colliding(t, c) => Some(
            Geom::new(
                Shape::Sphere { radius: r },
                Isometry3::translation(p[0], p[1], p[2]),
            )
            .with_collision(t, c),
        ),
    });
    let mut pan_geoms = vec![capsule([0.0, 0.0, -0.4], [0.0, 0.0, 0.2], 0.1)];
    pan_geoms.extend(eyes);
    let pan = add(
        scene,
        Body::new(
            "r_shoulder_pan_link",
            None,
            Isometry3::translation(base.x, base.y, base.z),
            SHOULDER_PAN.inertial(),
        )
        .with_joint(joint(
            "r_shoulder_pan_joint",
            Vector3::z(),
            Some(PAN_RANGE),
            10.0,
        )),
        pan_geoms,
    );
    let lift = add(
        scene,
        Body::new(
            "r_shoulder_lift_link",
            Some(pan),
            Isometry3::translation(0.1, 0.0, 0.0),
            SHOULDER_LIFT.inertial(),
        )
        .with_joint(joint(
            "r_shoulder_lift_joint",
            Vector3::y(),
            Some(LIFT_RANGE),
            10.0,
        )),
        vec![capsule([0.0, -0.1, 0.0], [0.0, 0.1, 0.0], 0.1)],
    );
    let upper_roll = add(
        scene,
        Body::new(
            "r_upper_arm_roll_link",
            Some(lift),
            Isometry3::identity(),
            ROLL.inertial(),
        )
        .with_joint(joint(
            "r_upper_arm_roll_joint",
            Vector3::x(),
            Some(UPPER_ROLL_RANGE),
            0.1,
        )),
        vec![capsule([-0.1, 0.0, 0.0], [0.1, 0.0, 0.0], 0.02)],
    );
    let upper_arm = add(
        scene,
        Body::new(
            "r_upper_arm_link",
            Some(upper_roll),
            Isometry3::identity(),
            UPPER_ARM.inertial(),
        ),
        vec![capsule([0.0; 3], [0.4, 0.0, 0.0], 0.06)],
    );
    let elbow = add(
        scene,
        Body::new(
            "r_elbow_flex_link",
            Some(upper_arm),
            Isometry3::translation(0.4, 0.0, 0.0),
            ELBOW.inertial(),
        )
        .with_joint(joint(
            "r_elbow_flex_joint",
            Vector3::y(),
            Some(ELBOW_RANGE),
            1.0,
        )),
        vec![capsule([0.0, -0.02, 0.0], [0.0, 0.02, 0.0], 0.06)],
    );
    let forearm_roll = add(
        scene,
        Body::new(
            "r_forearm_roll_link",
            Some(elbow),
            Isometry3::identity(),
            ROLL.inertial(),
        )
        .with_joint(joint("r_forearm_roll_joint", Vector3::x(), None, 0.1)),
        vec![capsule([-0.1, 0.0, 0.0], [0.1, 0.0, 0.0], 0.02)],
    );
    let forearm = add(
        scene,
        Body::new(
            "r_forearm_link",
            Some(forearm_roll),
            Isometry3::identity(),
            FOREARM.inertial(),
        ),
        vec![capsule([0.0; 3], [0.321, 0.0, 0.0], 0.05)],
    );
    let wrist_flex = add(
        scene,
        Body::new(
            "r_wrist_flex_link",
            Some(forearm),
            Isometry3::translation(0.321, 0.0, 0.0),
            WRIST_FLEX.inertial(),
        )
        .with_joint(joint(
            "r_wrist_flex_joint",
            Vector3::y(),
            Some(WRIST_FLEX_RANGE),
            0.1,
        )),
        vec![capsule([0.0, -0.02, 0.0], [0.0, 0.02, 0.0], 0.01)],
    );
    let wrist_roll = add(
        scene,
        Body::new(
            "r_wrist_roll_link",
            Some(wrist_flex),
            Isometry3::identity(),
            WRIST_ROLL.inertial(),
        )
        .with_joint(joint("r_wrist_roll_joint", Vector3::x(), None, 0.1)),
        vec![capsule([-0.02, 0.0, 0.0], [0.02, 0.0, 0.0], 0.01)],
    );
    let palm = add(
        scene,
        Body::new(
            "r_gripper_palm_link",
            Some(wrist_roll),
            Isometry3::identity(),
            PALM.inertial(),
        ),
        vec![capsule([0.05, 0.0, -0.02], [0.05, 0.0, 0.02], 0.05)],
    );
    let [tx, ty, tz] = TOOL_OFFSET;
    let tool_body = scene.add_body(tool.geoms.into_iter().fold(
        Body::new(
            "r_gripper_tool_frame",
            Some(palm),
            Isometry3::translation(tx, ty, tz),
            tool.inertial,
        ),
        Body::with_geom,
    ));
    // Two two-segment fingers: a segment tilted by ±0.00495 in y, then one along x.
    for (side, s) in [("l", 1.0), ("r", -1.0)] {
        let tilt = [0.09137, s * 0.00495, 0.0];
        let segment = |end: [f64; 3]| inertia::capsule(1000.0, Point3::origin(), end.into(), 0.01);
        let finger = add(
            scene,
            Body::new(
                format!("r_gripper_{side}_finger_link"),
                Some(palm),
                Isometry3::translation(0.07691, s * 0.03, 0.0),
                segment(tilt),
            ),
            vec![capsule([0.0; 3], tilt, 0.01)],
        );
        add(
            scene,
            Body::new(
                format!("r_gripper_{side}_finger_tip_link"),
                Some(finger),
                Isometry3::translation(tilt[0], tilt[1], tilt[2]),
                segment([0.09137, 0.0, 0.0]),
            ),
            vec![capsule([0.0; 3], [0.09137, 0.0, 0.0], 0.01)],
        );
    }
    for (k, name) in [
        "r_shoulder_pan_joint",
        "r_shoulder_lift_joint",
        "r_upper_arm_roll_joint",
        "r_elbow_flex_joint",
        "r_forearm_roll_joint",
        "r_wrist_flex_joint",
        "r_wrist_roll_joint",
    ]
    .iter()
    .enumerate()
    {
        scene.actuators.push(Actuator {
            name: (*name).into(),
            joint: first_joint + k,
            gear: 1.0,
            ctrl_range: Some((-TORQUE_LIMIT, TORQUE_LIMIT)),
        });
    }
    ArmIndices {
        base: pan,
        palm,
        tool: tool_body,
        first_joint,
        first_actuator,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use physics::{JointKind, Model};

    fn tool() -> Tool {
        Tool {
            inertial: inertia::solid_box(1000.0, [0.01; 3]),
            geoms: Vec::new(),
        }
    }

    #[test]
    fn the_arm_has_seven_motorised_joints_and_a_tool_frame() {
        let mut s = Scene::new("arm", 0.002, 25);
        let arm = add_arm(
            &mut s,
            Vector3::new(0.0, -0.188, 0.0),
            tool(),
            ArmGeoms::Visual,
        );
        let model = Model::new(s).unwrap();
        assert_eq!((model.nq(), model.nu()), (ARM_DOF, ARM_DOF));
        assert_eq!((arm.first_joint, arm.first_actuator, arm.base), (0, 0, 0));
        let joints: Vec<_> = model.joints().map(|(_, j)| j.clone()).collect();
        let axes = [
            Vector3::z(),
            Vector3::y(),
            Vector3::x(),
            Vector3::y(),
            Vector3::x(),
            Vector3::y(),
            Vector3::x(),
        ];
        let damping = [10.0, 10.0, 0.1, 1.0, 0.1, 0.1, 0.1];
        for (k, j) in joints.iter().enumerate() {
            assert_eq!(j.kind, JointKind::Hinge);
            assert_eq!(j.axis, axes[k], "joint {k}");
            assert_eq!((j.damping, j.armature), (damping[k], ARMATURE));
        }
        assert!(joints[4].range.is_none() && joints[6].range.is_none());
        assert_eq!(joints[0].range, Some(PAN_RANGE));
        // At q = 0 the arm points along +x: the tool frame is 0.1 + 0.4 + 0.321 + 0.18 m out.
        let mut poses = Vec::new();
        model.body_poses(&[0.0; 7], &mut poses).unwrap();
        let p = poses[arm.tool].translation.vector;
        assert!((p - Vector3::new(1.001, -0.188, 0.0)).norm() < 1e-12, "{p}");
        assert!(model.scene().bodies.iter().all(|b| b.geoms.is_empty()));
        // The four finger segments weigh ≈ 0.033 kg each.
        let fingers: Vec<f64> = model
            .scene()
            .bodies
            .iter()
            .filter(|b| b.name.contains("finger"))
            .map(|b| b.inertial.mass)
            .collect();
        assert_eq!(fingers.len(), 4);
        assert!(
            fingers.iter().all(|m| (m - 0.0329).abs() < 1e-4),
            "{fingers:?}"
        );
    }

    #[test]
    fn a_second_arm_and_colliding_geoms_index_after_what_is_there() {
        let mut s = Scene::new("arms", 0.002, 25);
        add_arm(&mut s, Vector3::zeros(), tool(), ArmGeoms::Visual);
        let arm = add_arm(&mut s, Vector3::x(), tool(), ArmGeoms::Colliding(1, 2));
        assert_eq!((arm.first_joint, arm.first_actuator), (7, 7));
        assert_eq!(s.actuators[arm.first_actuator].joint, 7);
        let geoms: usize = s.bodies[arm.base..].iter().map(|b| b.geoms.len()).sum();
        // Pan capsule + 4 eyes, lift, two rolls, upper arm, elbow, forearm, two wrist links,
        // palm, four finger segments.
        assert_eq!(geoms, 18);
        assert!(s.bodies[arm.base..]
            .iter()
            .flat_map(|b| &b.geoms)
            .all(|g| (g.contype, g.conaffinity) == (1, 2)));
        assert_eq!(s.bodies[arm.tool].parent, Some(arm.palm));
        Model::new(s).unwrap();
    }
}
