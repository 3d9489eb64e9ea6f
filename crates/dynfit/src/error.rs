//! The one error type of this crate.

use lingauss::LinGaussError;

/// Everything that can go wrong when fitting dynamics, evaluating a prior or running EM.
///
/// `what` names the offending quantity with its index path (`samples.X[3]`, `Σ_xu,xu at t = 4`,
/// `gmm.sigma[2] (EM iteration 7)`), so a failure on logged data can be traced to its source.
#[derive(Debug, thiserror::Error)]
pub enum DynFitError {
    /// Not enough samples (trajectories or points) for the requested fit.
    #[error("{what}: need at least {min}, found {found}")]
    TooFewSamples {
        /// What was counted.
        what: String,
        /// Number found.
        found: usize,
        /// Minimum required.
        min: usize,
    },
    /// An array does not have the expected shape.
    #[error("{what}: expected shape {expected}, found {found}")]
    Shape {
        /// Field and index path.
        what: String,
        /// Expected shape, e.g. `[10, 10]`.
        expected: String,
        /// Shape found.
        found: String,
    },
    /// A NaN or infinite entry.
    #[error("{what}: non-finite value {value} at [{row}, {col}]")]
    NonFinite {
        /// Field and index path.
        what: String,
        /// Row of the entry (0 for vectors and scalars).
        row: usize,
        /// Column of the entry (0 for scalars).
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// A matrix that must be positive definite is not (a Cholesky pivot is not positive).
    #[error("{what}: not positive definite (Cholesky pivot {pivot} is not positive)")]
    NotPositiveDefinite {
        /// Matrix and index path.
        what: String,
        /// Index of the first failing pivot.
        pivot: usize,
    },
    /// A matrix that must be inverted is numerically singular: some Cholesky pivot `L_jj²` is
    /// below [`crate::SINGULAR_RATIO`] times the diagonal entry `A_jj` it came from.
    ///
    /// Plain regression hits this with `N ≤ dX + dU` samples under the reference's rank-one
    /// regulariser (docs/reference.md §2.1, §13 row 6): use the GMM prior or
    /// [`crate::Regularization::Diagonal`].
    #[error(
        "{what}: numerically singular (pivot {pivot}: L_jj²/A_jj = {ratio:e}); with N ≤ dX+dU \
         samples use a prior or Regularization::Diagonal"
    )]
    Singular {
        /// Matrix and index path.
        what: String,
        /// Index of the first tiny pivot.
        pivot: usize,
        /// `L_jj² / A_jj` at that pivot.
        ratio: f64,
    },
    /// An injected initial cluster assignment names a cluster that does not exist.
    #[error("{what}[{index}] = {cluster}: cluster index must be < K = {k}")]
    AssignmentOutOfRange {
        /// Argument name.
        what: String,
        /// Point index.
        index: usize,
        /// Cluster index found.
        cluster: usize,
        /// Number of clusters.
        k: usize,
    },
    /// An initial cluster assignment leaves a cluster without any point, so its mean is undefined
    /// (the reference would produce NaN).
    #[error("{what}: cluster {cluster} of K = {k} has no point")]
    EmptyCluster {
        /// Argument name.
        what: String,
        /// The empty cluster.
        cluster: usize,
        /// Number of clusters.
        k: usize,
    },
    /// A hyperparameter is out of its valid range.
    #[error("parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// Valid range.
        reason: &'static str,
    },
    /// EM produced a non-finite log-likelihood.
    #[error("GMM EM iteration {iteration}: log-likelihood is {value}")]
    NonFiniteLogLikelihood {
        /// EM iteration (0-based E-step index).
        iteration: usize,
        /// The value.
        value: f64,
    },
    /// The prior was asked for something before it has seen any data.
    #[error("{what}: the prior has no data yet (call update first)")]
    NoPriorData {
        /// What was asked for.
        what: String,
    },
    /// Building or validating a `lingauss` type failed.
    #[error(transparent)]
    LinGauss(#[from] LinGaussError),
}

/// Result alias of this crate.
pub type Result<T, E = DynFitError> = core::result::Result<T, E>;
