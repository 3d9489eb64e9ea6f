//! The traits a physics backend implements.

use nalgebra::{Isometry3, Point3};

use crate::error::Result;
use crate::model::Model;
use crate::scene::{JointState, Scene};

/// A physics engine: builds worlds from scenes.
pub trait Engine: Sync {
    /// The world type this engine builds.
    type World: World;

    /// A short name for messages and reports (`"ode"`, `"bullet"`).
    fn name(&self) -> &'static str;

    /// Validates `scene` and builds a world at rest at `q = 0`. Fails with
    /// [`crate::PhysicsError::InvalidScene`] on an inconsistent scene or a feature the engine
    /// cannot honour.
    fn build(&self, scene: &Scene) -> Result<Self::World>;
}

/// One simulated world. Control steps hold the control over [`Scene::substeps`] physics
/// steps; readings refer to the state after the last step (or the reset).
pub trait World: Send {
    /// The validated model the world was built from.
    fn model(&self) -> &Model;

    /// Puts every body exactly where the joint state says (positions by the model's forward
    /// kinematics, velocities by its Jacobians), clears contacts and any divergence.
    fn reset(&mut self, state: &JointState) -> Result<()>;

    /// One control step: joint forces from `ctrl` (`dU`, clamped and geared by
    /// [`Model::joint_forces`]) held over the substeps. Fails on a wrong length or non-finite
    /// control (before anything moves) and with [`crate::PhysicsError::Diverged`] when a
    /// physics step produces a non-finite or faster-than-`max_speed` body; the world must then
    /// be reset.
    fn step(&mut self, ctrl: &[f64]) -> Result<()>;

    /// Joint positions (hinge angles unwrapped, continuous) and velocities, model order.
    fn joint_state(&self) -> &JointState;

    /// World position of site `s` (panics if `s` is out of range, like slice indexing).
    fn site_position(&self, s: usize) -> Point3<f64>;

    /// World pose of body `b`'s frame (panics if `b` is out of range).
    fn body_pose(&self, b: usize) -> Isometry3<f64>;

    /// Contacts active in the last physics step.
    fn contact_count(&self) -> usize;

    /// Physics steps since the last reset.
    fn physics_steps(&self) -> u64;
}

/// How joint damping `τ = −c q̇` enters the step (docs/engines.md §3.3, §3.4), a setting every
/// backend offers: its implicit share `c_i` goes into the joint's joint-space (armature) row, the
/// rest `(c − c_i) q̇` is an explicit torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DampingScheme {
    /// `c_i = c`: the step solves `(M + A + h C)(q̇⁺ − q̇) = h (τ − C q̇ − bias)`, i.e.
    /// `q̇⁺` damped implicitly; stable for any `h c / J` and what MuJoCo's own Euler
    /// integrator does (docs/engines.md §3.6). The default.
    #[default]
    Implicit,
    /// `c_i = 0`: damping is the explicit torque `−c q̇` evaluated at the start of each physics
    /// step; unstable when `h c / J > 2`.
    Explicit,
}
