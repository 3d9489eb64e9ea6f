//! Placement and readings: a reset puts every body where the model's kinematics say, rest
//! stays rest, hinge angles are continuous through many turns, and after stepping the ODE
//! bodies still sit where the model's kinematics put them at the reported q.

use std::f64::consts::{PI, TAU};

use crate::common::*;
use nalgebra::{Isometry3, Vector3};
use physics::{JointState, World};
use physics_ode::OdeWorld;

/// Max distance between the world's body poses / sites and the model's at the reported q.
fn kinematic_mismatch(w: &OdeWorld) -> f64 {
    let q = &w.joint_state().q;
    let mut poses = Vec::new();
    w.model().body_poses(q, &mut poses).unwrap();
    let mut worst: f64 = 0.0;
    for (b, want) in poses.iter().enumerate() {
        let got = w.body_pose(b);
        worst = worst.max((got.translation.vector - want.translation.vector).amax());
        worst = worst.max(got.rotation.angle_to(&want.rotation));
    }
    for (s, want) in w.model().site_positions(q).unwrap().iter().enumerate() {
        worst = worst.max((w.site_position(s) - want).amax());
    }
    worst
}

#[test]
fn reset_places_bodies_and_sites_exactly() {
    for scene in [
        planar_arm([1.0, 0.04], [0.5, 0.2]),
        chain_3d(),
        hinge_slide(),
    ] {
        let mut w = build(&scene);
        // At build (q = 0) already.
        assert!(kinematic_mismatch(&w) <= 1e-12, "{}", scene.name);
        let nq = w.model().nq();
        for k in 0..4 {
            let q: Vec<f64> = (0..nq)
                .map(|j| 2.7 * (k as f64 + 0.3 * j as f64).sin())
                .collect();
            let qd: Vec<f64> = (0..nq).map(|j| (j as f64 - 1.0) * 0.7).collect();
            let state = JointState { q, qd };
            w.reset(&state).unwrap();
            assert_eq!(w.joint_state(), &state);
            assert_eq!(w.physics_steps(), 0);
            let e = kinematic_mismatch(&w);
            println!("{} reset {k}: mismatch {e:e}", scene.name);
            assert!(e <= 1e-12, "{}: {e:e}", scene.name);
            // ODE's own readings: rates equal q̇, hinge angles ≡ q (mod 2π).
            let raw = w.engine_readings().unwrap();
            for j in 0..nq {
                assert!((raw.qd[j] - state.qd[j]).abs() <= 1e-12, "rate {j}");
                let d = raw.q[j] - state.q[j];
                assert!((d - TAU * (d / TAU).round()).abs() <= 1e-12, "angle {j}");
                assert!(raw.q[j].abs() <= PI + 1e-12);
            }
        }
    }
}

#[test]
fn reset_beyond_pi_keeps_the_build_reference() {
    let mut w = build(&pendulum(
        Vector3::z(),
        Vector3::new(0.1, 0.0, 0.0),
        0.1,
        0.0,
    ));
    w.reset(&JointState::at_rest(vec![7.5])).unwrap();
    let raw = w.engine_readings().unwrap();
    assert!((raw.q[0] - (7.5 - TAU)).abs() <= 1e-12, "{}", raw.q[0]);
    // Stepping on continues from 7.5, not from 7.5 − 2π.
    for _ in 0..10 {
        w.step(&[0.1]).unwrap();
    }
    let q = w.joint_state().q[0];
    assert!(q > 7.5 && q < 7.6, "{q}");
}

#[test]
fn zero_torque_from_rest_stays_exactly_at_rest() {
    for scene in [
        planar_arm([1.0, 0.04], [0.5, 0.2]),
        chain_3d(),
        hinge_slide(),
        sweeper(),
    ] {
        let mut w = build(&scene);
        let nq = w.model().nq();
        // Hinges away from zero; slides (the sweeper's block) where they start, clear of the arm.
        let q0: Vec<f64> = w
            .model()
            .joints()
            .enumerate()
            .map(|(j, (_, joint))| match joint.kind {
                physics::JointKind::Hinge => -0.4 + 0.3 * j as f64,
                physics::JointKind::Slide => 0.0,
            })
            .collect();
        w.reset(&JointState::at_rest(q0.clone())).unwrap();
        let zeros = vec![0.0; w.model().nu()];
        let mut worst: f64 = 0.0;
        for _ in 0..500 {
            w.step(&zeros).unwrap();
            let s = w.joint_state();
            for j in 0..nq {
                worst = worst.max((s.q[j] - q0[j]).abs()).max(s.qd[j].abs());
            }
        }
        println!(
            "{}: after {} steps max |Δq|, |q̇| = {worst:e}",
            scene.name,
            w.physics_steps()
        );
        assert!(worst <= 1e-13, "{}: {worst:e}", scene.name);
    }
}

