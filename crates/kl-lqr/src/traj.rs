//! The trajectory-level constraint (Levine & Abbeel 2014; docs/reference.md §4):
//!
//! ```text
//! min_p E_p[Σ_t c(x_t, u_t)]   s.t.   Σ_t E_{x_t ~ p}[KL(p(u_t|x_t) ‖ p̄(u_t|x_t))] ≤ ε,
//! ```
//!
//! `ε = kl_step · step_mult · T` in the reference's terms (the caller passes the total). The
//! Lagrangian with dual `η` (and max-entropy weight `ν`) is minimised by one backward pass on
//! the augmented cost `c/(η+ν) − η/(η+ν)·log p̄` ([`Dual::Trajectory`](crate::Dual::Trajectory)). The dual is searched
//! by the reference's geometric bracket: start at the warm `η₀` inside `[min_eta, max_eta]`;
//! each iteration runs a backward pass (raising η while `Q_uu` is not positive definite), the
//! forward pass and the KL, stops when `|KL − ε| < tol·ε`, and otherwise moves
//!
//! ```text
//! KL < ε (η too large):  hi = η,  η ← max(√(lo·hi), 0.1·hi)
//! KL ≥ ε (η too small):  lo = η,  η ← min(√(lo·hi), 10·lo)
//! ```
//!
//! at most `max_iterations` times. On exhaustion the returned `eta` is the next trial value,
//! as in the reference; `eta_of_returned_policy` is the one the policy was built with.

use serde::{Deserialize, Serialize};

use crate::backward::{KlLqrSolver, PdRetryParams};
use crate::error::Result;
use crate::search::{check_positive, solution, Counts};
use crate::solution::{TraceEntry, TrajKlSolution};

/// Settings of the trajectory-level search; the defaults are the reference's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajKlParams {
    /// Max-entropy weight `ν` (`max_ent_traj`; default 0).
    pub max_ent: f64,
    /// Measure the KL under p̄'s state marginal (`traj_distr_kl_alt`) instead of the new
    /// policy's (default false).
    pub use_prev_distr: bool,
    /// Lower end of the initial bracket (1e-8).
    pub min_eta: f64,
    /// Upper end of the initial bracket (1e16).
    pub max_eta: f64,
    /// Bracket iterations (`DGD_MAX_ITER`, 50).
    pub max_iterations: usize,
    /// Converged when `|KL − ε| < tolerance·ε` (0.1).
    pub tolerance: f64,
    /// Positive-definiteness retries.
    pub pd: PdRetryParams,
    /// Record one [`TraceEntry`] per backward pass (default false).
    pub record_trace: bool,
}

impl TrajKlParams {
    /// These parameters with the PD retries of `fidelity` ([`PdRetryParams::with_fidelity`]);
    /// the bracket search is the reference's in either case.
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        self.pd = self.pd.with_fidelity(fidelity);
        self
    }
}

impl Default for TrajKlParams {
    fn default() -> Self {
        Self {
            max_ent: 0.0,
            use_prev_distr: false,
            min_eta: 1e-8,
            max_eta: 1e16,
            max_iterations: 50,
            tolerance: 0.1,
            pd: PdRetryParams::default(),
            record_trace: false,
        }
    }
}

impl KlLqrSolver<'_> {
    /// Solves the trajectory-level problem (module [`traj`](crate::traj)) for the total KL
    /// bound `epsilon`, warm-started at `eta_init`.
    pub fn solve_trajectory(
        &mut self,
        eta_init: f64,
        epsilon: f64,
        params: &TrajKlParams,
    ) -> Result<TrajKlSolution> {
        check_positive("eta_init", eta_init)?;
        check_positive("epsilon", epsilon)?;
        check_positive("max_eta", params.max_eta)?;
        check_positive("min_eta", params.min_eta)?;
        params.pd.validate()?;
        if !(params.max_ent >= 0.0 && params.max_ent.is_finite()) {
            check_positive("max_ent", params.max_ent)?;
        }
        let mut counts = Counts::default();
        let mut trace = Vec::new();
        let (mut lo, mut hi) = (params.min_eta, params.max_eta);
        let mut eta = eta_init;
        let mut eta_used = eta;
        let mut kl = f64::INFINITY;
        let mut converged = false;
        for _ in 0..params.max_iterations.max(1) {
            let eta_in = eta;
            eta_used = self.backward_traj_retry(eta, params.max_ent, &params.pd, &mut counts)?;
            counts.n_bracket += 1;
            eta = eta_used;
            kl = self.constrained_kl(params.use_prev_distr)?;
            if params.record_trace {
                trace.push(TraceEntry {
                    eta_in,
                    eta_after_pd_fix: eta_used,
                    kl,
                });
            }
            let con = kl - epsilon;
            if con.abs() < params.tolerance * epsilon {
                converged = true;
                break;
            }
            if con < 0.0 {
                hi = eta;
                eta = (lo * hi).sqrt().max(0.1 * hi);
            } else {
                lo = eta;
                eta = (lo * hi).sqrt().min(10.0 * lo);
            }
        }
        let kl_too_high = kl > epsilon && !converged;
        let fin = self.finish(!params.use_prev_distr)?;
        Ok(solution(
            self,
            eta,
            eta_used,
            epsilon,
            kl,
            converged,
            kl_too_high,
            counts,
            fin,
            trace,
        ))
    }
}
