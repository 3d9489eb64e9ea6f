//! Small dense helpers shared by the whole workspace: validation (shape, finiteness,
//! symmetry, positive-definiteness), the upper Cholesky factor the reference uses,
//! symmetrisation, and conversion between faer matrices and the nested-list JSON form.
//!
//! The conversions, `chol_upper` and the definiteness checks allocate and are meant for
//! constructors and I/O. The rest does not allocate and also serves the per-time-step loops:
//! [`mirror_lower`], [`frobenius_dot`], [`all_finite`] and [`all_finite_mat`] (the scans
//! compiled through [`dense::with_wide_simd`]). The dense kernels are in the `dense` crate.

use faer::linalg::solvers::DenseSolveCore;
use faer::{Col, ColRef, Mat, MatMut, MatRef, Side};

use crate::error::{LinGaussError, Result};

/// Relative tolerance used by [`check_symmetric`]: scipy's `inv` output is not exactly symmetric.
pub const SYMMETRY_TOL: f64 = 1e-9;

/// Checks that `a` is `rows × cols`.
pub fn check_shape(what: &str, a: MatRef<'_, f64>, rows: usize, cols: usize) -> Result<()> {
    if a.nrows() != rows || a.ncols() != cols {
        return Err(LinGaussError::Shape {
            what: what.to_owned(),
            expected: format!("[{rows}, {cols}]"),
            found: format!("[{}, {}]", a.nrows(), a.ncols()),
        });
    }
    Ok(())
}

/// Checks that a vector has length `n`.
pub fn check_len(what: &str, len: usize, n: usize) -> Result<()> {
    if len != n {
        return Err(LinGaussError::Shape {
            what: what.to_owned(),
            expected: format!("[{n}]"),
            found: format!("[{len}]"),
        });
    }
    Ok(())
}

/// Whether every entry of `v` is finite: a branch-free scan (vectorised; 8 lanes wide on CPUs
/// with AVX-512F, 4 with AVX2).
pub fn all_finite(v: &[f64]) -> bool {
    all_finite_columns(std::iter::once(v))
}

/// Whether every entry of every slice is finite, choosing the instruction set once for all.
/// `x·0` is ±0 for finite `x` and NaN otherwise, so the OR of these products' bits has its
/// exponent bits set iff some entry is not finite.
fn all_finite_columns<'a>(mut columns: impl Iterator<Item = &'a [f64]>) -> bool {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    dense::with_wide_simd(
        #[inline(always)]
        || columns.all(|v| v.iter().fold(0_u64, |acc, x| acc | (x * 0.0).to_bits()) & EXP == 0),
    )
}

/// Whether every entry of the matrix `a` is finite: the scan of [`all_finite`] over its columns
/// when they are contiguous, an entry-wise test otherwise.
pub fn all_finite_mat(a: MatRef<'_, f64>) -> bool {
    match a.try_as_col_major() {
        Some(c) => all_finite_columns((0..a.ncols()).map(|j| c.col(j).as_slice())),
        None => a.col_iter().all(|c| c.iter().all(|v| v.is_finite())),
    }
}

