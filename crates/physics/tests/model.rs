//! Kinematics, Jacobians, mass matrix and validation of the engine-neutral model.
//!
//! Jacobians are checked against central finite differences of the forward kinematics; the
//! mass matrix against the textbook planar two-link formula and against the kinetic energy
//! of the body velocities (`½ q̇ᵀ M q̇ = Σ_b ½ m_b |v_b|² + ½ ω_bᵀ I_b ω_b` with armature off).

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use physics::{
    Actuator, Body, Geom, Inertial, Joint, JointState, Model, PhysicsError, Scene, Shape, Site,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

fn config() -> Config {
    Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(20_261_214),
        ..Config::default()
    }
}

/// Planar two-link arm about z: links of length `l`, COM at `l/2`, masses `m1, m2`,
/// inertia `i_zz` about the COM, armature `a` on both joints.
fn two_link(l: f64, m: [f64; 2], izz: [f64; 2], a: f64) -> Scene {
    let mut s = Scene::new("two-link", 0.002, 1);
    for k in 0..2usize {
        let parent = k.checked_sub(1);
        let pose = if k == 0 {
            Isometry3::identity()
        } else {
            Isometry3::translation(l, 0.0, 0.0)
        };
        let inertial = Inertial::diagonal(
            m[k],
            Vector3::new(0.5 * l, 0.0, 0.0),
            Vector3::new(1e-4, izz[k], izz[k]),
        );
        s.add_body(
            Body::new(format!("link{k}"), parent, pose, inertial).with_joint(
                Joint::hinge(format!("j{k}"), Vector3::z()).with_damping_armature(0.0, a),
            ),
        );
    }
    s.sites.push(Site {
        name: "tip".into(),
        body: Some(1),
        pos: Point3::new(l, 0.0, 0.0),
    });
    s
}

#[test]
fn planar_two_link_mass_matrix_matches_the_textbook_formula() {
    let (l, m, izz, a) = (0.3, [1.2, 0.7], [0.011, 0.006], 0.04);
    let model = Model::new(two_link(l, m, izz, a)).unwrap();
    for &(q1, q2) in &[(0.0, 0.0), (0.4, -1.1), (2.0, 2.5)] {
        let mm = model.mass_matrix(&[q1, q2]).unwrap();
        let lc = 0.5 * l;
        let c2 = f64::cos(q2);
        let m11 =
            izz[0] + izz[1] + m[0] * lc * lc + m[1] * (l * l + lc * lc + 2.0 * l * lc * c2) + a;
        let m12 = izz[1] + m[1] * (lc * lc + l * lc * c2);
        let m22 = izz[1] + m[1] * lc * lc + a;
        for (got, want) in [
            (mm[(0, 0)], m11),
            (mm[(0, 1)], m12),
            (mm[(1, 0)], m12),
            (mm[(1, 1)], m22),
        ] {
            assert!((got - want).abs() < 1e-14, "q=({q1},{q2}): {got} vs {want}");
        }
    }
}

#[test]
fn tip_site_follows_planar_forward_kinematics() {
    let model = Model::new(two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0)).unwrap();
    let (q1, q2) = (0.7, -0.4);
    let p = model.site_positions(&[q1, q2]).unwrap()[0];
    let want = Point3::new(
        0.3 * (q1.cos() + (q1 + q2).cos()),
        0.3 * (q1.sin() + (q1 + q2).sin()),
        0.0,
    );
    assert!((p - want).norm() < 1e-15, "{p} vs {want}");
}

