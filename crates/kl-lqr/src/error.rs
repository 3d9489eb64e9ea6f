//! The one error type of this crate.

use lingauss::LinGaussError;

/// Everything that can go wrong in a KL-constrained LQR solve.
#[derive(Debug, thiserror::Error)]
pub enum KlLqrError {
    /// The problem's inputs do not fit together or are invalid (shapes, a bad KL target).
    #[error("invalid KL-LQR input: {0}")]
    Input(#[from] LinGaussError),
    /// No dual variable within the bounds makes the action block of the Q-function positive
    /// definite at step `t`: the retry schedule `η ← η_base + δ`, `δ` doubling, reached
    /// `eta_limit`. The cost expansion or the dynamics are badly conditioned (docs/reference.md §4–5).
    #[error(
        "no positive-definite solution at time step {t}: the action block of the Q-function still \
         has smallest eigenvalue {min_eigenvalue:e} at eta = {eta:e} (limit {eta_limit:e}); check that the \
         dynamics and cost are reasonably well conditioned"
    )]
    NoPositiveDefiniteSolution {
        /// Time step of the last failure.
        t: usize,
        /// The η tried last at that step.
        eta: f64,
        /// The limit it reached.
        eta_limit: f64,
        /// Smallest eigenvalue of the matrix whose Cholesky factorisation failed.
        min_eigenvalue: f64,
    },
    /// A value became non-finite during the pass (overflow from extreme costs or η).
    #[error("non-finite {what} at time step {t} (eta = {eta:e})")]
    NonFinite {
        /// What overflowed (`K`, `k`, `V`, ...).
        what: &'static str,
        /// Time step.
        t: usize,
        /// The η in use at that step.
        eta: f64,
    },
    /// The new policy's KL or its expected cost under the model is not finite at step `t` (the
    /// cost model or the marginal overflows there), so the solution cannot be reported.
    #[error("non-finite {what} of the new policy at time step {t}: the cost model or the state marginal overflows")]
    NonFiniteDiagnostic {
        /// Which diagnostic (`KL`, `predicted cost`).
        what: &'static str,
        /// Time step.
        t: usize,
    },
    /// The reference's per-step treatment of a Cholesky failure at `t = 0` (it is taken as
    /// success and leaves the step-0 policy undefined, docs/reference.md §13 row 14), requested with
    /// [`PdT0::Reference`](crate::PdT0::Reference): reported instead of returning NaNs.
    #[error("reference mode: Cholesky failure at t = 0 treated as success (the reference leaves NaN policy terms at t = 0)")]
    ReferenceT0Failure,
}

/// Result alias of this crate.
pub type Result<T, E = KlLqrError> = core::result::Result<T, E>;