/// Checks that every entry of `a` is finite.
pub fn check_finite(what: &str, a: MatRef<'_, f64>) -> Result<()> {
    // Fast path: one scan; the entry is located only when it fails.
    if all_finite_mat(a) {
        return Ok(());
    }
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            let value = a[(i, j)];
            if !value.is_finite() {
                return Err(LinGaussError::NonFinite {
                    what: what.to_owned(),
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Checks that every entry of a vector is finite.
pub fn check_finite_col(what: &str, a: ColRef<'_, f64>) -> Result<()> {
    check_finite(what, a.as_mat())
}

/// Checks that a square matrix is symmetric to [`SYMMETRY_TOL`], each pair `(i, j)` relative to
/// its own scale `max(|a_ij|, |a_ji|, √|a_ii a_jj|)` (so a huge diagonal entry cannot hide an
/// asymmetric off-diagonal pair).
pub fn check_symmetric(what: &str, a: MatRef<'_, f64>) -> Result<()> {
    check_shape(what, a, a.nrows(), a.nrows())?;
    // Fast path: bit-identical mirror entries (what symmetric products and mirrored triangles
    // give), compared branch-free column against row; anything else (NaN, −0 against 0, genuine
    // round-off) goes to the measured test below.
    if let Some(c) = a.try_as_col_major() {
        let exact = (1..a.ncols()).all(|j| {
            let upper = &c.col(j).as_slice()[..j];
            let diff = upper
                .iter()
                .zip(a.row(j).iter())
                .fold(0_u64, |acc, (u, l)| acc | (u.to_bits() ^ l.to_bits()));
            diff == 0
        });
        if exact {
            return Ok(());
        }
    }
    let (mut worst, mut wi, mut wj, mut wd) = (0.0_f64, 0, 0, 0.0);
    for j in 0..a.ncols() {
        for i in 0..j {
            let diff = (a[(i, j)] - a[(j, i)]).abs();
            if diff == 0.0 {
                continue;
            }
            let scale = a[(i, j)]
                .abs()
                .max(a[(j, i)].abs())
                .max((a[(i, i)] * a[(j, j)]).abs().sqrt());
            let ratio = if diff.is_nan() {
                f64::INFINITY // a NaN entry counts as asymmetric
            } else {
                diff / scale
            };
            if ratio > worst {
                (worst, wi, wj, wd) = (ratio, i, j, diff);
            }
        }
    }
    if worst > SYMMETRY_TOL {
        return Err(LinGaussError::NotSymmetric {
            what: what.to_owned(),
            row: wi,
            col: wj,
            diff: wd,
        });
    }
    Ok(())
}

/// Largest absolute entry (0 for an empty matrix).
pub fn max_abs(a: MatRef<'_, f64>) -> f64 {
    let mut m = 0.0_f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            m = m.max(a[(i, j)].abs());
        }
    }
    m
}

/// Copies the strict lower triangle of the square `a` onto its upper one, making a matrix
/// computed on its lower triangle exactly symmetric.
#[inline]
pub fn mirror_lower(mut a: MatMut<'_, f64>) {
    let n = a.ncols();
    for j in 0..n {
        for i in j + 1..n {
            a[(j, i)] = a[(i, j)];
        }
    }
}

/// `Σ_ij a_ij b_ij` (= `tr(aᵀ b)`, or `tr(a b)` when `a` is symmetric) over two matrices of the
/// same shape, with eight independent partial sums (a single running sum is latency-bound).
pub fn frobenius_dot(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    debug_assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
    let mut acc = [0.0; 8];
    for j in 0..a.ncols() {
        let (ca, cb) = (a.col(j), b.col(j));
        let n = ca.nrows();
        let mut i = 0;
        while i + 8 <= n {
            for (l, s) in acc.iter_mut().enumerate() {
                *s += ca[i + l] * cb[i + l];
            }
            i += 8;
        }
        for (l, s) in acc.iter_mut().enumerate().take(n - i) {
            *s += ca[i + l] * cb[i + l];
        }
    }
    acc.iter().sum()
}

/// Replaces `a` by `(a + aᵀ) / 2`, as the reference does after every covariance update.
pub fn symmetrize_in_place(mut a: MatMut<'_, f64>) {
    let n = a.nrows();
    for j in 0..n {
        for i in 0..j {
            let s = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = s;
            a[(j, i)] = s;
        }
    }
}

/// Upper Cholesky factor `U` with `a = Uᵀ U` (scipy's `cholesky` default, the reference's convention).
///
/// Fails with [`LinGaussError::NotPositiveDefinite`] naming the first failing pivot.
pub fn chol_upper(what: &str, a: MatRef<'_, f64>) -> Result<Mat<f64>> {
    check_shape(what, a, a.nrows(), a.nrows())?;
    check_finite(what, a)?;
    let llt = a.llt(Side::Lower).map_err(
        |faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }| {
            LinGaussError::NotPositiveDefinite {
                what: what.to_owned(),
                pivot: index,
            }
        },
    )?;
    let upper = llt.L().transpose().to_owned();
    check_finite_result(what, "Cholesky factor", upper.as_ref())?;
    Ok(upper)
}

/// A derived matrix (factor, inverse) that overflowed or underflowed into a non-finite value:
/// the input is numerically singular even though its Cholesky pivots were positive.
fn check_finite_result(what: &str, derived: &str, a: MatRef<'_, f64>) -> Result<()> {
    if all_finite_mat(a) {
        return Ok(());
    }
    Err(LinGaussError::Invalid {
        what: what.to_owned(),
        reason: format!("numerically singular: its {derived} is not finite"),
    })
}

/// Inverse of a symmetric positive-definite matrix, symmetrised.
pub fn spd_inverse(what: &str, a: MatRef<'_, f64>) -> Result<Mat<f64>> {
    check_shape(what, a, a.nrows(), a.nrows())?;
    check_finite(what, a)?;
    let llt = a.llt(Side::Lower).map_err(
        |faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }| {
            LinGaussError::NotPositiveDefinite {
                what: what.to_owned(),
                pivot: index,
            }
        },
    )?;
    let mut inv = llt.inverse();
    symmetrize_in_place(inv.as_mut());
    check_finite_result(what, "inverse", inv.as_ref())?;
    Ok(inv)
}

