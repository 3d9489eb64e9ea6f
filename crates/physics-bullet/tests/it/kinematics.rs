//! Bullet's multibody places every body where the model's forward kinematics says, at any
//! joint state and after driven motion: the frame conventions of the mapping are right.

use physics::conformance::*;
use physics::{Engine, JointState, Scene, World};
use physics_bullet::{BulletEngine, BulletWorld};

/// The worst position (m) and rotation (rad) difference between Bullet's body poses and the
/// model's.
fn pose_error(w: &BulletWorld) -> (f64, f64) {
    let nb = w.model().scene().bodies.len();
    (0..nb).fold((0.0, 0.0), |(dp, dr), b| {
        let sim = w.simulated_body_pose(b).unwrap();
        let model = w.body_pose(b);
        let d = sim.inverse() * model;
        (
            f64::max(dp, d.translation.vector.norm()),
            f64::max(dr, d.rotation.angle()),
        )
    })
}

fn check(scene: &Scene, q: Vec<f64>) {
    let mut w = BulletEngine::new().build(scene).unwrap();
    let (dp, dr) = pose_error(&w);
    assert!(
        dp < 1e-14 && dr < 1e-14,
        "{} at rest: {dp:e} m, {dr:e} rad",
        scene.name
    );
    let n = q.len();
    w.reset(&JointState::at_rest(q.clone())).unwrap();
    let (dp, dr) = pose_error(&w);
    println!("{} at {q:?}: {dp:.1e} m, {dr:.1e} rad", scene.name);
    assert!(
        dp < 1e-12 && dr < 1e-12,
        "{} at {q:?}: {dp:e} m, {dr:e} rad",
        scene.name
    );
    for u in controls(200, n, 5.0) {
        w.step(&u).unwrap();
    }
    let (dp, dr) = pose_error(&w);
    println!(
        "{} driven to {:?}: {dp:.1e} m, {dr:.1e} rad",
        scene.name,
        w.joint_state().q
    );
    assert!(
        dp < 1e-10 && dr < 1e-10,
        "{} driven: {dp:e} m, {dr:e} rad",
        scene.name
    );
}

#[test]
fn planar_arm_with_a_welded_hand() {
    check(&planar_arm([1.0, 0.04], [0.5, 0.2]), vec![0.3, -0.7]);
}

#[test]
fn three_d_chain_with_rotated_links_and_a_full_inertia() {
    check(&chain_3d(), vec![0.2, -0.4, 0.9]);
}

#[test]
fn slide_on_a_rotating_arm() {
    check(&hinge_slide(), vec![0.4, 0.1]);
}
