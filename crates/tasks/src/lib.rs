//! # tasks — the PILQR tasks on any physics backend, and the rollout sampler
//!
//! A [`Task`] bundles what an experiment needs (docs/tasks.md §0): per-condition models (a
//! [`physics::Scene`] validated into a [`physics::Model`]), initial joint states, costs, the
//! horizon, the initial TVLG controller (`init_lqr`, §0.4) and a success [`Metric`]. Tasks are
//! engine-neutral; a backend ([`physics::Engine`]) builds the worlds.
//!
//! * [`reacher`] — Gymnasium's 2-DoF reacher (§1): dX = 16, dU = 2, T = 50, 16 seeded
//!   training conditions and a seeded test set.
//! * [`pusher`] — the gripper pusher (§2): dX = 36, dU = 4, T = 100, 4 conditions,
//!   frictionless block contacts.
//! * [`door`] — door opening (§3): dX = 38, dU = 6, T = 100, 4 training base positions and
//!   seeded test positions, a hook that must catch a handle through frictionless contacts.
//! * [`plug`] — power-plug insertion (§5): dX = 32, dU = 7, T = 100, one base position (or
//!   the reference's four offsets), two prongs into 1 mm-clearance slots with friction, on the
//!   7-DoF PR2 arm of [`pr2_arm`] (which any task can give a tool; [`inertia`] holds MuJoCo's
//!   primitive mass properties).
//! * [`hockey`] — hockey (§4): dX = 52, dU = 7, T = 100, the PR2 arm with a stick striking a
//!   puck that slides under friction into a goal 1.4 m away (one goal offset, or the network's
//!   three), a gravity-free arm and a puck under gravity with per-pair materials.
//!
//! ## Example
//!
//! The reacher, its initial controller for condition 0, and one sample of it on the ODE
//! backend:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use physics_ode::OdeEngine;
//! use tasks::reacher::{self, ReacherConfig};
//!
//! let task = reacher::task(&ReacherConfig::default())?;
//! assert_eq!(task.conditions.len(), 16);
//! assert_eq!((task.horizon, task.dx(), task.du()), (50, 16, 2));
//! let policy = task.init_policy(0)?;
//! let seed = 7;
//! let samples = tasks::sample_some(&OdeEngine::new(), &task, &[0], &[policy], 1, seed)?;
//! // Condition 0: one sample of T × dX states and T × dU actions, with its noise ε stored.
//! let s = &samples[0];
//! assert_eq!((s.len(), s.horizon(), s.dx(), s.du()), (1, 50, 16, 2));
//! assert!(s.noise(0).is_some());
//! // It starts at condition 0's x₀; the metric scores its last state.
//! let x0 = task.initial_state(0)?;
//! assert!((0..16).all(|j| (s.x(0)[(0, j)] - x0[j]).abs() < 1e-12));
//! let distance = task.final_metrics(s)?[0];
//! assert!(distance.is_finite(), "distance {distance} m");
//! # Ok(())
//! # }
//! ```
//!
//! **State** ([`StateLayout`], §0.2): `x = [q | q̇ | sites | site velocities]`, the site
//! velocities being finite differences `(p_{t+1} − p_t)/dt`, zero at `t = 0`.
//!
//! **Costs**: weighted sums ([`TaskCost`]) of `cost` terms and [`CostSites`], the
//! forward-kinematics term `loss(Σ_k c_k p_k − target)` whose derivatives reach the joint
//! angles through the site Jacobians, `lx[q] = Jᵀ ∂ℓ/∂d`, `lxx[q,q] = Jᵀ ∂²ℓ/∂d² J`
//! (Gauss–Newton, the reference's `CostFK` / `CostFKBlock`).
//!
//! **Sampling** ([`rollout()`]): `u_t = K_t x_t + k_t + U_tᵀ ε_t` with stored noise, the
//! unclamped action recorded and only the first `T − 1` executed (§0.1); [`sample_conditions`]
//! runs all (condition, sample) pairs in parallel on rayon with a seeded stream per pair, so
//! the result is bit-identical for any number of threads.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod door;
pub mod error;
pub mod fk_cost;
pub mod hockey;
pub mod inertia;
pub mod layout;
pub mod plug;
pub mod pr2_arm;
pub mod pusher;
pub mod reacher;
pub mod rollout;
pub mod task;
pub mod yardstick;

pub use error::{Result, TaskError};
pub use fk_cost::{CostSites, SiteResidual};
pub use layout::{InitLayout, StateLayout};
pub use rollout::{
    noise, rollout, rollout_observed, run, run_observed, sample_conditions, sample_some,
    sample_some_with, StepFailure, Trajectory,
};
pub use task::{Condition, CostTerm, Metric, MetricKind, Task, TaskCost};
