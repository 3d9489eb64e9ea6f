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
//! upper Cholesky factor, as the reference stores them. `Q` and `V` are kept exactly symmetric
//! (built on their lower triangles), where the reference symmetrises them after each step.
//!
//! A step whose `M` is not positive definite makes the pass fail at that step; the searches
//! react by raising η there ([`PdRetryParams`]).

use faer::linalg::matmul::triangular::{self as tri, BlockStructure};
use faer::{unzip, zip, Accum, Col, Mat, MatMut, MatRef, Par};
use lingauss::linalg::{clear_upper_simd_state, matmul};
use lingauss::small::{chol_lower_packed, inverse_from_chol_lower_packed, solve_chol_lower_rows};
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

/// Terms of the reference policy p̄ that every pass reuses, packed column-major per step.
#[derive(Clone, Debug)]
struct PrevTerms {
    /// `P̄_t K̄_t` (`dU × dX` per step).
    pk: Vec<f64>,
    /// `P̄_t k̄_t` (`dU` per step).
    pkv: Vec<f64>,
    /// `PKLm_t` (`(dX+dU)²` per step), built on the first trajectory-level pass.
    pkl_m: Vec<f64>,
    /// `PKLv_t` (`dX+dU` per step).
    pkl_v: Vec<f64>,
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
///
/// The pass's matrices live in packed column-major buffers (`a[i + j·rows]`) viewed as faer
/// matrices for the products, so that the element-wise work between products runs on plain
/// slices.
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
    /// `½(Cm_t + Cm_tᵀ)`, `(dX+dU)²` per step: the cost's quadratic term, exactly symmetric.
    cost_sym: Vec<f64>,
    /// `cv_t`, `dX+dU` per step.
    cost_v: Vec<f64>,
    // Pass scratch.
    /// `V_{t+1}` then `V_t` (`dX × dX`, exactly symmetric).
    V: Vec<f64>,
    /// `v_{t+1}` then `v_t` (`dX`).
    v: Vec<f64>,
    VFm: Mat<f64>,
    Vfv: Vec<f64>,
    /// `Q_t` (`(dX+dU)²`); only its lower triangle is kept up to date.
    Q: Vec<f64>,
    /// `q_t` (`dX+dU`).
    q: Vec<f64>,
    /// `dU × dU`: `M_t`, then its lower Cholesky factor.
    m_buf: Vec<f64>,
    /// `dU × (dX+1)`, **row-major**: `[G_t  g_t]`, then `M_t⁻¹ [G_t  g_t]`.
    rhs_buf: Vec<f64>,
    /// `dU × dU`: `Σ_t`, then its lower Cholesky factor.
    s_buf: Vec<f64>,
    /// `dU × dU`: `Q_uu` (full).
    quu_buf: Vec<f64>,
    W: Mat<f64>,
    w: Col<f64>,
}

/// A packed column-major `rows × cols` buffer viewed as a faer matrix.
fn view(buf: &[f64], rows: usize, cols: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(buf, rows, cols)
}

/// The mutable view of [`view`].
fn view_mut(buf: &mut [f64], rows: usize, cols: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(buf, rows, cols)
}

/// Packs `m` (column-major) onto the end of `out`.
fn pack(m: MatRef<'_, f64>, out: &mut Vec<f64>) {
    for j in 0..m.ncols() {
        out.extend(m.col(j).iter().copied());
    }
}

