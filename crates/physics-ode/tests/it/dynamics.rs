//! The dynamics ODE produces are the joint-space ones the model defines: the mass-matrix
//! probe of docs/engines.md §3.1 (armature exactly on the diagonal, no coupling), the slide's
//! armature, and the implicit / explicit damping recursions.

use crate::common::*;
use nalgebra::Vector3;
use physics::{Engine, JointState, Model, World};
use physics_ode::{DampingScheme, GyroscopicScheme, OdeEngine, OdeParams};

fn explicit() -> OdeEngine {
    OdeEngine::with_params(OdeParams {
        damping: DampingScheme::Explicit,
        ..OdeParams::default()
    })
}

/// Probes `M_eff` at each configuration with both damping schemes and returns the worst
/// relative error against `M(q) + A (+ h C)`.
fn probe(scene: &physics::Scene, configs: &[Vec<f64>], scale: f64) -> f64 {
    [(OdeEngine::new(), true), (explicit(), false)]
        .into_iter()
        .map(|(engine, implicit)| {
            let mut w = engine.build(scene).unwrap();
            inertia_error(&mut w, configs, scale, implicit).unwrap()
        })
        .fold(0.0, f64::max)
}

#[test]
fn planar_arm_mass_matrix_with_armature_and_a_welded_hand() {
    // Armature 1.0 dominates the shoulder, as in the Gym reacher: folding it into the link
    // inertia would give a coupling of ≈ 1 off the diagonal.
    let scene = planar_arm([1.0, 0.04], [0.5, 0.2]);
    let worst = probe(&scene, &[vec![0.3, -0.7], vec![1.2, 2.1]], 1.0);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn three_d_chain_mass_matrix() {
    // Unit torque: the links then turn by h·Δq̇ during the probing step, which rotates the
    // axes the rates are read along (a second-order effect in the planar arm, first order
    // here); a small torque keeps the reading at the start configuration, and the response is
    // linear from rest.
    let scene = chain_3d();
    let configs = [vec![0.2, -0.4, 0.9], vec![-1.1, 0.7, -2.5]];
    let unit = probe(&scene, &configs, 1.0);
    println!("3-D chain, unit torque: worst {unit:e}");
    let worst = probe(&scene, &configs, 1e-4);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn hinge_with_slide_mass_matrix() {
    // The slide's LMotor row on a rotating parent, its torque decoupling, and the slide rate.
    let scene = hinge_slide();
    let worst = probe(&scene, &[vec![0.4, 0.1], vec![-2.0, -0.15]], 1e-3);
    assert!(worst <= 1e-6, "worst relative error {worst:e}");
}

#[test]
fn slide_armature_adds_to_the_mass() {
    let (m, ja, f) = (0.7, 0.3, 2.5);
    let axis = Vector3::new(1.0, 2.0, -0.5);
    let mut w = build(&slide_block(axis, m, ja, 0.0));
    w.step(&[f]).unwrap();
    let dv = w.joint_state().qd[0];
    let want = H * f / (m + ja);
    println!("slide: Δv = {dv:e}, h F / (m + J_a) = {want:e}");
    assert!((dv - want).abs() <= 1e-9 * want, "{dv} vs {want}");
    // The block moves along the scene's axis with positive force: q > 0, and the site follows
    // the model's kinematics at the reported q.
    for _ in 0..50 {
        w.step(&[f]).unwrap();
    }
    let q = w.joint_state().q[0];
    assert!(q > 0.0);
    let want = w.model().site_positions(&[q]).unwrap()[0];
    assert!((w.site_position(0) - want).norm() <= 1e-9);
}

/// Free deceleration of a hinge with armature and damping from `qd0`, zero torque: every
/// step `q̇⁺ = J q̇ / (J + c h)` (implicit) or `q̇ (1 − h c / J)` (explicit), J = M + J_a.
fn decay(com: Vector3<f64>, engine: &OdeEngine, implicit: bool, tol: f64) {
    let (ja, c) = (0.05, 0.8);
    let scene = pendulum(Vector3::new(0.2, -0.3, 1.0), com, ja, c);
    let model = Model::new(scene.clone()).unwrap();
    let j = model.mass_matrix(&[0.0]).unwrap()[(0, 0)];
    let mut w = engine.build(&scene).unwrap();
    w.reset(&JointState {
        q: vec![0.0],
        qd: vec![3.0],
    })
    .unwrap();
    let mut qd = 3.0;
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        w.step(&[0.0]).unwrap();
        qd = if implicit {
            j * qd / (j + c * H)
        } else {
            qd * (1.0 - H * c / j)
        };
        worst = worst.max((w.joint_state().qd[0] - qd).abs() / qd.abs());
    }
    println!("decay com {com:?} implicit {implicit}: J = {j}, worst relative error {worst:e}, final q̇ {qd}");
    assert!(worst <= tol, "worst relative error {worst:e}");
}

#[test]
fn implicit_damping_decay_is_the_implicit_euler_recursion() {
    // Centre of mass on the axis: a pure rotation, exact to round-off.
    decay(Vector3::zeros(), &OdeEngine::new(), true, 1e-9);
    // Offset centre of mass: the hinge's positional drift correction changes the radius by
    // O((h q̇)²) per step, hence J by a few ppm.
    decay(Vector3::new(0.12, 0.05, 0.0), &OdeEngine::new(), true, 1e-4);
}

#[test]
fn explicit_damping_decay_is_the_explicit_euler_recursion() {
    decay(Vector3::zeros(), &explicit(), false, 1e-9);
}

#[test]
fn slide_damping_is_implicit_too() {
    // A slide with damping only (no armature): the LMotor row is a pure implicit damper.
    let (m, c) = (0.4, 30.0);
    let mut w = build(&slide_block(Vector3::x(), m, 0.0, c));
    w.reset(&JointState {
        q: vec![0.0],
        qd: vec![1.0],
    })
    .unwrap();
    let mut v: f64 = 1.0;
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
        v *= m / (m + c * H);
        let got = w.joint_state().qd[0];
        assert!((got - v).abs() <= 1e-9 * v, "{got} vs {v}");
    }
}

#[test]
fn odes_implicit_gyroscopic_term_perturbs_a_spinning_hinge() {
    // Why GyroscopicScheme::Explicit is the default: a hinge about a non-principal axis,
    // spinning freely, keeps J q̇ exactly with the explicit term but not with ODE's.
    let scene = pendulum(Vector3::new(0.2, -0.3, 1.0), Vector3::zeros(), 0.05, 0.0);
    let spin = |gyroscopic| {
        let engine = OdeEngine::with_params(OdeParams {
            gyroscopic,
            ..OdeParams::default()
        });
        let mut w = engine.build(&scene).unwrap();
        w.reset(&JointState {
            q: vec![0.0],
            qd: vec![3.0],
        })
        .unwrap();
        for _ in 0..500 {
            w.step(&[0.0]).unwrap();
        }
        (w.joint_state().qd[0] - 3.0).abs() / 3.0
    };
    let explicit = spin(GyroscopicScheme::Explicit);
    let implicit = spin(GyroscopicScheme::Implicit);
    println!("free spin after 500 steps: relative rate change explicit {explicit:e}, ODE's implicit {implicit:e}");
    assert!(explicit <= 1e-12, "{explicit:e}");
    assert!(implicit > 1e3 * explicit.max(1e-15), "{implicit:e}");
}
