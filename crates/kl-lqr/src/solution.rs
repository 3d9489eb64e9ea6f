//! What a dual search returns.

use lingauss::LinGaussPolicy;
use serde::Serialize;

/// The new policy with the diagnostics of the search that produced it. `E` is `f64` for the
/// trajectory-level constraint ([`TrajKlSolution`]) and `Vec<f64>` (one entry per step) for the
/// per-step constraint ([`StepKlSolution`]).
#[derive(Clone, Debug, Serialize)]
pub struct KlLqrSolution<E> {
    /// The new TVLG policy.
    pub policy: LinGaussPolicy,
    /// The dual variable to warm-start the next iteration with. In reference mode this is the
    /// reference's return value: after an exhausted search it is the *next* trial value, one
    /// update ahead of [`policy`](Self::policy) (docs/reference.md §4–5, §13 rows 11–12).
    pub eta: E,
    /// The dual variable `policy` was built with (after any positive-definiteness increase).
    pub eta_of_returned_policy: E,
    /// The KL target `ε` (total, or per step).
    pub epsilon: E,
    /// The KL the search compared with `ε`, for `policy` (under the new marginal, or under p̄'s
    /// with `use_prev_distr`; the total, or per step).
    pub kl_constrained: E,
    /// `KL_t(new ‖ p̄)` per step under the new policy's own state marginal (nats, clamped at 0).
    pub kl_per_t: Vec<f64>,
    /// `Σ_t kl_per_t`.
    pub kl_total: f64,
    /// Whether the constraint test passed (`|KL − ε| < tol·ε`, per step for the per-step
    /// constraint; the fast per-step search also accepts `KL_t < ε_t` at `η_t = min_eta`).
    pub converged: bool,
    /// The reference's "final KL divergence after DGD convergence is too high" warning.
    pub kl_too_high: bool,
    /// Backward passes run (each may include positive-definiteness retries).
    pub n_backward: usize,
    /// Of those, bracket iterations (the reference searches).
    pub n_bracket: usize,
    /// Of those, Adam iterations (the reference per-step search).
    pub n_adam: usize,
    /// Sweeps of the fast per-step search (0 for the others).
    pub n_sweeps: usize,
    /// Per-step policy evaluations inside the sweeps of the fast per-step search.
    pub n_step_evaluations: usize,
    /// Positive-definiteness retries (η increases) over the whole search.
    pub n_pd_retries: usize,
    /// Expected cost of `policy` under the fitted model, per step (Laplace:
    /// `cc + ½tr(ΣCm) + ½μᵀCmμ + μᵀcv`).
    pub predicted_cost_per_t: Vec<f64>,
    /// `Σ_t predicted_cost_per_t`.
    pub predicted_cost: f64,
    /// One entry per backward pass, when requested (`record_trace`).
    pub trace: Vec<TraceEntry<E>>,
}

/// One backward pass of a dual search (the golden files' `dgd_trace`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceEntry<E> {
    /// The η the pass was called with.
    pub eta_in: E,
    /// The η after any positive-definiteness increase: what the policy was built with.
    pub eta_after_pd_fix: E,
    /// The KL the search compared with `ε`.
    pub kl: E,
}

/// Solution of the trajectory-level constraint.
pub type TrajKlSolution = KlLqrSolution<f64>;
/// Solution of the per-step constraint.
pub type StepKlSolution = KlLqrSolution<Vec<f64>>;
