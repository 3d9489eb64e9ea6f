//! Contacts: a dropped box comes to rest on the ground at the contact margin, frictionless
//! contact lets a pushed box slide (friction holds it), bitmasks filter pairs, and the
//! contact count is reported.

use crate::common::*;
use physics::{Engine, JointState, World};
use physics_ode::{OdeEngine, OdeParams};

const HALF: f64 = 0.05;

/// Drops the box from 0.3 m for 2 s; returns (gap between box bottom and ground, final speed,
/// contacts).
fn drop_box(engine: &OdeEngine) -> (f64, f64, usize) {
    let scene = dropped_box(0.3, (1, 1), (1, 1));
    let mut w = engine.build(&scene).unwrap();
    // 2 s = 100 control steps of 10 × 2 ms.
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
    }
    let z = w.body_pose(0).translation.z;
    (z - HALF, w.joint_state().qd[0].abs(), w.contact_count())
}

#[test]
fn dropped_box_rests_on_the_ground() {
    let (gap, speed, contacts) = drop_box(&OdeEngine::new());
    let margin = physics::ContactParams::default().margin;
    println!(
        "margin honoured: gap {gap:e} m (margin {margin}), penetration into the margin {:e}, speed {speed:e}, {contacts} contacts",
        margin - gap
    );
    assert!((gap - margin).abs() < 5e-3 && gap > 0.0, "gap {gap}");
    assert!(
        (gap - margin).abs() < 1e-4,
        "rests at the margin: gap {gap}"
    );
    assert!(speed < 1e-3);
    assert_eq!(contacts, 4, "four box corners on the plane");

    let exact = OdeEngine::with_params(OdeParams {
        inflate_margin: false,
        ..OdeParams::default()
    });
    let (gap, speed, contacts) = drop_box(&exact);
    println!(
        "margin ignored: penetration {:e} m, speed {speed:e}, {contacts} contacts",
        -gap
    );
    assert!(gap.abs() < 5e-3, "penetration {}", -gap);
    assert!(gap.abs() < 1e-4, "penetration {}", -gap);
    assert!(speed < 1e-3);
    assert!(contacts >= 1);
}

#[test]
fn collision_bits_filter_pairs() {
    // Box contype/conaffinity 2/2, plane 1/1: (2 & 1) | (1 & 2) = 0, the box falls through.
    let mut w = build(&dropped_box(0.3, (2, 2), (1, 1)));
    for _ in 0..50 {
        w.step(&[0.0]).unwrap();
        assert_eq!(w.contact_count(), 0);
    }
    let z = w.body_pose(0).translation.z;
    assert!(z < -3.0, "fell through: z = {z}");
    // One direction suffices (MuJoCo: contype₁ & conaffinity₂ or the reverse): box 2/0 with
    // plane 0/2 collides.
    let mut w = build(&dropped_box(0.3, (2, 0), (0, 2)));
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
    }
    assert!(w.body_pose(0).translation.z > 0.0);
    assert!(w.contact_count() > 0);
}

/// Pushes the box along x with `force` for 1 s after it settled; returns its x displacement.
fn push(friction: Option<f64>, force: f64) -> (f64, f64) {
    let mut w = build(&pushed_box(friction));
    for _ in 0..25 {
        w.step(&[0.0, 0.0]).unwrap();
    }
    let x0 = w.joint_state().q[1];
    let z0 = w.body_pose(1).translation.z;
    for _ in 0..50 {
        w.step(&[0.0, force]).unwrap();
    }
    let dz = w.body_pose(1).translation.z - z0;
    (w.joint_state().q[1] - x0, dz)
}

#[test]
fn frictionless_box_slides_and_friction_holds_it() {
    let (m, f) = (0.5, 1.0);
    let (dx, dz) = push(None, f);
    // Semi-implicit Euler from rest: x_n = F h² n (n + 1) / (2 m).
    let n = 500.0;
    let want = f * H * H * n * (n + 1.0) / (2.0 * m);
    println!("frictionless: Δx {dx} (free: {want}), Δz {dz:e}");
    assert!((dx - want).abs() <= 1e-3 * want, "{dx} vs {want}");
    assert!(dz.abs() < 1e-4, "stays on the ground: {dz}");
    // μ = 1: static friction up to μ m g = 4.9 N holds a 1 N push.
    let (dx, _) = push(Some(1.0), f);
    println!("μ = 1: Δx {dx:e}");
    assert!(dx.abs() < 1e-3, "{dx}");
    // A 10 N push overcomes it: a = (F − μ m g) / m.
    let (dx, _) = push(Some(1.0), 10.0);
    let want = (10.0 - 0.5 * 9.81) * H * H * n * (n + 1.0) / (2.0 * m);
    println!("μ = 1, 10 N: Δx {dx} (Coulomb: {want})");
    assert!((dx - want).abs() <= 0.05 * want, "{dx} vs {want}");
}

#[test]
fn jointed_neighbours_never_collide_but_others_do() {
    // The sweeper arm's links overlap at the elbow (jointed: skipped); the block is hit by
    // the arm when the shoulder sweeps through it.
    let mut w = build(&sweeper());
    w.step(&[0.0, 0.0]).unwrap();
    assert_eq!(
        w.contact_count(),
        0,
        "adjacent links and the welded hand are filtered"
    );
    let mut touched = 0;
    let mut pushed: f64 = 0.0;
    for _ in 0..200 {
        w.step(&[1.5, 0.0]).unwrap();
        touched += usize::from(w.contact_count() > 0);
        pushed = pushed.max(w.joint_state().q[2].abs() + w.joint_state().q[3].abs());
    }
    println!("sweeper: {touched} control steps in contact, block moved {pushed}");
    assert!(touched > 0 && pushed > 0.01);
}

#[test]
fn reset_clears_contacts() {
    let mut w = build(&dropped_box(0.3, (1, 1), (1, 1)));
    for _ in 0..100 {
        w.step(&[0.0]).unwrap();
    }
    assert!(w.contact_count() > 0);
    w.reset(&JointState::at_rest(vec![0.0])).unwrap();
    assert_eq!(w.contact_count(), 0);
    assert_eq!(w.physics_steps(), 0);
}

#[test]
fn restitution_bounces() {
    // Dropped from 0.25 m above the ground with restitution 0.8: after the first impact it
    // rises again to about 0.8² of the fall (plastic, restitution 0: it stays down).
    let apex_after_impact = |restitution: f64| {
        let mut scene = dropped_box(0.3, (1, 1), (1, 1));
        scene.contact.restitution = restitution;
        scene.substeps = 1;
        let mut w = build(&scene);
        let (mut hit, mut apex) = (false, 0.0f64);
        for _ in 0..600 {
            w.step(&[0.0]).unwrap();
            hit |= w.contact_count() > 0;
            if hit {
                apex = apex.max(w.body_pose(0).translation.z - HALF);
            }
        }
        apex
    };
    let fall = 0.25 - 0.002;
    let bouncy = apex_after_impact(0.8);
    let plastic = apex_after_impact(0.0);
    println!(
        "apex after impact: restitution 0.8 → {bouncy} ({:.3} of the fall), 0 → {plastic}",
        bouncy / fall
    );
    assert!((bouncy / fall - 0.64).abs() < 0.05, "{bouncy}");
    assert!(plastic < 0.01, "{plastic}");
}
