//! The backward pass of KL-constrained LQR (paper appendix 8.1; REFERENCE.md §4–5) and the
//! solver state that owns every buffer it needs.
//!
//! For `t = T−1 … 0`, with `V_T = 0`, `v_T = 0`:
//!
//! ```text
//! Q_t = C̃_t + Fm_tᵀ V_{t+1} Fm_t,        q_t = c̃_t + Fm_tᵀ (v_{t+1} + V_{t+1} fv_t)   (symmetrised)
//! ```
//!
//! * **Trajectory level** ([`Dual::Trajectory`]): `C̃ = Cm/(η+ν) + η/(η+ν)·PKLm`,
//!   `c̃ = cv/(η+ν) + η/(η+ν)·PKLv`, where `½ yᵀ PKLm y + yᵀ PKLv` is `−log p̄(u|x)` up to a
//!   constant (`PKLm = [[K̄ᵀP̄K̄, −K̄ᵀP̄], [−P̄K̄, P̄]]`, `PKLv = [K̄ᵀP̄k̄; −P̄k̄]`). Then
//!   `M = Q_uu`, `K = −M⁻¹Q_ux`, `k = −M⁻¹q_u` and the optimum shortcut
//!   `V = Q_xx + Q_xu K`, `v = q_x + Q_xu k`.
//! * **Per step** ([`Dual::PerStep`], paper Eq. 1): `C̃ = Cm` (the raw cost-to-go) and
//!   `M = Q_uu/η_t + P̄_t`, `K = −M⁻¹(Q_ux/η_t − P̄_t K̄_t)`, `k = −M⁻¹(q_u/η_t − P̄_t k̄_t)`; the
//!   value is the raw cost-to-go of the *new* policy (not the optimum shortcut):
//!   `V = Q_xx + KᵀQ_uuK + Q_xuK + KᵀQ_ux`, `v = q_x + Kᵀq_u + KᵀQ_uu k + Q_xu k`.
//!
//! In both, the new policy is `N(Kx + k, M⁻¹)`: `inv_pol_covar = M`, `pol_covar = M⁻¹` and its
//! upper Cholesky factor, as the reference stores them. `V` is symmetrised after each step.
//!
//! A step whose `M` is not positive definite makes the pass fail at that step; the searches
//! react by raising η there ([`PdRetryParams`]).

use faer::linalg::matmul::triangular::{self as tri, BlockStructure};
use faer::{Accum, Col, Mat, MatRef, Par};
use lingauss::linalg::{clear_upper_simd_state, matmul, symmetrize_in_place};
use lingauss::small::{
    chol_upper_in_place, inverse_from_chol_upper_into, solve_chol_upper_in_place,
};
use lingauss::{ForwardWorkspace, KlWorkspace, LinGaussPolicy, TrajDistribution};
use serde::{Deserialize, Serialize};

use crate::error::{KlLqrError, Result};
use crate::problem::LqrProblem;

/// The constraint a backward pass is run for, with its dual variable(s).
#[derive(Clone, Copy, Debug)]
pub enum Dual<'a> {
    /// Trajectory-level KL: one `η` for the whole horizon and the max-entropy weight `ν`
    /// (`max_ent_traj`, 0 by default).
    Trajectory {
        /// Dual variable `η > 0`.
        eta: f64,
        /// Max-entropy weight `ν ≥ 0`.
        max_ent: f64,
    },
    /// Per-step KL: one `η_t > 0` per step (`T` values).
    PerStep {
        /// Dual variables `η[T]`.
        eta: &'a [f64],
    },
}

/// How a Cholesky failure of `M_t` raises `η` (REFERENCE.md §4–5, §13 row 13).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PdRetry {
    /// `η ← η_base + δ`, `η_base` the value the pass was called with and `δ` doubling from
    /// `del0` on every failure (the trajectory-level reference rule, used for both).
    #[default]
    Fixed,
    /// The reference's per-step rule: `η₀` aliases `η`, so the increments accumulate
    /// (`η_t ← η_t + δ_t`). Trajectory-level passes behave as `Fixed`.
    ReferenceAccumulate,
}

