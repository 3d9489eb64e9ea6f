//! KL divergence between two TVLG policies, per time step, in nats (docs/reference.md §3,
//! `traj_opt_utils.traj_distr_kl` / `traj_distr_kl_alt`; paper Eq. 1 / §3.1).
//!
//! Both give, per step `t`, `KL_t = E_{x_t ~ ρ}[ KL(p_new(u|x_t) ‖ p_prev(u|x_t)) ]`, clamped at 0;
//! the total is the sum of the clamped steps.
//!
//! **[`traj_distr_kl`]** (the reference's main formula) takes the expectation under the *new*
//! joint marginal `y_t = [x_t; u_t] ~ N(μ_t, Σ_t)` from [`forward`](crate::forward()) of the new
//! policy. Each `−log p(u|x)` is, up to `½ logdet Σ^π`, the quadratic `½ yᵀ M y + yᵀ v + c` with
//!
//! ```text
//! M = [[Kᵀ P K, −Kᵀ P], [−P K, P]],   v = [Kᵀ P k; −P k],   c = ½ kᵀ P k,
//! KL_t = max(0, −½ μᵀ ΔM μ − μᵀ Δv − Δc − ½ tr(Σ ΔM) − ½ logdet_new + ½ logdet_prev),
//! ```
//!
//! `Δ = new − prev`. As in the reference, `P` is recomputed from the **upper** Cholesky factor
//! (`P = (cholᵀ chol)⁻¹` by two triangular solves) and `logdet = 2 Σ log diag(chol)`.
//!
//! **[`traj_distr_kl_alt`]** is the closed form under any state marginal `x_t ~ N(μ_x, Σ_x)`
//! (only the state blocks of the given distribution are read), with `ΔK = K_prev − K_new`,
//! `Δk = k_prev − k_new`, `d = ΔK μ_x + Δk` and the *stored* precision `P_prev`
//! (`inv_pol_covar`, as the reference):
//!
//! ```text
//! KL_t = max(0, ½ [logdet_prev − logdet_new − dU + tr(P_prev Σ_new) + dᵀ P_prev d
//!                  + tr(ΔKᵀ P_prev ΔK Σ_x)]).
//! ```
//!
//! Under the new marginal the two agree. Shapes: both policies `T`, `dX`, `dU`; the marginal
//! `T` steps of `dX+dU`. The `_in_place` forms write `per_t[T]` with a reusable
//! [`KlWorkspace`] and do not allocate.

use dense::faer_kernels::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
use dense::matmul;
use faer::prelude::ReborrowMut;
use faer::{Accum, Col, ColRef, Mat, MatMut, MatRef, Par};

use crate::error::{LinGaussError, Result};
use crate::forward::TrajDistribution;
use crate::policy::LinGaussPolicy;

/// Per-step KL divergences (nats, each clamped at 0) and their sum.
#[derive(Clone, Debug, PartialEq)]
pub struct KlDivergence {
    /// `KL_t` for `t = 0 … T−1`.
    pub per_t: Vec<f64>,
    /// `Σ_t KL_t`.
    pub total: f64,
}

/// `log det Σ = 2 Σ_i log chol_ii` from an (upper or lower) Cholesky factor.
pub fn logdet_from_chol(chol: MatRef<'_, f64>) -> f64 {
    2.0 * (0..chol.nrows()).map(|i| chol[(i, i)].ln()).sum::<f64>()
}

/// Writes `P = (cholᵀ chol)⁻¹` for an upper Cholesky factor `chol` (`dU×dU`) into `out`, by
/// the two triangular solves `cholᵀ W = I`, `chol P = W` (the reference's recomputation).
pub fn precision_from_chol_into(chol: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    let n = chol.nrows();
    out.fill(0.0);
    for i in 0..n {
        out[(i, i)] = 1.0;
    }
    solve_lower_triangular_in_place(chol.transpose(), out.rb_mut(), Par::Seq);
    solve_upper_triangular_in_place(chol, out.rb_mut(), Par::Seq);
}

