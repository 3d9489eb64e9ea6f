//! Per-step linear-Gaussian fits: plain regression (docs/reference.md §2.1, `DynamicsLR.fit`) and the
//! NIW posterior (§2.2 "Posterior", `gauss_fit_joint_prior`), plus the initial-state estimate
//! (§2.2 "Initial state", `Algorithm._update_dynamics`).
//!
//! One kernel serves both fits. For each `t < T−1`, with `y = [x_t; u_t]` (`dX+dU`) and
//! `x' = x_{t+1}`, on the `N` points `[y; x']` (`D = 2dX+dU`):
//!
//! 1. `μ̂ = mean`, `Ŝ = (1/N) Σ (p−μ̂)(p−μ̂)ᵀ` (ddof 0; lower-triangle Gram product);
//! 2. with a prior: `Σ = (N Ŝ + Φ + (N m/(N+m)) (μ̂−μ0)(μ̂−μ0)ᵀ)/(N+n0)`, symmetrised; else `Σ = Ŝ`;
//! 3. `Σ_yy += reg·11ᵀ` (reference) or `reg·I` ([`Regularization::Diagonal`]);
//! 4. `Σ_yy = L Lᵀ`, `V = L⁻¹ Σ_yx'`, `Fm = (L⁻ᵀ V)ᵀ = (Σ_yy⁻¹ Σ_yx')ᵀ`, `fv = μ̂_x' − Fm μ̂_y`,
//!    `dyn_covar = Σ_x'x' − Vᵀ V` (= `Σ_x'x' − Fm Σ_yy Fmᵀ`) on its lower triangle, mirrored
//!    by [`DynamicsBuilder::push_lower`] (exactly symmetric).
//!
//! **Sample form** (plain regression with `reg·I`, `reg = λ > 0`, and `N ≤ dX+dU`,
//! [`RegressionForm::Auto`]): with the centred rows `X_c` (`N × (dX+dU)`) and `Y_c` (`N × dX`),
//! `Σ_yy = X_cᵀX_c/N + λI` and the push-through identity
//! `(X_cᵀX_c + NλI)⁻¹ X_cᵀ = X_cᵀ (X_cX_cᵀ + NλI)⁻¹` turn steps 1–4 into `N × N` algebra:
//! `G = X_cX_cᵀ + NλI = L Lᵀ`, `Z = L⁻¹X_c`, `W = L⁻¹Y_c`, then `Fm = Y_cᵀ G⁻¹ X_c = WᵀZ` and
//! `dyn_covar = Σ_x'x' − Σ_x'y Σ_yy⁻¹ Σ_yx' = λ Y_cᵀ G⁻¹ Y_c = λ WᵀW`, a Gram matrix (positive
//! semi-definite by construction, so no definiteness check follows). At the pusher size
//! (`N = 20`, `dX+dU = 40`) that is ≈ 77 k multiply-adds per step instead of ≈ 160 k.

use dense::faer_kernels::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place, triangular_matmul,
};
use faer::dyn_stack::MemBuffer;
use faer::linalg::matmul::triangular::BlockStructure;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Col, Mat, MatMut, MatRef, Par};
use lingauss::{DynamicsBuilder, LinGaussDynamics, TrajectorySamples};

use crate::error::{DynFitError, Result};
use crate::niw::NiwPrior;
use crate::params::{FitParams, RegressionForm, Regularization, X0Prior};
use dense::gemm::{self, Part};
use lingauss::linalg::mirror_lower;

use crate::util::{check_pivots, check_psd_scaled, chol_buffer, chol_in_place};

/// Preallocated scratch of the per-step kernel for `N` samples, state `dX`, action `dU`.
/// Made once per fit; per step only the step's output matrices are allocated.
pub(crate) struct StepWorkspace {
    n: usize,
    dx: usize,
    du: usize,
    /// `N × D` points, row `n` = `[x_t; u_t; x_{t+1}]` of sample `n` (centred in place).
    pub(crate) Y: Mat<f64>,
    mean: Vec<f64>,
    Sigma: Mat<f64>,
    Lyy: Mat<f64>,
    V: Mat<f64>,
    Z: Mat<f64>,
    diag: Vec<f64>,
    buf: MemBuffer,
    Sc: Mat<f64>,
    buf_x: MemBuffer,
    /// Scratch of the sample form, present when the fit uses it.
    gram: Option<GramWorkspace>,
}

