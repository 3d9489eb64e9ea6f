//! # physics — the engine-neutral scene model and the `Engine` / `World` traits
//!
//! A [`Scene`] describes a robot task as any rigid-body engine can build it (see
//! docs/tasks.md §0.6): a tree of [`Body`]s, each with explicit mass, centre of mass and inertia,
//! attached to its parent by at most one [`Joint`] (hinge or slide, with limits, viscous
//! damping and **armature**), collision [`Geom`]s (box, sphere, capsule, cylinder, static
//! plane) filtered by MuJoCo-style bitmasks, torque [`Actuator`]s (gear, control range),
//! observed [`Site`]s, one soft [`ContactParams`] model, gravity, the physics step `h` and the
//! substeps per control step. Frames follow MuJoCo's model semantics so the reference models
//! transcribe directly (see [`scene`]).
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
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod error;
pub mod model;
pub mod scene;
pub mod world;

pub use error::{PhysicsError, Result};
pub use model::{JointFrame, Model, SiteKinematics};
pub use scene::{
    Actuator, Body, ContactParams, Geom, Inertial, Joint, JointKind, JointState, Scene, Shape, Site,
};
pub use world::{Engine, World};
