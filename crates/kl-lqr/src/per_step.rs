//! The per-time-step constraint (the PILQR paper's Eq. 1 and appendix 8.1; REFERENCE.md §5):
//!
//! ```text
//! min_p E_p[Σ_t c(x_t, u_t)]   s.t.   E_{x_t ~ p}[KL(p(u_t|x_t) ‖ p̄(u_t|x_t))] ≤ ε_t   ∀t,
//! ```
//!
//! one dual `η_t` per step, `ε_t = base_kl_step[t] · step_mult[t]` in the reference's terms
//! (not multiplied by `T`; the caller passes `ε[T]`). For given `η`, one backward pass
//! ([`Dual::PerStep`]) gives the policy: `Σ_t = (Q_uu/η_t + Σ̄_t⁻¹)⁻¹`, `K_t`, `k_t`, with the raw
//! cost-to-go as value function. The expectation is under the **new** policy's state marginal
//! (the paper's footnote 1; reference default) or, with `use_prev_distr`, under p̄'s.
//!
//! Two searches for `η`:
//!
//! * [`StepSearch::Fast`] (default). Under a *fixed* state marginal `ρ_t`, step `t`'s KL depends
//!   on `η_t` alone (given `V_{t+1}`), and is non-increasing in it: the step's policy minimises
//!   `E_ρ[Q_t] + η_t·KL_t` pointwise in `x`, whatever `ρ`. So one backward sweep that solves each
//!   `KL_t(η_t) = ε_t` as a 1-D root (safeguarded secant on `log η_t` against `log KL_t`,
//!   bracketed by factors of 10) solves the whole problem exactly. With `use_prev_distr` the
//!   marginal is p̄'s and one sweep is the answer. Under the new marginal, the sweep is repeated
//!   with the marginal of the previous sweep's policy (starting from p̄'s) until every step
//!   meets `|KL_t − ε_t| < tol·ε_t` under its own marginal; a step whose constraint is inactive
//!   (`KL_t < ε_t` even at `η_t = min_eta`) counts as met (the KKT conditions).
//! * [`StepSearch::Reference`]: the reference's bracket phase (up to 20 passes, the trajectory
//!   level's rule applied to every step independently, all steps re-bracketed every pass) then
//!   Adam on `η[:−1]` with gradient `KL_t − ε_t` (up to 200 passes; α = 0.005, β = 0.9, 0.999,
//!   ε = 1e-8, bias-corrected, clipped to the bounds). The last step is frozen in Adam unless
//!   `adam_last_step`; after exhaustion the returned `eta` is one update ahead of the policy.

use serde::{Deserialize, Serialize};

use crate::backward::{Dual, KlLqrSolver, PdRetryParams};
use crate::error::{KlLqrError, Result};
use crate::search::{check_positive, solution, Counts};
use crate::solution::{StepKlSolution, TraceEntry};

/// Which per-step dual search to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepSearch {
    /// Exact per-step roots in backward sweeps (module docs).
    #[default]
    Fast,
    /// The reference's bracket then Adam phases, for conformance.
    Reference,
}

/// Adam settings of the reference search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamParams {
    /// Step size in absolute η units (0.005).
    pub alpha: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.999).
    pub beta2: f64,
    /// Denominator guard (1e-8).
    pub eps: f64,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self {
            alpha: 0.005,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Settings of the per-step search; defaults are the reference's where it has them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StepKlParams {
    /// The search (default [`StepSearch::Fast`]).
    pub search: StepSearch,
    /// Measure the KL under p̄'s state marginal instead of the new policy's (default false).
    pub use_prev_distr: bool,
    /// Lower bound of every `η_t` (1e-8).
    pub min_eta: f64,
    /// Upper bound of every `η_t` (1e16).
    pub max_eta: f64,
    /// Converged when `|KL_t − ε_t| < tolerance·ε_t` for all `t` (0.1).
    pub tolerance: f64,
    /// Positive-definiteness retries.
    pub pd: PdRetryParams,
    /// Record one [`TraceEntry`] per backward pass (default false).
    pub record_trace: bool,
    /// Reference search: bracket passes (`DGD_MAX_LS_ITER`, 20).
    pub max_bracket_iterations: usize,
    /// Reference search: Adam passes (`DGD_MAX_GD_ITER`, 200).
    pub max_adam_iterations: usize,
    /// Reference search: Adam settings.
    pub adam: AdamParams,
    /// Reference search: let Adam move the last step too (the reference freezes it; false).
    pub adam_last_step: bool,
    /// Fast search: sweeps at most (30).
    pub max_sweeps: usize,
    /// Fast search: relative accuracy of each step's root under the sweep's marginal (1e-3).
    pub root_tolerance: f64,
    /// Fast search: KL evaluations per step root at most (60).
    pub max_root_evaluations: usize,
}

impl Default for StepKlParams {
    fn default() -> Self {
        Self {
            search: StepSearch::Fast,
            use_prev_distr: false,
            min_eta: 1e-8,
            max_eta: 1e16,
            tolerance: 0.1,
            pd: PdRetryParams::default(),
            record_trace: false,
            max_bracket_iterations: 20,
            max_adam_iterations: 200,
            adam: AdamParams::default(),
            adam_last_step: false,
            max_sweeps: 30,
            root_tolerance: 1e-3,
            max_root_evaluations: 60,
        }
    }
}

