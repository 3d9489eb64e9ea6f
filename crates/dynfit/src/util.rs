//! Small numerical helpers: checks mapped to [`DynFitError`], the in-place Cholesky used by every
//! kernel, log-sum-exp, and triangle mirroring.

use dense::faer_kernels::cholesky_in_place;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place_scratch, LltError, LltRegularization};
use faer::reborrow::ReborrowMut;
use faer::{MatMut, MatRef, Par};

use crate::error::{DynFitError, Result};

/// Ratio `L_jj² / A_jj` below which a Cholesky pivot counts as numerical rank deficiency
/// (see [`DynFitError::Singular`]). Round-off pivots of a singular PSD matrix are
/// `O(n·ε) ≈ 1e-14`; a genuine pivot this small means a variable is reproduced by the others
/// to a relative standard deviation of `1e-6`, beyond which the regression is meaningless.
pub const SINGULAR_RATIO: f64 = 1e-12;

/// Scratch buffer large enough for an in-place Cholesky of an `n × n` matrix.
pub(crate) fn chol_buffer(n: usize) -> MemBuffer {
    MemBuffer::new(cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ))
}

/// In-place lower Cholesky `A = L Lᵀ` (reads and overwrites the lower triangle; the strict upper
/// triangle is left as it was and must be ignored). With `singular_check`, also fails with
/// [`DynFitError::Singular`] when a pivot ratio `L_jj²/A_jj` is below [`SINGULAR_RATIO`]; `diag`
/// receives the original diagonal (length ≥ n).
pub(crate) fn chol_in_place(
    what: impl FnOnce() -> String,
    mut a: MatMut<'_, f64>,
    buf: &mut MemBuffer,
    diag: Option<&mut [f64]>,
) -> Result<()> {
    let n = a.nrows();
    if let Some(d) = diag.as_deref() {
        debug_assert!(d.len() >= n);
    }
    let mut diag = diag;
    if let Some(d) = diag.as_deref_mut() {
        for j in 0..n {
            d[j] = a[(j, j)];
        }
    }
    let stack = MemStack::new(buf);
    let res = cholesky_in_place(a.rb_mut(), LltRegularization::default(), Par::Seq, stack);
    match res {
        Ok(_) => {}
        Err(LltError::NonPositivePivot { index }) => {
            return Err(DynFitError::NotPositiveDefinite {
                what: what(),
                pivot: index,
            });
        }
    }
    match diag {
        Some(d) => check_pivot_ratios(what, (0..n).map(|j| a[(j, j)]), d),
        None => Ok(()),
    }
}

/// The [`SINGULAR_RATIO`] test on a packed `n × n` lower Cholesky factor `l` of a matrix with
/// diagonal `diag`.
pub(crate) fn check_pivots(
    what: impl FnOnce() -> String,
    l: &[f64],
    n: usize,
    diag: &[f64],
) -> Result<()> {
    check_pivot_ratios(what, (0..n).map(|j| l[j + j * n]), diag)
}

/// Fails with [`DynFitError::Singular`] at the first pivot `L_jj` with `L_jj²/diag_j` below
/// [`SINGULAR_RATIO`] (or NaN).
fn check_pivot_ratios(
    what: impl FnOnce() -> String,
    pivots: impl Iterator<Item = f64>,
    diag: &[f64],
) -> Result<()> {
    for (j, (l, d)) in pivots.zip(diag).enumerate() {
        let ratio = l * l / d;
        if ratio.is_nan() || ratio < SINGULAR_RATIO {
            return Err(DynFitError::Singular {
                what: what(),
                pivot: j,
                ratio,
            });
        }
    }
    Ok(())
}

/// `log Σ exp(v)`, stable; `−∞` for an empty slice or all `−∞` (the reference's `logsum`).
pub(crate) fn logsumexp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let m = if m == f64::NEG_INFINITY { 0.0 } else { m };
    let s: f64 = v.iter().map(|&x| exp_or_zero(x - m)).sum();
    s.ln() + m
}

