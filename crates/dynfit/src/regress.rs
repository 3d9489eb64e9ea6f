//! Per-step linear-Gaussian fits: plain regression (REFERENCE.md §2.1, `DynamicsLR.fit`) and the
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
//!    `dyn_covar = Σ_x'x' − Vᵀ V` (= `Σ_x'x' − Fm Σ_yy Fmᵀ`), exactly symmetric.

use faer::dyn_stack::MemBuffer;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Col, Mat, MatMut, Par};
use lingauss::{LinGaussDynamics, TrajectorySamples};

use crate::error::{DynFitError, Result};
use crate::niw::NiwPrior;
use crate::params::{FitParams, Regularization, X0Prior};
use lingauss::linalg::{clear_upper_simd_state, mirror_lower};

use crate::util::{check_psd_scaled, chol_buffer, chol_in_place};

/// Preallocated scratch of the per-step kernel for `N` samples, state `dX`, action `dU`.
/// Made once per fit; the per-step loop does not allocate.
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
}

impl StepWorkspace {
    pub(crate) fn new(n: usize, dx: usize, du: usize) -> Self {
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
        }
    }

    /// Loads the `N` points `[x_t, u_t, x_{t+1}]` of step `t` (requires `t + 1 < T`).
    pub(crate) fn load(&mut self, samples: &TrajectorySamples, t: usize) {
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

    /// Fits step `t` from the loaded points; writes `Fm` (`dX × (dX+dU)`), `fv` (`dX`) and
    /// `dyn_covar` (`dX × dX`). `prior`, if any, must be validated for dimension `D`.
    pub(crate) fn fit(
        &mut self,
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
        triangular::matmul(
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
        clear_upper_simd_state();
        mirror_lower(self.Sigma.as_mut());
        // 2. NIW posterior.
        if let Some(p) = prior {
            let c = if nf + p.m > 0.0 {
                nf * p.m / (nf + p.m)
            } else {
                0.0
            };
            let denom = nf + p.n0;
            for j in 0..d {
                let dj = self.mean[j] - p.mu0[j];
                for i in 0..d {
                    let di = self.mean[i] - p.mu0[i];
                    self.Sigma[(i, j)] =
                        (nf * self.Sigma[(i, j)] + p.Phi[(i, j)] + c * di * dj) / denom;
                }
            }
            lingauss::linalg::symmetrize_in_place(self.Sigma.as_mut());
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
        clear_upper_simd_state();
        S.copy_from(self.Sigma.submatrix(dxu, dxu, dx, dx));
        triangular::matmul(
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
        clear_upper_simd_state();
        mirror_lower(S.rb_mut());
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
        clear_upper_simd_state();
        Fm.copy_from(self.Z.transpose());
        for i in 0..dx {
            let mut acc = self.mean[dxu + i];
            for j in 0..dxu {
                acc -= Fm[(i, j)] * self.mean[j];
            }
            fv[i] = acc;
        }
        Ok(())
    }
}

fn check_samples(samples: &TrajectorySamples) -> Result<()> {
    if samples.len() < 2 {
        return Err(DynFitError::TooFewSamples {
            what: "dynamics fit: samples".to_owned(),
            found: samples.len(),
            min: 2,
        });
    }
    Ok(())
}

/// Zero-filled output arrays `Fm[T]`, `fv[T]`, `dyn_covar[T]`.
type Outputs = (Vec<Mat<f64>>, Vec<Col<f64>>, Vec<Mat<f64>>);

fn zero_outputs(t_len: usize, dx: usize, du: usize) -> Outputs {
    (
        (0..t_len).map(|_| Mat::zeros(dx, dx + du)).collect(),
        (0..t_len).map(|_| Col::zeros(dx)).collect(),
        (0..t_len).map(|_| Mat::zeros(dx, dx)).collect(),
    )
}

/// Plain per-step regression (REFERENCE.md §2.1) plus the initial state without prior.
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
    let (mut Fm, mut fv, mut S) = zero_outputs(t_len, dx, du);
    let mut ws = StepWorkspace::new(n, dx, du);
    for t in 0..t_len.saturating_sub(1) {
        ws.load(samples, t);
        ws.fit(None, params, t, Fm[t].as_mut(), &mut fv[t], S[t].as_mut())?;
    }
    let (x0mu, x0sigma) = initial_state(samples, None, params)?;
    Ok(LinGaussDynamics::new_psd_unchecked(
        Fm, fv, S, x0mu, x0sigma,
    )?)
}

/// The NIW posterior fit given one prior per step (REFERENCE.md §2.2 "Posterior"), usable on its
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
    let (mut Fm, mut fv, mut S) = zero_outputs(t_len, dx, du);
    let mut ws = StepWorkspace::new(n, dx, du);
    for t in 0..steps {
        ws.load(samples, t);
        ws.fit(
            Some(&priors[t]),
            params,
            t,
            Fm[t].as_mut(),
            &mut fv[t],
            S[t].as_mut(),
        )?;
    }
    let (x0mu, x0sigma) = initial_state(samples, x0_prior, params)?;
    Ok(LinGaussDynamics::new_psd_unchecked(
        Fm, fv, S, x0mu, x0sigma,
    )?)
}

/// Initial-state distribution (REFERENCE.md §2.2 "Initial state"): `x0mu = mean_n X[n,0]`,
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
        let c = if nf + p.m > 0.0 {
            nf * p.m / (nf + p.m)
        } else {
            0.0
        };
        let denom = nf + p.n0;
        for j in 0..dx {
            let dj = mu[j] - p.mu0[j];
            for i in 0..dx {
                let di = mu[i] - p.mu0[i];
                sigma[(i, j)] = match params.x0_prior {
                    X0Prior::Reference => sigma[(i, j)] + p.Phi[(i, j)] + c * di * dj / denom,
                    X0Prior::Posterior => {
                        (nf * sigma[(i, j)] + p.Phi[(i, j)] + c * di * dj) / denom
                    }
                };
            }
        }
        lingauss::linalg::symmetrize_in_place(sigma.as_mut());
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