/// Scratch of the sample form for `N` samples: the points as columns of `Pᵀ` (packed column-major
/// `D × N`, centred in place, then overwritten by `Mᵀ = (L⁻¹ [X_c Y_c])ᵀ = [Zᵀ; Wᵀ]`), `X_c`
/// (`N × (dX+dU)`), the Gram matrix `G` (then its factor `L`, packed column-major `N × N`) and
/// its diagonal.
struct GramWorkspace {
    Mt: Vec<f64>,
    Xc: Mat<f64>,
    G: Vec<f64>,
    diag: Vec<f64>,
}

/// Whether plain regression of `n` samples with `dxu` regressors takes the sample form.
fn sample_form_applies(params: &FitParams, n: usize, dxu: usize) -> bool {
    params.form == RegressionForm::Auto
        && params.regularization_kind == Regularization::Diagonal
        && params.regularization > 0.0
        && n <= dxu
}

impl StepWorkspace {
    /// Workspace for `N = n` samples; `sample_form` adds the scratch of the sample form.
    pub(crate) fn new(n: usize, dx: usize, du: usize, sample_form: bool) -> Self {
        let dxu = dx + du;
        let d = dxu + dx;
        Self {
            n,
            dx,
            du,
            Y: Mat::zeros(n, d),
            mean: vec![0.0; d],
            Sigma: Mat::zeros(d, d),
            Lyy: Mat::zeros(dxu, dxu),
            V: Mat::zeros(dxu, dx),
            Z: Mat::zeros(dxu, dx),
            diag: vec![0.0; dxu],
            buf: chol_buffer(dxu),
            Sc: Mat::zeros(dx, dx),
            buf_x: chol_buffer(dx),
            gram: sample_form.then(|| GramWorkspace {
                Mt: vec![0.0; d * n],
                Xc: Mat::zeros(n, dxu),
                G: vec![0.0; n * n],
                diag: vec![0.0; n],
            }),
        }
    }

    /// Loads the `N` points `[x_t, u_t, x_{t+1}]` of step `t` as the rows of `Y`.
    #[inline(always)]
    fn load(&mut self, samples: &TrajectorySamples, t: usize) {
        let (dx, du) = (self.dx, self.du);
        for i in 0..self.n {
            let (x, u) = (samples.x(i), samples.u(i));
            for j in 0..dx {
                self.Y[(i, j)] = x[(t, j)];
                self.Y[(i, dx + du + j)] = x[(t + 1, j)];
            }
            for j in 0..du {
                self.Y[(i, dx + j)] = u[(t, j)];
            }
        }
    }