/// `exp(x)`, bit-identical, short-cutting arguments whose exponential rounds to `0`
/// (`x < ln 2⁻¹⁰⁷⁵ ≈ −745.13`): libm takes a slow special-case path there, and about a third of
/// EM's arguments are such (negligible responsibilities).
#[inline]
pub(crate) fn exp_or_zero(x: f64) -> f64 {
    if x < -745.2 {
        0.0
    } else {
        x.exp()
    }
}

/// Fails with [`DynFitError::NonFinite`] at the first non-finite entry.
pub(crate) fn check_finite(what: impl FnOnce() -> String, a: MatRef<'_, f64>) -> Result<()> {
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let value = a[(i, j)];
            if !value.is_finite() {
                return Err(DynFitError::NonFinite {
                    what: what(),
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Fails with [`DynFitError::Shape`] unless `a` is `rows × cols`.
pub(crate) fn check_shape(
    what: impl FnOnce() -> String,
    a: MatRef<'_, f64>,
    rows: usize,
    cols: usize,
) -> Result<()> {
    if a.nrows() != rows || a.ncols() != cols {
        return Err(DynFitError::Shape {
            what: what(),
            expected: format!("[{rows}, {cols}]"),
            found: format!("[{}, {}]", a.nrows(), a.ncols()),
        });
    }
    Ok(())
}

/// Tolerance of the definiteness checks of fitted covariances: `A + (PSD_TOL·scale)·I` must be
/// positive definite, `scale` being the largest diagonal entry of the covariance `A` was derived
/// from (`Σ_x'x'` of the joint fit for `dyn_covar`, `x0sigma` itself for the initial state).
/// Round-off of a PSD Schur complement is `O(D·ε·scale)`, far below this.
pub const PSD_TOL: f64 = 1e-9;

/// Fails with [`DynFitError::NotPositiveDefinite`] unless `a + (PSD_TOL·scale + tiny)·I` has a
/// Cholesky factor; `scratch` (`n × n`) and `buf` are workspaces.
pub(crate) fn check_psd_scaled(
    what: impl FnOnce() -> String,
    a: MatRef<'_, f64>,
    scale: f64,
    scratch: &mut faer::Mat<f64>,
    buf: &mut MemBuffer,
) -> Result<()> {
    scratch.copy_from(a);
    let delta = PSD_TOL * scale.max(0.0) + f64::MIN_POSITIVE;
    for j in 0..a.nrows() {
        scratch[(j, j)] += delta;
    }
    let what = what();
    chol_in_place(
        || format!("{what} (beyond round-off)"),
        scratch.as_mut(),
        buf,
        None,
    )
}

/// Workers of the parallel parts: the current rayon pool's threads (the pool a caller entered
/// with `ThreadPool::install`, else the global one). Results never depend on it.
pub(crate) fn workers() -> usize {
    rayon::current_num_threads()
}

/// `0..n` split into `min(parts, n)` contiguous ranges (at least one) whose lengths differ by at
/// most one, in order.
pub(crate) fn even_ranges(n: usize, parts: usize) -> Vec<core::ops::Range<usize>> {
    let parts = parts.min(n).max(1);
    let (base, extra) = (n / parts, n % parts);
    let mut start = 0;
    (0..parts)
        .map(|i| {
            let len = base + usize::from(i < extra);
            let range = start..start + len;
            start += len;
            range
        })
        .collect()
}

/// Column `j` of `m` as a slice. Every view this crate splits for its workers comes from an
/// owned `Mat`, whose columns are contiguous, so the conversion cannot fail.
pub(crate) fn col_slice(m: MatRef<'_, f64>, j: usize) -> &[f64] {
    m.col(j)
        .try_as_col_major()
        .expect("a column of an owned Mat is contiguous") // ok: callers pass views of owned Mats
        .as_slice()
}

/// [`col_slice`] of a mutable view.
pub(crate) fn col_slice_mut(m: MatMut<'_, f64>, j: usize) -> &mut [f64] {
    m.col_mut(j)
        .try_as_col_major_mut()
        .expect("a column of an owned Mat is contiguous") // ok: as in col_slice
        .as_slice_mut()
}
