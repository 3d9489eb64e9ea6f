//! # physics-ode — the Open Dynamics Engine backend
//!
//! [`OdeEngine`] builds an [`OdeWorld`] from an engine-neutral [`physics::Scene`] on Debian's
//! libode 0.16 (double precision, through `ode-sys`) and implements [`physics::Engine`] /
//! [`physics::World`]. This is the only crate outside `vendor-sys` with `unsafe` code; every
//! ODE handle has one Rust owner, and inputs are validated before ODE sees them, because ODE
//! answers bad input with an internal assertion that aborts the process
//! (`docs/engines.md` §1).
//!
//! ## Example
//!
//! A pendulum released from rest with its centre of mass level with the hinge: gravity gives
//! it the angular acceleration `m g l / M`, it swings up to the opposite horizontal and back,
//! and its energy (`dWorldStep` is semi-implicit Euler) stays within 1 % of `m g l` of the
//! start.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use nalgebra::{Isometry3, Vector3};
//! use physics::{Body, Engine, Inertial, Joint, Scene, World};
//! use physics_ode::{OdeEngine, OdeWorld};
//! use std::f64::consts::PI;
//!
//! // 0.5 kg on a hinge about y, centre of mass 0.3 m along x; h = 2 ms, 10 steps per control.
//! let (m, l, g) = (0.5, 0.3, 9.81);
//! let mut scene = Scene::new("pendulum", 0.002, 10);
//! scene.gravity = Vector3::new(0.0, 0.0, -g);
//! let inertial = Inertial::diagonal(m, Vector3::new(l, 0.0, 0.0), Vector3::repeat(0.015));
//! let hinge = Joint::hinge("swing", Vector3::y());
//! scene.add_body(Body::new("rod", None, Isometry3::identity(), inertial).with_joint(hinge));
//!
//! let mut world = OdeEngine::new().build(&scene)?; // at rest at q = 0
//!
//! // M = m l² + I_yy; E = ½ M q̇² − m g l sin q (a positive angle lowers the centre of mass).
//! let mass = world.model().mass_matrix(&[0.0])?[(0, 0)];
//! let energy = |w: &OdeWorld| {
//!     let s = w.joint_state();
//!     0.5 * mass * s.qd[0] * s.qd[0] - m * g * l * s.q[0].sin()
//! };
//! world.step(&[])?; // no actuators: an empty control
//! let expected = m * g * l / mass * scene.control_period(); // q̇ = α t with α = m g l / M
//! assert!((world.joint_state().qd[0] - expected).abs() < 1e-3 * expected);
//! // One period (≈ 1.44 s): up to the opposite horizontal, q = π, and back; E stays ≈ 0.
//! let (mut q_max, mut drift) = (0.0_f64, 0.0_f64);
//! for _ in 0..72 {
//!     world.step(&[])?;
//!     q_max = q_max.max(world.joint_state().q[0]);
//!     drift = drift.max(energy(&world).abs());
//! }
//! assert!((q_max - PI).abs() < 0.02, "q_max = {q_max}");
//! assert!(drift < 0.01 * m * g * l, "energy drift {drift} J");
//! assert!(world.joint_state().q[0].abs() < 0.05); // back near the start
//! # Ok(())
//! # }
//! ```
//!
//! ## Mapping
//!
//! * **Bodies.** ODE needs the centre of mass at the body origin. Each scene body with a
//!   joint becomes one ODE body, merged with every body welded to it (`joint: None`): the
//!   compound has the total mass `m = Σ m_w`, the combined centre of mass
//!   `c = Σ m_w c_w / m` and, by the parallel-axis theorem,
//!   `I = Σ R_w I_w R_wᵀ + m_w (|d_w|² 𝟙 − d_w d_wᵀ)`, `d_w = c_w − c`, all in the root
//!   body's frame (exact, unlike a `dJointFixed`). The ODE body frame is the root's frame
//!   rotation placed at `c` (`dMassSetParameters` with `c = 0`); geoms are attached with
//!   `dGeomSetOffsetPosition/Quaternion` relative to it; [`physics::World::body_pose`] undoes
//!   the offset. Static geoms attach to no body. The world is built at `q = 0`
//!   ([`physics::Model::body_poses`]).
//! * **Joints.** Hinge → `dJointCreateHinge`, slide → `dJointCreateSlider`, attached
//!   `(child, parent or null)`, so a positive torque or force increases `q`; anchors and
//!   axes are given in world coordinates at build time.
//! * **Hinge angles** come from `dJointGetHingeAngle`, which is relative to the build pose
//!   and wraps at ±π. After every physics step the angle `a` is unwrapped against the
//!   previous `q`: `q⁺ = a + 2π·round((q − a) / 2π)`; if that disagrees with the step the
//!   rate implies (`|q⁺ − q − h q̇⁺| > π/2`), the joint turned by more than π in one step and
//!   the step fails with [`physics::PhysicsError::Diverged`]. A reset keeps the reference
//!   pose, so after it `dJointGetHingeAngle ≡ q (mod 2π)` (checked).
//! * **Armature** exactly (docs/engines.md §3.3): per joint with armature `J_a > 0` or implicit
//!   damping `c_i > 0` a motor row, an `AMotor` (user mode, one axis anchored to the child,
//!   the hinge axis) for a hinge or an `LMotor` (one axis anchored to the child) for a
//!   slide, with `FMax = ∞`. Before every `dWorldStep`, with `q̇` the joint rate at the start
//!   of the step,
//!
//!   `Vel = J_a q̇ / (J_a + c_i h)`,  `CFM = 1 / (J_a / h + c_i)`,
//!
//!   so that the row's force is `λ = −J_a (q̇⁺ − q̇)/h − c_i q̇⁺` and the Dantzig LCP, solved
//!   with the joints, stops and contacts, makes the step
//!   `(M + A)(q̇⁺ − q̇) = h (τ − (c − c_i) q̇ − c_i q̇⁺ − bias)`, MuJoCo's armature
//!   `A = diag(J_a)` on the joint-space diagonal. The explicit rest
//!   `τ − (c − c_i) q̇` goes on with `dJointAddHingeTorque` / `dJointAddSliderForce` every
//!   physics step (ODE clears force accumulators after each). With `J_a = 0` and `c_i = c`
//!   the row is a pure implicit damper. [`OdeParams::damping`] picks `c_i = c` (default) or
//!   `c_i = 0`.
//! * **Limits.** Hinge ranges inside ±(π − 0.5) use the hinge's own stops
//!   (`dParamLoStop/HiStop`); wider ones (the pusher's gripper roll, [−3.3213, 3.3]) a second
//!   user-mode AMotor whose angle is set to the unwrapped `q` before every step, with the
//!   stops and `FMax = 0`. Slides use the slider's stops. Stops never share a row with the
//!   armature motor (at a stop ODE would apply `±FMax·fudge = ∞` as a torque and abort).
//! * **Contacts** (docs/tasks.md §0.6-4). ODE's category/collide bits test
//!   `(cat₁ & col₂) ∨ (cat₂ & col₁)`, exactly MuJoCo's contype/conaffinity rule, so
//!   category = contype and collide = conaffinity. Pairs on one body or on bodies connected
//!   by a joint are skipped (`dAreConnectedExcluding`); a body jointed to the world still
//!   meets static geometry. Up to `contact.max_contacts` contacts per pair, each
//!   `dContactSoftERP` with `ERP = h k / (h k + c)`, `(k, c) = (1/(τ²ζ²), 2/τ)`
//!   ([`physics::ContactParams::erp`]; ≈ 0.048 at `h = 0.002` for MuJoCo's defaults) and
//!   `dContactSoftCFM` [`OdeParams::contact_cfm`]. Friction and restitution are the pair's
//!   ([`physics::ContactParams::pair_material`]: each geom's override, else the scene's,
//!   combined by the maximum), chosen per pair in the near callback from each geom's material
//!   (found through its `dGeomSetData` index): frictionless (`mu = 0`, one row) when the
//!   pair's coefficient is 0, else `dContactApprox1` (friction bounded by `mu` times the
//!   normal force); `dContactBounce` when the pair's restitution is positive. The margin is
//!   honoured by inflating geoms ([`OdeParams::inflate_margin`]).
//! * **Gravity compensation** ([`physics::Body::gravcomp`]): an ODE body whose welded group
//!   has compensated members gets `dBodyAddForceAtRelPos(−gravcomp_mass · g)` at the group's
//!   compensation point ([`physics::RigidGroup`]; the centre of mass when the members agree)
//!   every physics step; against ODE's own `m g` a gravcomp of 1 cancels exactly.
//! * **Stepping.** One control step = `scene.substeps` physics steps with the control held;
//!   each: armature rows, joint torques, `dSpaceCollide`, `dWorldStep(world, h)`,
//!   `dJointGroupEmpty`, read and unwrap the joints, check every body (finite, speed ≤
//!   `max_speed`, else `Diverged` naming the body).
//!
//! ## Pitfalls handled
//!
//! * `dInitODE2(0)` once per process in a `OnceLock`, never `dCloseODE` (after the last close
//!   any call aborts); the library's configuration is checked for `ODE_double_precision`.
//! * `dAllocateODEDataForThread` once on every thread before it calls ODE (a thread-local
//!   flag, checked by every entry point: build, reset, step, drop, [`OdeWorld::engine_readings`];
//!   the other readings use Rust caches). Worlds are `Send` (usable from rayon workers and
//!   movable between threads), not `Sync`.
//! * A self-threaded threading implementation per world: with ODE's shared global one two
//!   worlds stepping at once abort. Drop frees the contact group, the space (and its geoms),
//!   the world (bodies, joints), then the threading implementation; a failed build frees what
//!   it created (one owner, built incrementally).
//! * `dWorldStep` only: bit-reproducible serially and across threads (`dWorldQuickStep`
//!   reorders rows with a process-global random generator, and its iterative solver fails the
//!   armature row).
//! * ODE's error and debug handlers abort by default; ours print the formatted message to
//!   stderr and abort (they must not return); the message (warning) handler prints and
//!   returns. The near callback never unwinds (infallible, and `catch_unwind` around it).
//! * ODE asserts on bad input, so everything is checked first: the scene
//!   ([`physics::Model::new`]), compound inertias whose condition number ODE's Cholesky test
//!   could fail on, `max_contacts ≤ 65535`, geom pairs that may touch but have no collider
//!   in the linked ODE (probed once per process; e.g. cylinder–cylinder without libccd);
//!   controls ([`physics::Model::joint_forces`]: length, finiteness); reset states (finite,
//!   speeds within the limit); absurd finite forces (the force guard of [`OdeWorld`]).
//! * `dAreConnectedExcluding` asserts a non-null first body: called only for two bodies.
//! * ODE reads a friction coefficient as a force limit unless `dContactApprox1` is set.
//! * The slide rate is the LMotor row's `a·(v₁ − v₂) + ½ ((p₂ − p₁) × a)·(ω₁ + ω₂)`, exact on
//!   a rotating parent; `dJointGetSliderPositionRate` omits the rotation term.
//! * Rotations are integrated exactly ([`OdeParams::finite_rotation`]), and the gyroscopic
//!   torque explicitly ([`OdeParams::gyroscopic`]): ODE 0.16's built-in implicit gyroscopic
//!   term changes the momentum of a body spinning about a non-principal hinge axis.
#![deny(missing_docs)]

mod contact;
mod params;
mod sys;
mod world;

pub use params::{DampingScheme, GyroscopicScheme, OdeParams};
pub use world::OdeWorld;

use physics::{Result, Scene};

/// The ODE backend: builds [`OdeWorld`]s from scenes with fixed [`OdeParams`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OdeEngine {
    params: OdeParams,
}

impl OdeEngine {
    /// An engine with the default [`OdeParams`].
    pub fn new() -> Self {
        Self::default()
    }

    /// An engine with the given settings (checked when a world is built).
    pub fn with_params(params: OdeParams) -> Self {
        Self { params }
    }

    /// The engine's settings.
    pub fn params(&self) -> &OdeParams {
        &self.params
    }
}

impl physics::Engine for OdeEngine {
    type World = OdeWorld;

    fn name(&self) -> &'static str {
        sys::ENGINE
    }

    /// Validates `scene` and the settings and builds a world at rest at `q = 0`.
    fn build(&self, scene: &Scene) -> Result<OdeWorld> {
        world::build(&self.params, scene)
    }
}
