//! The one error type of this crate.

/// Everything that can go wrong when building, running, training, saving or loading a network
/// policy. Library code returns these instead of panicking on bad input.
#[derive(Debug, thiserror::Error)]
pub enum GpsError {
    /// Two sizes that must agree do not (a batch's width, a parameter vector's length, …).
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        /// What was checked.
        what: String,
        /// The size required.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// An input (or a parameter to be saved) holds a NaN or an infinity.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Where it was found.
        what: String,
    },
    /// A target precision is not symmetric positive definite.
    #[error("target precision {index} is not symmetric positive definite")]
    NotPositiveDefinite {
        /// The index of the sample (`n·T + t`) whose precision failed.
        index: usize,
    },
    /// A setting or input value outside its domain (a zero layer size, a non-positive learning
    /// rate, fewer samples than a batch, negative weights, …).
    #[error("invalid input: {0}")]
    Invalid(String),
    /// A matrix of the policy linearisation ([`crate::linearize()`]) that must be positive
    /// definite is not, or is numerically singular (a Cholesky pivot ratio `L_jj²/A_jj` below
    /// [`dynfit::SINGULAR_RATIO`]); `what` names it with its time step.
    #[error("{what}: not positive definite ({reason})")]
    FitNotPositiveDefinite {
        /// The matrix and its step, e.g. `Σ_xx at t = 3`.
        what: String,
        /// The failing pivot and why.
        reason: String,
    },
    /// Building the linearised policy failed (a `lingauss` validation).
    #[error(transparent)]
    LinGauss(#[from] lingauss::LinGaussError),
    /// The GMM of the policy prior failed ([`crate::PolicyPriorGmm`]: an initial assignment
    /// out of range, a cluster covariance that is not positive definite, too few points).
    #[error(transparent)]
    DynFit(#[from] dynfit::DynFitError),
    /// The C-step's KL-constrained LQR failed ([`crate::c_step`]).
    #[error(transparent)]
    KlLqr(#[from] kl_lqr::KlLqrError),
    /// The dynamics fit of an MDGPS iteration failed ([`crate::Mdgps::iterate`], through
    /// `pilqr`'s [`pilqr::DynamicsModel`]).
    #[error("dynamics fit of condition {condition}: {source}")]
    Dynamics {
        /// The condition (index into the driver's conditions).
        condition: usize,
        /// What failed.
        source: pilqr::PilqrError,
    },
    /// MDGPS-PILQR's step rule or PILQR update failed for one condition (`pilqr`'s error).
    #[error("{stage} of condition {condition}: {source}")]
    Pilqr {
        /// The stage (`step adjust`, `C-step (PILQR)`).
        stage: &'static str,
        /// The condition (index into the driver's conditions).
        condition: usize,
        /// What failed.
        source: pilqr::PilqrError,
    },
    /// A step of an MDGPS iteration failed for one condition (policy fit, C-step, targets).
    #[error("{stage} of condition {condition}: {source}")]
    Condition {
        /// The stage (`policy linearisation`, `C-step`, …).
        stage: &'static str,
        /// The condition (index into the driver's conditions).
        condition: usize,
        /// What failed.
        source: Box<GpsError>,
    },
    /// The JSON text is not a network policy.
    #[error("policy JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Result alias of this crate.
pub type Result<T, E = GpsError> = core::result::Result<T, E>;

/// `Err(Shape)` unless `got == expected`.
pub(crate) fn check_len(what: &str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(GpsError::Shape {
            what: what.to_owned(),
            expected,
            got,
        })
    }
}

/// `Err(NonFinite)` unless every value is finite.
pub(crate) fn check_finite<'a>(
    what: &str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<()> {
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GpsError::NonFinite {
            what: what.to_owned(),
        })
    }
}

/// `Err(NonFinite)` unless every entry of `m` is finite.
pub(crate) fn check_finite_mat(what: &str, m: faer::MatRef<'_, f64>) -> Result<()> {
    for j in 0..m.ncols() {
        if !m.col(j).iter().all(|v| v.is_finite()) {
            return Err(GpsError::NonFinite {
                what: what.to_owned(),
            });
        }
    }
    Ok(())
}