/// A random chain of up to 5 bodies, each a hinge or slide about a random axis with a random
/// placement, anchor and inertial, and a site on every body.
fn random_chain() -> impl Strategy<Value = Scene> {
    let unit = -1.0..1.0f64;
    let body = (
        prop::bool::ANY,
        [unit.clone(), unit.clone(), unit.clone()],
        [unit.clone(), unit.clone(), unit.clone()],
        [unit.clone(), unit.clone(), unit.clone()],
        [unit.clone(), unit.clone(), unit.clone()],
        (0.1..3.0f64, 0.01..1.0f64, 0.01..1.0f64, 0.0..1.0f64),
    );
    prop::collection::vec(body, 1..=5).prop_map(|spec| {
        let mut s = Scene::new("chain", 0.002, 1);
        for (b, (hinge, axis, pos, rot, anchor, (mass, i1, i2, arm))) in
            spec.into_iter().enumerate()
        {
            let axis = Vector3::from(axis) + Vector3::new(0.0, 0.0, 1.5);
            let joint = if hinge {
                Joint::hinge(format!("j{b}"), axis)
            } else {
                Joint::slide(format!("j{b}"), axis)
            };
            let joint = Joint {
                anchor: Point3::from(Vector3::from(anchor) * 0.2),
                ..joint.with_damping_armature(0.1, arm)
            };
            let pose = Isometry3::from_parts(
                Translation3::from(Vector3::from(pos) * 0.4),
                UnitQuaternion::from_scaled_axis(Vector3::from(rot)),
            );
            let r = UnitQuaternion::from_scaled_axis(Vector3::new(i1, -i2, 0.3));
            let inertia = r.to_rotation_matrix().matrix()
                * Matrix3::from_diagonal(&Vector3::new(i1, i2, i1 + i2 * 0.5))
                * r.to_rotation_matrix().matrix().transpose();
            let inertia = 0.5 * (inertia + inertia.transpose());
            let inertial = Inertial {
                mass,
                com: Vector3::new(0.1, -0.05, 0.02) * (b as f64 + 1.0),
                inertia,
            };
            s.add_body(
                Body::new(format!("b{b}"), b.checked_sub(1), pose, inertial).with_joint(joint),
            );
            s.sites.push(Site {
                name: format!("s{b}"),
                body: Some(b),
                pos: Point3::new(0.2, 0.1, -0.1),
            });
        }
        s
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn site_jacobians_match_finite_differences(scene in random_chain(), q0 in prop::collection::vec(-3.0..3.0f64, 5)) {
        let model = Model::new(scene).unwrap();
        let q = &q0[..model.nq()];
        let kin = model.site_jacobians(q).unwrap();
        let eps = 1e-6;
        for j in 0..model.nq() {
            let mut qp = q.to_vec();
            let mut qm = q.to_vec();
            qp[j] += eps;
            qm[j] -= eps;
            let (pp, pm) = (model.site_positions(&qp).unwrap(), model.site_positions(&qm).unwrap());
            for s in 0..pp.len() {
                let fd = (pp[s] - pm[s]) / (2.0 * eps);
                let an = kin.jacobians[s].column(j);
                prop_assert!((fd - an).norm() < 1e-8, "site {s} joint {j}: fd {fd} vs {an}");
            }
        }
    }

    #[test]
    fn mass_matrix_is_the_kinetic_energy_of_the_body_velocities(
        scene in random_chain(),
        q0 in prop::collection::vec(-3.0..3.0f64, 5),
        qd0 in prop::collection::vec(-2.0..2.0f64, 5),
    ) {
        let model = Model::new(scene).unwrap();
        let n = model.nq();
        let state = JointState { q: q0[..n].to_vec(), qd: qd0[..n].to_vec() };
        let mm = model.mass_matrix(&state.q).unwrap();
        let qd = nalgebra::DVector::from_column_slice(&state.qd);
        let armature: f64 = model.joints().zip(&state.qd).map(|((_, j), v)| j.armature * v * v).sum();
        let from_m = 0.5 * (qd.transpose() * &mm * &qd)[0] - 0.5 * armature;
        let mut poses = Vec::new();
        model.body_poses(&state.q, &mut poses).unwrap();
        let vel = model.body_velocities(&state).unwrap();
        let mut from_bodies = 0.0;
        for (b, (v, w)) in vel.iter().enumerate() {
            let inertial = &model.scene().bodies[b].inertial;
            let r = poses[b].rotation.to_rotation_matrix();
            let i_world = r.matrix() * inertial.inertia * r.matrix().transpose();
            from_bodies += 0.5 * inertial.mass * v.norm_squared() + 0.5 * (w.transpose() * i_world * w)[0];
        }
        prop_assert!((from_m - from_bodies).abs() <= 1e-12 * (1.0 + from_bodies), "{from_m} vs {from_bodies}");
        // Symmetric positive definite.
        prop_assert!((&mm - mm.transpose()).abs().max() < 1e-14);
        prop_assert!(mm.clone().cholesky().is_some());
    }
}

#[test]
fn controls_are_clamped_then_geared() {
    let mut s = two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0);
    s.actuators = vec![
        Actuator {
            name: "a0".into(),
            joint: 1,
            gear: 200.0,
            ctrl_range: Some((-1.0, 1.0)),
        },
        Actuator {
            name: "a1".into(),
            joint: 0,
            gear: -2.0,
            ctrl_range: None,
        },
    ];
    let model = Model::new(s).unwrap();
    let mut tau = [7.0; 2];
    model.joint_forces(&[3.0, 0.5], &mut tau).unwrap();
    assert_eq!(tau, [-1.0, 200.0]);
    assert_eq!(
        model.applied_controls(&[-3.0, 0.5]).unwrap(),
        vec![-1.0, 0.5]
    );
    let err = model.joint_forces(&[f64::NAN, 0.0], &mut tau).unwrap_err();
    assert!(
        matches!(&err, PhysicsError::InvalidInput { what, .. } if what == "ctrl[0]"),
        "{err}"
    );
    assert!(model.joint_forces(&[0.0], &mut tau).is_err());
}

fn scene_error(s: Scene) -> String {
    match Model::new(s) {
        Err(PhysicsError::InvalidScene { what, reason }) => format!("{what}: {reason}"),
        other => panic!("expected InvalidScene, got {other:?}"),
    }
}

#[test]
fn invalid_scenes_are_rejected_with_the_offending_item() {
    let base = || two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0);
    let mut s = base();
    s.bodies[1].inertial.mass = 0.0;
    assert!(scene_error(s).starts_with("bodies[1] \"link1\".inertial.mass"));
    let mut s = base();
    s.bodies[0].inertial.inertia[(1, 2)] = f64::NAN;
    assert!(scene_error(s).contains("inertia"));
    let mut s = base();
    s.bodies[0].inertial.inertia = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
    assert!(scene_error(s).contains("not positive definite"));
    let mut s = base();
    s.bodies[0].parent = Some(1);
    assert!(scene_error(s).contains("must come before"));
    let mut s = base();
    s.bodies[0].joint = None;
    assert!(scene_error(s).contains("welded to the world"));
    let mut s = base();
    s.bodies[1].joint.as_mut().unwrap().axis = Vector3::zeros();
    assert!(scene_error(s).contains("axis"));
    let mut s = base();
    s.bodies[1].joint.as_mut().unwrap().range = Some((1.0, -1.0));
    assert!(scene_error(s).contains("range"));
    let mut s = base();
    s.actuators.push(Actuator {
        name: "a".into(),
        joint: 2,
        gear: 1.0,
        ctrl_range: None,
    });
    assert!(scene_error(s).contains("does not exist"));
    let mut s = base();
    s.sites[0].body = Some(9);
    assert!(scene_error(s).starts_with("sites[0]"));
    let mut s = base();
    s.bodies[0]
        .geoms
        .push(Geom::new(Shape::Plane, Isometry3::identity()));
    assert!(scene_error(s).contains("plane"));
    let mut s = base();
    s.timestep = 0.0;
    assert!(scene_error(s).starts_with("timestep"));
    let mut s = base();
    s.substeps = 0;
    assert!(scene_error(s).starts_with("substeps"));
}

