//! The backward pass of KL-constrained LQR (paper appendix 8.1; docs/reference.md §4–5) and the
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
//! * **Unconstrained** ([`Dual::Unconstrained`]): `C̃ = Cm`, `M = Q_uu`, then as at trajectory
//!   level (plain LQR; p̄ is not read).
//!
//! In all, the new policy is `N(Kx + k, M⁻¹)`: `inv_pol_covar = M`, `pol_covar = M⁻¹` and its
//! upper Cholesky factor, as the reference stores them. `Q` and `V` are exactly symmetric: each is
//! built and read on its lower triangle only (`Fmᵀ V` reads `V` as a symmetric operand,
//! [`gemm::matmul_symmetric_rhs`]), where the reference symmetrises them after each step.
//!
//! How a step is computed: `PKLm = E L` with `E = [K̄ᵀP̄; −P̄]` and `L = [K̄  −I]`, so one product
//! `[Fmᵀ V  b·E]·[Fm; L]` (`b = η/(η+ν)`) adds both `Fmᵀ V Fm` and `b·PKLm` to `Q`'s lower
//! triangle, and `V_t` is then built in place of `Q_t`'s block `Q_xx` (two alternating slots,
//! so that step `t−1` reads it where step `t` left it). Per step the pusher pass (`dX = 36`,
//! `dU = 4`) issues ≈ 12 100 zmm multiply-adds in its six products (`benches/README.md`).
//!
//! A step whose `M` is not positive definite makes the pass fail at that step; the searches
//! react by raising η there ([`PdRetryParams`]).

use dense::gemm::{self, Part};
use dense::matmul;
use dense::small::{chol_lower_packed, inverse_from_chol_lower_packed, solve_chol_lower_rows};
use faer::{unzip, zip, Accum, Col, Mat, MatMut, MatRef};
use lingauss::{
    ForwardWorkspace, KlWorkspace, LinGaussDynamics, LinGaussPolicy, QuadraticCost,
    TrajDistribution,
};
use serde::{Deserialize, Serialize};

use crate::error::{KlLqrError, Result};
use crate::problem::LqrProblem;

/// The constraint a backward pass is run for, with its dual variable(s).
#[derive(Clone, Copy, Debug)]
pub enum Dual<'a> {
    /// No constraint: plain LQR on the cost, `C̃ = Cm`, `M = Q_uu` (the trajectory-level pass
    /// at `η = 0`, `ν = 1`, without reading p̄): the policy minimising the expected cost, with
    /// the maximum-entropy covariance `Q_uu⁻¹` ([`crate::unconstrained_lqr`]).
    Unconstrained,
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

/// How a Cholesky failure of `M_t` raises `η` (docs/reference.md §4–5, §13 row 13).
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

/// What the per-step pass does on a Cholesky failure at `t = 0` (docs/reference.md §13 row 14).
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

impl PdRetryParams {
    /// These parameters under `fidelity`: the increment rule and the step-0 failure of the fix
    /// ([`PdRetry::Fixed`], [`PdT0::Retry`]) or the reference ([`PdRetry::ReferenceAccumulate`],
    /// [`PdT0::Reference`], §13 rows 13–14).
    pub fn with_fidelity(mut self, fidelity: lingauss::Fidelity) -> Self {
        (self.rule, self.t0) = match fidelity {
            lingauss::Fidelity::Fixed => (PdRetry::Fixed, PdT0::Retry),
            lingauss::Fidelity::Reference => (PdRetry::ReferenceAccumulate, PdT0::Reference),
        };
        self
    }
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

impl PdRetryParams {
    /// Checks that `del0` and `eta_limit` are positive (`eta_limit` may be infinite): a zero
    /// or negative increment would retry forever or lower η.
    pub fn validate(&self) -> Result<()> {
        crate::search::check_positive("pd.del0", self.del0)?;
        if self.eta_limit.is_nan() || self.eta_limit <= 0.0 {
            return crate::search::check_positive("pd.eta_limit", self.eta_limit);
        }
        Ok(())
    }
}

/// Terms of the reference policy p̄ that every pass reuses, packed column-major per step.
#[derive(Clone, Debug)]
struct PrevTerms {
    /// `P̄_t K̄_t` (`dU × dX` per step).
    pk: Vec<f64>,
    /// `P̄_t k̄_t` (`dU` per step).
    pkv: Vec<f64>,
    /// `E_t = [(P̄K̄)ᵀ; −P̄]` (`(dX+dU) × dU` per step, column-major), the left factor of
    /// `PKLm_t = E_t L_t` with `L_t = [K̄_t  −I]`, whose transpose sits beside `Fm_tᵀ` in the
    /// workspace's `fm_t`; built on the first trajectory-level pass.
    pkl_left: Vec<f64>,
    /// `PKLv_t` (`dX+dU` per step).
    pkl_v: Vec<f64>,
    /// Whether `pkl_left`, `pkl_v` and the `L_tᵀ` columns of `fm_t` hold the bound problem's
    /// terms.
    pkl_ready: bool,
}

/// A step whose `M_t` has no Cholesky factor.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NotPd {
    pub(crate) t: usize,
}

