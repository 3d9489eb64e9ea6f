//! Contacts: a dropped box comes to rest on the ground, collision bits filter pairs by
//! MuJoCo's rule, frictionless contact lets a pushed box slide while friction holds it, and the
//! contact count is reported.

use crate::common::*;
use physics::conformance::*;
use physics::World;

const HALF: f64 = 0.05;

#[test]
fn dropped_box_rests_on_the_ground() {
    let mut w = build(&dropped_box(0.3, (1, 1), (1, 1)));
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
    }
    let gap = w.body_pose(0).translation.z - HALF;
    let speed = w.joint_state().qd[0].abs();
    println!(
        "gap {gap:e} m, speed {speed:e}, {} contacts",
        w.contact_count()
    );
    assert!(gap.abs() < 2e-3, "gap {gap}");
    assert!(speed < 1e-3, "speed {speed}");
    assert!(w.contact_count() >= 1);
    assert_eq!(w.solver_fallbacks().unwrap(), 0);
}

#[test]
fn collision_bits_filter_pairs() {
    // Box 2/2, plane 1/1: (2 & 1) | (1 & 2) = 0, the box falls through.
    let mut w = build(&dropped_box(0.3, (2, 2), (1, 1)));
    for _ in 0..50 {
        w.step(&[0.0]).unwrap();
    }
    assert!(w.body_pose(0).translation.z < -0.5, "fell through");
    assert_eq!(w.contact_count(), 0);
    // Box 2/1, plane 1/0: the box's conaffinity accepts the plane's contype: (2 & 0) | (1 & 1).
    let mut w = build(&dropped_box(0.3, (2, 1), (1, 0)));
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
    }
    assert!((w.body_pose(0).translation.z - HALF - 0.002).abs() < 1e-4);
}

/// Pushes the box with `force` for 1 s; returns (x travelled, final height of the box).
fn push(friction: Option<f64>, force: f64) -> (f64, f64) {
    let mut w = build(&pushed_box(friction));
    for _ in 0..20 {
        w.step(&[0.0, 0.0]).unwrap(); // settle
    }
    let x0 = w.joint_state().q[1];
    for _ in 0..50 {
        w.step(&[0.0, force]).unwrap();
    }
    assert_eq!(w.solver_fallbacks().unwrap(), 0, "friction {friction:?}");
    (w.joint_state().q[1] - x0, w.body_pose(1).translation.z)
}

#[test]
fn frictionless_box_slides_and_friction_holds_it() {
    // 0.5 kg, 1 N for 1 s: x = ½ (F/m) t² = 1 m without friction.
    let (free, z) = push(None, 1.0);
    println!("frictionless: {free} m (1 m expected), box at z = {z}");
    assert!((free - 1.0).abs() < 0.02, "{free}");
    // μ = 1 holds it: μ m g ≈ 4.9 N > 1 N.
    let (held, _) = push(Some(1.0), 1.0);
    println!("μ = 1: {held} m");
    assert!(held.abs() < 1e-3, "{held}");
}
