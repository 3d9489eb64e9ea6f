//! Bad input never reaches ODE (whose answer would be an aborting assertion): invalid scenes
//! and settings fail `build`, bad controls and states fail before anything moves, absurd
//! forces are refused or end in `Diverged`, and a reset recovers. Worlds are created and
//! dropped by the thousand.

use crate::common::*;
use nalgebra::{Isometry3, Matrix3, Vector3};
use physics::{Body, Engine, Geom, Inertial, JointState, PhysicsError, Scene, Shape, World};
use physics_ode::{OdeEngine, OdeParams};

fn scene_error(scene: &Scene) -> (String, String) {
    match OdeEngine::new().build(scene) {
        Err(PhysicsError::InvalidScene { what, reason }) => (what, reason),
        Err(e) => panic!("expected InvalidScene, got {e}"),
        Ok(_) => panic!("expected InvalidScene, the scene built"),
    }
}

#[test]
fn invalid_scenes_fail_build() {
    let mut s = planar_arm([0.1, 0.1], [0.0, 0.0]);
    s.bodies[1].inertial.mass = 0.0;
    let (what, _) = scene_error(&s);
    assert!(
        what.contains("bodies[1]") && what.contains("mass"),
        "{what}"
    );

    let mut s = planar_arm([0.1, 0.1], [0.0, 0.0]);
    s.bodies[0].inertial.inertia[(1, 1)] = f64::NAN;
    let (what, _) = scene_error(&s);
    assert!(what.contains("inertia"), "{what}");

    // A joint-less body parented to the world.
    let mut s = planar_arm([0.1, 0.1], [0.0, 0.0]);
    s.add_body(Body::new(
        "loose",
        None,
        Isometry3::identity(),
        Inertial::diagonal(1.0, Vector3::zeros(), Vector3::repeat(0.01)),
    ));
    let (what, reason) = scene_error(&s);
    assert!(
        what.contains("loose") && reason.contains("static"),
        "{what}: {reason}"
    );

    // Positive definite but too ill-conditioned for ODE's Cholesky check.
    let mut s = planar_arm([0.1, 0.1], [0.0, 0.0]);
    s.bodies[0].inertial.inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1e-14));
    let (what, reason) = scene_error(&s);
    assert!(
        what.contains("inertia") && reason.contains("ill-conditioned"),
        "{what}: {reason}"
    );

    // Too many contacts per pair for dCollide.
    let mut s = dropped_box(0.3, (1, 1), (1, 1));
    s.contact.max_contacts = 70_000;
    let (what, _) = scene_error(&s);
    assert!(what.contains("max_contacts"), "{what}");

    // Bad engine settings.
    let bad = OdeEngine::with_params(OdeParams {
        contact_cfm: -1.0,
        ..OdeParams::default()
    });
    match bad.build(&planar_arm([0.1, 0.1], [0.0, 0.0])) {
        Err(PhysicsError::InvalidScene { what, .. }) => assert!(what.contains("contact_cfm")),
        other => panic!("{:?}", other.map(|_| ())),
    }
}

