//! The crate's error type, shared by every backend.

/// Everything that can go wrong building or stepping a world. Each variant says what and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PhysicsError {
    /// The scene description is inconsistent (found by [`crate::Scene::validate`] or by a
    /// backend that cannot honour a feature).
    #[error("invalid scene: {what}: {reason}")]
    InvalidScene {
        /// The offending item, e.g. `bodies[3] "link2".inertial.mass`.
        what: String,
        /// Why it is rejected.
        reason: String,
    },
    /// A call's argument is wrong: a state or control of the wrong length, NaN/Inf, an index
    /// out of range.
    #[error("invalid input: {what}: {reason}")]
    InvalidInput {
        /// The offending argument, e.g. `ctrl[1]`.
        what: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The simulation blew up: a non-finite or absurdly fast body after a physics step. The
    /// world must be [`crate::World::reset`] before it is stepped again.
    #[error("the simulation diverged at physics step {step}: {what}")]
    Diverged {
        /// Physics steps since the last reset (1-based: the step that produced the state).
        step: u64,
        /// What was found, e.g. `body 2 "block" speed 3.1e5 > 1e4`.
        what: String,
    },
    /// The engine itself reported a failure.
    #[error("{engine}: {message}")]
    Engine {
        /// The backend's name.
        engine: &'static str,
        /// The engine's message.
        message: String,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, PhysicsError>;

pub(crate) fn invalid_scene(what: impl Into<String>, reason: impl Into<String>) -> PhysicsError {
    PhysicsError::InvalidScene {
        what: what.into(),
        reason: reason.into(),
    }
}

pub(crate) fn invalid_input(what: impl Into<String>, reason: impl Into<String>) -> PhysicsError {
    PhysicsError::InvalidInput {
        what: what.into(),
        reason: reason.into(),
    }
}