#[test]
fn capsule_between_spans_the_segment() {
    let (a, b) = (Point3::new(0.0, 0.0, -0.2), Point3::new(0.2, 0.0, -0.2));
    let g = Geom::capsule_between(a, b, 0.04);
    let Shape::Capsule {
        radius,
        half_length,
    } = g.shape
    else {
        panic!()
    };
    assert_eq!(radius, 0.04);
    assert!((half_length - 0.1).abs() < 1e-15);
    let end = g.pose * Point3::new(0.0, 0.0, half_length);
    assert!(
        (end - b).norm() < 1e-15
            && (g.pose * Point3::new(0.0, 0.0, -half_length) - a).norm() < 1e-15
    );
    let down = Geom::capsule_between(
        Point3::new(0.0, 0.0, 0.2),
        Point3::new(0.0, 0.0, -0.2),
        0.04,
    );
    assert!((down.pose * Point3::new(0.0, 0.0, 0.2) - Point3::new(0.0, 0.0, -0.2)).norm() < 1e-15);
}

#[test]
fn default_contact_maps_to_mujoco_soft_contact() {
    let c = physics::ContactParams::default();
    let (k, d) = c.stiffness_damping();
    assert!((k - 2500.0).abs() < 1e-9 && (d - 100.0).abs() < 1e-12);
    assert!((c.erp(0.01) - 0.2).abs() < 1e-12);
}

