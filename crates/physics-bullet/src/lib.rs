//! # physics-bullet — the Bullet backend
//!
//! [`BulletEngine`] builds a [`BulletWorld`] from an engine-neutral [`physics::Scene`] on
//! Debian's Bullet 3.24 (double precision, `btMultiBody`, through `bullet-sys` and the C ABI
//! shim in `ffi/bullet`) and implements [`physics::Engine`] / [`physics::World`], so every task
//! runs on Bullet or ODE by one switch (docs/engines.md §2, §3.4).
//!
//! ## Example
//!
//! The pendulum of `physics-ode`'s example on Bullet: released level with its hinge, it swings
//! down with the angular acceleration `m g l / M` and back up to the opposite horizontal.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use nalgebra::{Isometry3, Vector3};
//! use physics::{Body, Engine, Inertial, Joint, Scene, World};
//! use physics_bullet::BulletEngine;
//! use std::f64::consts::PI;
//!
//! let (m, l, g) = (0.5, 0.3, 9.81);
//! let mut scene = Scene::new("pendulum", 0.002, 10);
//! scene.gravity = Vector3::new(0.0, 0.0, -g);
//! let inertial = Inertial::diagonal(m, Vector3::new(l, 0.0, 0.0), Vector3::repeat(0.015));
//! let hinge = Joint::hinge("swing", Vector3::y());
//! scene.add_body(Body::new("rod", None, Isometry3::identity(), inertial).with_joint(hinge));
//!
//! let mut world = BulletEngine::new().build(&scene)?; // at rest at q = 0
//! let mass = world.model().mass_matrix(&[0.0])?[(0, 0)];
//! world.step(&[])?;
//! let expected = m * g * l / mass * scene.control_period();
//! assert!((world.joint_state().qd[0] - expected).abs() < 1e-3 * expected);
//! let mut q_max = 0.0_f64;
//! for _ in 0..72 {
//!     world.step(&[])?;
//!     q_max = q_max.max(world.joint_state().q[0]);
//! }
//! assert!((q_max - PI).abs() < 0.02, "q_max = {q_max}");
//! # Ok(())
//! # }
//! ```
//!
//! ## Mapping
//!
//! * **Trees and links.** Every body of the world with a joint starts a fixed-base
//!   `btMultiBody`; each rigid group ([`physics::Model::rigid_groups`]: a jointed body and the
//!   bodies welded to it, with their compound mass) is one link, revolute for a hinge and
//!   prismatic for a slide. Bullet wants a link frame at the centre of mass along the principal
//!   axes (`setupRevolute` takes principal moments), so the link frame is the root body's frame
//!   moved to the compound centre of mass `c` and turned onto the eigenvectors of the compound
//!   inertia, `I = R diag(λ) Rᵀ` (a diagonal tensor keeps its axes). With `W_L` and `W_P` the
//!   link's and its parent's frames at `q = 0` (`W_P = 1` for the world), the shim gets
//!   `rotParentToThis = W_Lᵣ⁻¹ W_Pᵣ`, the axis `W_Lᵣ⁻¹ a`, the pivot offset `W_P⁻¹ p` from the
//!   parent's centre of mass and `W_Lᵣ⁻¹ (c − p)` from the pivot to the centre of mass, `p`
//!   the hinge anchor (the centre of mass itself for a slide).
//! * **Armature and damping exactly** (docs/engines.md §3.4): one joint-space row per joint with
//!   armature `J_a` or implicit damping `c_i`, `v_t = J_a q̇ / (J_a + c_i h)`,
//!   `cfm = 1 / (J_a + c_i h)`, so that its impulse is `λ = −J_a (q̇⁺ − q̇) − c_i h q̇⁺` and the
//!   step is `(M + A)(q̇⁺ − q̇) = h (τ − (c − c_i) q̇ − c_i q̇⁺ − bias)`, MuJoCo's armature
//!   `A = diag(J_a)`. [`BulletParams::damping`] picks `c_i = c` (default) or `c_i = 0`.
//! * **Limits**: a hard unilateral row for a limited joint whose position at the end of the step
//!   would pass a bound (from its unconstrained or its previous rate), asking
//!   `q̇⁺ ≥ (lower − q)/h` (the step ends exactly on the bound) or, for a joint already beyond
//!   it after a reset, `q̇⁺ ≥ erp (lower − q)/h` with [`BulletParams::limit_erp`]; the upper
//!   bound alike. A joint clear of its bounds has no limit row.
//! * **One LCP.** The armature rows, the limit rows and the contacts are solved together by
//!   Bullet's Dantzig MLCP solver with a corrected matrix (each row's own constraint mixing on
//!   the diagonal, every cross term of rows on one multibody).
//! * **Contacts** (docs/tasks.md §0.6-4): error reduction `contact.erp(h)`, mixing
//!   [`BulletParams::contact_cfm`], Coulomb friction `contact.friction` (each object gets `√μ`,
//!   as Bullet multiplies the two), restitution alike. When a geom overrides friction or
//!   restitution ([`physics::Geom::friction`]), every shape gets its material's number and the
//!   shim a table of each pair's material ([`physics::Material::combine`]: the maximum of
//!   each); a contact-added callback gives a contact point between two shapes (compound
//!   children, found by Bullet's child index) their pair's values unless those are the scene's
//!   own, which the per-object square roots already give. A scene without overrides keeps the
//!   square roots alone. MuJoCo's `contype`/`conaffinity` rule
//!   filters the broadphase pairs; links of one multibody with their parents never touch
//!   (Bullet's link colliders), other pairs of one tree may. The geoms of one rigid group form
//!   one compound collider, so they must share their collision bits (else
//!   [`physics::PhysicsError::InvalidScene`]). Bullet keeps at most 4 points per pair
//!   (`contact.max_contacts` is not used); [`physics::World::contact_count`] counts points at
//!   most `contact.margin` apart. As on ODE, every geom grows by half the margin on each side
//!   ([`BulletParams::inflate_margin`]), so bodies rest `margin` apart. Boxes and cylinders
//!   carry the collision margin
//!   [`BulletParams::shape_margin`] inside their outer size.
//! * **Gravity compensation** ([`physics::Body::gravcomp`]): each link gets the constant force
//!   `−gravcomp_mass · g` of its rigid group ([`physics::RigidGroup`]) every physics step, at
//!   the group's compensation point (a torque about the centre of mass only when its members'
//!   gravcomp differ); against Bullet's own `m g` a gravcomp of 1 cancels exactly.
//! * **Parity settings** (docs/engines.md §2): link and base damping 0, no sleeping, the
//!   generalized velocity clamp raised to 10⁴, `stepSimulation(h, 0, h)`: exactly one step of
//!   `h` per physics step, [`physics::Scene::substeps`] of them per control step.
//! * **Readings.** Joint positions and velocities are Bullet's; body poses and sites follow by
//!   the model's kinematics (checked against Bullet's link transforms by the tests,
//!   [`BulletWorld::simulated_body_pose`]). A non-finite or faster-than-`max_speed` joint rate
//!   after a physics step, or body speed after a control step, is a
//!   [`physics::PhysicsError::Diverged`].
//! * **Determinism and threads.** Bullet's solvers are sequential and deterministic; a reset
//!   recreates the native world (see [`BulletWorld`]), so results do not depend on a world's
//!   history or on the thread that runs it.
#![deny(missing_docs)]

