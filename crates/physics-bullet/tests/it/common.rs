//! The Bullet world builder and a driver the tests share.

use physics::{Engine, Scene, World};
use physics_bullet::{BulletEngine, BulletWorld};

pub fn build(scene: &Scene) -> BulletWorld {
    BulletEngine::new().build(scene).expect("scene builds")
}

/// Drives joint 0 with `torque` (other actuators 0) for `steps` control steps; returns
/// (min q₀, max q₀, final q₀, max |q̇₀|).
pub fn drive(w: &mut BulletWorld, torque: f64, steps: usize) -> (f64, f64, f64, f64) {
    let nu = w.model().nu();
    let (mut lo, mut hi, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for _ in 0..steps {
        let mut u = vec![0.0; nu];
        u[0] = torque;
        w.step(&u).unwrap();
        let s = w.joint_state();
        lo = lo.min(s.q[0]);
        hi = hi.max(s.q[0]);
        vmax = vmax.max(s.qd[0].abs());
    }
    (lo, hi, w.joint_state().q[0], vmax)
}