/// `Σ x` with eight independent partial sums (vectorisable). Any non-finite entry makes it
/// non-finite, as does overflow of the sum itself: the cheap overflow check of a pass.
fn sum(x: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let chunks = x.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().sum();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Copies the strictly lower triangle of the packed `n × n` matrix `a` onto its upper one.
fn mirror_lower(a: &mut [f64], n: usize) {
    for j in 0..n {
        for i in j + 1..n {
            a[j + i * n] = a[i + j * n];
        }
    }
}

impl<'a> KlLqrSolver<'a> {
    /// Allocates every buffer for `problem` and precomputes p̄'s terms.
    pub fn new(problem: LqrProblem<'a>) -> Self {
        let (t_len, dx, du) = (problem.horizon(), problem.dx(), problem.du());
        let n = dx + du;
        let prev = problem.prev;
        let mut pk = Vec::with_capacity(t_len * du * dx);
        let mut pkv = Vec::with_capacity(t_len * du);
        let mut cost_sym = Vec::with_capacity(t_len * n * n);
        let mut cost_v = Vec::with_capacity(t_len * n);
        for t in 0..t_len {
            pack((prev.precision(t) * prev.gain(t)).as_ref(), &mut pk);
            pkv.extend((prev.precision(t) * prev.offset(t)).iter().copied());
            let c = problem.cost.cm(t);
            pack(
                Mat::from_fn(n, n, |i, j| 0.5 * (c[(i, j)] + c[(j, i)])).as_ref(),
                &mut cost_sym,
            );
            cost_v.extend(problem.cost.cv(t).iter().copied());
        }
        clear_upper_simd_state();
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
            cost_sym,
            cost_v,
            V: vec![0.0; dx * dx],
            v: vec![0.0; dx],
            VFm: Mat::zeros(dx, n),
            Vfv: vec![0.0; dx],
            Q: vec![0.0; n * n],
            q: vec![0.0; n],
            m_buf: vec![0.0; du * du],
            rhs_buf: vec![0.0; du * (dx + 1)],
            s_buf: vec![0.0; du * du],
            quu_buf: vec![0.0; du * du],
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
        let mut pkl_m = Vec::with_capacity(t_len * n * n);
        let mut pkl_v = Vec::with_capacity(t_len * n);
        for t in 0..t_len {
            let pk = view(&self.prev_terms.pk[t * du * dx..(t + 1) * du * dx], du, dx);
            let pkv = &self.prev_terms.pkv[t * du..(t + 1) * du];
            let ktpk = prev.gain(t).transpose() * pk;
            let P = prev.precision(t);
            let m = Mat::from_fn(n, n, |i, j| match (i < dx, j < dx) {
                (true, true) => ktpk[(i, j)],
                (false, true) => -pk[(i - dx, j)],
                (true, false) => -pk[(j - dx, i)],
                (false, false) => P[(i - dx, j - dx)],
            });
            pack(m.as_ref(), &mut pkl_m);
            let ktpkv = prev.gain(t).transpose() * view(pkv, du, 1);
            pkl_v.extend(ktpkv.col(0).iter().copied());
            pkl_v.extend(pkv.iter().map(|x| -x));
        }
        clear_upper_simd_state();
        self.prev_terms.pkl_m = pkl_m;
        self.prev_terms.pkl_v = pkl_v;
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
        if !(sum(&self.V) + sum(&self.v)).is_finite() {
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

    /// `Q_t`, `q_t` into `self.Q` (lower triangle only), `self.q` from the value buffers
    /// (`V_{t+1}`, `v_{t+1}`).
    pub(crate) fn q_function(&mut self, t: usize, dual: Dual<'_>) {
        let par = Par::Seq;
        let (t_len, dx) = (self.problem.horizon(), self.problem.dx());
        let n = self.q.len();
        let cm = &self.cost_sym[t * n * n..(t + 1) * n * n];
        let cv = &self.cost_v[t * n..(t + 1) * n];
        match dual {
            Dual::Trajectory { eta, max_ent } => {
                let a = 1.0 / (eta + max_ent);
                let b = eta / (eta + max_ent);
                let pm = &self.prev_terms.pkl_m[t * n * n..(t + 1) * n * n];
                let pv = &self.prev_terms.pkl_v[t * n..(t + 1) * n];
                // Lower triangle only: column j from row j down.
                for j in 0..n {
                    let r = j * n + j..(j + 1) * n;
                    for ((q, c), p) in self.Q[r.clone()].iter_mut().zip(&cm[r.clone()]).zip(&pm[r])
                    {
                        *q = a * c + b * p;
                    }
                }
                for ((q, c), p) in self.q.iter_mut().zip(cv).zip(pv) {
                    *q = a * c + b * p;
                }
            }
            Dual::PerStep { .. } => {
                for j in 0..n {
                    let r = j * n + j..(j + 1) * n;
                    self.Q[r.clone()].copy_from_slice(&cm[r]);
                }
                self.q.copy_from_slice(cv);
            }
        }
        if t + 1 < t_len {
            let Fm = self.problem.dynamics.fm(t);
            let fv = self.problem.dynamics.fv(t);
            let V = view(&self.V, dx, dx);
            // V Fm (dX × n), then the lower triangle of Fmᵀ (V Fm).
            matmul(self.VFm.as_mut(), Accum::Replace, V, Fm, 1.0, par);
            tri::matmul(
                view_mut(&mut self.Q, n, n),
                BlockStructure::TriangularLower,
                Accum::Add,
                Fm.transpose(),
                BlockStructure::Rectangular,
                self.VFm.as_ref(),
                BlockStructure::Rectangular,
                1.0,
                par,
            );
            // v + V fv, then q += Fmᵀ (v + V fv).
            self.Vfv.copy_from_slice(&self.v);
            matmul(
                view_mut(&mut self.Vfv, dx, 1),
                Accum::Add,
                V,
                fv.as_mat(),
                1.0,
                par,
            );
            matmul(
                view_mut(&mut self.q, n, 1),
                Accum::Add,
                Fm.transpose(),
                view(&self.Vfv, dx, 1),
                1.0,
                par,
            );
        }
        clear_upper_simd_state();
    }

    /// The policy at step `t` from `self.Q`, `self.q` (module docs); writes step `t` of
    /// `self.policy`. Fails when `M_t` or `Σ_t` has no Cholesky factor.
    pub(crate) fn policy_step(&mut self, t: usize, dual: Dual<'_>) -> core::result::Result<(), ()> {
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let (n, m) = (dx + du, dx + 1);
        let (r, shift) = match dual {
            Dual::Trajectory { .. } => (1.0, false),
            Dual::PerStep { eta } => (1.0 / eta[t], true),
        };
        // M_t = r Q_uu (+ P̄), and the row-major [G g] = r [Q_ux q_u] (− [P̄K̄ P̄k̄]), from the
        // lower triangle of Q.
        let Q = &self.Q;
        for j in 0..du {
            for i in j..du {
                let quu = Q[dx + i + (dx + j) * n];
                self.quu_buf[i + j * du] = quu;
                self.quu_buf[j + i * du] = quu;
                self.m_buf[i + j * du] = r * quu;
                self.m_buf[j + i * du] = r * quu;
            }
        }
        for j in 0..dx {
            let qc = &Q[j * n + dx..(j + 1) * n];
            for i in 0..du {
                self.rhs_buf[i * m + j] = r * qc[i];
            }
        }
        for i in 0..du {
            self.rhs_buf[i * m + dx] = r * self.q[dx + i];
        }
        if shift {
            let P = self.problem.prev.precision(t);
            for j in 0..du {
                for i in 0..du {
                    self.m_buf[i + j * du] += P[(i, j)];
                }
            }
            let pk = &self.prev_terms.pk[t * du * dx..(t + 1) * du * dx];
            let pkv = &self.prev_terms.pkv[t * du..(t + 1) * du];
            for j in 0..dx {
                for i in 0..du {
                    self.rhs_buf[i * m + j] -= pk[i + j * du];
                }
            }
            for i in 0..du {
                self.rhs_buf[i * m + dx] -= pkv[i];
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
        precision.copy_from(view(&self.m_buf, du, du));
        chol_lower_packed(&mut self.m_buf, du).map_err(|_| ())?;
        solve_chol_lower_rows(&self.m_buf, du, &mut self.rhs_buf, m);
        if !self.rhs_buf.iter().sum::<f64>().is_finite() {
            return Err(());
        }
        let sol = MatRef::from_row_major_slice(&self.rhs_buf, du, m);
        zip!(gain.as_mut(), sol.submatrix(0, 0, du, dx)).for_each(|unzip!(g, s)| *g = -*s);
        zip!(offset.as_mut(), sol.col(dx)).for_each(|unzip!(o, s)| *o = -*s);
        inverse_from_chol_lower_packed(&self.m_buf, du, &mut self.s_buf);
        covar.copy_from(view(&self.s_buf, du, du));
        chol_lower_packed(&mut self.s_buf, du).map_err(|_| ())?;
        chol.copy_from(view(&self.s_buf, du, du).transpose());
        Ok(())
    }

    /// `V_t`, `v_t` into the value buffers from `self.Q`, `self.q` and step `t` of the policy;
    /// `V_t` is built on its lower triangle and mirrored (exactly symmetric).
    fn value_update(&mut self, t: usize, dual: Dual<'_>) {
        let par = Par::Seq;
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let n = dx + du;
        for j in 0..dx {
            self.V[j * dx + j..(j + 1) * dx].copy_from_slice(&self.Q[j * n + j..j * n + dx]);
        }
        self.v.copy_from_slice(&self.q[..dx]);
        let Q = view(&self.Q, n, n);
        let Qux = Q.submatrix(dx, 0, du, dx);
        let Qxu = Qux.transpose();
        let K = self.policy.gain(t);
        let k = self.policy.offset(t);
        let mut V = view_mut(&mut self.V, dx, dx);
        let mut lower = |lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>| {
            tri::matmul(
                V.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Add,
                lhs,
                BlockStructure::Rectangular,
                rhs,
                BlockStructure::Rectangular,
                1.0,
                par,
            )
        };
        let mut v = view_mut(&mut self.v, dx, 1);
        match dual {
            Dual::Trajectory { .. } => {
                // V = Q_xx + Q_xu K (symmetric at the optimum), v = q_x + Q_xu k.
                lower(Qxu, K);
            }
            Dual::PerStep { .. } => {
                // W = Q_ux + Q_uu K; V = Q_xx + Kᵀ W + Q_xu K.
                let Quu = view(&self.quu_buf, du, du);
                self.W.copy_from(Qux);
                matmul(self.W.as_mut(), Accum::Add, Quu, K, 1.0, par);
                lower(K.transpose(), self.W.as_ref());
                lower(Qxu, K);
                // w = q_u + Q_uu k; v = q_x + Kᵀ w + Q_xu k.
                self.w.copy_from(view(&self.q[dx..], du, 1).col(0));
                matmul(
                    self.w.as_mut().as_mat_mut(),
                    Accum::Add,
                    Quu,
                    k.as_mat(),
                    1.0,
                    par,
                );
                matmul(
                    v.as_mut(),
                    Accum::Add,
                    K.transpose(),
                    self.w.as_ref().as_mat(),
                    1.0,
                    par,
                );
            }
        }
        matmul(v, Accum::Add, Qxu, k.as_mat(), 1.0, par);
        clear_upper_simd_state();
        mirror_lower(&mut self.V, dx);
    }

    /// The error for a step whose `M_t` stays indefinite at the η of `dual`.
    pub(crate) fn not_pd_error(&self, t: usize, dual: Dual<'_>, eta_limit: f64) -> KlLqrError {
        // Rebuild M_t from Q_t (the failed factorisation overwrote M) for its smallest eigenvalue.
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let Q = view(&self.Q, dx + du, dx + du);
        let (m, eta) = match dual {
            Dual::Trajectory { eta, .. } => (
                Mat::from_fn(du, du, |i, j| Q[(dx + i.max(j), dx + i.min(j))]),
                eta,
            ),
            Dual::PerStep { eta } => {
                let P = self.problem.prev.precision(t);
                let r = 1.0 / eta[t];
                (
                    Mat::from_fn(du, du, |i, j| {
                        r * Q[(dx + i.max(j), dx + i.min(j))] + P[(i, j)]
                    }),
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
