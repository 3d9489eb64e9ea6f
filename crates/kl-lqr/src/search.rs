//! Pieces shared by the dual searches: backward passes with the positive-definiteness retry,
//! the constrained KL, and the final diagnostics.

use lingauss::{estimate_cost, forward_in_place, traj_distr_kl_alt_in_place, LinGaussError};

use crate::backward::{Dual, KlLqrSolver, NotPd, PdRetry, PdRetryParams, PdT0};
use crate::error::{KlLqrError, Result};
use crate::solution::{KlLqrSolution, TraceEntry};

/// Diagnostics shared by every search, filled at the end.
pub(crate) struct Finish {
    pub(crate) kl_per_t: Vec<f64>,
    pub(crate) kl_total: f64,
    pub(crate) predicted_cost_per_t: Vec<f64>,
    pub(crate) predicted_cost: f64,
}

/// Counters of a search.
#[derive(Default)]
pub(crate) struct Counts {
    pub(crate) n_backward: usize,
    pub(crate) n_bracket: usize,
    pub(crate) n_adam: usize,
    pub(crate) n_sweeps: usize,
    pub(crate) n_step_evaluations: usize,
    pub(crate) n_pd_retries: usize,
}

pub(crate) fn check_positive(what: &str, v: f64) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        return Ok(());
    }
    Err(LinGaussError::Invalid {
        what: what.to_owned(),
        reason: format!("must be positive and finite, got {v}"),
    }
    .into())
}