/// What the per-step pass does on a Cholesky failure at `t = 0` (REFERENCE.md §13 row 14).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PdT0 {
    /// Retry like any other step (the fix).
    #[default]
    Retry,
    /// The reference treats it as success and leaves step 0 undefined (NaN); this mode reports
    /// [`KlLqrError::ReferenceT0Failure`] instead, for diagnostics.
    Reference,
}

/// The regularisation schedule that keeps `M_t` positive definite.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdRetryParams {
    /// First increment `δ₀` of `η` (reference `del0`, 1e-4).
    pub del0: f64,
    /// Give up with [`KlLqrError::NoPositiveDefiniteSolution`] once `η` reaches this
    /// (reference: 1e16).
    pub eta_limit: f64,
    /// How increments combine.
    pub rule: PdRetry,
    /// Per-step failure at `t = 0`.
    pub t0: PdT0,
}

impl Default for PdRetryParams {
    fn default() -> Self {
        Self {
            del0: 1e-4,
            eta_limit: 1e16,
            rule: PdRetry::Fixed,
            t0: PdT0::Retry,
        }
    }
}

/// Terms of the reference policy p̄ that every pass reuses.
#[derive(Clone, Debug)]
struct PrevTerms {
    /// `P̄_t K̄_t` (`dU × dX`).
    pk: Vec<Mat<f64>>,
    /// `P̄_t k̄_t` (`dU`).
    pkv: Vec<Col<f64>>,
    /// `PKLm_t` (`(dX+dU)²`), built on the first trajectory-level pass.
    pkl_m: Vec<Mat<f64>>,
    /// `PKLv_t` (`dX+dU`).
    pkl_v: Vec<Col<f64>>,
}

/// A step whose `M_t` has no Cholesky factor.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NotPd {
    pub(crate) t: usize,
}

/// Solver state for one [`LqrProblem`]: every buffer of the backward pass, the forward pass and
/// the KL, allocated once by [`KlLqrSolver::new`]; nothing allocates per time step.
///
/// Method groups: one pass ([`backward_pass`](Self::backward_pass),
/// [`policy`](Self::policy)); dual searches ([`solve_trajectory`](Self::solve_trajectory),
/// [`solve_per_step`](Self::solve_per_step), in their modules).
#[derive(Debug)]
pub struct KlLqrSolver<'a> {
    pub(crate) problem: LqrProblem<'a>,
    prev_terms: PrevTerms,
    /// The policy of the last pass (starts as a copy of p̄).
    pub(crate) policy: LinGaussPolicy,
    /// Forward-pass marginal of `policy` (valid after `forward_new`).
    pub(crate) marginal: TrajDistribution,
    /// Forward-pass marginal of p̄ (valid once `prev_marginal_ready`).
    pub(crate) prev_marginal: TrajDistribution,
    pub(crate) prev_marginal_ready: bool,
    pub(crate) fwd: ForwardWorkspace,
    pub(crate) kl: KlWorkspace,
    pub(crate) kl_per_t: Vec<f64>,
    // Pass scratch.
    V: Mat<f64>,
    v: Col<f64>,
    VFm: Mat<f64>,
    Vfv: Col<f64>,
    pub(crate) Q: Mat<f64>,
    pub(crate) q: Col<f64>,
    M: Mat<f64>,
    rhs: Mat<f64>,
    W: Mat<f64>,
    w: Col<f64>,
}

