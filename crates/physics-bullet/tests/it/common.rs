//! The Bullet world builder the tests share.

use physics::{Engine, Scene};
use physics_bullet::{BulletEngine, BulletWorld};

pub fn build(scene: &Scene) -> BulletWorld {
    BulletEngine::new().build(scene).expect("scene builds")
}
