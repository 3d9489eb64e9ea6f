//! # physics — the engine-neutral scene model and the `Engine` / `World` traits
//!
//! A [`Scene`] describes a robot task as any rigid-body engine can build it (see
//! docs/tasks.md §0.6): a tree of [`Body`]s, each with explicit mass, centre of mass and inertia,
//! attached to its parent by at most one [`Joint`] (hinge or slide, with limits, viscous
//! damping and **armature**), collision [`Geom`]s (box, sphere, capsule, cylinder, static
//! plane) filtered by MuJoCo-style bitmasks, torque [`Actuator`]s (gear, control range),
//! observed [`Site`]s, one soft [`ContactParams`] model with per-geom friction and restitution
//! overrides (a pair takes the larger of each, [`Material::combine`]), gravity with per-body
//! compensation ([`Body::gravcomp`], MuJoCo's), the physics step `h` and the substeps per
//! control step. Frames follow MuJoCo's model semantics so the reference models
//! transcribe directly (see [`scene`]). A [`Puck`] is a cylinder sliding on a floor, built
//! from slides and a hinge ([`puck`]).
//!
//! ## Example
//!
//! A pendulum, one body on a hinge about y through the world origin with its centre of mass
//! 0.3 m out along x and one clamped motor, validated into a [`Model`]:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use nalgebra::{Isometry3, Point3, Vector3};
//! use physics::{Actuator, Body, Inertial, Joint, Model, Scene, Site};
//!
//! let (m, l, i_yy, armature) = (0.5, 0.3, 0.015, 0.01);
//! let mut scene = Scene::new("pendulum", 0.002, 10);
//! let inertial = Inertial::diagonal(m, Vector3::new(l, 0.0, 0.0), Vector3::repeat(i_yy));
//! let hinge = Joint::hinge("swing", Vector3::y()).with_damping_armature(0.0, armature);
//! let body = Body::new("rod", None, Isometry3::identity(), inertial).with_joint(hinge);
//! let rod = scene.add_body(body);
//! scene.actuators.push(Actuator {
//!     name: "motor".into(),
//!     joint: 0,
//!     gear: 2.0,
//!     ctrl_range: Some((-1.0, 1.0)),
//! });
//! scene.sites.push(Site {
//!     name: "tip".into(),
//!     body: Some(rod),
//!     pos: Point3::new(2.0 * l, 0.0, 0.0),
//! });
//!
//! let model = Model::new(scene)?;
//! assert_eq!((model.nq(), model.nu()), (1, 1));
//! // The joint-space mass matrix is m l² + I_yy + armature at every angle.
//! let mass = model.mass_matrix(&[0.7])?;
//! assert!((mass[(0, 0)] - (m * l * l + i_yy + armature)).abs() < 1e-12);
//! // A quarter turn about y swings the tip from +x to straight down.
//! let tip = model.site_positions(&[std::f64::consts::FRAC_PI_2])?[0];
//! assert!((tip - Point3::new(0.0, 0.0, -2.0 * l)).norm() < 1e-12);
//! // Controls are clamped to their range, then geared: τ = 2 · clamp(3, −1, 1).
//! let mut tau = [0.0];
//! model.joint_forces(&[3.0], &mut tau)?;
//! assert_eq!(tau, [2.0]);
//! # Ok(())
//! # }
//! ```
//!
//! [`Model::new`] validates a scene (every failure an [`PhysicsError::InvalidScene`] naming the
//! item) and derives what every backend and task needs, engine-independently:
//!
//! * forward kinematics, `P_b(q) = P_parent(q) · pose_b · J_b(q_b)`, with `J` a rotation
//!   `R(a, q)` about the joint axis `a` through its anchor `c`
//!   (`x ↦ c + R (x − c)`) for a hinge and a translation `a q` for a slide;
//! * point and site Jacobians `∂p/∂q`: column `j` is `a_j × (p − c_j)` for a hinge `j` among
//!   the point's ancestors, `a_j` for a slide, zero otherwise (the FK-cost derivatives of
//!   docs/tasks.md §0.2, and how a maximal-coordinate engine is reset to an exact `(q, q̇)`);
//! * the joint-space mass matrix with armature (docs/engines.md §3.1),
//!   `M(q) + A = Σ_b m_b J_v,bᵀ J_v,b + J_ω,bᵀ R_b I_b R_bᵀ J_ω,b + diag(J_a)`,
//!   the target every backend's dynamics must reproduce: MuJoCo's step is
//!   `(M(q) + A)(q̇⁺ − q̇) = h (τ − c ⊙ q̇ − bias)`;
//! * joint forces from controls, `τ_j = Σ_{i → j} gear_i · clamp(u_i, range_i)`.
//!
//! The [`Engine`] / [`World`] traits are what a backend (`physics-ode`, later
//! `physics-bullet`) implements: build a world from a scene, reset it to an exact joint state,
//! step it with controls held over the substeps, read joint positions and velocities, site
//! positions and body poses. A blown-up simulation is a [`PhysicsError::Diverged`], never NaN
//! in the output. Geometry is nalgebra's.
//!
//! [`mjcf::to_mjcf`] writes a scene as a MuJoCo model (MJCF) that MuJoCo simulates as our
//! engines do: the yardstick the backends are held to (docs/engines.md §3.7).
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod conformance;
pub mod error;
pub mod mjcf;
pub mod model;
pub mod puck;
pub mod scene;
pub mod world;

pub use error::{PhysicsError, Result};
pub use model::{JointFrame, Model, RigidGroup, RigidGroups, SiteKinematics};
pub use puck::Puck;
pub use scene::{
    Actuator, Body, ContactParams, Geom, Inertial, Joint, JointKind, JointState, Material, Scene,
    Shape, Site,
};
pub use world::{DampingScheme, Engine, World};
