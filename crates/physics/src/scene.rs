//! The scene description: plain data that any engine can build.
//!
//! Frames follow MuJoCo's model semantics, so the reference models (docs/tasks.md) transcribe
//! directly: a body's `pose` places its frame in its parent's frame **at q = 0**; its joint
//! (at most one; none = welded to the parent) lives in the body's own frame and moves the body
//! relative to that placement; inertial properties, geoms and sites are in the body frame.

use nalgebra::{Isometry3, Matrix3, Point3, UnitQuaternion, Vector3};

/// A whole model: bodies in tree order, static geometry, actuators, sites, contact model and
/// integration settings. Check it with [`crate::Model::new`] (which calls [`Scene::validate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// A short name for messages.
    pub name: String,
    /// The moving bodies; a body's parent comes before it (`parent < own index`).
    pub bodies: Vec<Body>,
    /// Geometry fixed in the world (ground plane, a robot's static base), poses in world frame.
    pub static_geoms: Vec<Geom>,
    /// Torque (or force) motors on joints, in control order (`dU` of them).
    pub actuators: Vec<Actuator>,
    /// Points on bodies (or fixed in the world) whose world positions the tasks observe.
    pub sites: Vec<Site>,
    /// How contacts behave (one model for every geom pair).
    pub contact: ContactParams,
    /// Gravity acceleration in the world frame, m/s².
    pub gravity: Vector3<f64>,
    /// Physics step `h`, s.
    pub timestep: f64,
    /// Physics steps per control step; the control is held over them (`dt = substeps · h`).
    pub substeps: usize,
    /// A body whose linear (m/s) or angular (rad/s) speed exceeds this after a physics step
    /// makes the step fail with [`crate::PhysicsError::Diverged`]. Default 1e4.
    pub max_speed: f64,
}

impl Scene {
    /// An empty scene with the given step and substeps, zero gravity and the default contact
    /// model.
    pub fn new(name: impl Into<String>, timestep: f64, substeps: usize) -> Self {
        Self {
            name: name.into(),
            bodies: Vec::new(),
            static_geoms: Vec::new(),
            actuators: Vec::new(),
            sites: Vec::new(),
            contact: ContactParams::default(),
            gravity: Vector3::zeros(),
            timestep,
            substeps,
            max_speed: 1e4,
        }
    }

    /// The control period `dt = substeps · h`.
    pub fn control_period(&self) -> f64 {
        self.timestep * self.substeps as f64
    }

    /// Appends a body and returns its index.
    pub fn add_body(&mut self, body: Body) -> usize {
        self.bodies.push(body);
        self.bodies.len() - 1
    }

    /// Index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }
}

/// A rigid body attached to its parent (or the world) by at most one joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// A name for messages and lookups.
    pub name: String,
    /// Index of the parent body, `None` for the world.
    pub parent: Option<usize>,
    /// The body frame in the parent frame at `q = 0`.
    pub pose: Isometry3<f64>,
    /// Mass, centre of mass and inertia tensor, given explicitly (docs/tasks.md §0.6-7).
    pub inertial: Inertial,
    /// The joint to the parent; `None` welds the body to its parent (which must then be a
    /// body: a body welded to the world is static geometry, see [`Scene::static_geoms`]).
    pub joint: Option<Joint>,
    /// Collision geometry, poses in the body frame.
    pub geoms: Vec<Geom>,
    /// Gravity compensation in `[0, 1]` (MuJoCo's `gravcomp`): the fraction of the body's
    /// weight cancelled by a force `−gravcomp · m · g` at its centre of mass, so a body with 1
    /// is gravity-free and one with 0 (the default) feels the scene's full gravity.
    pub gravcomp: f64,
}

impl Body {
    /// A body with the given parent, placement and inertial, no joint and no geoms.
    pub fn new(
        name: impl Into<String>,
        parent: Option<usize>,
        pose: Isometry3<f64>,
        inertial: Inertial,
    ) -> Self {
        Self {
            name: name.into(),
            parent,
            pose,
            inertial,
            joint: None,
            geoms: Vec::new(),
            gravcomp: 0.0,
        }
    }