#[test]
fn unlimited_hinge_unwraps_through_many_turns() {
    // A pendulum with an offset centre of mass, driven by a constant torque through 5+ turns;
    // one physics step per control step so that ∫q̇ can be summed exactly.
    let mut w = build(&pendulum(
        Vector3::new(0.0, 0.3, 1.0),
        Vector3::new(0.1, 0.02, 0.0),
        0.05,
        0.01,
    ));
    let mut integral = 0.0;
    let mut prev = 0.0;
    let mut worst_step: f64 = 0.0;
    for _ in 0..4000 {
        w.step(&[0.15]).unwrap();
        let s = w.joint_state();
        integral += H * s.qd[0];
        worst_step = worst_step.max((s.q[0] - prev).abs());
        prev = s.q[0];
    }
    let q = w.joint_state().q[0];
    println!(
        "q = {q} ({:.2} turns), ∫q̇ = {integral}, max step {worst_step}, kinematic mismatch {:e}",
        q / TAU,
        kinematic_mismatch(&w)
    );
    assert!(q > 5.0 * TAU, "{q}");
    assert!((q - integral).abs() <= 1e-6 * q, "q {q} vs ∫q̇ {integral}");
    assert!(worst_step < 0.1, "continuous: max step {worst_step}");
    // Positional drift of the hinge at up to 10 rad/s (see the next test): ≈ 1e-4 m.
    assert!(kinematic_mismatch(&w) <= 1e-3);
    // And back through zero the other way.
    for _ in 0..12000 {
        w.step(&[-0.15]).unwrap();
    }
    let q = w.joint_state().q[0];
    assert!(q < -2.0 * TAU, "{q}");
    assert!(kinematic_mismatch(&w) <= 1e-3);
}

#[test]
fn driven_chains_stay_on_the_model_kinematics() {
    // Sign conventions and unwrapping end to end: after seconds of driven motion (two turns of
    // the shoulder, a spinning wrist) the ODE bodies sit where the model puts them at the
    // reported q, up to the joints' positional drift: ODE turns each body about its centre of
    // mass and moves that along its velocity, so a body turning at ω about an anchor r away
    // drifts off it by ≈ ½ (h ω)² r per step, which the joint ERP corrects at 20 % per step:
    // ≈ 2.5 (h ω)² r in steady state, ≈ 1e-4 m at ω = 10 rad/s. A wrong sign or unwrapping
    // would be off by decimetres.
    for (scene, amp) in [
        (planar_arm([1.0, 0.04], [0.5, 0.2]), 3.0),
        (chain_3d(), 1.5),
        (hinge_slide(), 3.0),
    ] {
        let mut w = build(&scene);
        let mut shift = vec![0.0; w.model().nu()];
        shift[0] = amp;
        let mut max_rate: f64 = 0.0;
        let mut worst: f64 = 0.0;
        for u in controls(3000, w.model().nu(), amp) {
            let u: Vec<f64> = u.iter().zip(&shift).map(|(a, b)| a + b).collect();
            w.step(&u).unwrap();
            max_rate = w
                .joint_state()
                .qd
                .iter()
                .fold(max_rate, |m, x| m.max(x.abs()));
            worst = worst.max(kinematic_mismatch(&w));
        }
        println!(
            "{}: q = {:?}, max |q̇| {max_rate:.2}, worst mismatch {worst:e}",
            scene.name,
            w.joint_state().q
        );
        assert!(
            w.joint_state().q[0].abs() > TAU,
            "{}: it should have turned",
            scene.name
        );
        assert!(worst <= 1e-3, "{}: {worst:e}", scene.name);
    }
}

#[test]
fn welded_body_pose_includes_its_weld() {
    let scene = planar_arm([0.1, 0.1], [0.0, 0.0]);
    let mut w = build(&scene);
    let q = [0.7, -1.3];
    w.reset(&JointState::at_rest(q.to_vec())).unwrap();
    let mut poses = Vec::new();
    w.model().body_poses(&q, &mut poses).unwrap();
    let hand: Isometry3<f64> = w.body_pose(2);
    assert!((hand.translation.vector - poses[2].translation.vector).norm() <= 1e-12);
    assert!(hand.rotation.angle_to(&poses[2].rotation) <= 1e-12);
}