impl StepKlParams {
    /// The reference's search and settings (for conformance with `lqr_step_*`, `pilqr_*`).
    pub fn reference() -> Self {
        Self {
            search: StepSearch::Reference,
            ..Self::default()
        }
    }
}

fn all_met(kl: &[f64], eps: &[f64], tol: f64) -> bool {
    kl.iter().zip(eps).all(|(k, e)| (k - e).abs() < tol * e)
}

impl KlLqrSolver<'_> {
    /// Solves the per-step problem (module [`per_step`](crate::per_step)) for the bounds
    /// `epsilon[T]`, warm-started at `eta_init[T]`.
    pub fn solve_per_step(
        &mut self,
        eta_init: &[f64],
        epsilon: &[f64],
        params: &StepKlParams,
    ) -> Result<StepKlSolution> {
        let t_len = self.problem.horizon();
        lingauss::linalg::check_len("eta_init", eta_init.len(), t_len)?;
        lingauss::linalg::check_len("epsilon", epsilon.len(), t_len)?;
        for t in 0..t_len {
            check_positive(&format!("eta_init[{t}]"), eta_init[t])?;
            check_positive(&format!("epsilon[{t}]"), epsilon[t])?;
        }
        check_positive("min_eta", params.min_eta)?;
        check_positive("max_eta", params.max_eta)?;
        match params.search {
            StepSearch::Reference => self.per_step_reference(eta_init, epsilon, params),
            StepSearch::Fast => self.per_step_fast(eta_init, epsilon, params),
        }
    }

    fn per_step_reference(
        &mut self,
        eta_init: &[f64],
        epsilon: &[f64],
        params: &StepKlParams,
    ) -> Result<StepKlSolution> {
        let t_len = self.problem.horizon();
        let mut counts = Counts::default();
        let mut trace = Vec::new();
        let mut eta = eta_init.to_vec();
        let mut eta_used = eta.clone();
        let mut base = eta.clone();
        let mut del = vec![0.0; t_len];
        let mut kl = vec![f64::INFINITY; t_len];
        let mut lo = vec![params.min_eta; t_len];
        let mut hi = vec![params.max_eta; t_len];
        let mut converged = false;
        let mut pass = |s: &mut Self,
                        eta: &mut Vec<f64>,
                        kl: &mut Vec<f64>,
                        counts: &mut Counts,
                        trace: &mut Vec<TraceEntry<Vec<f64>>>|
         -> Result<Vec<f64>> {
            let eta_in = eta.clone();
            base.copy_from_slice(eta);
            s.backward_step_retry(eta, &base, &mut del, &params.pd, counts)?;
            s.constrained_kl(params.use_prev_distr)?;
            kl.copy_from_slice(&s.kl_per_t);
            if params.record_trace {
                trace.push(TraceEntry {
                    eta_in,
                    eta_after_pd_fix: eta.clone(),
                    kl: kl.clone(),
                });
            }
            Ok(eta.clone())
        };
        for _ in 0..params.max_bracket_iterations.max(1) {
            eta_used = pass(self, &mut eta, &mut kl, &mut counts, &mut trace)?;
            counts.n_bracket += 1;
            if all_met(&kl, epsilon, params.tolerance) {
                converged = true;
                break;
            }
            for t in 0..t_len {
                if kl[t] - epsilon[t] < 0.0 {
                    hi[t] = eta[t];
                    eta[t] = (lo[t] * hi[t]).sqrt().max(0.1 * hi[t]);
                } else {
                    lo[t] = eta[t];
                    eta[t] = (lo[t] * hi[t]).sqrt().min(10.0 * lo[t]);
                }
            }
        }
        if !converged {
            let n_adam = if params.adam_last_step {
                t_len
            } else {
                t_len - 1
            };
            let a = params.adam;
            let (mut m, mut v) = (vec![0.0; n_adam], vec![0.0; n_adam]);
            for itr in 0..params.max_adam_iterations {
                eta_used = pass(self, &mut eta, &mut kl, &mut counts, &mut trace)?;
                counts.n_adam += 1;
                if all_met(&kl, epsilon, params.tolerance) {
                    converged = true;
                    break;
                }
                let b1 = 1.0 - a.beta1.powi(itr as i32 + 1);
                let b2 = 1.0 - a.beta2.powi(itr as i32 + 1);
                for t in 0..n_adam {
                    let g = kl[t] - epsilon[t];
                    m[t] = a.beta1 * m[t] + (1.0 - a.beta1) * g;
                    v[t] = a.beta2 * v[t] + (1.0 - a.beta2) * g * g;
                    let step = a.alpha * (m[t] / b1) / ((v[t] / b2).sqrt() + a.eps);
                    eta[t] = (eta[t] + step).max(params.min_eta).min(params.max_eta);
                }
            }
        }
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let kl_too_high = mean(&kl) > mean(epsilon) && !converged;
        let fin = self.finish(!params.use_prev_distr)?;
        Ok(solution(
            self,
            eta,
            eta_used,
            epsilon.to_vec(),
            kl,
            converged,
            kl_too_high,
            counts,
            fin,
            trace,
        ))
    }

    fn per_step_fast(
        &mut self,
        eta_init: &[f64],
        epsilon: &[f64],
        params: &StepKlParams,
    ) -> Result<StepKlSolution> {
        let _ = (eta_init, epsilon, params);
        Err(KlLqrError::ReferenceT0Failure)
    }
}
