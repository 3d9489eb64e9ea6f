//! Creates, steps and drops many ODE worlds of a small contact scene (a box pushed across the
//! ground by a swinging arm), for leak checking: `scripts/valgrind-worlds.sh` (`make valgrind`)
//! runs it under valgrind. Usage: `create_drop_worlds [count]` (default 1000).

use nalgebra::{Isometry3, Point3, Vector3};
use physics::{Actuator, Body, Engine, Geom, Inertial, Joint, Scene, Shape, World};
use physics_ode::OdeEngine;

fn scene() -> Scene {
    let mut s = Scene::new("create-drop", 0.002, 5);
    s.gravity = Vector3::new(0.0, 0.0, -9.81);
    s.contact.friction = Some(0.5);
    // An arm swinging about a vertical axis, with armature, damping and a stop beyond π.
    s.add_body(
        Body::new(
            "arm",
            None,
            Isometry3::translation(0.0, 0.0, 0.05),
            Inertial::diagonal(
                1.0,
                Vector3::new(0.2, 0.0, 0.0),
                Vector3::new(1e-3, 0.013, 0.013),
            ),
        )
        .with_joint(
            Joint::hinge("swing", Vector3::z())
                .with_damping_armature(0.5, 0.04)
                .with_range(-3.3, 3.3),
        )
        .with_geom(Geom::capsule_between(
            Point3::origin(),
            Point3::new(0.4, 0.0, 0.0),
            0.03,
        )),
    );
    // A box on the ground: a light carrier on a vertical slide, the box on a slide along y.
    s.add_body(
        Body::new(
            "carrier",
            None,
            Isometry3::translation(0.3, 0.2, 0.06),
            Inertial::diagonal(1e-3, Vector3::zeros(), Vector3::repeat(1e-7)),
        )
        .with_joint(Joint::slide("z", Vector3::z())),
    );
    s.add_body(
        Body::new(
            "box",
            Some(1),
            Isometry3::identity(),
            Inertial::diagonal(0.2, Vector3::zeros(), Vector3::repeat(3e-4)),
        )
        .with_joint(Joint::slide("y", Vector3::y()).with_damping_armature(0.07, 0.04))
        .with_geom(Geom::new(
            Shape::Box {
                half_extents: Vector3::repeat(0.05),
            },
            Isometry3::identity(),
        )),
    );
    s.static_geoms
        .push(Geom::new(Shape::Plane, Isometry3::identity()));
    s.actuators.push(Actuator {
        name: "swing".into(),
        joint: 0,
        gear: 1.0,
        ctrl_range: Some((-2.0, 2.0)),
    });
    s
}

fn main() -> Result<(), physics::PhysicsError> {
    let count: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("count: a whole number"))
        .unwrap_or(1000);
    let engine = OdeEngine::new();
    let scene = scene();
    let mut contacts = 0;
    for _ in 0..count {
        let mut world = engine.build(&scene)?;
        for _ in 0..10 {
            world.step(&[2.0])?;
            contacts += world.contact_count();
        }
    }
    println!("created, stepped and dropped {count} worlds ({contacts} contacts in all)");
    Ok(())
}