    /// Fits step `t` (requires `t + 1 < T`) from the `N` points `[x_t; u_t; x_{t+1}]` of
    /// `samples`; writes `Fm` (`dX × (dX+dU)`), `fv` (`dX`) and the lower triangle of
    /// `dyn_covar` (`dX × dX`). `prior`, if any, must be validated for dimension `D`. Without a
    /// prior, a workspace made with `sample_form` takes the sample form.
    #[inline(always)]
    fn fit(
        &mut self,
        samples: &TrajectorySamples,
        prior: Option<&NiwPrior>,
        params: &FitParams,
        t: usize,
        mut Fm: MatMut<'_, f64>,
        fv: &mut Col<f64>,
        mut S: MatMut<'_, f64>,
    ) -> Result<()> {
        let (n, dx, du) = (self.n, self.dx, self.du);
        let dxu = dx + du;
        let d = dxu + dx;
        let nf = n as f64;
        if let (None, Some(g)) = (prior, self.gram.as_mut()) {
            g.load_centred(samples, t, dx, du, &mut self.mean);
            g.fit(dx, params.regularization, t, Fm.rb_mut(), S)?;
            self.offset(Fm.rb(), fv);
            return Ok(());
        }
        self.load(samples, t);
        // 1. mean and centred points.
        for j in 0..d {
            let col = self.Y.col_as_slice_mut(j);
            let m = col.iter().sum::<f64>() / nf;
            self.mean[j] = m;
            for v in col.iter_mut() {
                *v -= m;
            }
        }
        // Ŝ = YcᵀYc / N, lower triangle, then mirrored.
        triangular_matmul(
            self.Sigma.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            self.Y.transpose(),
            BlockStructure::Rectangular,
            self.Y.as_ref(),
            BlockStructure::Rectangular,
            1.0 / nf,
            Par::Seq,
        );
        mirror_lower(self.Sigma.as_mut());
        // 2. NIW posterior.
        if let Some(p) = prior {
            p.posterior_covariance_in_place(nf, &self.mean, self.Sigma.as_mut());
        }
        // 3. regularisation of the [x,u] block.
        let reg = params.regularization;
        match params.regularization_kind {
            Regularization::RankOne => {
                for j in 0..dxu {
                    for i in 0..dxu {
                        self.Sigma[(i, j)] += reg;
                    }
                }
            }
            Regularization::Diagonal => {
                for j in 0..dxu {
                    self.Sigma[(j, j)] += reg;
                }
            }
        }
        // 4. conditioning.
        self.Lyy.copy_from(self.Sigma.submatrix(0, 0, dxu, dxu));
        chol_in_place(
            || format!("Σ_xu,xu at t = {t}"),
            self.Lyy.as_mut(),
            &mut self.buf,
            Some(&mut self.diag),
        )?;
        self.V.copy_from(self.Sigma.submatrix(0, dxu, dxu, dx));
        solve_lower_triangular_in_place(self.Lyy.as_ref(), self.V.as_mut(), Par::Seq);
        S.copy_from(self.Sigma.submatrix(dxu, dxu, dx, dx));
        triangular_matmul(
            S.rb_mut(),
            BlockStructure::TriangularLower,
            Accum::Add,
            self.V.transpose(),
            BlockStructure::Rectangular,
            self.V.as_ref(),
            BlockStructure::Rectangular,
            -1.0,
            Par::Seq,
        );
        let scale = (dxu..d).fold(0.0_f64, |m, i| m.max(self.Sigma[(i, i)]));
        check_psd_scaled(
            || format!("dyn_covar at t = {t}"),
            S.rb(),
            scale,
            &mut self.Sc,
            &mut self.buf_x,
        )?;
        self.Z.copy_from(&self.V);
        solve_upper_triangular_in_place(self.Lyy.transpose(), self.Z.as_mut(), Par::Seq);
        Fm.copy_from(self.Z.transpose());
        self.offset(Fm.rb(), fv);
        Ok(())
    }

    /// `fv = μ̂_x' − Fm μ̂_y`.
    #[inline(always)]
    fn offset(&self, Fm: MatRef<'_, f64>, fv: &mut Col<f64>) {
        let (dx, dxu) = (self.dx, self.dx + self.du);
        for i in 0..dx {
            fv[i] = self.mean[dxu + i];
        }
        // Column by column (contiguous reads); per entry the same ordered sum over `j`.
        for j in 0..dxu {
            let (m, col) = (self.mean[j], Fm.col(j));
            for i in 0..dx {
                fv[i] -= col[i] * m;
            }
        }
    }

    /// Fits step `t` as [`Self::fit`] does into freshly allocated matrices and appends them to
    /// `out`, which mirrors `dyn_covar` and validates the step while it is in cache.
    pub(crate) fn fit_into(
        &mut self,
        samples: &TrajectorySamples,
        prior: Option<&NiwPrior>,
        params: &FitParams,
        t: usize,
        out: &mut DynamicsBuilder,
    ) -> Result<()> {
        // The loops inlined here (loading and centring, the sample form's solve, the offset,
        // the small Cholesky) run 8 lanes wide where the CPU allows.
        dense::with_wide_simd(
            #[inline(always)]
            || {
                let (dx, dxu) = (self.dx, self.dx + self.du);
                let (mut Fm, mut fv, mut S) =
                    (Mat::zeros(dx, dxu), Col::zeros(dx), Mat::zeros(dx, dx));
                self.fit(samples, prior, params, t, Fm.as_mut(), &mut fv, S.as_mut())?;
                Ok(out.push_lower(Fm, fv, S)?)
            },
        )
    }
}