impl KlLqrSolver<'_> {
    /// A trajectory-level pass; on a non-PD step, `η ← η_base + δ` with `δ` doubling, the
    /// whole pass again. Returns the η the policy was built with.
    pub(crate) fn backward_traj_retry(
        &mut self,
        eta: f64,
        max_ent: f64,
        pd: &PdRetryParams,
        counts: &mut Counts,
    ) -> Result<f64> {
        counts.n_backward += 1;
        let t_last = self.problem.horizon() - 1;
        let (base, mut eta, mut del) = (eta, eta, pd.del0);
        loop {
            match self.pass_from(t_last, Dual::Trajectory { eta, max_ent })? {
                Ok(()) => return Ok(eta),
                Err(NotPd { t }) => {
                    let tried = eta;
                    eta = base + del;
                    del *= 2.0;
                    counts.n_pd_retries += 1;
                    if eta >= pd.eta_limit || !eta.is_finite() {
                        return Err(self.not_pd_error(
                            t,
                            Dual::Trajectory {
                                eta: tried,
                                max_ent,
                            },
                            pd.eta_limit,
                        ));
                    }
                }
            }
        }
    }

    /// A per-step pass; on a non-PD step `t`, `η_t` is raised by `δ_t` (doubling per failure
    /// at `t`) by `pd.rule`, and the pass resumes at `t` (steps after `t` do not depend on
    /// `η_t`, so this gives the numbers of the reference's restart from `T−1`). `eta` is
    /// updated in place to what the policy was built with; `del` is `T` scratch.
    pub(crate) fn backward_step_retry(
        &mut self,
        eta: &mut [f64],
        base: &[f64],
        del: &mut [f64],
        pd: &PdRetryParams,
        counts: &mut Counts,
    ) -> Result<()> {
        counts.n_backward += 1;
        del.fill(pd.del0);
        let mut from = self.problem.horizon() - 1;
        loop {
            match self.pass_from(from, Dual::PerStep { eta })? {
                Ok(()) => return Ok(()),
                Err(NotPd { t }) => {
                    if t == 0 && pd.t0 == PdT0::Reference {
                        return Err(KlLqrError::ReferenceT0Failure);
                    }
                    let tried = eta[t];
                    eta[t] = match pd.rule {
                        PdRetry::Fixed => base[t] + del[t],
                        PdRetry::ReferenceAccumulate => eta[t] + del[t],
                    };
                    del[t] *= 2.0;
                    counts.n_pd_retries += 1;
                    if eta[t] >= pd.eta_limit || !eta[t].is_finite() {
                        eta[t] = tried;
                        return Err(self.not_pd_error(t, Dual::PerStep { eta }, pd.eta_limit));
                    }
                    from = t;
                }
            }
        }
    }

    /// p̄'s forward-pass marginal, computed on first use.
    pub(crate) fn ensure_prev_marginal(&mut self) -> Result<()> {
        if !self.ws.prev_marginal_ready {
            let p = self.problem;
            forward_in_place(
                p.prev,
                p.dynamics,
                &mut self.ws.prev_marginal,
                &mut self.ws.fwd,
            )?;
            self.ws.prev_marginal_ready = true;
        }
        Ok(())
    }

    /// The forward pass of the current policy into `self.ws.marginal`.
    pub(crate) fn forward_new(&mut self) -> Result<()> {
        forward_in_place(
            &self.policy,
            self.problem.dynamics,
            &mut self.ws.marginal,
            &mut self.ws.fwd,
        )?;
        Ok(())
    }

    /// The KL the search constrains, per step into `self.ws.kl_per_t`; returns the total: under
    /// the new policy's state marginal (after a forward pass) or, with `use_prev_distr`, under
    /// p̄'s. Both use the closed form of `traj_distr_kl_alt`, which under the new marginal is the
    /// reference's `traj_distr_kl` (the same expectation, docs/reference.md §3) at a fraction of the
    /// cost: it never forms the `(dX+dU)²` quadratic forms.
    pub(crate) fn constrained_kl(&mut self, use_prev_distr: bool) -> Result<f64> {
        let prev = self.problem.prev;
        let marginal = if use_prev_distr {
            self.ensure_prev_marginal()?;
            &self.ws.prev_marginal
        } else {
            self.forward_new()?;
            &self.ws.marginal
        };
        Ok(traj_distr_kl_alt_in_place(
            marginal,
            &self.policy,
            prev,
            &mut self.ws.kl_per_t,
            &mut self.ws.kl,
        )?)
    }

    /// KL under the new marginal and the Laplace cost of the current policy. `fresh` says
    /// whether `self.ws.marginal` and `self.ws.kl_per_t` already hold its forward pass and its
    /// KL under it (as after a search under the new marginal).
    pub(crate) fn finish(&mut self, fresh: bool) -> Result<Finish> {
        if !fresh {
            self.forward_new()?;
            traj_distr_kl_alt_in_place(
                &self.ws.marginal,
                &self.policy,
                self.problem.prev,
                &mut self.ws.kl_per_t,
                &mut self.ws.kl,
            )?;
        }
        let kl_per_t = self.ws.kl_per_t.clone();
        let kl_total = kl_per_t.iter().sum();
        if let Some(t) = kl_per_t.iter().position(|v| !v.is_finite()) {
            return Err(KlLqrError::NonFiniteDiagnostic { what: "KL", t });
        }
        let predicted_cost_per_t = estimate_cost(&self.ws.marginal, self.problem.cost)?;
        if let Some(t) = predicted_cost_per_t.iter().position(|v| !v.is_finite()) {
            return Err(KlLqrError::NonFiniteDiagnostic {
                what: "predicted cost",
                t,
            });
        }
        let predicted_cost = predicted_cost_per_t.iter().sum();
        Ok(Finish {
            kl_per_t,
            kl_total,
            predicted_cost_per_t,
            predicted_cost,
        })
    }
}

/// Assembles a solution from its parts.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solution<E>(
    solver: &KlLqrSolver<'_>,
    eta: E,
    eta_of_returned_policy: E,
    epsilon: E,
    kl_constrained: E,
    converged: bool,
    kl_too_high: bool,
    counts: Counts,
    fin: Finish,
    trace: Vec<TraceEntry<E>>,
) -> KlLqrSolution<E> {
    KlLqrSolution {
        policy: solver.policy.clone(),
        eta,
        eta_of_returned_policy,
        epsilon,
        kl_constrained,
        kl_per_t: fin.kl_per_t,
        kl_total: fin.kl_total,
        converged,
        kl_too_high,
        n_backward: counts.n_backward,
        n_bracket: counts.n_bracket,
        n_adam: counts.n_adam,
        n_sweeps: counts.n_sweeps,
        n_step_evaluations: counts.n_step_evaluations,
        n_pd_retries: counts.n_pd_retries,
        predicted_cost_per_t: fin.predicted_cost_per_t,
        predicted_cost: fin.predicted_cost,
        trace,
    }
}