/// Scratch space of the KL formulas for one `(dX, dU)`.
#[derive(Clone, Debug)]
pub struct KlWorkspace {
    dx: usize,
    du: usize,
    p_new: Mat<f64>,
    p_prev: Mat<f64>,
    kt_p: Mat<f64>,
    dm: Mat<f64>,
    dv: Col<f64>,
    z: Col<f64>,
    pk: Col<f64>,
    dk: Mat<f64>,
    w: Mat<f64>,
    v: Mat<f64>,
    d: Col<f64>,
}

impl KlWorkspace {
    /// Allocates the workspace for state dimension `dx` and action dimension `du`.
    pub fn new(dx: usize, du: usize) -> Self {
        let n = dx + du;
        Self {
            dx,
            du,
            p_new: Mat::zeros(du, du),
            p_prev: Mat::zeros(du, du),
            kt_p: Mat::zeros(dx, du),
            dm: Mat::zeros(n, n),
            dv: Col::zeros(n),
            z: Col::zeros(n),
            pk: Col::zeros(du),
            dk: Mat::zeros(du, dx),
            w: Mat::zeros(du, dx),
            v: Mat::zeros(du, du),
            d: Col::zeros(du),
        }
    }
}

fn check_kl_inputs(
    marginal: &TrajDistribution,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
    per_t: &[f64],
    ws: &KlWorkspace,
) -> Result<()> {
    let n = (new.horizon(), new.dx(), new.du());
    let p = (prev.horizon(), prev.dx(), prev.du());
    if p != n {
        return Err(LinGaussError::Shape {
            what: "prev policy (T, dX, dU) against the new policy".to_owned(),
            expected: format!("{n:?}"),
            found: format!("{p:?}"),
        });
    }
    let m = (marginal.horizon(), marginal.dx(), marginal.du());
    if m != n {
        return Err(LinGaussError::Shape {
            what: "marginal (T, dX, dU) against the new policy".to_owned(),
            expected: format!("{n:?}"),
            found: format!("{m:?}"),
        });
    }
    crate::linalg::check_len("kl per_t output", per_t.len(), n.0)?;
    if (ws.dx, ws.du) != (n.1, n.2) {
        return Err(LinGaussError::Shape {
            what: "KL workspace (dX, dU)".to_owned(),
            expected: format!("{:?}", (n.1, n.2)),
            found: format!("{:?}", (ws.dx, ws.du)),
        });
    }
    Ok(())
}

fn dot(a: ColRef<'_, f64>, b: ColRef<'_, f64>) -> f64 {
    (0..a.nrows()).map(|i| a[i] * b[i]).sum()
}

/// Adds `sign · M(K, P)` to `dm` and `sign · v(K, k, P)` to `dv`; returns `sign · c(k, P)`.
fn add_quadratic_form(
    ws: &mut KlWorkspace,
    K: MatRef<'_, f64>,
    k: ColRef<'_, f64>,
    use_new: bool,
    sign: f64,
) -> f64 {
    let (dx, du) = (ws.dx, ws.du);
    let P = if use_new {
        ws.p_new.as_ref()
    } else {
        ws.p_prev.as_ref()
    };
    // KᵀP (dX×dU).
    matmul(ws.kt_p.as_mut(), Accum::Replace, K.transpose(), P, 1.0);
    let (top, bot) = ws.dm.as_mut().split_at_row_mut(dx);
    let (mxx, mut mxu) = top.split_at_col_mut(dx);
    let (mux, mut muu) = bot.split_at_col_mut(dx);
    matmul(mxx, Accum::Add, ws.kt_p.as_ref(), K, sign);
    matmul(mux, Accum::Add, P, K, -sign);
    for j in 0..du {
        for i in 0..dx {
            mxu[(i, j)] -= sign * ws.kt_p[(i, j)];
        }
        for i in 0..du {
            muu[(i, j)] += sign * P[(i, j)];
        }
    }
    let (vx, vu) = ws.dv.as_mut().split_at_row_mut(dx);
    matmul(
        vx.as_mat_mut(),
        Accum::Add,
        ws.kt_p.as_ref(),
        k.as_mat(),
        sign,
    );
    matmul(
        ws.pk.as_mut().as_mat_mut(),
        Accum::Replace,
        P,
        k.as_mat(),
        1.0,
    );
    let mut vu = vu;
    for i in 0..du {
        vu[i] -= sign * ws.pk[i];
    }
    sign * 0.5 * dot(k, ws.pk.as_ref())
}

