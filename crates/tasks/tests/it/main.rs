//! Integration tests of the `tasks` crate in one binary: the task definitions against docs/tasks.md,
//! the tasks on the ODE backend, the backends held to MuJoCo's trajectories, and a short LQR-FLM
//! learning check on the reacher.

mod door;
mod hockey;
mod learning;
mod model;
mod mujoco_yardstick;
mod ode;
mod plug;
mod support;