impl GramWorkspace {
    /// Loads the points of step `t` as the columns of `Pᵀ`, writes their mean to `mean` (the
    /// ordered sum over samples divided by `N`, as in the covariance form), centres them, and
    /// copies the centred `[x_t; u_t]` parts as the rows of `X_c`.
    #[inline(always)]
    fn load_centred(
        &mut self,
        samples: &TrajectorySamples,
        t: usize,
        dx: usize,
        du: usize,
        mean: &mut [f64],
    ) {
        let (n, dxu) = (samples.len(), dx + du);
        let d = dxu + dx;
        for (i, p) in self.Mt.chunks_exact_mut(d).enumerate() {
            let (x, u) = (samples.x(i), samples.u(i));
            let (xu, next) = p.split_at_mut(dxu);
            let (xt, ut) = xu.split_at_mut(dx);
            gather_row(xt, x, t);
            gather_row(ut, u, t);
            gather_row(next, x, t + 1);
        }
        mean.fill(0.0);
        for p in self.Mt.chunks_exact(d) {
            for (m, &v) in mean.iter_mut().zip(p) {
                *m += v;
            }
        }
        let nf = n as f64;
        mean.iter_mut().for_each(|m| *m /= nf);
        for p in self.Mt.chunks_exact_mut(d) {
            for (v, &m) in p.iter_mut().zip(mean.iter()) {
                *v -= m;
            }
        }
        for c in 0..dxu {
            for (x, p) in self
                .Xc
                .col_as_slice_mut(c)
                .iter_mut()
                .zip(self.Mt.chunks_exact(d))
            {
                *x = p[c];
            }
        }
    }

    /// The sample form (module doc) on the loaded, centred points with `λ = reg > 0`: writes `Fm`
    /// and the lower triangle of `dyn_covar`.
    ///
    /// Errors: [`DynFitError::NotPositiveDefinite`] / [`DynFitError::Singular`] naming step `t`
    /// when `G` has a pivot that is not positive or, relative to its diagonal entry, below
    /// [`crate::SINGULAR_RATIO`] (non-finite data, or `λ` negligible against the data's scale).
    #[inline(always)]
    fn fit(
        &mut self,
        dx: usize,
        reg: f64,
        t: usize,
        Fm: MatMut<'_, f64>,
        mut S: MatMut<'_, f64>,
    ) -> Result<()> {
        let (n, dxu) = (self.Xc.nrows(), self.Xc.ncols());
        let d = dxu + dx;
        let what = || format!("Gram matrix X_c X_cᵀ + Nλ I of [x_t, u_t] (sample form) at t = {t}");
        gemm::matmul(
            MatMut::from_column_major_slice_mut(&mut self.G, n, n),
            Accum::Replace,
            self.Xc.as_ref(),
            self.Xc.transpose(),
            1.0,
            Part::Lower,
        );
        let shift = n as f64 * reg;
        for j in 0..n {
            self.G[j + j * n] += shift;
            self.diag[j] = self.G[j + j * n];
        }
        dense::small::chol_lower_packed(&mut self.G, n).map_err(|pivot| {
            DynFitError::NotPositiveDefinite {
                what: what(),
                pivot,
            }
        })?;
        check_pivots(what, &self.G, n, &self.diag)?;
        self.forward_solve(d);
        let Mt = MatRef::from_column_major_slice(&self.Mt, d, n);
        let (Zt, Wt) = (Mt.subrows(0, dxu), Mt.subrows(dxu, dx));
        gemm::matmul(Fm, Accum::Replace, Wt, Zt.transpose(), 1.0, Part::Full);
        gemm::matmul(
            S.rb_mut(),
            Accum::Replace,
            Wt,
            Wt.transpose(),
            reg,
            Part::Lower,
        );
        Ok(())
    }