/// [`traj_distr_kl`] into `per_t[T]` with a reusable workspace; returns the total.
pub fn traj_distr_kl_in_place(
    marginal: &TrajDistribution,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
    per_t: &mut [f64],
    ws: &mut KlWorkspace,
) -> Result<f64> {
    check_kl_inputs(marginal, new, prev, per_t, ws)?;
    let mut total = 0.0;
    for t in 0..new.horizon() {
        per_t[t] = traj_distr_kl_step(t, marginal.mu(t), marginal.sigma(t), new, prev, ws);
        total += per_t[t];
    }
    Ok(total)
}

/// One step of [`traj_distr_kl`]: `KL_t` (clamped at 0) under the joint marginal
/// `y_t ~ N(mu, sigma)` (`dX+dU`). Shapes are the caller's contract (as checked by the
/// `_in_place` form): `t < T`, both policies and `ws` of the same `dX`, `dU`.
pub fn traj_distr_kl_step(
    t: usize,
    mu: ColRef<'_, f64>,
    sigma: MatRef<'_, f64>,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
    ws: &mut KlWorkspace,
) -> f64 {
    debug_assert_eq!(mu.nrows(), ws.dx + ws.du);
    precision_from_chol_into(new.chol(t), ws.p_new.as_mut());
    precision_from_chol_into(prev.chol(t), ws.p_prev.as_mut());
    let logdet_new = logdet_from_chol(new.chol(t));
    let logdet_prev = logdet_from_chol(prev.chol(t));
    ws.dm.fill(0.0);
    ws.dv.fill(0.0);
    let c_new = add_quadratic_form(ws, new.gain(t), new.offset(t), true, 1.0);
    let c_prev = add_quadratic_form(ws, prev.gain(t), prev.offset(t), false, -1.0);
    let dc = c_new + c_prev;
    matmul(
        ws.z.as_mut().as_mat_mut(),
        Accum::Replace,
        ws.dm.as_ref(),
        mu.as_mat(),
        1.0,
    );
    let quad = dot(mu, ws.z.as_ref());
    let lin = dot(mu, ws.dv.as_ref());
    // tr(Σ M) = Σ_ij Σ_ij M_ij (Σ symmetric).
    let tr = crate::linalg::frobenius_dot(sigma, ws.dm.as_ref());
    let kl = -0.5 * quad - lin - dc - 0.5 * tr - 0.5 * logdet_new + 0.5 * logdet_prev;
    kl.max(0.0)
}

/// Runs an `_in_place` KL with a per-step buffer and a workspace made for `new`'s sizes.
fn with_fresh_buffers(
    new: &LinGaussPolicy,
    kl: impl FnOnce(&mut [f64], &mut KlWorkspace) -> Result<f64>,
) -> Result<KlDivergence> {
    let mut per_t = vec![0.0; new.horizon()];
    let mut ws = KlWorkspace::new(new.dx(), new.du());
    let total = kl(&mut per_t, &mut ws)?;
    Ok(KlDivergence { per_t, total })
}

/// `KL(p_new(u|x) ‖ p_prev(u|x))` per step under the new joint marginal `marginal` (the
/// forward pass of `new`), by the quadratic forms `M, v, c` (module docs); nats, clamped at 0
/// per step.
pub fn traj_distr_kl(
    marginal: &TrajDistribution,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
) -> Result<KlDivergence> {
    with_fresh_buffers(new, |per_t, ws| {
        traj_distr_kl_in_place(marginal, new, prev, per_t, ws)
    })
}