#[test]
fn bad_materials_and_gravity_compensation_are_rejected_with_the_offending_item() {
    let with_geom = |geom: Geom| {
        let mut s = two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0);
        s.bodies[1].geoms.push(geom);
        s
    };
    let sphere = || Geom::new(Shape::Sphere { radius: 0.1 }, Isometry3::identity());
    for (geom, item) in [
        (
            sphere().with_friction(-0.1),
            "bodies[1] \"link1\".geoms[0].friction",
        ),
        (
            sphere().with_friction(f64::NAN),
            "bodies[1] \"link1\".geoms[0].friction",
        ),
        (
            sphere().with_friction(f64::INFINITY),
            "bodies[1] \"link1\".geoms[0].friction",
        ),
        (
            sphere().with_restitution(1.5),
            "bodies[1] \"link1\".geoms[0].restitution",
        ),
        (
            sphere().with_restitution(-0.1),
            "bodies[1] \"link1\".geoms[0].restitution",
        ),
        (
            sphere().with_restitution(f64::NAN),
            "bodies[1] \"link1\".geoms[0].restitution",
        ),
    ] {
        let e = scene_error(with_geom(geom));
        assert!(e.starts_with(item), "{e} does not name {item}");
    }
    let mut s = two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0);
    s.static_geoms
        .push(Geom::new(Shape::Plane, Isometry3::identity()).with_friction(-1.0));
    assert!(scene_error(s).starts_with("static_geoms[0].friction"));
    for gravcomp in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
        let mut s = two_link(0.3, [1.0, 1.0], [0.01, 0.01], 0.0);
        s.bodies[0].gravcomp = gravcomp;
        let e = scene_error(s);
        assert!(e.starts_with("bodies[0] \"link0\".gravcomp"), "{e}");
    }
    // The bounds themselves are valid.
    let mut s = with_geom(sphere().with_friction(0.0).with_restitution(1.0));
    s.bodies[0].gravcomp = 1.0;
    s.bodies[1].gravcomp = 0.0;
    assert!(Model::new(s).is_ok());
}

#[test]
fn a_pairs_material_is_the_larger_of_each_coefficient() {
    let mut c = physics::ContactParams::default();
    let plain = Geom::new(Shape::Sphere { radius: 0.1 }, Isometry3::identity());
    let grippy = plain.clone().with_friction(0.3);
    let bouncy = plain.clone().with_restitution(0.5);
    let m = |friction, restitution| physics::Material {
        friction,
        restitution,
    };
    // A frictionless, plastic scene: a plain pair is frictionless (friction 0).
    assert_eq!(c.pair_material(&plain, &plain), m(0.0, 0.0));
    assert_eq!(c.pair_material(&grippy, &plain), m(0.3, 0.0));
    assert_eq!(c.pair_material(&plain, &bouncy), m(0.0, 0.5));
    assert_eq!(c.pair_material(&grippy, &bouncy), m(0.3, 0.5));
    // The scene's values fill in what a geom does not override, and the larger wins.
    c.friction = Some(0.5);
    c.restitution = 0.2;
    assert_eq!(c.pair_material(&grippy, &plain), m(0.5, 0.2));
    assert_eq!(c.pair_material(&grippy, &grippy), m(0.3, 0.2));
    assert_eq!(
        c.pair_material(&grippy, &bouncy),
        c.pair_material(&bouncy, &grippy)
    );
    assert_eq!(c.pair_material(&bouncy, &bouncy), m(0.5, 0.5));
    // A geom's 0 does not make a pair frictionless against a geom with friction.
    let slick = plain.clone().with_friction(0.0);
    assert_eq!(c.pair_material(&slick, &slick), m(0.0, 0.2));
    assert_eq!(c.pair_material(&slick, &plain), m(0.5, 0.2));
}

#[test]
fn gravity_compensation_acts_at_the_compensated_members_centres_of_mass() {
    use physics::conformance::gravcomp_lever;
    // Uniform gravcomp: the force acts at the compound centre of mass, exactly.
    for g in [0.0, 0.5, 1.0] {
        let model = Model::new(gravcomp_lever(g, g)).unwrap();
        let groups = model.rigid_groups();
        let gr = &groups.groups[0];
        assert_eq!(gr.gravcomp_point, gr.com);
        assert_eq!(gr.gravcomp_mass, g * 1.0 + g * 0.5);
    }
    // Rod (1 kg at x = 0.2) fully compensated, weight (0.5 kg at x = 0.4) half: Σ gᵢ mᵢ = 1.25
    // at (1 · 0.2 + 0.25 · 0.4) / 1.25 = 0.24.
    let model = Model::new(gravcomp_lever(1.0, 0.5)).unwrap();
    let groups = model.rigid_groups();
    let gr = &groups.groups[0];
    assert_eq!(gr.gravcomp_mass, 1.25);
    assert!((gr.gravcomp_point - Vector3::new(0.24, 0.0, 0.0)).norm() < 1e-15);
    assert_eq!(gr.mass, 1.5);
}