    /// `Mᵀ = (L⁻¹ [X_c Y_c])ᵀ` in place of the centred `Pᵀ` (`d` rows), for the factor `L` in
    /// `G`: row `k` of `M` is `(P_c[k,:] − Σ_{j<k} l_kj M[j,:]) · (1/l_kk)`, the contiguous column
    /// `k` of `Mᵀ`. Rows go in blocks of [`SOLVE_BLOCK`]: the sum over earlier blocks is one
    /// product on the kernel, the rest axpys within the block.
    #[inline(always)]
    fn forward_solve(&mut self, d: usize) {
        let n = self.Xc.nrows();
        let L = MatRef::from_column_major_slice(&self.G, n, n);
        let mut k0 = 0;
        while k0 < n {
            let b = SOLVE_BLOCK.min(n - k0);
            let (done, rest) = self.Mt.split_at_mut(k0 * d);
            if k0 > 0 {
                gemm::matmul(
                    MatMut::from_column_major_slice_mut(&mut rest[..b * d], d, b),
                    Accum::Add,
                    MatRef::from_column_major_slice(done, d, k0),
                    L.submatrix(k0, 0, b, k0).transpose(),
                    -1.0,
                    Part::Full,
                );
            }
            for k in 0..b {
                let (block_done, row) = rest.split_at_mut(k * d);
                let row = &mut row[..d];
                for j in 0..k {
                    let lkj = L[(k0 + k, k0 + j)];
                    for (x, &m) in row.iter_mut().zip(&block_done[j * d..(j + 1) * d]) {
                        *x -= lkj * m;
                    }
                }
                let inv = 1.0 / L[(k0 + k, k0 + k)];
                row.iter_mut().for_each(|x| *x *= inv);
            }
            k0 += b;
        }
    }
}

/// Copies row `t` of `m` into `dst` (`m.ncols()` long).
#[inline(always)]
fn gather_row(dst: &mut [f64], m: MatRef<'_, f64>, t: usize) {
    for (j, v) in dst.iter_mut().enumerate() {
        *v = m[(t, j)];
    }
}

/// Rows per block of the sample form's forward solve.
const SOLVE_BLOCK: usize = 4;

/// Fails with [`DynFitError::TooFewSamples`] unless there are at least two samples.
pub(crate) fn check_samples(samples: &TrajectorySamples) -> Result<()> {
    if samples.len() < 2 {
        return Err(DynFitError::TooFewSamples {
            what: "dynamics fit: samples".to_owned(),
            found: samples.len(),
            min: 2,
        });
    }
    Ok(())
}

/// Completes fitted steps `0 … T−2` with the zero slice `t = T−1` (the reference's convention)
/// and the initial state.
pub(crate) fn finish(
    mut out: DynamicsBuilder,
    dx: usize,
    du: usize,
    (x0mu, x0sigma): (Col<f64>, Mat<f64>),
) -> Result<LinGaussDynamics> {
    out.push(Mat::zeros(dx, dx + du), Col::zeros(dx), Mat::zeros(dx, dx))?;
    Ok(out.finish_psd_unchecked(x0mu, x0sigma)?)
}

