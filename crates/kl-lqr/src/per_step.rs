//! The per-time-step constraint (the PILQR paper's Eq. 1 and appendix 8.1; docs/reference.md §5):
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

use lingauss::{traj_distr_kl_alt_in_place, traj_distr_kl_alt_step, TrajDistribution};

use crate::backward::{Dual, KlLqrSolver, NotPd, PdRetryParams};
use crate::error::Result;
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
    /// Positive-definiteness retries of the reference search's passes. The fast search needs
    /// none: a step whose `M_t` is not positive definite at a trial `η_t` counts as "η_t too
    /// small" inside that step's root bracket (its `del0`, `eta_limit` are still validated).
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
    /// The defaults with the reference's search (bracket, then Adam with the last step frozen);
    /// the PD retries stay fixed. [`with_fidelity`](Self::with_fidelity)`(Fidelity::Reference)`
    /// also restores the reference's retries.
    pub fn reference() -> Self {
        Self {
            search: StepSearch::Reference,
            ..Self::default()
        }
    }

    /// These parameters under `fidelity`: the exact search ([`StepSearch::Fast`]) or the
    /// reference's bracket + Adam search with its last step frozen (§13 row 12), and the PD
    /// retries of [`PdRetryParams::with_fidelity`].
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        match fidelity {
            lingauss::Fidelity::Fixed => self.search = StepSearch::Fast,
            lingauss::Fidelity::Reference => {
                self.search = StepSearch::Reference;
                self.adam_last_step = false;
            }
        }
        self.pd = self.pd.with_fidelity(fidelity);
        self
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
        params.pd.validate()?;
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
            kl.copy_from_slice(&s.ws.kl_per_t);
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
        let t_len = self.problem.horizon();
        let mut counts = Counts::default();
        let mut trace = Vec::new();
        let mut eta: Vec<f64> = eta_init
            .iter()
            .map(|e| e.max(params.min_eta).min(params.max_eta))
            .collect();
        self.ensure_prev_marginal()?;
        // The sweeps read a marginal while writing the solver: take the two marginal buffers
        // out of the workspace for the loop, and put them back whatever happens.
        let prev_m =
            std::mem::replace(&mut self.ws.prev_marginal, TrajDistribution::zeros(0, 0, 0));
        let mut estimate =
            std::mem::replace(&mut self.ws.estimate, TrajDistribution::zeros(0, 0, 0));
        let mut kl = vec![f64::INFINITY; t_len];
        let mut converged = false;
        let mut fresh = false;
        let run = (|| -> Result<()> {
            for sweep in 0..params.max_sweeps.max(1) {
                let eta_in = eta.clone();
                let m = if sweep == 0 || params.use_prev_distr {
                    &prev_m
                } else {
                    &estimate
                };
                self.sweep(&mut eta, epsilon, m, params, &mut counts)?;
                counts.n_sweeps += 1;
                counts.n_backward += 1;
                let m = if params.use_prev_distr {
                    &prev_m
                } else {
                    self.forward_new()?;
                    fresh = true;
                    &self.ws.marginal
                };
                traj_distr_kl_alt_in_place(
                    m,
                    &self.policy,
                    self.problem.prev,
                    &mut kl,
                    &mut self.ws.kl,
                )?;
                if params.record_trace {
                    trace.push(TraceEntry {
                        eta_in,
                        eta_after_pd_fix: eta.clone(),
                        kl: kl.clone(),
                    });
                }
                converged = (0..t_len).all(|t| {
                    (kl[t] - epsilon[t]).abs() < params.tolerance * epsilon[t]
                        || (eta[t] <= params.min_eta && kl[t] < epsilon[t])
                });
                if converged {
                    break;
                }
                if !params.use_prev_distr {
                    // The next sweep linearises the constraint about this policy's marginal.
                    std::mem::swap(&mut estimate, &mut self.ws.marginal);
                    fresh = false;
                }
            }
            Ok(())
        })();
        self.ws.prev_marginal = prev_m;
        self.ws.estimate = estimate;
        run?;
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let kl_too_high = mean(&kl) > mean(epsilon) && !converged;
        if fresh {
            self.ws.kl_per_t.copy_from_slice(&kl);
        }
        let fin = self.finish(fresh)?;
        Ok(solution(
            self,
            eta.clone(),
            eta,
            epsilon.to_vec(),
            kl,
            converged,
            kl_too_high,
            counts,
            fin,
            trace,
        ))
    }

    /// One backward sweep solving `KL_t(η_t) = ε_t` at every step under the state marginal of
    /// `estimate`; `eta` is the warm start and receives the roots.
    fn sweep(
        &mut self,
        eta: &mut [f64],
        epsilon: &[f64],
        estimate: &TrajDistribution,
        params: &StepKlParams,
        counts: &mut Counts,
    ) -> Result<()> {
        for t in (0..self.problem.horizon()).rev() {
            self.q_function(t, Dual::PerStep { eta });
            self.step_root(t, eta, epsilon[t], estimate, params, counts)?;
            if let Err(NotPd { t }) = self.finish_step(t, Dual::PerStep { eta })? {
                return Err(self.not_pd_error(t, Dual::PerStep { eta }, params.max_eta));
            }
        }
        Ok(())
    }

    /// `KL_t` at `η_t = e` under `estimate` (`+∞` when `M_t` is not positive definite there).
    fn step_kl_at(
        &mut self,
        t: usize,
        eta: &mut [f64],
        e: f64,
        estimate: &TrajDistribution,
        counts: &mut Counts,
    ) -> f64 {
        eta[t] = e;
        counts.n_step_evaluations += 1;
        if self.policy_step(t, Dual::PerStep { eta }).is_err() {
            return f64::INFINITY;
        }
        traj_distr_kl_alt_step(
            t,
            estimate.mu_x(t),
            estimate.sigma_x(t),
            &self.policy,
            self.problem.prev,
            &mut self.ws.kl,
        )
    }

    /// Solves `KL_t(η_t) = ε` for `η_t ∈ [min_eta, max_eta]` into `eta[t]` (`Q_t` in place):
    /// expand from the warm start by factors of 10 until the root is bracketed, then Illinois
    /// regula falsi on `log KL` against `log η` (bisection while an end is infinite or zero).
    /// Stops at `|KL − ε| ≤ root_tolerance·ε`; an unreachable bound leaves `η_t` at it.
    fn step_root(
        &mut self,
        t: usize,
        eta: &mut [f64],
        eps: f64,
        estimate: &TrajDistribution,
        params: &StepKlParams,
        counts: &mut Counts,
    ) -> Result<()> {
        let (u_min, u_max) = (params.min_eta.ln(), params.max_eta.ln());
        let tol = params.root_tolerance * eps;
        let start = counts.n_step_evaluations;
        // exp(ln η) is not η to the last bit: the bounds themselves are used exactly.
        let kl_at = |s: &mut Self, eta: &mut [f64], counts: &mut Counts, u: f64| {
            let e = if u <= u_min {
                params.min_eta
            } else if u >= u_max {
                params.max_eta
            } else {
                u.exp().max(params.min_eta).min(params.max_eta)
            };
            s.step_kl_at(t, eta, e, estimate, counts)
        };
        let mut u = eta[t].ln();
        let mut k = kl_at(self, eta, counts, u);
        if (k - eps).abs() <= tol {
            return Ok(());
        }
        // Bracket: (ua, ka) with KL > ε (η too small), (ub, kb) with KL < ε.
        let step = std::f64::consts::LN_10;
        let (mut ua, mut ka, mut ub, mut kb);
        if k > eps {
            loop {
                let (u0, k0) = (u, k);
                u = (u + step).min(u_max);
                k = kl_at(self, eta, counts, u);
                if (k - eps).abs() <= tol {
                    return Ok(());
                }
                if k < eps {
                    (ua, ka, ub, kb) = (u0, k0, u, k);
                    break;
                }
                if u >= u_max {
                    return Ok(()); // the bound cannot be met: η_t stays at max_eta
                }
            }
        } else {
            loop {
                let (u0, k0) = (u, k);
                u = (u - step).max(u_min);
                k = kl_at(self, eta, counts, u);
                if (k - eps).abs() <= tol {
                    return Ok(());
                }
                if k > eps {
                    (ua, ka, ub, kb) = (u, k, u0, k0);
                    break;
                }
                if u <= u_min {
                    return Ok(()); // inactive: KL < ε even at min_eta
                }
            }
        }
        let log_eps = eps.ln();
        let h = |k: f64| {
            if k > 0.0 && k.is_finite() {
                k.ln() - log_eps
            } else {
                f64::NAN
            }
        };
        let (mut fa, mut fb) = (h(ka), h(kb));
        let mut side = 0i8;
        while counts.n_step_evaluations - start < params.max_root_evaluations {
            let mut um = if fa.is_finite() && fb.is_finite() {
                (ua * fb - ub * fa) / (fb - fa)
            } else {
                0.5 * (ua + ub)
            };
            if !(um > ua.min(ub) && um < ua.max(ub)) {
                um = 0.5 * (ua + ub);
            }
            let km = kl_at(self, eta, counts, um);
            if (km - eps).abs() <= tol || (ua - ub).abs() < 1e-14 {
                return Ok(());
            }
            if km > eps {
                (ua, ka, fa) = (um, km, h(km));
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            } else {
                (ub, kb, fb) = (um, km, h(km));
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            }
        }
        let _ = (ka, kb);
        // Out of evaluations: settle on the feasible end (KL < ε).
        kl_at(self, eta, counts, ub);
        Ok(())
    }
}
