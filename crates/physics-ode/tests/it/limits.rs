//! Joint limits are hard stops: hinge ranges inside ±π (the hinge's own stops), beyond π
//! (the pusher gripper's [−3.3213, 3.3]: an AMotor fed the unwrapped angle), and slides; all
//! together with the armature row on the same axis.

use crate::common::*;
use nalgebra::Vector3;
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
    // Released, it leaves the stop freely.
    let (lo, hi, _, _) = drive(&mut w, 2.0, 50).unwrap();
    assert!(hi > -0.45 && lo >= -0.52);
}

#[test]
fn hinge_stops_beyond_pi() {
    // The gripper roll's range: the upper stop lies past π, where ODE's hinge angle has
    // wrapped to −2.98; the AMotor stops see the unwrapped angle.
    let mut w = build(&limited_pendulum((-3.3213, 3.3)));
    let (_, hi, end, vmax) = drive(&mut w, 1.0, 3000).unwrap();
    println!("+: max q {hi}, final {end}, max |q̇| {vmax}");
    assert!(
        hi <= 3.3 + 0.03 && (end - 3.3).abs() <= 0.01,
        "max {hi}, final {end}"
    );
    let raw = w.engine_readings().unwrap();
    assert!(raw.q[0] < -2.9, "ODE's own angle has wrapped: {}", raw.q[0]);
    let (lo, _, end, vmax) = drive(&mut w, -1.0, 4000).unwrap();
    println!("−: min q {lo}, final {end}, max |q̇| {vmax}");
    assert!(
        lo >= -3.3213 - 0.03 && (end + 3.3213).abs() <= 0.01,
        "min {lo}, final {end}"
    );
}

#[test]
fn hinge_stop_from_a_reset_beyond_pi() {
    // A reset close to the upper stop past π: the stop is active at once.
    let mut w = build(&limited_pendulum((-3.3213, 3.3)));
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