/// [`traj_distr_kl_alt`] into `per_t[T]` with a reusable workspace; returns the total.
pub fn traj_distr_kl_alt_in_place(
    marginal: &TrajDistribution,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
    per_t: &mut [f64],
    ws: &mut KlWorkspace,
) -> Result<f64> {
    check_kl_inputs(marginal, new, prev, per_t, ws)?;
    let mut total = 0.0;
    for t in 0..new.horizon() {
        per_t[t] = traj_distr_kl_alt_step(t, marginal.mu_x(t), marginal.sigma_x(t), new, prev, ws);
        total += per_t[t];
    }
    Ok(total)
}

/// One step of [`traj_distr_kl_alt`]: `KL_t` (clamped at 0) under the state marginal
/// `x_t ~ N(mu_x, sigma_x)` (`dX`). Shapes are the caller's contract (as checked by the
/// `_in_place` form): `t < T`, both policies and `ws` of the same `dX`, `dU`.
pub fn traj_distr_kl_alt_step(
    t: usize,
    mu_x: ColRef<'_, f64>,
    sigma_x: MatRef<'_, f64>,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
    ws: &mut KlWorkspace,
) -> f64 {
    let (dx, du) = (ws.dx, ws.du);
    debug_assert_eq!(mu_x.nrows(), dx);
    let P = prev.precision(t);
    let logdet_new = logdet_from_chol(new.chol(t));
    let logdet_prev = logdet_from_chol(prev.chol(t));
    let (Kp, Kn) = (prev.gain(t), new.gain(t));
    let (kp, kn) = (prev.offset(t), new.offset(t));
    for j in 0..dx {
        for i in 0..du {
            ws.dk[(i, j)] = Kp[(i, j)] - Kn[(i, j)];
        }
    }
    // d = ΔK μ_x + Δk.
    for i in 0..du {
        ws.d[i] = kp[i] - kn[i];
    }
    matmul(
        ws.d.as_mut().as_mat_mut(),
        Accum::Add,
        ws.dk.as_ref(),
        mu_x.as_mat(),
        1.0,
    );
    matmul(
        ws.pk.as_mut().as_mat_mut(),
        Accum::Replace,
        P,
        ws.d.as_ref().as_mat(),
        1.0,
    );
    let quad = dot(ws.d.as_ref(), ws.pk.as_ref());
    // tr(P ΔK Σ_x ΔKᵀ).
    matmul(ws.w.as_mut(), Accum::Replace, ws.dk.as_ref(), sigma_x, 1.0);
    matmul(
        ws.v.as_mut(),
        Accum::Replace,
        ws.w.as_ref(),
        ws.dk.as_ref().transpose(),
        1.0,
    );
    let sn = new.covar(t);
    let (mut tr_gain, mut tr_cov) = (0.0, 0.0);
    for j in 0..du {
        for i in 0..du {
            tr_gain += P[(i, j)] * ws.v[(j, i)];
            tr_cov += P[(i, j)] * sn[(j, i)];
        }
    }
    let kl = 0.5 * (logdet_prev - logdet_new - du as f64 + tr_cov + quad + tr_gain);
    kl.max(0.0)
}

/// `KL(p_new(u|x) ‖ p_prev(u|x))` per step in closed form under the state marginal of
/// `marginal` (only `μ_t[..dX]`, `Σ_t[..dX, ..dX]` are read), e.g. the previous policy's forward
/// pass for `use_prev_distr`; nats, clamped at 0 per step.
pub fn traj_distr_kl_alt(
    marginal: &TrajDistribution,
    new: &LinGaussPolicy,
    prev: &LinGaussPolicy,
) -> Result<KlDivergence> {
    with_fresh_buffers(new, |per_t, ws| {
        traj_distr_kl_alt_in_place(marginal, new, prev, per_t, ws)
    })
}