impl<'a> KlLqrSolver<'a> {
    /// Allocates every buffer for `problem` and precomputes p̄'s terms.
    pub fn new(problem: LqrProblem<'a>) -> Self {
        let (t_len, dx, du) = (problem.horizon(), problem.dx(), problem.du());
        let n = dx + du;
        let prev = problem.prev;
        let mut pk = Vec::with_capacity(t_len);
        let mut pkv = Vec::with_capacity(t_len);
        for t in 0..t_len {
            let mut a = Mat::zeros(du, dx);
            matmul(
                a.as_mut(),
                Accum::Replace,
                prev.precision(t),
                prev.gain(t),
                1.0,
                Par::Seq,
            );
            let mut b = Col::zeros(du);
            matmul(
                b.as_mut().as_mat_mut(),
                Accum::Replace,
                prev.precision(t),
                prev.offset(t).as_mat(),
                1.0,
                Par::Seq,
            );
            pk.push(a);
            pkv.push(b);
        }
        Self {
            problem,
            prev_terms: PrevTerms {
                pk,
                pkv,
                pkl_m: Vec::new(),
                pkl_v: Vec::new(),
            },
            policy: prev.clone(),
            marginal: TrajDistribution::zeros(t_len, dx, du),
            prev_marginal: TrajDistribution::zeros(t_len, dx, du),
            prev_marginal_ready: false,
            fwd: ForwardWorkspace::new(dx, du),
            kl: KlWorkspace::new(dx, du),
            kl_per_t: vec![0.0; t_len],
            V: Mat::zeros(dx, dx),
            v: Col::zeros(dx),
            VFm: Mat::zeros(dx, n),
            Vfv: Col::zeros(dx),
            Q: Mat::zeros(n, n),
            q: Col::zeros(n),
            M: Mat::zeros(du, du),
            rhs: Mat::zeros(du, dx + 1),
            W: Mat::zeros(du, dx),
            w: Col::zeros(du),
        }
    }

