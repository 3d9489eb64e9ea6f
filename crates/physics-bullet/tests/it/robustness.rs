//! Bad input is a typed error that names the argument, before anything moves; a diverged world
//! refuses to step until reset; scenes the backend cannot honour are refused.

use crate::common::*;
use nalgebra::{Isometry3, Vector3};
use physics::conformance::*;
use physics::{Engine, Geom, JointState, PhysicsError, Shape, World};
use physics_bullet::{BulletEngine, BulletParams};

#[test]
fn bad_controls_and_states_are_refused_before_anything_moves() {
    let mut w = build(&planar_arm([1.0, 0.04], [0.5, 0.2]));
    let before = w.joint_state().clone();
    let e = w.step(&[0.0]).unwrap_err();
    assert!(
        matches!(&e, PhysicsError::InvalidInput { what, .. } if what == "ctrl"),
        "{e}"
    );
    let e = w.step(&[0.0, f64::NAN]).unwrap_err();
    assert!(
        matches!(&e, PhysicsError::InvalidInput { what, .. } if what == "ctrl[1]"),
        "{e}"
    );
    let e = w
        .reset(&JointState {
            q: vec![0.0, f64::INFINITY],
            qd: vec![0.0; 2],
        })
        .unwrap_err();
    assert!(
        matches!(&e, PhysicsError::InvalidInput { what, .. } if what == "state.q[1]"),
        "{e}"
    );
    let e = w.reset(&JointState::at_rest(vec![0.0; 3])).unwrap_err();
    assert!(matches!(e, PhysicsError::InvalidInput { .. }), "{e}");
    assert_eq!(w.joint_state(), &before);
    assert_eq!(w.physics_steps(), 0);
    assert!(w.simulated_body_pose(7).is_err());
}

#[test]
fn a_diverged_world_refuses_to_step_until_reset() {
    let mut s = slide_block(Vector3::x(), 0.1, 0.0, 0.0);
    s.max_speed = 10.0;
    let mut w = build(&s);
    let e = w.step(&[1e4]).unwrap_err();
    println!("{e}");
    assert!(matches!(e, PhysicsError::Diverged { step: 1, .. }), "{e}");
    let e = w.step(&[0.0]).unwrap_err();
    assert!(e.to_string().contains("reset"), "{e}");
    w.reset(&JointState::at_rest(vec![0.0])).unwrap();
    w.step(&[1.0]).unwrap();
}

#[test]
fn unsupported_scenes_and_bad_settings_are_refused() {
    // Geoms of one rigid body with different collision bits.
    let mut s = planar_arm([1.0, 0.04], [0.5, 0.2]);
    s.bodies[2].geoms.push(
        Geom::new(Shape::Sphere { radius: 0.01 }, Isometry3::identity()).with_collision(2, 2),
    );
    let e = BulletEngine::new().build(&s).unwrap_err();
    println!("{e}");
    assert!(
        matches!(&e, PhysicsError::InvalidScene { what, .. } if what.contains("geoms")),
        "{e}"
    );
    let bad = BulletEngine::with_params(BulletParams {
        limit_erp: 1.5,
        ..BulletParams::default()
    });
    let e = bad.build(&sweeper()).unwrap_err();
    assert!(e.to_string().contains("limit_erp"), "{e}");
}