    /// Sets the joint (builder style).
    pub fn with_joint(mut self, joint: Joint) -> Self {
        self.joint = Some(joint);
        self
    }

    /// Adds a geom (builder style).
    pub fn with_geom(mut self, geom: Geom) -> Self {
        self.geoms.push(geom);
        self
    }

    /// Sets the gravity compensation (builder style; see [`Body::gravcomp`]).
    pub fn with_gravcomp(mut self, gravcomp: f64) -> Self {
        self.gravcomp = gravcomp;
        self
    }
}

/// Mass properties in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg (> 0).
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, body-frame axes, kg·m² (symmetric positive
    /// definite).
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    /// Mass `mass` at `com` with principal moments `diag` along the body axes.
    pub fn diagonal(mass: f64, com: Vector3<f64>, diag: Vector3<f64>) -> Self {
        Self {
            mass,
            com,
            inertia: Matrix3::from_diagonal(&diag),
        }
    }
}

/// A hinge or slide joint between a body and its parent.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// A name for messages.
    pub name: String,
    /// Rotation about or translation along the axis.
    pub kind: JointKind,
    /// The axis in the body frame (normalised by the model; must be non-zero).
    pub axis: Vector3<f64>,
    /// The hinge's pivot in the body frame (ignored by slides).
    pub anchor: Point3<f64>,
    /// Position limits `(lower, upper)` (rad or m) enforced as hard stops; `None` = unlimited.
    pub range: Option<(f64, f64)>,
    /// Viscous damping `c` (τ = −c q̇), N·m·s/rad or N·s/m.
    pub damping: f64,
    /// Armature `J_a`: reflected rotor inertia added to the joint's diagonal of the joint-space
    /// mass matrix, `(M(q) + diag(J_a)) q̈ = τ − bias` (MuJoCo semantics), kg·m² or kg.
    pub armature: f64,
}

/// The kind of a [`Joint`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis through the anchor, position in rad.
    Hinge,
    /// Translation along the axis, position in m.
    Slide,
}

impl Joint {
    /// An unlimited, undamped hinge about `axis` through the body origin.
    pub fn hinge(name: impl Into<String>, axis: Vector3<f64>) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Hinge,
            axis,
            anchor: Point3::origin(),
            range: None,
            damping: 0.0,
            armature: 0.0,
        }
    }

    /// An unlimited, undamped slide along `axis`.
    pub fn slide(name: impl Into<String>, axis: Vector3<f64>) -> Self {
        Self {
            kind: JointKind::Slide,
            ..Self::hinge(name, axis)
        }
    }

    /// Sets the limits (builder style).
    pub fn with_range(mut self, lower: f64, upper: f64) -> Self {
        self.range = Some((lower, upper));
        self
    }

    /// Sets damping and armature (builder style).
    pub fn with_damping_armature(mut self, damping: f64, armature: f64) -> Self {
        self.damping = damping;
        self.armature = armature;
        self
    }
}

/// Collision geometry attached to a body (or to the world, in [`Scene::static_geoms`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Geom {
    /// The shape, in its own frame.
    pub shape: Shape,
    /// The shape frame in the body frame (world frame for static geoms).
    pub pose: Isometry3<f64>,
    /// Collision bits this geom has (MuJoCo `contype`).
    pub contype: u32,
    /// Collision bits this geom accepts (MuJoCo `conaffinity`). Two geoms may touch when
    /// `contype₁ & conaffinity₂ ≠ 0` or `contype₂ & conaffinity₁ ≠ 0`, and they are not on the
    /// same body or on bodies connected by a joint.
    pub conaffinity: u32,
    /// This geom's Coulomb friction coefficient (≥ 0), overriding [`ContactParams::friction`]
    /// for its contacts; `None` (the default) takes the scene's. A pair's coefficient is the
    /// larger of its two geoms' ([`ContactParams::pair_material`]).
    pub friction: Option<f64>,
    /// This geom's coefficient of restitution in `[0, 1]`, overriding
    /// [`ContactParams::restitution`] for its contacts; `None` (the default) takes the
    /// scene's. A pair's coefficient is the larger of its two geoms'.
    pub restitution: Option<f64>,
}