    /// The problem this solver was built for.
    pub fn problem(&self) -> LqrProblem<'a> {
        self.problem
    }

    /// The policy written by the last backward pass (p̄ before the first).
    pub fn policy(&self) -> &LinGaussPolicy {
        &self.policy
    }

    /// One backward pass for `dual`, without any η retry: on success the new policy is in
    /// [`policy`](Self::policy). Fails with [`KlLqrError::NoPositiveDefiniteSolution`] naming
    /// the first step (from `T−1` down) whose `M_t` is not positive definite, or
    /// [`KlLqrError::NonFinite`] on overflow. The searches use the retrying form.
    pub fn backward_pass(&mut self, dual: Dual<'_>) -> Result<&LinGaussPolicy> {
        self.check_dual(dual)?;
        match self.pass_from(self.problem.horizon() - 1, dual)? {
            Ok(()) => Ok(&self.policy),
            Err(NotPd { t }) => Err(self.not_pd_error(t, dual, f64::INFINITY)),
        }
    }

    pub(crate) fn check_dual(&self, dual: Dual<'_>) -> Result<()> {
        let bad = |what: &str, v: f64| {
            Err(lingauss::LinGaussError::Invalid {
                what: what.to_owned(),
                reason: format!("must be positive and finite, got {v}"),
            }
            .into())
        };
        match dual {
            Dual::Trajectory { eta, max_ent } => {
                if !(eta > 0.0 && eta.is_finite()) {
                    return bad("eta", eta);
                }
                if !(max_ent >= 0.0 && max_ent.is_finite()) {
                    return bad("max_ent", max_ent);
                }
            }
            Dual::PerStep { eta } => {
                lingauss::linalg::check_len("eta", eta.len(), self.problem.horizon())?;
                for (t, &e) in eta.iter().enumerate() {
                    if !(e > 0.0 && e.is_finite()) {
                        return bad(&format!("eta[{t}]"), e);
                    }
                }
            }
        }
        Ok(())
    }

    /// Builds `PKLm`, `PKLv` once (trajectory-level passes only).
    fn ensure_pkl(&mut self) {
        if !self.prev_terms.pkl_m.is_empty() {
            return;
        }
        let (t_len, dx, du) = (self.problem.horizon(), self.problem.dx(), self.problem.du());
        let prev = self.problem.prev;
        let n = dx + du;
        for t in 0..t_len {
            let pk = self.prev_terms.pk[t].as_ref();
            let mut m = Mat::zeros(n, n);
            matmul(
                m.as_mut().submatrix_mut(0, 0, dx, dx),
                Accum::Replace,
                prev.gain(t).transpose(),
                pk,
                1.0,
                Par::Seq,
            );
            let P = prev.precision(t);
            for j in 0..dx {
                for i in 0..du {
                    m[(dx + i, j)] = -pk[(i, j)];
                    m[(j, dx + i)] = -pk[(i, j)];
                }
            }
            for j in 0..du {
                for i in 0..du {
                    m[(dx + i, dx + j)] = P[(i, j)];
                }
            }
            let mut v = Col::zeros(n);
            matmul(
                v.as_mut().subrows_mut(0, dx).as_mat_mut(),
                Accum::Replace,
                prev.gain(t).transpose(),
                self.prev_terms.pkv[t].as_mat(),
                1.0,
                Par::Seq,
            );
            for i in 0..du {
                v[dx + i] = -self.prev_terms.pkv[t][i];
            }
            self.prev_terms.pkl_m.push(m);
            self.prev_terms.pkl_v.push(v);
        }
    }

    /// Runs steps `from_t, from_t−1, …, 0`. For `from_t < T−1` the value buffers must hold
    /// `V_{from_t+1}`, `v_{from_t+1}` (they do after a pass that failed at `from_t`: a failing
    /// step leaves them untouched). The outer `Result` is a hard error, the inner one a
    /// non-PD step to retry.
    pub(crate) fn pass_from(&mut self, from_t: usize, dual: Dual<'_>) -> Result<Result<(), NotPd>> {
        let t_len = self.problem.horizon();
        if matches!(dual, Dual::Trajectory { .. }) {
            self.ensure_pkl();
        }
        if from_t == t_len - 1 {
            self.reset_value();
        }
        for t in (0..=from_t).rev() {
            self.q_function(t, dual);
            if let Err(e) = self.finish_step(t, dual)? {
                return Ok(Err(e));
            }
        }
        Ok(Ok(()))
    }

    /// After [`q_function`](Self::q_function) at `t`: the policy step and the value update
    /// (`V_t`, `v_t`), checking the value for overflow.
    pub(crate) fn finish_step(&mut self, t: usize, dual: Dual<'_>) -> Result<Result<(), NotPd>> {
        if self.policy_step(t, dual).is_err() {
            return Ok(Err(NotPd { t }));
        }
        self.value_update(t, dual);
        if !all_finite(self.V.as_ref()) || !self.v.iter().all(|x| x.is_finite()) {
            return Err(KlLqrError::NonFinite {
                what: "value function V, v",
                t,
                eta: match dual {
                    Dual::Trajectory { eta, .. } => eta,
                    Dual::PerStep { eta } => eta[t],
                },
            });
        }
        Ok(Ok(()))
    }

    /// Resets the value buffers to `V_T = 0`, `v_T = 0` (before a hand-driven sweep).
    pub(crate) fn reset_value(&mut self) {
        self.V.fill(0.0);
        self.v.fill(0.0);
    }

    /// `Q_t`, `q_t` into `self.Q`, `self.q` from the value buffers (`V_{t+1}`, `v_{t+1}`).
    pub(crate) fn q_function(&mut self, t: usize, dual: Dual<'_>) {
        let par = Par::Seq;
        let t_len = self.problem.horizon();
        let n = self.Q.nrows();
        let cost = self.problem.cost;
        let (Cm, cv) = (cost.cm(t), cost.cv(t));
        match dual {
            Dual::Trajectory { eta, max_ent } => {
                let a = 1.0 / (eta + max_ent);
                let b = eta / (eta + max_ent);
                let (pm, pv) = (
                    self.prev_terms.pkl_m[t].as_ref(),
                    self.prev_terms.pkl_v[t].as_ref(),
                );
                for j in 0..n {
                    for i in 0..n {
                        self.Q[(i, j)] = a * Cm[(i, j)] + b * pm[(i, j)];
                    }
                    self.q[j] = a * cv[j] + b * pv[j];
                }
            }
            Dual::PerStep { .. } => {
                self.Q.copy_from(Cm);
                self.q.copy_from(cv);
            }
        }
        symmetrize_in_place(self.Q.as_mut());
        if t + 1 < t_len {
            let Fm = self.problem.dynamics.fm(t);
            let fv = self.problem.dynamics.fv(t);
            // V Fm (dX × n), then the lower triangle of Fmᵀ (V Fm), mirrored.
            faer::linalg::matmul::matmul(
                self.VFm.as_mut(),
                Accum::Replace,
                self.V.as_ref(),
                Fm,
                1.0,
                par,
            );
            tri::matmul(
                self.Q.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Add,
                Fm.transpose(),
                BlockStructure::Rectangular,
                self.VFm.as_ref(),
                BlockStructure::Rectangular,
                1.0,
                par,
            );
            for j in 0..n {
                for i in j + 1..n {
                    self.Q[(j, i)] = self.Q[(i, j)];
                }
            }
            // v + V fv, then q += Fmᵀ (v + V fv).
            self.Vfv.copy_from(self.v.as_ref());
            faer::linalg::matmul::matmul(
                self.Vfv.as_mut().as_mat_mut(),
                Accum::Add,
                self.V.as_ref(),
                fv.as_mat(),
                1.0,
                par,
            );
            matmul(
                self.q.as_mut().as_mat_mut(),
                Accum::Add,
                Fm.transpose(),
                self.Vfv.as_ref().as_mat(),
                1.0,
                par,
            );
        }
    }

    /// The policy at step `t` from `self.Q`, `self.q` (module docs); writes step `t` of
    /// `self.policy`. Fails when `M_t` has no Cholesky factor.
    pub(crate) fn policy_step(&mut self, t: usize, dual: Dual<'_>) -> core::result::Result<(), ()> {
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let Q = self.Q.as_ref();
        match dual {
            Dual::Trajectory { .. } => {
                for j in 0..du {
                    for i in 0..du {
                        self.M[(i, j)] = Q[(dx + i, dx + j)];
                    }
                }
                for j in 0..dx {
                    for i in 0..du {
                        self.rhs[(i, j)] = Q[(dx + i, j)];
                    }
                }
                for i in 0..du {
                    self.rhs[(i, dx)] = self.q[dx + i];
                }
            }
            Dual::PerStep { eta } => {
                let r = 1.0 / eta[t];
                let P = self.problem.prev.precision(t);
                let (pk, pkv) = (&self.prev_terms.pk[t], &self.prev_terms.pkv[t]);
                for j in 0..du {
                    for i in 0..du {
                        self.M[(i, j)] = r * Q[(dx + i, dx + j)] + P[(i, j)];
                    }
                }
                for j in 0..dx {
                    for i in 0..du {
                        self.rhs[(i, j)] = r * Q[(dx + i, j)] - pk[(i, j)];
                    }
                }
                for i in 0..du {
                    self.rhs[(i, dx)] = r * self.q[dx + i] - pkv[i];
                }
            }
        }
        let step = self.policy.step_mut_unchecked(t);
        let (mut gain, mut offset, mut covar, mut chol, mut precision) = (
            step.gain,
            step.offset,
            step.covar,
            step.chol,
            step.precision,
        );
        precision.copy_from(self.M.as_ref());
        chol_upper_in_place(self.M.as_mut()).map_err(|_| ())?;
        solve_chol_upper_in_place(self.M.as_ref(), self.rhs.as_mut());
        for j in 0..dx {
            for i in 0..du {
                gain[(i, j)] = -self.rhs[(i, j)];
            }
        }
        for i in 0..du {
            offset[i] = -self.rhs[(i, dx)];
        }
        inverse_from_chol_upper_into(self.M.as_ref(), covar.as_mut());
        chol.copy_from(covar.as_ref());
        chol_upper_in_place(chol.as_mut()).map_err(|_| ())?;
        if !all_finite(self.rhs.as_ref()) || !all_finite(covar.as_ref()) {
            return Err(());
        }
        Ok(())
    }

    /// `V_t`, `v_t` into the value buffers from `self.Q`, `self.q` and step `t` of the policy.
    fn value_update(&mut self, t: usize, dual: Dual<'_>) {
        let par = Par::Seq;
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let Q = self.Q.as_ref();
        let (Qxx, Qxu) = (Q.submatrix(0, 0, dx, dx), Q.submatrix(0, dx, dx, du));
        let (Qux, Quu) = (Q.submatrix(dx, 0, du, dx), Q.submatrix(dx, dx, du, du));
        let K = self.policy.gain(t);
        let k = self.policy.offset(t);
        self.V.copy_from(Qxx);
        self.v.copy_from(self.q.as_ref().subrows(0, dx));
        match dual {
            Dual::Trajectory { .. } => {
                // V = Q_xx + Q_xu K, v = q_x + Q_xu k.
                matmul(self.V.as_mut(), Accum::Add, Qxu, K, 1.0, par);
            }
            Dual::PerStep { .. } => {
                // W = Q_uu K + Q_ux; V = Q_xx + Kᵀ W + Q_xu K.
                self.W.copy_from(Qux);
                matmul(self.W.as_mut(), Accum::Add, Quu, K, 1.0, par);
                matmul(
                    self.V.as_mut(),
                    Accum::Add,
                    K.transpose(),
                    self.W.as_ref(),
                    1.0,
                    par,
                );
                matmul(self.V.as_mut(), Accum::Add, Qxu, K, 1.0, par);
                // w = q_u + Q_uu k; v = q_x + Kᵀ w + Q_xu k.
                self.w.copy_from(self.q.as_ref().subrows(dx, du));
                matmul(
                    self.w.as_mut().as_mat_mut(),
                    Accum::Add,
                    Quu,
                    k.as_mat(),
                    1.0,
                    par,
                );
                matmul(
                    self.v.as_mut().as_mat_mut(),
                    Accum::Add,
                    K.transpose(),
                    self.w.as_ref().as_mat(),
                    1.0,
                    par,
                );
            }
        }
        matmul(
            self.v.as_mut().as_mat_mut(),
            Accum::Add,
            Qxu,
            k.as_mat(),
            1.0,
            par,
        );
        symmetrize_in_place(self.V.as_mut());
        clear_upper_simd_state();
    }

    /// The error for a step whose `M_t` stays indefinite at the η of `dual`.
    pub(crate) fn not_pd_error(&self, t: usize, dual: Dual<'_>, eta_limit: f64) -> KlLqrError {
        // Rebuild M_t from Q_t (the failed factorisation overwrote M) for its smallest eigenvalue.
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let Q = self.Q.as_ref();
        let (m, eta) = match dual {
            Dual::Trajectory { eta, .. } => (Q.submatrix(dx, dx, du, du).to_owned(), eta),
            Dual::PerStep { eta } => {
                let P = self.problem.prev.precision(t);
                let r = 1.0 / eta[t];
                (
                    Mat::from_fn(du, du, |i, j| r * Q[(dx + i, dx + j)] + P[(i, j)]),
                    eta[t],
                )
            }
        };
        KlLqrError::NoPositiveDefiniteSolution {
            t,
            eta,
            eta_limit,
            min_eigenvalue: smallest_eigenvalue(m.as_ref()),
        }
    }
}

/// Smallest eigenvalue of a small symmetric matrix (NaN if it has non-finite entries).
fn smallest_eigenvalue(m: MatRef<'_, f64>) -> f64 {
    if !all_finite(m) {
        return f64::NAN;
    }
    m.self_adjoint_eigenvalues(faer::Side::Lower)
        .ok()
        .and_then(|e| e.first().copied())
        .unwrap_or(f64::NAN)
}

pub(crate) fn all_finite(m: MatRef<'_, f64>) -> bool {
    m.col_iter().all(|c| c.iter().all(|x| x.is_finite()))
}