/// Checks that a symmetric matrix is positive semi-definite: its smallest eigenvalue is not
/// below `-1e-9` times its largest absolute eigenvalue (round-off of a PSD matrix).
pub fn check_psd(what: &str, a: MatRef<'_, f64>) -> Result<()> {
    check_symmetric(what, a)?;
    if a.nrows() == 0 {
        return Ok(());
    }
    let eig = a
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|_| LinGaussError::Invalid {
            what: what.to_owned(),
            reason: "eigenvalue iteration did not converge".to_owned(),
        })?;
    let lo = eig.first().copied().unwrap_or(0.0);
    let hi = eig.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if lo < -1e-9 * hi.max(1e-300) {
        return Err(LinGaussError::Invalid {
            what: what.to_owned(),
            reason: format!("not positive semi-definite (smallest eigenvalue {lo:e})"),
        });
    }
    Ok(())
}

/// Relative difference `‖a − b‖_max / max(‖b‖_max, tiny)`.
pub fn rel_diff(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let mut d = 0.0_f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            d = d.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    d / max_abs(b).max(1e-300)
}

/// Builds a `rows × cols` matrix from nested rows (the JSON form), checking the shape.
pub fn mat_from_rows(what: &str, data: &[Vec<f64>], rows: usize, cols: usize) -> Result<Mat<f64>> {
    check_len(what, data.len(), rows)?;
    for (i, r) in data.iter().enumerate() {
        check_len(&format!("{what}[{i}]"), r.len(), cols)?;
    }
    Ok(Mat::from_fn(rows, cols, |i, j| data[i][j]))
}

/// Nested rows of a matrix (the JSON form).
pub fn mat_to_rows(a: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..a.nrows())
        .map(|i| (0..a.ncols()).map(|j| a[(i, j)]).collect())
        .collect()
}

/// Builds a vector of length `n` from a slice, checking the length.
pub fn col_from_slice(what: &str, data: &[f64], n: usize) -> Result<Col<f64>> {
    check_len(what, data.len(), n)?;
    Ok(Col::from_fn(n, |i| data[i]))
}

/// The entries of a vector (the JSON form).
pub fn col_to_vec(a: ColRef<'_, f64>) -> Vec<f64> {
    (0..a.nrows()).map(|i| a[i]).collect()
}

/// Builds `T` matrices from a `[T][rows][cols]` nested array, checking every shape.
pub fn mats_from_nested(
    what: &str,
    data: &[Vec<Vec<f64>>],
    t_len: usize,
    rows: usize,
    cols: usize,
) -> Result<Vec<Mat<f64>>> {
    check_len(what, data.len(), t_len)?;
    data.iter()
        .enumerate()
        .map(|(t, m)| mat_from_rows(&format!("{what}[{t}]"), m, rows, cols))
        .collect()
}

/// Builds `T` vectors from a `[T][n]` nested array, checking every length.
pub fn cols_from_nested(
    what: &str,
    data: &[Vec<f64>],
    t_len: usize,
    n: usize,
) -> Result<Vec<Col<f64>>> {
    check_len(what, data.len(), t_len)?;
    data.iter()
        .enumerate()
        .map(|(t, v)| col_from_slice(&format!("{what}[{t}]"), v, n))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every length (the 8-lane body and its tail), every position, every non-finite kind,
    /// and finite extremes (subnormals, ±MAX, −0).
    #[test]
    fn all_finite_finds_any_non_finite_entry() {
        let finite = [
            0.0,
            -0.0,
            1.5,
            -f64::MAX,
            f64::MAX,
            f64::MIN_POSITIVE / 4.0,
            -3e-310,
        ];
        for n in 0..40 {
            let v: Vec<f64> = (0..n).map(|i| finite[i % finite.len()]).collect();
            assert!(all_finite(&v), "n = {n}");
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN] {
                for at in 0..n {
                    let mut w = v.clone();
                    w[at] = bad;
                    assert!(!all_finite(&w), "n = {n}, {bad} at {at}");
                }
            }
        }
    }
}
