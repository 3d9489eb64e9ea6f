//! The one error type of this crate.

/// Everything that can go wrong in a PILQR update.
#[derive(Debug, thiserror::Error)]
pub enum PilqrError {
    /// Invalid or mismatched inputs (shapes, non-finite costs, missing noise, bad settings).
    #[error("invalid PILQR input: {0}")]
    Input(#[from] lingauss::LinGaussError),
    /// The LQR-FLM step failed.
    #[error("LQR-FLM step: {0}")]
    Lqr(#[from] kl_lqr::KlLqrError),
    /// The PI² step failed.
    #[error("PI² step: {0}")]
    Pi2(#[from] pi2::Pi2Error),
    /// The dynamics fit (or its GMM prior) failed.
    #[error("dynamics fit: {0}")]
    Dynamics(#[from] dynfit::DynFitError),
}

/// Result alias of this crate.
pub type Result<T, E = PilqrError> = core::result::Result<T, E>;