/// Plain per-step regression (docs/reference.md §2.1) plus the initial state without prior.
///
/// Input: `N ≥ 2` samples of `T` steps (`X[N][T×dX]`, `U[N][T×dU]`). Output: `Fm[T][dX×(dX+dU)]`,
/// `fv[T][dX]`, `dyn_covar[T][dX×dX]` with the slice `t = T−1` left at zero, `x0mu[dX]`,
/// `x0sigma[dX×dX]` (see [`initial_state`]).
///
/// Errors: [`DynFitError::TooFewSamples`] for `N = 1`; [`DynFitError::Singular`] /
/// [`DynFitError::NotPositiveDefinite`] naming the step when `Σ_xu,xu` cannot be inverted (with
/// the default rank-one regulariser this happens whenever `N ≤ dX+dU`); invalid parameters.
pub fn fit_lr(samples: &TrajectorySamples, params: &FitParams) -> Result<LinGaussDynamics> {
    params.validate()?;
    check_samples(samples)?;
    let (n, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
    let mut out = DynamicsBuilder::new(dx, du, t_len);
    let mut ws = StepWorkspace::new(n, dx, du, sample_form_applies(params, n, dx + du));
    for t in 0..t_len.saturating_sub(1) {
        ws.fit_into(samples, None, params, t, &mut out)?;
    }
    finish(out, dx, du, initial_state(samples, None, params)?)
}

/// The NIW posterior fit given one prior per step (docs/reference.md §2.2 "Posterior"), usable on its
/// own (e.g. with the golden files' `prior_eval_per_t`).
///
/// `priors[t]` (`t < T−1`) has dimension `D = 2dX+dU` over `[x_t; u_t; x_{t+1}]`; `x0_prior`, if
/// any, has dimension `dX` and enters `x0sigma` as [`FitParams::x0_prior`] says.
/// Shapes as in [`fit_lr`].
pub fn fit_posterior(
    samples: &TrajectorySamples,
    priors: &[NiwPrior],
    x0_prior: Option<&NiwPrior>,
    params: &FitParams,
) -> Result<LinGaussDynamics> {
    params.validate()?;
    check_samples(samples)?;
    let (n, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
    let d = 2 * dx + du;
    let steps = t_len.saturating_sub(1);
    if priors.len() != steps {
        return Err(DynFitError::Shape {
            what: "fit_posterior: priors (one per t < T−1)".to_owned(),
            expected: format!("[{steps}]"),
            found: format!("[{}]", priors.len()),
        });
    }
    for (t, p) in priors.iter().enumerate() {
        p.validate(&format!("priors[{t}]"), d)?;
        p.check_count(n)?;
    }
    let mut out = DynamicsBuilder::new(dx, du, t_len);
    let mut ws = StepWorkspace::new(n, dx, du, false);
    for (t, prior) in priors.iter().enumerate() {
        ws.fit_into(samples, Some(prior), params, t, &mut out)?;
    }
    finish(out, dx, du, initial_state(samples, x0_prior, params)?)
}

/// Initial-state distribution (docs/reference.md §2.2 "Initial state"): `x0mu = mean_n X[n,0]`,
/// `x0sigma = diag(max(var_n X[n,0], initial_state_var))` (ddof 0), then with a prior
/// `(μ0, Φ0, m0, n0)` of dimension `dX` and `d = x0mu − μ0`, `c = N m0/(N+m0)`:
///
/// * [`X0Prior::Reference`]: `x0sigma += Φ0 + c d dᵀ/(N+n0)` (`Φ0` undivided, as the reference);
/// * [`X0Prior::Posterior`]: `x0sigma = (N x0sigma + Φ0 + c d dᵀ)/(N+n0)`.
///
/// Returns `(x0mu[dX], x0sigma[dX×dX])`. Works for `N = 1` (variance 0, floored).
pub fn initial_state(
    samples: &TrajectorySamples,
    prior: Option<&NiwPrior>,
    params: &FitParams,
) -> Result<(Col<f64>, Mat<f64>)> {
    params.validate()?;
    let (n, dx) = (samples.len(), samples.dx());
    let nf = n as f64;
    let mut mu = Col::<f64>::zeros(dx);
    for i in 0..n {
        for j in 0..dx {
            mu[j] += samples.x(i)[(0, j)];
        }
    }
    for j in 0..dx {
        mu[j] /= nf;
    }
    let mut sigma = Mat::<f64>::zeros(dx, dx);
    for j in 0..dx {
        let mut v = 0.0;
        for i in 0..n {
            let e = samples.x(i)[(0, j)] - mu[j];
            v += e * e;
        }
        sigma[(j, j)] = (v / nf).max(params.initial_state_var);
    }
    if let Some(p) = prior {
        p.validate("x0_prior", dx)?;
        p.check_count(n)?;
        match params.x0_prior {
            X0Prior::Posterior => {
                let mean: Vec<f64> = mu.iter().copied().collect();
                p.posterior_covariance_in_place(nf, &mean, sigma.as_mut());
            }
            X0Prior::Reference => {
                let (c, denom) = p.mean_weight_and_count(nf);
                for j in 0..dx {
                    let dj = mu[j] - p.mu0[j];
                    for i in 0..dx {
                        let di = mu[i] - p.mu0[i];
                        // (s + Φ) + …, the order of the reference's sum.
                        sigma[(i, j)] = sigma[(i, j)] + p.Phi[(i, j)] + c * di * dj / denom;
                    }
                }
                lingauss::linalg::symmetrize_in_place(sigma.as_mut());
            }
        }
    }
    let scale = (0..dx).fold(0.0_f64, |m, i| m.max(sigma[(i, i)]));
    check_psd_scaled(
        || "x0sigma".to_owned(),
        sigma.as_ref(),
        scale,
        &mut Mat::zeros(dx, dx),
        &mut chol_buffer(dx),
    )?;
    Ok((mu, sigma))
}
