//! The dynamics Bullet produces are the joint-space ones the model defines: the mass-matrix
//! probe of docs/engines.md §3.1 (armature exactly on the diagonal, no coupling) under both
//! damping schemes, and the slide's armature.

use nalgebra::Vector3;
use physics::conformance::*;
use physics::{Engine, Scene, World};
use physics_bullet::{BulletEngine, BulletParams, DampingScheme};

fn explicit() -> BulletEngine {
    BulletEngine::with_params(BulletParams {
        damping: DampingScheme::Explicit,
        ..BulletParams::default()
    })
}

/// Probes `M_eff` at each configuration with both damping schemes and returns the worst
/// relative error against `M(q) + A (+ h C)`; Dantzig never fell back.
fn probe(scene: &Scene, configs: &[Vec<f64>], scale: f64) -> f64 {
    [(BulletEngine::new(), true), (explicit(), false)]
        .into_iter()
        .map(|(engine, implicit)| {
            let mut w = engine.build(scene).unwrap();
            let e = inertia_error(&mut w, configs, scale, implicit).unwrap();
            assert_eq!(w.solver_fallbacks().unwrap(), 0);
            e
        })
        .fold(0.0, f64::max)
}

#[test]
fn planar_arm_mass_matrix_with_armature_and_a_welded_hand() {
    let scene = planar_arm([1.0, 0.04], [0.5, 0.2]);
    let worst = probe(&scene, &[vec![0.3, -0.7], vec![1.2, 2.1]], 1.0);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn three_d_chain_mass_matrix() {
    // A small torque keeps the links at the probed configuration during the step.
    let scene = chain_3d();
    let worst = probe(&scene, &[vec![0.2, -0.4, 0.9], vec![-1.1, 0.7, -2.5]], 1e-4);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn hinge_with_slide_mass_matrix() {
    let scene = hinge_slide();
    let worst = probe(&scene, &[vec![0.4, 0.1], vec![-2.0, -0.15]], 1e-3);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn slide_armature_adds_to_the_mass() {
    let (m, ja, f) = (0.7, 0.3, 2.5);
    let axis = Vector3::new(1.0, 2.0, -0.5);
    let mut w = BulletEngine::new()
        .build(&slide_block(axis, m, ja, 0.0))
        .unwrap();
    w.step(&[f]).unwrap();
    let dv = w.joint_state().qd[0];
    let want = H * f / (m + ja);
    println!("slide: Δv = {dv:e}, h F / (m + J_a) = {want:e}");
    assert!((dv - want).abs() <= 1e-9 * want, "{dv} vs {want}");
}