mod plan;
mod world;

pub use physics::DampingScheme;
pub use world::BulletWorld;

use physics::{Model, PhysicsError, Result, Scene};

/// The engine's name in messages and reports.
pub(crate) const ENGINE: &str = "bullet";

/// Settings of [`BulletEngine`] that the engine-neutral scene does not carry.
/// `BulletParams::default()` is the recommended configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BulletParams {
    /// Implicit or explicit joint damping. Default [`DampingScheme::Implicit`].
    pub damping: DampingScheme,
    /// Error reduction per physics step of a joint beyond a limit (after a reset there), in
    /// `[0, 1]`. Default 0.2 (ODE's joint ERP).
    pub limit_erp: f64,
    /// Constraint mixing of contact rows: the row reads `J v⁺ + (cfm / h) λ = erp · depth / h`
    /// with `λ` the contact impulse. It regularises redundant contacts; default `1e-6`, as ODE's
    /// contact CFM.
    pub contact_cfm: f64,
    /// Collision margin of boxes and cylinders, m (inside their outer size). Default `1e-3`.
    pub shape_margin: f64,
    /// Emulate MuJoCo's contact margin as ODE's backend does: every geom grows by half of
    /// `contact.margin` on each side (a plane moves out by as much), so that two geoms touch
    /// when their true surfaces are `margin` apart. `false`: contacts at overlap only.
    /// Default `true`.
    pub inflate_margin: bool,
}

impl Default for BulletParams {
    fn default() -> Self {
        Self {
            damping: DampingScheme::Implicit,
            limit_erp: 0.2,
            contact_cfm: 1e-6,
            shape_margin: 1e-3,
            inflate_margin: true,
        }
    }
}

impl BulletParams {
    /// Checks every setting's range.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: f64, want: &str| PhysicsError::InvalidInput {
            what: format!("BulletParams::{what}"),
            reason: format!("{v} is not {want}"),
        };
        if !(0.0..=1.0).contains(&self.limit_erp) {
            return Err(bad("limit_erp", self.limit_erp, "in [0, 1]"));
        }
        if !(self.contact_cfm.is_finite() && self.contact_cfm >= 0.0) {
            return Err(bad("contact_cfm", self.contact_cfm, "finite and >= 0"));
        }
        if !(self.shape_margin.is_finite() && self.shape_margin > 0.0) {
            return Err(bad("shape_margin", self.shape_margin, "finite and > 0"));
        }
        Ok(())
    }
}

/// The Bullet backend: builds [`BulletWorld`]s from scenes with fixed [`BulletParams`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BulletEngine {
    params: BulletParams,
}

impl BulletEngine {
    /// An engine with the default [`BulletParams`].
    pub fn new() -> Self {
        Self::default()
    }

    /// An engine with the given settings (checked when a world is built).
    pub fn with_params(params: BulletParams) -> Self {
        Self { params }
    }

    /// The engine's settings.
    pub fn params(&self) -> &BulletParams {
        &self.params
    }
}

impl physics::Engine for BulletEngine {
    type World = BulletWorld;

    fn name(&self) -> &'static str {
        ENGINE
    }

    /// Validates `scene` and the settings and builds a world at rest at `q = 0`.
    fn build(&self, scene: &Scene) -> Result<BulletWorld> {
        let model = Model::new(scene.clone())?;
        let plan = plan::plan(&self.params, &model)?;
        BulletWorld::new(model, plan)
    }
}
