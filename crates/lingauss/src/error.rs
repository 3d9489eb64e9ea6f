//! The one error type of this crate.

/// Everything that can go wrong when building or using the linear-Gaussian types.
///
/// `what` always names the offending field with its index path, e.g. `policy.K[3]`
/// or `samples.X[2][7]`, so a user feeding in logged data can find the bad entry.
#[derive(Debug, thiserror::Error)]
pub enum LinGaussError {
    /// An array does not have the expected length or shape.
    #[error("{what}: expected shape {expected}, found {found}")]
    Shape {
        /// Field and index path.
        what: String,
        /// Expected shape, e.g. `[2, 4]`.
        expected: String,
        /// Shape found.
        found: String,
    },
    /// A NaN or infinite entry.
    #[error("{what}: non-finite value {value} at [{row}, {col}]")]
    NonFinite {
        /// Field and index path.
        what: String,
        /// Row of the entry (0 for vectors).
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// A matrix that must be symmetric is not (beyond round-off).
    #[error("{what}: not symmetric, |A[{row},{col}] - A[{col},{row}]| = {diff:e}")]
    NotSymmetric {
        /// Field and index path.
        what: String,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// The asymmetry found.
        diff: f64,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error("{what}: not positive definite (Cholesky pivot {pivot} is not positive)")]
    NotPositiveDefinite {
        /// Field and index path.
        what: String,
        /// Index of the first failing pivot.
        pivot: usize,
    },
    /// Redundant fields disagree (e.g. `chol_pol_covar` is not the Cholesky factor of `pol_covar`).
    #[error("{what}: inconsistent with {with}, relative error {error:e}")]
    Inconsistent {
        /// Field and index path.
        what: String,
        /// The field it was checked against.
        with: String,
        /// Relative error found.
        error: f64,
    },
    /// An input that is well-formed but cannot be used (too few samples, bad index list, ...).
    #[error("{what}: {reason}")]
    Invalid {
        /// Field or argument.
        what: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// Malformed JSON (syntax, a wrong type, or a value that fails validation).
    #[error("malformed JSON at `{path}`: {source}")]
    Json {
        /// Path of the offending entry in the document (e.g. `K[1][0][2]`; `.` for the root).
        path: String,
        /// The parser's error, with line and column.
        #[source]
        source: serde_json::Error,
    },
}

impl From<serde_json::Error> for LinGaussError {
    fn from(source: serde_json::Error) -> Self {
        Self::Json {
            path: ".".to_owned(),
            source,
        }
    }
}

impl LinGaussError {
    /// The same error with `prefix` put in front of the field path it names (e.g. the sample
    /// index when a per-sample constructor fails: `cost_derivs[3]` + `cost.lxx[2]`).
    #[must_use]
    pub fn at(self, prefix: &str) -> Self {
        let join = |what: String| format!("{prefix}: {what}");
        match self {
            Self::Shape {
                what,
                expected,
                found,
            } => Self::Shape {
                what: join(what),
                expected,
                found,
            },
            Self::NonFinite {
                what,
                row,
                col,
                value,
            } => Self::NonFinite {
                what: join(what),
                row,
                col,
                value,
            },
            Self::NotSymmetric {
                what,
                row,
                col,
                diff,
            } => Self::NotSymmetric {
                what: join(what),
                row,
                col,
                diff,
            },
            Self::NotPositiveDefinite { what, pivot } => Self::NotPositiveDefinite {
                what: join(what),
                pivot,
            },
            Self::Inconsistent { what, with, error } => Self::Inconsistent {
                what: join(what),
                with,
                error,
            },
            Self::Invalid { what, reason } => Self::Invalid {
                what: join(what),
                reason,
            },
            Self::Json { path, source } => Self::Json {
                path: join(path),
                source,
            },
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = LinGaussError> = core::result::Result<T, E>;