#[test]
fn collider_gaps_are_refused_or_work() {
    // Every pair of the supported primitives either builds (and collides) or is refused at
    // build time; none silently passes through.
    let shapes = [
        Shape::Box {
            half_extents: Vector3::repeat(0.05),
        },
        Shape::Sphere { radius: 0.05 },
        Shape::Capsule {
            radius: 0.04,
            half_length: 0.03,
        },
        Shape::Cylinder {
            radius: 0.05,
            half_length: 0.04,
        },
    ];
    for (i, a) in shapes.iter().enumerate() {
        for b in &shapes[i..] {
            // A falling body with shape `a` onto a static `b` (0.1 m below its start).
            let mut s = dropped_box(0.3, (1, 1), (0, 0));
            s.bodies[0].geoms[0].shape = *a;
            s.static_geoms
                .push(Geom::new(*b, Isometry3::translation(0.0, 0.0, 0.05)));
            match OdeEngine::new().build(&s) {
                Ok(mut w) => {
                    let mut touched = false;
                    for _ in 0..100 {
                        w.step(&[0.0]).unwrap();
                        touched |= w.contact_count() > 0;
                    }
                    assert!(touched, "{a:?} on {b:?}: built but never touched");
                    assert!(
                        w.body_pose(0).translation.z > 0.1,
                        "{a:?} on {b:?}: fell through"
                    );
                }
                Err(PhysicsError::InvalidScene { reason, .. }) => {
                    println!("{a:?} on {b:?}: refused ({reason})");
                    assert!(reason.contains("collider"));
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
}

#[test]
fn bad_controls_and_states_change_nothing() {
    let mut w = build(&planar_arm([1.0, 0.04], [0.5, 0.2]));
    for _ in 0..5 {
        w.step(&[0.3, -0.2]).unwrap();
    }
    let before = w.joint_state().clone();
    let pose = w.body_pose(2);
    let steps = w.physics_steps();
    let check = |w: &physics_ode::OdeWorld| {
        assert_eq!(w.joint_state(), &before);
        assert_eq!(w.body_pose(2), pose);
        assert_eq!(w.physics_steps(), steps);
    };
    for bad in [
        vec![f64::NAN, 0.0],
        vec![0.0, f64::INFINITY],
        vec![0.0],
        vec![0.0; 3],
    ] {
        match w.step(&bad) {
            Err(PhysicsError::InvalidInput { what, .. }) => assert!(what.contains("ctrl")),
            other => panic!("{bad:?}: {other:?}"),
        }
        check(&w);
    }
    for bad in [
        JointState::at_rest(vec![0.0]),
        JointState {
            q: vec![0.0, f64::NAN],
            qd: vec![0.0, 0.0],
        },
        JointState {
            q: vec![0.0, 0.0],
            qd: vec![1e40, 0.0],
        },
        JointState::at_rest(vec![1e10, 0.0]),
    ] {
        assert!(
            matches!(w.reset(&bad), Err(PhysicsError::InvalidInput { .. })),
            "{bad:?}"
        );
        check(&w);
    }
    // And the world still steps.
    w.step(&[0.3, -0.2]).unwrap();
}

#[test]
fn huge_torques_diverge_or_are_refused_and_reset_recovers() {
    let scene = planar_arm([1.0, 0.04], [0.5, 0.2]);
    let mut reference = build(&scene);
    reference.step(&[0.5, 0.5]).unwrap();
    for tau in [1e6, 1e9, 1e12, 1e300, f64::MAX] {
        let mut w = build(&scene);
        let r = w.step(&[tau, -tau]);
        println!("τ = {tau:e}: {r:?}");
        match r {
            Err(PhysicsError::Diverged { step, what }) => {
                assert!(step >= 1 && what.contains("body"), "{what}");
                // Refuses to go on until reset.
                assert!(matches!(
                    w.step(&[0.0, 0.0]),
                    Err(PhysicsError::Diverged { .. })
                ));
                // Readings stay finite (the last good state).
                assert!(w.joint_state().q.iter().all(|x| x.is_finite()));
                assert!(w.site_position(1).coords.iter().all(|x| x.is_finite()));
            }
            Err(PhysicsError::InvalidInput { what, .. }) => {
                assert!(tau >= 1e12, "a force of {tau:e} should be simulated");
                assert!(what.contains("ctrl"));
                assert_eq!(w.physics_steps(), 0);
            }
            other => panic!("τ = {tau:e}: {other:?}"),
        }
        w.reset(&JointState::at_rest(vec![0.0, 0.0])).unwrap();
        w.step(&[0.5, 0.5]).unwrap();
        assert_eq!(w.joint_state(), reference.joint_state(), "τ = {tau:e}");
    }
}

#[test]
fn divergence_names_the_body() {
    // A low speed limit turns an ordinary push into a divergence.
    let mut scene = slide_block(Vector3::x(), 0.5, 0.0, 0.0);
    scene.max_speed = 1.01;
    scene.substeps = 10;
    let mut w = build(&scene);
    let mut result = Ok(());
    for _ in 0..100 {
        result = w.step(&[5.0]);
        if result.is_err() {
            break;
        }
    }
    match result {
        Err(PhysicsError::Diverged { step, what }) => {
            println!("diverged at step {step}: {what}");
            assert!(
                what.contains("\"block\"") && what.contains("speed"),
                "{what}"
            );
            // v = n h F / m = 0.02 n > 1.01 first at n = 51.
            assert_eq!(step, 51);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn create_and_drop_a_thousand_worlds() {
    let scene = sweeper();
    for k in 0..1000 {
        let mut w = build(&scene);
        if k % 100 == 0 {
            w.step(&[1.0, -1.0]).unwrap();
        }
    }
    // Refused builds in between break nothing.
    let mut bad = scene.clone();
    bad.bodies[4].inertial.inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1e-14));
    for _ in 0..100 {
        assert!(OdeEngine::new().build(&bad).is_err());
    }
    build(&scene).step(&[1.0, -1.0]).unwrap();
}

#[test]
fn engine_name() {
    assert_eq!(OdeEngine::new().name(), "ode");
}