/// A [`KlLqrWorkspace`] bound to one [`LqrProblem`]: runs backward passes and dual searches.
///
/// Method groups: one pass ([`backward_pass`](Self::backward_pass),
/// [`policy`](Self::policy)); dual searches ([`solve_trajectory`](Self::solve_trajectory),
/// [`solve_per_step`](Self::solve_per_step), in their modules); reuse
/// ([`into_workspace`](Self::into_workspace)).
#[derive(Debug)]
pub struct KlLqrSolver<'a> {
    pub(crate) problem: LqrProblem<'a>,
    /// The policy of the last pass (starts as a copy of p̄).
    pub(crate) policy: LinGaussPolicy,
    pub(crate) ws: KlLqrWorkspace,
}

/// Every buffer of the backward pass, the forward pass and the KL for one `(T, dX, dU)`,
/// allocated once by [`KlLqrWorkspace::new`] and reused by every problem
/// [`bind`](KlLqrWorkspace::bind)-ed to it: nothing allocates per time step, and an iteration
/// loop that keeps its workspace allocates nothing per solve but the returned solution.
///
/// The pass's matrices live in packed column-major buffers (`a[i + j·rows]`) viewed as faer
/// matrices for the products, so that the element-wise work between products runs on plain
/// slices.
#[derive(Debug)]
pub struct KlLqrWorkspace {
    t_len: usize,
    dx: usize,
    du: usize,
    prev_terms: PrevTerms,
    /// The working policy's storage while unbound (made on the first bind).
    policy: Option<LinGaussPolicy>,
    /// Forward-pass marginal of `policy` (valid after `forward_new`).
    pub(crate) marginal: TrajDistribution,
    /// Forward-pass marginal of p̄ (valid once `prev_marginal_ready`).
    pub(crate) prev_marginal: TrajDistribution,
    pub(crate) prev_marginal_ready: bool,
    /// The state marginal a fast per-step sweep linearises about.
    pub(crate) estimate: TrajDistribution,
    pub(crate) fwd: ForwardWorkspace,
    pub(crate) kl: KlWorkspace,
    pub(crate) kl_per_t: Vec<f64>,
    /// The lower triangle of `½(Cm_t + Cm_tᵀ)`, column by column (`(dX+dU)(dX+dU+1)/2` per
    /// step): the cost's quadratic term, exactly symmetric.
    cost_lower: Vec<f64>,
    /// `cv_t`, `dX+dU` per step.
    cost_v: Vec<f64>,
    /// `[Fm_tᵀ  L_tᵀ]`, `(dX+dU) × (dX+dU)` per step, column-major: `Fm_tᵀ` is the left factor
    /// of both products of `Fm_tᵀ V Fm_t` (the kernel reads its left factor by contiguous
    /// columns), and the whole, transposed, the right factor of `Q`'s product (below).
    /// `L_tᵀ = [K̄_tᵀ; −I]` is written with `pkl_left`.
    fm_t: Vec<f64>,
    /// `fv_t`, `dX` per step: copied with `fm_t`, so that the pass streams it from one array
    /// rather than from one allocation per step.
    fv: Vec<f64>,
    // Pass scratch.
    /// `[Fm_tᵀ V_{t+1}  b·E_t]` (`(dX+dU) × (dX+dU)`): the left factor of one product that
    /// adds both `Fm_tᵀ V_{t+1} Fm_t` and `b·PKLm_t = b·E_t L_t` to `Q_t`.
    FmtV: Vec<f64>,
    /// Two slots of `(dX+dU)²`, step `t` using slot `t mod 2` ([`slots`]): `Q_t`'s lower
    /// triangle and, copied from `Q_ux`, its block `Q_xu`; then the value update turns the
    /// block `Q_xx` into `V_t` in place, which step `t−1` reads from the other slot. Nothing
    /// writes above the diagonal of the `Q_xx` block, which stays 0 from allocation, so a scan
    /// of the slot's first `dX` columns checks `V_t` for overflow.
    Q: Vec<f64>,
    /// Two slots of `dX+dU`, as `Q`: `q_t`, whose first `dX` entries become `v_t`.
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

/// Step `t`'s slot (mutable) and step `t+1`'s (shared) of a buffer of two `len`-long slots
/// ([`KlLqrWorkspace`]'s `Q`, `q`).
fn slots(buf: &mut [f64], len: usize, t: usize) -> (&mut [f64], &[f64]) {
    let (even, odd) = buf.split_at_mut(len);
    if t.is_multiple_of(2) {
        (even, odd)
    } else {
        (odd, even)
    }
}

/// Step `t`'s slot of a buffer of two `len`-long slots.
fn slot(buf: &[f64], len: usize, t: usize) -> &[f64] {
    &buf[(t % 2) * len..(t % 2 + 1) * len]
}

/// Copies the packed column-major square `src` (or its transpose) into `dst`, by plain loops:
/// for the `dU × dU` policy outputs, where faer's generic copy costs more than the few entries.
fn copy_packed(mut dst: MatMut<'_, f64>, src: &[f64], transpose: bool) {
    let n = dst.nrows();
    for j in 0..n {
        for i in 0..n {
            let (r, c) = if transpose { (j, i) } else { (i, j) };
            dst[(i, j)] = src[r + c * n];
        }
    }
}

/// The mutable view of [`view`].
fn view_mut(buf: &mut [f64], rows: usize, cols: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(buf, rows, cols)
}

impl KlLqrWorkspace {
    /// Allocates every buffer for horizon `t_len`, state dimension `dx`, action dimension `du`.
    pub fn new(t_len: usize, dx: usize, du: usize) -> Self {
        let n = dx + du;
        Self {
            t_len,
            dx,
            du,
            prev_terms: PrevTerms {
                pk: vec![0.0; t_len * du * dx],
                pkv: vec![0.0; t_len * du],
                pkl_left: vec![0.0; t_len * n * du],
                pkl_v: vec![0.0; t_len * n],
                pkl_ready: false,
            },
            policy: None,
            marginal: TrajDistribution::zeros(t_len, dx, du),
            prev_marginal: TrajDistribution::zeros(t_len, dx, du),
            prev_marginal_ready: false,
            estimate: TrajDistribution::zeros(t_len, dx, du),
            fwd: ForwardWorkspace::new(dx, du),
            kl: KlWorkspace::new(dx, du),
            kl_per_t: vec![0.0; t_len],
            cost_lower: vec![0.0; t_len * n * (n + 1) / 2],
            cost_v: vec![0.0; t_len * n],
            fm_t: vec![0.0; t_len * n * n],
            fv: vec![0.0; t_len * dx],
            FmtV: vec![0.0; n * n],
            Q: vec![0.0; 2 * n * n],
            q: vec![0.0; 2 * n],
            m_buf: vec![0.0; du * du],
            rhs_buf: vec![0.0; du * (dx + 1)],
            s_buf: vec![0.0; du * du],
            quu_buf: vec![0.0; du * du],
            W: Mat::zeros(du, dx),
            w: Col::zeros(du),
        }
    }

