//! Joint limits hold on hinges (inside and beyond ±π: Bullet's angles do not wrap) and slides,
//! together with the armature row on the same joint, and let the joint leave the stop.

use crate::common::*;
use nalgebra::Vector3;
use physics::conformance::*;
use physics::{JointState, World};

#[test]
fn hinge_stops_inside_pi() {
    let mut w = build(&limited_pendulum((-0.5, 0.5)));
    let (_, hi, end, vmax) = drive(&mut w, 2.0, 1500).unwrap();
    println!("+: max q {hi}, final {end}, max |q̇| {vmax}");
    assert!(
        hi <= 0.52 && (end - 0.5).abs() <= 0.01,
        "max {hi}, final {end}"
    );
    let (lo, _, end, vmax) = drive(&mut w, -2.0, 1500).unwrap();
    println!("−: min q {lo}, final {end}, max |q̇| {vmax}");
    assert!(
        lo >= -0.52 && (end + 0.5).abs() <= 0.01,
        "min {lo}, final {end}"
    );
    let (_, hi, _, _) = drive(&mut w, 2.0, 50).unwrap();
    assert!(hi > -0.45, "leaves the stop: {hi}");
}

#[test]
fn hinge_stops_beyond_pi() {
    // The pusher gripper roll's range [−3.3213, 3.3].
    let mut w = build(&limited_pendulum((-3.3213, 3.3)));
    let (_, hi, end, vmax) = drive(&mut w, 1.0, 3000).unwrap();
    println!("+: max q {hi}, final {end}, max |q̇| {vmax}");
    assert!(
        hi <= 3.33 && (end - 3.3).abs() <= 0.01,
        "max {hi}, final {end}"
    );
    let (lo, _, end, _) = drive(&mut w, -1.0, 4000).unwrap();
    assert!(
        lo >= -3.3513 && (end + 3.3213).abs() <= 0.01,
        "min {lo}, final {end}"
    );
    // From a reset close to the stop, moving into it.
    w.reset(&JointState {
        q: vec![3.25],
        qd: vec![4.0],
    })
    .unwrap();
    let (_, hi, end, _) = drive(&mut w, 0.5, 500).unwrap();
    assert!(
        hi <= 3.34 && (end - 3.3).abs() <= 0.01,
        "max {hi}, final {end}"
    );
    assert_eq!(w.solver_fallbacks().unwrap(), 0);
}

#[test]
fn slide_stops() {
    let mut s = slide_block(Vector3::new(0.0, 1.0, 1.0), 0.5, 0.2, 0.3);
    s.bodies[0].joint.as_mut().unwrap().range = Some((-0.1, 0.25));
    let mut w = build(&s);
    let (_, hi, end, vmax) = drive(&mut w, 3.0, 1000).unwrap();
    println!("slide +: max q {hi}, final {end}, max |q̇| {vmax}");
    assert!(
        hi <= 0.26 && (end - 0.25).abs() <= 0.002,
        "max {hi}, final {end}"
    );
    let (lo, _, end, _) = drive(&mut w, -3.0, 1000).unwrap();
    assert!(
        lo >= -0.11 && (end + 0.1).abs() <= 0.002,
        "min {lo}, final {end}"
    );
}