/// A geometric primitive in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box with the given half extents along x, y, z.
    Box {
        /// Half extents, m.
        half_extents: Vector3<f64>,
    },
    /// A sphere about the origin.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
    /// A capsule along z: a cylinder of half length `half_length` capped by hemispheres.
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Half length of the cylindrical part, m.
        half_length: f64,
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half length, m.
        half_length: f64,
    },
    /// The half space `z ≤ 0` of its frame (static geometry only).
    Plane,
}

impl Geom {
    /// A geom with the default collision bits (`contype = conaffinity = 1`).
    pub fn new(shape: Shape, pose: Isometry3<f64>) -> Self {
        Self {
            shape,
            pose,
            contype: 1,
            conaffinity: 1,
            friction: None,
            restitution: None,
        }
    }

    /// A capsule of `radius` whose axis runs from `a` to `b` (MuJoCo `fromto`). Fails (as
    /// [`crate::Model::new`] would) only later if `a == b`: the capsule then has zero length
    /// along z.
    pub fn capsule_between(a: Point3<f64>, b: Point3<f64>, radius: f64) -> Self {
        let d = b - a;
        let half_length = 0.5 * d.norm();
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
            // d is anti-parallel to z (or zero): a half turn about x maps z to −z.
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let centre = a + 0.5 * d;
        Self::new(
            Shape::Capsule {
                radius,
                half_length,
            },
            Isometry3::from_parts(centre.coords.into(), rotation),
        )
    }

    /// Sets the collision bits (builder style).
    pub fn with_collision(mut self, contype: u32, conaffinity: u32) -> Self {
        self.contype = contype;
        self.conaffinity = conaffinity;
        self
    }

    /// Sets this geom's friction coefficient (builder style; see [`Geom::friction`]).
    pub fn with_friction(mut self, friction: f64) -> Self {
        self.friction = Some(friction);
        self
    }

    /// Sets this geom's coefficient of restitution (builder style; see
    /// [`Geom::restitution`]).
    pub fn with_restitution(mut self, restitution: f64) -> Self {
        self.restitution = Some(restitution);
        self
    }

    /// Whether two geoms' bits let them collide.
    pub fn may_collide(&self, other: &Geom) -> bool {
        self.contype & other.conaffinity != 0 || other.contype & self.conaffinity != 0
    }
}

/// A torque (hinge) or force (slide) motor: joint force `gear · clamp(ctrl, ctrl_range)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Actuator {
    /// A name for messages.
    pub name: String,
    /// Index of the driven joint in model order ([`crate::Model::joints`]).
    pub joint: usize,
    /// Transmission ratio from control to joint force.
    pub gear: f64,
    /// The control is clamped into `(lower, upper)` before the gear (MuJoCo `ctrllimited`);
    /// `None` = unclamped.
    pub ctrl_range: Option<(f64, f64)>,
}

/// A point fixed on a body (or in the world) whose world position is observed.
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// A name for messages.
    pub name: String,
    /// The body it is fixed to, `None` for the world.
    pub body: Option<usize>,
    /// Its position in that body's frame, m.
    pub pos: Point3<f64>,
}