    /// `(T, dX, dU)` this workspace was made for.
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.t_len, self.dx, self.du)
    }

    /// Binds `problem` (same `T`, `dX`, `dU`) to this workspace: copies p̄ into the working
    /// policy and precomputes p̄'s terms and the symmetrised cost, without allocating.
    pub fn bind(self, problem: LqrProblem<'_>) -> Result<KlLqrSolver<'_>> {
        let sizes = (problem.horizon(), problem.dx(), problem.du());
        if sizes != self.sizes() {
            return Err(lingauss::LinGaussError::Shape {
                what: "problem (T, dX, dU) against the workspace".to_owned(),
                expected: format!("{:?}", self.sizes()),
                found: format!("{sizes:?}"),
            }
            .into());
        }
        Ok(self.bind_sized(problem))
    }

    /// [`bind`](Self::bind) for a problem of this workspace's sizes.
    fn bind_sized(mut self, problem: LqrProblem<'_>) -> KlLqrSolver<'_> {
        let (dx, du) = (self.dx, self.du);
        let n = dx + du;
        let prev = problem.prev;
        let policy = match self.policy.take() {
            Some(mut p) => {
                for t in 0..self.t_len {
                    let step = p.step_mut_unchecked(t);
                    let (mut K, mut k, mut S, mut C, mut P) = (
                        step.gain,
                        step.offset,
                        step.covar,
                        step.chol,
                        step.precision,
                    );
                    K.copy_from(prev.gain(t));
                    k.copy_from(prev.offset(t));
                    S.copy_from(prev.covar(t));
                    C.copy_from(prev.chol(t));
                    P.copy_from(prev.precision(t));
                }
                p
            }
            None => prev.clone(),
        };
        for t in 0..self.t_len {
            let pk = &mut self.prev_terms.pk[t * du * dx..(t + 1) * du * dx];
            matmul(
                view_mut(pk, du, dx),
                Accum::Replace,
                prev.precision(t),
                prev.gain(t),
                1.0,
            );
            matmul(
                view_mut(&mut self.prev_terms.pkv[t * du..(t + 1) * du], du, 1),
                Accum::Replace,
                prev.precision(t),
                prev.offset(t).as_mat(),
                1.0,
            );
            // The lower triangle of ½(C + Cᵀ), each pair as ½a + ½b (no overflow near the float
            // limit).
            let tri = n * (n + 1) / 2;
            let out = &mut self.cost_lower[t * tri..(t + 1) * tri];
            let cm = problem.cost.cm(t);
            let mut at = 0;
            for j in 0..n {
                out[at] = cm[(j, j)];
                for i in j + 1..n {
                    out[at + i - j] = 0.5 * cm[(i, j)] + 0.5 * cm[(j, i)];
                }
                at += n - j;
            }
            let cv = problem.cost.cv(t);
            for i in 0..n {
                self.cost_v[t * n + i] = cv[i];
            }
            view_mut(&mut self.fm_t[t * n * n..t * n * n + n * dx], n, dx)
                .copy_from(problem.dynamics.fm(t).transpose());
            view_mut(&mut self.fv[t * dx..(t + 1) * dx], dx, 1)
                .col_mut(0)
                .copy_from(problem.dynamics.fv(t));
        }
        self.prev_terms.pkl_ready = false;
        self.prev_marginal_ready = false;
        KlLqrSolver {
            problem,
            policy,
            ws: self,
        }
    }
}

impl<'a> KlLqrSolver<'a> {
    /// A solver for `problem` with a workspace of its own
    /// (`KlLqrWorkspace::new(T, dX, dU).bind(problem)`).
    pub fn new(problem: LqrProblem<'a>) -> Self {
        KlLqrWorkspace::new(problem.horizon(), problem.dx(), problem.du()).bind_sized(problem)
    }

    /// Releases the workspace, to [`bind`](KlLqrWorkspace::bind) the next problem of the same
    /// sizes without allocating.
    pub fn into_workspace(self) -> KlLqrWorkspace {
        let mut ws = self.ws;
        ws.policy = Some(self.policy);
        ws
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
            Dual::Unconstrained => {}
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

    /// Builds `E_t`, `L_tᵀ` and `PKLv_t` once per bound problem (trajectory-level passes only).
    fn ensure_pkl(&mut self) {
        if self.ws.prev_terms.pkl_ready {
            return;
        }
        let (t_len, dx, du) = (self.problem.horizon(), self.problem.dx(), self.problem.du());
        let prev = self.problem.prev;
        let n = dx + du;
        let terms = &mut self.ws.prev_terms;
        for t in 0..t_len {
            let pk = view(&terms.pk[t * du * dx..(t + 1) * du * dx], du, dx);
            let pkv = &terms.pkv[t * du..(t + 1) * du];
            let P = prev.precision(t);
            let mut e = view_mut(&mut terms.pkl_left[t * n * du..(t + 1) * n * du], n, du);
            e.as_mut()
                .submatrix_mut(0, 0, dx, du)
                .copy_from(pk.transpose());
            zip!(e.submatrix_mut(dx, 0, du, du), P).for_each(|unzip!(e, p)| *e = -*p);
            let mut lt = view_mut(
                &mut self.ws.fm_t[t * n * n + n * dx..(t + 1) * n * n],
                n,
                du,
            );
            lt.as_mut()
                .submatrix_mut(0, 0, dx, du)
                .copy_from(prev.gain(t).transpose());
            let mut minus_identity = lt.submatrix_mut(dx, 0, du, du);
            minus_identity.fill(0.0);
            for i in 0..du {
                minus_identity[(i, i)] = -1.0;
            }
            let v = &mut terms.pkl_v[t * n..(t + 1) * n];
            matmul(
                view_mut(&mut v[..dx], dx, 1),
                Accum::Replace,
                prev.gain(t).transpose(),
                view(pkv, du, 1),
                1.0,
            );
            for i in 0..du {
                v[dx + i] = -pkv[i];
            }
        }
        terms.pkl_ready = true;
    }

    /// Runs steps `from_t, from_t−1, …, 0`. For `from_t < T−1` step `from_t+1`'s slots must
    /// hold `V_{from_t+1}`, `v_{from_t+1}` (they do after a pass that failed at `from_t`: a
    /// failing step writes only its own slots). The outer `Result` is a hard error, the inner one a
    /// non-PD step to retry.
    pub(crate) fn pass_from(&mut self, from_t: usize, dual: Dual<'_>) -> Result<Result<(), NotPd>> {
        // The per-step loops inlined into the body (setting up `Q`, the `dU × dU`
        // factorisations, the policy writes, the value update and its checks) run 8 lanes wide
        // where the CPU allows.
        dense::with_wide_simd(
            #[inline(always)]
            || self.pass_from_body(from_t, dual),
        )
    }

    #[inline(always)]
    fn pass_from_body(&mut self, from_t: usize, dual: Dual<'_>) -> Result<Result<(), NotPd>> {
        if matches!(dual, Dual::Trajectory { .. }) {
            self.ensure_pkl();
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
    #[inline(always)]
    pub(crate) fn finish_step(&mut self, t: usize, dual: Dual<'_>) -> Result<Result<(), NotPd>> {
        if self.policy_step(t, dual).is_err() {
            return Ok(Err(NotPd { t }));
        }
        self.value_update(t, dual);
        let (dx, n) = (self.problem.dx(), self.problem.dx() + self.problem.du());
        let (V, v) = (slot(&self.ws.Q, n * n, t), slot(&self.ws.q, n, t));
        if !(lingauss::linalg::all_finite(&V[..n * dx]) && lingauss::linalg::all_finite(&v[..dx])) {
            return Err(KlLqrError::NonFinite {
                what: "value function V, v",
                t,
                eta: match dual {
                    Dual::Unconstrained => 0.0,
                    Dual::Trajectory { eta, .. } => eta,
                    Dual::PerStep { eta } => eta[t],
                },
            });
        }
        Ok(Ok(()))
    }

    /// `Q_t`, `q_t` into step `t`'s slots of `self.ws.Q` (lower triangle, and the block
    /// `Q_xu`), `self.ws.q`, from `V_{t+1}`, `v_{t+1}` in the other slots.
    ///
    /// `Q_t`'s lower triangle is `a·Cm_t` plus one product, added onto the packed cost directly
    /// ([`gemm::matmul_lower_onto_packed`]): `[Fm_tᵀV  b·E_t]·[Fm_t; L_t]`,
    /// whose inner dimension runs over the `dX` columns of `Fm_tᵀV` (none at `t = T−1`, where
    /// `V_T = 0`) and, at trajectory level, the `dU` columns of `b·E_t` (so that `PKLm_t` costs
    /// `dU` more inner steps of the product instead of products and loops of its own).
    #[inline(always)]
    pub(crate) fn q_function(&mut self, t: usize, dual: Dual<'_>) {
        let (t_len, dx, du) = (self.problem.horizon(), self.problem.dx(), self.problem.du());
        let n = dx + du;
        let tri = n * (n + 1) / 2;
        let cm = &self.ws.cost_lower[t * tri..(t + 1) * tri];
        let cv = &self.ws.cost_v[t * n..(t + 1) * n];
        let (Q, V_next) = slots(&mut self.ws.Q, n * n, t);
        let (q, v_next) = slots(&mut self.ws.q, n, t);
        let a = match dual {
            Dual::Trajectory { eta, max_ent } => 1.0 / (eta + max_ent),
            Dual::PerStep { .. } | Dual::Unconstrained => 1.0,
        };
        let has_value = t + 1 < t_len;
        // The inner range of Q's product: `Fm_tᵀV`'s columns, then `b·E_t`'s.
        let (k0, k1) = match dual {
            Dual::Trajectory { eta, max_ent } => {
                // + b·PKLm (through the product), + b·PKLv.
                let b = eta / (eta + max_ent);
                let terms = &self.ws.prev_terms;
                let e = &terms.pkl_left[t * n * du..(t + 1) * n * du];
                for (f, e) in self.ws.FmtV[n * dx..].iter_mut().zip(e) {
                    *f = b * e;
                }
                let pv = &terms.pkl_v[t * n..(t + 1) * n];
                for ((q, c), p) in q.iter_mut().zip(cv).zip(pv) {
                    *q = a * c + b * p;
                }
                (if has_value { 0 } else { dx }, n)
            }
            Dual::PerStep { .. } | Dual::Unconstrained => {
                q.copy_from_slice(cv);
                (0, if has_value { dx } else { 0 })
            }
        };
        let fm_t = view(&self.ws.fm_t[t * n * n..(t + 1) * n * n], n, n);
        let FmT = fm_t.submatrix(0, 0, n, dx);
        if has_value {
            // Fmᵀ V (n × dX, V read by its lower triangle): n = dX+dU rows, the kernel's fast
            // dimension; Fm is read only through its stored transpose (one copy of the dynamics
            // streamed per pass).
            let V = MatRef::from_column_major_slice_with_stride(V_next, dx, dx, n);
            gemm::matmul_symmetric_rhs(
                view_mut(&mut self.ws.FmtV[..n * dx], n, dx),
                Accum::Replace,
                FmT,
                V,
                1.0,
                Part::Full,
            );
        }
        // Q's lower triangle = a·Cm (packed) + the product (empty when k1 = k0).
        gemm::matmul_lower_onto_packed(
            view_mut(Q, n, n),
            view(&self.ws.FmtV[n * k0..n * k1], n, k1 - k0),
            fm_t.subcols(k0, k1 - k0).transpose(),
            1.0,
            cm,
            a,
        );
        if has_value {
            // q += Fmᵀ v + (Fmᵀ V) fv.
            let fv = view(&self.ws.fv[t * dx..(t + 1) * dx], dx, 1);
            let mut q = view_mut(q, n, 1);
            let v = view(&v_next[..dx], dx, 1);
            gemm::matmul(q.as_mut(), Accum::Add, FmT, v, 1.0, Part::Full);
            let FmtV = view(&self.ws.FmtV[..n * dx], n, dx);
            gemm::matmul(q, Accum::Add, FmtV, fv, 1.0, Part::Full);
        }
        // Q_xu (the upper-right block) from Q_ux: its columns are Q_ux's rows, contiguous.
        for j in 0..du {
            for i in 0..dx {
                Q[i + (dx + j) * n] = Q[dx + j + i * n];
            }
        }
    }

    /// The policy at step `t` from `self.ws.Q`, `self.ws.q` (module docs); writes step `t` of
    /// `self.policy`. Fails when `M_t` or `Σ_t` has no Cholesky factor.
    #[inline(always)]
    pub(crate) fn policy_step(&mut self, t: usize, dual: Dual<'_>) -> core::result::Result<(), ()> {
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let (n, m) = (dx + du, dx + 1);
        let (r, shift) = match dual {
            Dual::Trajectory { .. } | Dual::Unconstrained => (1.0, false),
            Dual::PerStep { eta } => (1.0 / eta[t], true),
        };
        // M_t = r Q_uu (+ P̄), and the row-major [G g] = r [Q_ux q_u] (− [P̄K̄ P̄k̄]), from the
        // lower triangle of Q and its block Q_xu (Q_ux's rows as contiguous columns).
        let Q = slot(&self.ws.Q, n * n, t);
        let q = slot(&self.ws.q, n, t);
        for j in 0..du {
            for i in j..du {
                let quu = Q[dx + i + (dx + j) * n];
                self.ws.quu_buf[i + j * du] = quu;
                self.ws.quu_buf[j + i * du] = quu;
                self.ws.m_buf[i + j * du] = r * quu;
                self.ws.m_buf[j + i * du] = r * quu;
            }
        }
        for i in 0..du {
            let row = &mut self.ws.rhs_buf[i * m..(i + 1) * m];
            for (g, q) in row[..dx]
                .iter_mut()
                .zip(&Q[(dx + i) * n..(dx + i) * n + dx])
            {
                *g = r * q;
            }
            row[dx] = r * q[dx + i];
        }
        if shift {
            let P = self.problem.prev.precision(t);
            for j in 0..du {
                for i in 0..du {
                    self.ws.m_buf[i + j * du] += P[(i, j)];
                }
            }
            let pk = &self.ws.prev_terms.pk[t * du * dx..(t + 1) * du * dx];
            let pkv = &self.ws.prev_terms.pkv[t * du..(t + 1) * du];
            for j in 0..dx {
                for i in 0..du {
                    self.ws.rhs_buf[i * m + j] -= pk[i + j * du];
                }
            }
            for i in 0..du {
                self.ws.rhs_buf[i * m + dx] -= pkv[i];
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
        copy_packed(precision.as_mut(), &self.ws.m_buf, false);
        chol_lower_packed(&mut self.ws.m_buf, du).map_err(|_| ())?;
        solve_chol_lower_rows(&self.ws.m_buf, du, &mut self.ws.rhs_buf, m);
        if !lingauss::linalg::all_finite(&self.ws.rhs_buf) {
            return Err(());
        }
        let sol = &self.ws.rhs_buf;
        for j in 0..dx {
            for i in 0..du {
                gain[(i, j)] = -sol[i * m + j];
            }
        }
        for i in 0..du {
            offset[i] = -sol[i * m + dx];
        }
        inverse_from_chol_lower_packed(&self.ws.m_buf, du, &mut self.ws.s_buf);
        copy_packed(covar.as_mut(), &self.ws.s_buf, false);
        chol_lower_packed(&mut self.ws.s_buf, du).map_err(|_| ())?;
        // The reference's upper factor: the transpose of the lower one.
        copy_packed(chol.as_mut(), &self.ws.s_buf, true);
        Ok(())
    }

    /// `V_t`, `v_t` in place of `Q_xx`, `q_x` in step `t`'s slots, from `Q_t`, `q_t` and step
    /// `t` of the policy; `V_t` is built on its lower triangle, which is all that the next step
    /// reads.
    #[inline(always)]
    fn value_update(&mut self, t: usize, dual: Dual<'_>) {
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let n = dx + du;
        let (Q, _) = slots(&mut self.ws.Q, n * n, t);
        let (q, _) = slots(&mut self.ws.q, n, t);
        let K = self.policy.gain(t);
        let k = self.policy.offset(t);
        if let Dual::PerStep { .. } = dual {
            // W = Q_ux + Q_uu K (before V overwrites the columns Q_ux sits in).
            let Quu = view(&self.ws.quu_buf, du, du);
            self.ws.W.copy_from(view(Q, n, n).submatrix(dx, 0, du, dx));
            gemm::matmul(self.ws.W.as_mut(), Accum::Add, Quu, K, 1.0, Part::Full);
            // w = q_u + Q_uu k.
            self.ws.w.copy_from(view(&q[dx..], du, 1).col(0));
            let w = self.ws.w.as_mut().as_mat_mut();
            gemm::matmul(w, Accum::Add, Quu, k.as_mat(), 1.0, Part::Full);
        }
        // Columns 0..dX (holding Q_xx, becoming V) and dX.. (holding Q_xu) are disjoint.
        let (left, right) = Q.split_at_mut(n * dx);
        let mut V = MatMut::from_column_major_slice_with_stride_mut(left, dx, dx, n);
        let Qxu = MatRef::from_column_major_slice_with_stride(right, dx, du, n);
        let (q_x, _) = q.split_at_mut(dx);
        let mut v = view_mut(q_x, dx, 1);
        if let Dual::PerStep { .. } = dual {
            // V = Q_xx + Kᵀ W + Q_xu K; v = q_x + Kᵀ w + Q_xu k.
            let Kt = K.transpose();
            let W = self.ws.W.as_ref();
            gemm::matmul(V.as_mut(), Accum::Add, Kt, W, 1.0, Part::Lower);
            let w = self.ws.w.as_ref().as_mat();
            gemm::matmul(v.as_mut(), Accum::Add, Kt, w, 1.0, Part::Full);
        }
        // Trajectory level and unconstrained: V = Q_xx + Q_xu K (symmetric at the optimum),
        // v = q_x + Q_xu k.
        gemm::matmul(V, Accum::Add, Qxu, K, 1.0, Part::Lower);
        gemm::matmul(v, Accum::Add, Qxu, k.as_mat(), 1.0, Part::Full);
    }

    /// The error for a step whose `M_t` stays indefinite at the η of `dual`.
    pub(crate) fn not_pd_error(&self, t: usize, dual: Dual<'_>, eta_limit: f64) -> KlLqrError {
        // Rebuild M_t from Q_t (the failed factorisation overwrote M) for its smallest eigenvalue.
        let (dx, du) = (self.problem.dx(), self.problem.du());
        let n = dx + du;
        let Q = view(slot(&self.ws.Q, n * n, t), n, n);
        let quu = || Mat::from_fn(du, du, |i, j| Q[(dx + i.max(j), dx + i.min(j))]);
        let (m, eta) = match dual {
            Dual::Unconstrained => (quu(), 0.0),
            Dual::Trajectory { eta, .. } => (quu(), eta),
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

/// Plain LQR on `dynamics` and `cost` (no reference policy, no KL bound): one backward pass with
/// [`Dual::Unconstrained`], giving `N(K_t x + k_t, Q_uu,t⁻¹)`. Fails as
/// [`KlLqrSolver::backward_pass`] does (a step whose `Q_uu` is not positive definite, overflow)
/// and if the two do not share `T`, `dX`, `dU`.
pub fn unconstrained_lqr(
    dynamics: &LinGaussDynamics,
    cost: &QuadraticCost,
) -> Result<LinGaussPolicy> {
    let (t_len, dx, du) = (dynamics.horizon(), dynamics.dx(), dynamics.du());
    // The problem needs a p̄ of these sizes; an unconstrained pass never reads it.
    let unread = LinGaussPolicy::from_precision(
        vec![Mat::zeros(du, dx); t_len],
        vec![Col::zeros(du); t_len],
        vec![Mat::identity(du, du); t_len],
    )?;
    let problem = LqrProblem::new(dynamics, cost, &unread)?;
    let mut solver = KlLqrSolver::new(problem);
    solver.backward_pass(Dual::Unconstrained)?;
    Ok(solver.policy)
}

/// Smallest eigenvalue of a small symmetric matrix (NaN if it has non-finite entries).
fn smallest_eigenvalue(m: MatRef<'_, f64>) -> f64 {
    if !lingauss::linalg::all_finite_mat(m) {
        return f64::NAN;
    }
    m.self_adjoint_eigenvalues(faer::Side::Lower)
        .ok()
        .and_then(|e| e.first().copied())
        .unwrap_or(f64::NAN)
}
