//! Creates, steps and drops many Bullet worlds of `physics::conformance::create_drop` (a box
//! pushed across the ground by a swinging arm), for leak checking: `scripts/valgrind-worlds.sh`
//! (`make valgrind`) runs it under valgrind. Usage: `bullet_create_drop_worlds [count]` (default 1000).

fn main() -> Result<(), physics::PhysicsError> {
    let count: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("count: a whole number"))
        .unwrap_or(1000);
    let contacts =
        physics::conformance::create_step_drop(&physics_bullet::BulletEngine::new(), count)?;
    println!("created, stepped and dropped {count} worlds ({contacts} contacts in all)");
    Ok(())
}
