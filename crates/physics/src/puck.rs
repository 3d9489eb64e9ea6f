//! A puck that slides on a horizontal floor, built from the joints every engine has: slides
//! along z (outermost), x and y, then a hinge about z (docs/engines.md §2.1; the hockey puck of
//! docs/tasks.md §4).
//!
//! The three slides carry light carriages of [`CARRIAGE_MASS`] each. Armature on the x and y
//! slides (one and two carriage masses) makes the joint-space mass of every translation
//! [`Puck::joint_mass`] `= m + 3 · CARRIAGE_MASS`, and with z outermost the floor carries the
//! weight of everything the x and y slides move, so Coulomb friction μ decelerates a sliding
//! puck by exactly `μ g`. The puck cannot tilt: the joints are `(z, x, y, spin)`, in that
//! model order, all zero at the placement.

use nalgebra::{Isometry3, Vector3};

use crate::scene::{Body, Geom, Inertial, Joint, Scene, Shape};

/// Mass of each of the puck's three carriages, kg.
pub const CARRIAGE_MASS: f64 = 0.005;

/// A solid cylindrical puck, its axis along world z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Puck {
    /// Radius, m.
    pub radius: f64,
    /// Half its height, m.
    pub half_height: f64,
    /// Mass, kg.
    pub mass: f64,
}

/// An ice-hockey puck: radius 0.0381 m, 0.0254 m tall, 0.165 kg.
pub const HOCKEY_PUCK: Puck = Puck {
    radius: 0.0381,
    half_height: 0.0127,
    mass: 0.165,
};

impl Puck {
    /// The joint-space mass of each translation, kg: the puck and its three carriages.
    pub fn joint_mass(&self) -> f64 {
        self.mass + 3.0 * CARRIAGE_MASS
    }

    /// The puck's cylinder in its body frame (default collision bits, no material override).
    pub fn cylinder(&self) -> Geom {
        Geom::new(
            Shape::Cylinder {
                radius: self.radius,
                half_length: self.half_height,
            },
            Isometry3::identity(),
        )
    }

    /// The solid cylinder's mass properties about its centre.
    pub fn inertial(&self) -> Inertial {
        let (r, hh, m) = (self.radius, self.half_height, self.mass);
        let across = m * (3.0 * r * r + 4.0 * hh * hh) / 12.0;
        Inertial::diagonal(
            m,
            Vector3::zeros(),
            Vector3::new(across, across, 0.5 * m * r * r),
        )
    }

    /// Adds the carriages and the puck body, centred at `centre` (world frame) when its four
    /// joints are zero, with `geoms` (body frame, in this order) to `scene`; returns the puck
    /// body's index. The bodies feel the scene's gravity (no compensation).
    pub fn add(&self, scene: &mut Scene, centre: Vector3<f64>, geoms: Vec<Geom>) -> usize {
        let carriage = |name: &str, parent: Option<usize>, pose: Isometry3<f64>| {
            Body::new(
                name,
                parent,
                pose,
                Inertial::diagonal(CARRIAGE_MASS, Vector3::zeros(), Vector3::repeat(1e-6)),
            )
        };
        let z = scene.add_body(
            carriage(
                "carriage-z",
                None,
                Isometry3::translation(centre.x, centre.y, centre.z),
            )
            .with_joint(Joint::slide("z", Vector3::z())),
        );
        let x = scene.add_body(
            carriage("carriage-x", Some(z), Isometry3::identity()).with_joint(
                Joint::slide("x", Vector3::x()).with_damping_armature(0.0, CARRIAGE_MASS),
            ),
        );
        let y = scene.add_body(
            carriage("carriage-y", Some(x), Isometry3::identity()).with_joint(
                Joint::slide("y", Vector3::y()).with_damping_armature(0.0, 2.0 * CARRIAGE_MASS),
            ),
        );
        let puck = Body::new("puck", Some(y), Isometry3::identity(), self.inertial())
            .with_joint(Joint::hinge("spin", Vector3::z()));
        scene.add_body(geoms.into_iter().fold(puck, Body::with_geom))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;

    #[test]
    fn every_translation_has_the_joint_mass_and_the_spin_the_cylinders_inertia() {
        let mut s = Scene::new("puck", 0.002, 1);
        let p = HOCKEY_PUCK;
        let body = p.add(&mut s, Vector3::new(0.5, -0.2, 0.1), vec![p.cylinder()]);
        assert_eq!(body, 3);
        let model = Model::new(s).unwrap();
        assert_eq!(model.nq(), 4);
        for q in [[0.0; 4], [0.03, 0.4, -0.7, 2.0]] {
            let m = model.mass_matrix(&q).unwrap();
            for k in 0..3 {
                assert!((m[(k, k)] - p.joint_mass()).abs() < 1e-15, "{m}");
            }
            let spin = 0.5 * p.mass * p.radius * p.radius;
            assert!((m[(3, 3)] - spin).abs() < 1e-15);
            // Orthogonal slides through one point: nothing couples.
            for (a, b) in [(0, 1), (0, 2), (1, 2), (0, 3), (1, 3), (2, 3)] {
                assert!(m[(a, b)].abs() < 1e-15, "{m}");
            }
        }
    }
}
