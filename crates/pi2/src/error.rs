//! The one error type of this crate.

use lingauss::LinGaussError;

/// Everything that can go wrong in a PI² update.
#[derive(Debug, thiserror::Error)]
pub enum Pi2Error {
    /// Inputs that do not fit together or are invalid (shapes, non-finite costs, bad settings).
    #[error("invalid PI² input: {0}")]
    Input(#[from] LinGaussError),
    /// PI² reweights samples against each other: it needs at least two.
    #[error("PI² needs at least 2 samples, got {n}")]
    TooFewSamples {
        /// Number of samples given.
        n: usize,
    },
    /// The new covariance at step `t` stayed singular (not positive definite) after raising
    /// the temperature `retries` times (the reference's `LinAlgError` path, bounded).
    #[error(
        "the new policy covariance at time step {t} is not positive definite (temperature {eta:e} \
         after {retries} increases): the weights collapse onto too few samples"
    )]
    SingularCovariance {
        /// Time step.
        t: usize,
        /// The last temperature tried.
        eta: f64,
        /// Increases tried.
        retries: usize,
    },
    /// The weighted maximum-likelihood refit of `[K k]` is singular at step `t`.
    #[error("weighted maximum-likelihood refit at time step {t}: the weighted state moments are singular")]
    SingularRefit {
        /// Time step.
        t: usize,
    },
}

/// Result alias of this crate.
pub type Result<T, E = Pi2Error> = core::result::Result<T, E>;
