//! The Bullet world builder the tests share.

use physics::{Engine, Scene};
use physics_bullet::{BulletEngine, BulletWorld};

pub fn build(scene: &Scene) -> BulletWorld {
    BulletEngine::new().build(scene).expect("scene builds")
}

/// The scene ran on the exact Dantzig solve throughout (no fallback to Bullet's iterative one).
pub fn solver_is_exact(w: &BulletWorld, what: &str) {
    assert_eq!(w.solver_fallbacks().unwrap(), 0, "{what}");
}
