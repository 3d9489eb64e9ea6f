//! The crate's error type.

use physics::PhysicsError;

/// What can go wrong building a task, rolling it out or costing its samples.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// A task or sampler argument is wrong (names the item and why).
    #[error("{what}: {reason}")]
    Invalid {
        /// The offending item.
        what: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The physics backend failed outside a rollout (building a world, kinematics).
    #[error(transparent)]
    Physics(#[from] PhysicsError),
    /// A rollout failed: the condition, sample and time step where it happened.
    #[error("rollout of condition {condition}, sample {sample}, failed at step {t}: {source}")]
    Rollout {
        /// Condition index.
        condition: usize,
        /// Sample index within the condition.
        sample: usize,
        /// Control step at which the world failed.
        t: usize,
        /// The physics error.
        #[source]
        source: PhysicsError,
    },
    /// A cost evaluation failed.
    #[error(transparent)]
    Cost(#[from] cost::CostError),
    /// A linear-Gaussian type rejected its input (policy, samples).
    #[error(transparent)]
    LinGauss(#[from] lingauss::LinGaussError),
    /// The initial controller could not be built (`init_lqr`: a bad layout or parameter, or
    /// an LQR step without a positive-definite action block).
    #[error(transparent)]
    InitialController(#[from] kl_lqr::KlLqrError),
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, TaskError>;

pub(crate) fn invalid(what: impl Into<String>, reason: impl Into<String>) -> TaskError {
    TaskError::Invalid {
        what: what.into(),
        reason: reason.into(),
    }
}