/// The contact model shared by every colliding pair: MuJoCo-style soft contacts given as a
/// time constant and damping ratio (`solref`), per unit effective mass a spring
/// `k = 1 / (τ² ζ²)` and a damper `c = 2 / τ` (docs/tasks.md §0.6-4). Friction and
/// restitution are the scene's defaults, which a geom may override ([`Geom::friction`],
/// [`Geom::restitution`]; the pair rule is [`ContactParams::pair_material`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactParams {
    /// Contact time constant τ, s (MuJoCo default 0.02).
    pub time_constant: f64,
    /// Damping ratio ζ (MuJoCo default 1: critically damped).
    pub damping_ratio: f64,
    /// Coulomb friction coefficient; `None` = frictionless normal contact (MuJoCo `condim 1`).
    pub friction: Option<f64>,
    /// Coefficient of restitution in `[0, 1]` (0 = plastic).
    pub restitution: f64,
    /// Geoms closer than this count as touching, m (MuJoCo `margin`; default 0.002).
    pub margin: f64,
    /// Contacts generated per geom pair at most (default 8).
    pub max_contacts: usize,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            time_constant: 0.02,
            damping_ratio: 1.0,
            friction: None,
            restitution: 0.0,
            margin: 0.002,
            max_contacts: 8,
        }
    }
}

impl ContactParams {
    /// Spring and damper per unit effective mass: `(k, c) = (1/(τ² ζ²), 2/τ)` (s⁻², s⁻¹).
    pub fn stiffness_damping(&self) -> (f64, f64) {
        let tau = self.time_constant;
        (
            1.0 / (tau * tau * self.damping_ratio * self.damping_ratio),
            2.0 / tau,
        )
    }

    /// The scene's own material: its friction coefficient (0 when `None`, frictionless) and
    /// restitution.
    pub fn scene_material(&self) -> Material {
        Material {
            friction: self.friction.unwrap_or(0.0),
            restitution: self.restitution,
        }
    }

    /// The material of `geom`: each of its overrides, else the scene's value.
    pub fn geom_material(&self, geom: &Geom) -> Material {
        let scene = self.scene_material();
        Material {
            friction: geom.friction.unwrap_or(scene.friction),
            restitution: geom.restitution.unwrap_or(scene.restitution),
        }
    }

    /// The material of a contact between geoms `a` and `b`: the two geoms' materials
    /// combined by [`Material::combine`] (each coefficient the larger of the two). A pair whose
    /// friction comes out 0 is frictionless (MuJoCo's `condim 1`: a normal force only).
    pub fn pair_material(&self, a: &Geom, b: &Geom) -> Material {
        self.geom_material(a).combine(self.geom_material(b))
    }

    /// The error-reduction parameter that realises `(k, c)` in a velocity-level stepper of
    /// step `h`: `ERP = h k / (h k + c)` (0.2 at h = 0.01, ≈ 0.048 at h = 0.002 for the defaults).
    pub fn erp(&self, h: f64) -> f64 {
        let (k, c) = self.stiffness_damping();
        h * k / (h * k + c)
    }
}

/// The friction and restitution of a geom, or of a contact between two geoms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Coulomb friction coefficient (≥ 0; 0 = frictionless).
    pub friction: f64,
    /// Coefficient of restitution in `[0, 1]` (0 = plastic).
    pub restitution: f64,
}

impl Material {
    /// The material of a contact between two geoms of materials `self` and `other`: friction
    /// the larger of the two coefficients (MuJoCo's rule for geoms of equal priority), and
    /// restitution the larger as well (MuJoCo has none; the larger keeps a bouncy geom bouncy
    /// against any other, as the max keeps a grippy one grippy). Symmetric, and a geom
    /// paired with its own material keeps it exactly.
    pub fn combine(self, other: Material) -> Material {
        Material {
            friction: self.friction.max(other.friction),
            restitution: self.restitution.max(other.restitution),
        }
    }
}

/// Joint positions and velocities in model joint order (`nq` each).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct JointState {
    /// Positions, rad or m; hinge angles are continuous (never wrapped).
    pub q: Vec<f64>,
    /// Velocities, rad/s or m/s.
    pub qd: Vec<f64>,
}

impl JointState {
    /// The state at rest in the given configuration.
    pub fn at_rest(q: Vec<f64>) -> Self {
        let qd = vec![0.0; q.len()];
        Self { q, qd }
    }
}
