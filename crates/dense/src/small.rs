//! Unblocked kernels for the small symmetric positive-definite systems of per-step updates: the
//! `dU × dU` systems of policy updates (an LQR backward pass factors `M_t = Q_uu …` at every
//! step) and the `N × N` Gram matrices of the sample form of ridge regression (`dynfit`).
//!
//! At `dU = 2 … 7` a blocked library factorisation spends most of its time in dispatch (a few
//! hundred nanoseconds per call, `benches/README.md`), and indexing a matrix view entry by
//! entry is slower than the arithmetic; these loops work on **packed column-major slices**
//! (`a[i + j·n]`, what [`faer::MatRef::from_column_major_slice`] views) and do not allocate
//! for `n ≤ 16`.
//! The factor is the lower `L` of `A = L Lᵀ`; the reference's upper factor is `U = Lᵀ`.

/// Overwrites the packed `n × n` symmetric matrix `a` (only its lower triangle is read) with
/// its lower Cholesky factor `L` (`a = L Lᵀ`; the strictly upper part is set to 0).
///
/// Column by column, each column updated by axpys with the columns before it (contiguous, so
/// they vectorise); per entry this is the ordered sum `l_ij = (a_ij − Σ_{k<j} l_ik l_jk)/l_jj`.
///
/// Fails with the index of the first pivot that is not positive (or not finite); `a` is then
/// partially overwritten.
#[inline(always)]
pub fn chol_lower_packed(a: &mut [f64], n: usize) -> Result<(), usize> {
    debug_assert_eq!(a.len(), n * n);
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let col = &mut rest[j..n];
        for k in 0..j {
            let lk = &done[k * n + j..(k + 1) * n];
            let ljk = lk[0];
            for (x, &l) in col.iter_mut().zip(lk) {
                *x -= l * ljk;
            }
        }
        let d = col[0];
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let r = d.sqrt();
        col[0] = r;
        for x in &mut col[1..] {
            *x /= r;
        }
        rest[..j].fill(0.0);
    }
    Ok(())
}

/// Overwrites the packed `n × m` matrix `b` with `(L Lᵀ)⁻¹ b` for a packed lower Cholesky
/// factor `l`: the forward solve `L y = b`, then the back solve `Lᵀ x = y` (the reference's two
/// `solve_triangular` calls with `U = Lᵀ`).
pub fn solve_chol_lower_packed(l: &[f64], n: usize, b: &mut [f64]) {
    debug_assert_eq!(l.len(), n * n);
    debug_assert_eq!(b.len() % n.max(1), 0);
    // Reciprocal pivots: one division per pivot instead of one per entry of `b`.
    const MAX_INLINE: usize = 16;
    let mut inv = [0.0; MAX_INLINE];
    let mut inv_heap = Vec::new();
    let inv: &mut [f64] = if n <= MAX_INLINE {
        &mut inv[..n]
    } else {
        inv_heap.resize(n, 0.0);
        &mut inv_heap
    };
    for i in 0..n {
        inv[i] = 1.0 / l[i + i * n];
    }
    for col in b.chunks_exact_mut(n.max(1)) {
        for i in 0..n {
            let mut s = col[i];
            for k in 0..i {
                s -= l[i + k * n] * col[k];
            }
            col[i] = s * inv[i];
        }
        for i in (0..n).rev() {
            let mut s = col[i];
            for k in i + 1..n {
                s -= l[k + i * n] * col[k];
            }
            col[i] = s * inv[i];
        }
    }
}

/// Overwrites the **row-major** `n × m` matrix `b` (`b[i·m + c]`) with `(L Lᵀ)⁻¹ b` for a
/// packed lower Cholesky factor `l`. The inner loops run along rows of `b`, independent across
/// columns, so they vectorise: the form for many right-hand sides (a gain `K_t` has `dX`).
/// Per entry the arithmetic is that of [`solve_chol_lower_packed`] on the matching column.
/// Always inlined, so that it vectorises as wide as its caller is compiled for
/// ([`crate::with_wide_simd`]).
#[inline(always)]
pub fn solve_chol_lower_rows(l: &[f64], n: usize, b: &mut [f64], m: usize) {
    debug_assert_eq!(l.len(), n * n);
    debug_assert_eq!(b.len(), n * m);
    for i in 0..n {
        let (done, rest) = b.split_at_mut(i * m);
        let bi = &mut rest[..m];
        for k in 0..i {
            let lik = l[i + k * n];
            for (x, y) in bi.iter_mut().zip(&done[k * m..(k + 1) * m]) {
                *x -= lik * y;
            }
        }
        let inv = 1.0 / l[i + i * n];
        bi.iter_mut().for_each(|x| *x *= inv);
    }
    for i in (0..n).rev() {
        let (head, done) = b.split_at_mut((i + 1) * m);
        let bi = &mut head[i * m..];
        for k in i + 1..n {
            let lki = l[k + i * n];
            let row = &done[(k - i - 1) * m..(k - i) * m];
            for (x, y) in bi.iter_mut().zip(row) {
                *x -= lki * y;
            }
        }
        let inv = 1.0 / l[i + i * n];
        bi.iter_mut().for_each(|x| *x *= inv);
    }
}

/// Writes `(L Lᵀ)⁻¹` (packed `n × n`, exactly symmetric) for a packed lower Cholesky factor `l`:
/// the `n` solves on the identity's columns, run together by [`solve_chol_lower_rows`] (the
/// identity is its own row-major form, and the result is symmetrised), then `½(X + Xᵀ)`.
#[inline(always)]
pub fn inverse_from_chol_lower_packed(l: &[f64], n: usize, out: &mut [f64]) {
    debug_assert_eq!(out.len(), n * n);
    out.fill(0.0);
    for i in 0..n {
        out[i + i * n] = 1.0;
    }
    solve_chol_lower_rows(l, n, out, n);
    for j in 0..n {
        for i in j + 1..n {
            let s = 0.5 * (out[i + j * n] + out[j + i * n]);
            out[i + j * n] = s;
            out[j + i * n] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `A·Aᵀ + n·I` (packed) from a deterministic pseudo-random `A`.
    fn spd(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a: Vec<f64> = (0..n * n).map(|_| next()).collect();
        let mut m = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                m[i + j * n] = (0..n).map(|k| a[i + k * n] * a[j + k * n]).sum::<f64>()
                    + if i == j { n as f64 } else { 0.0 };
            }
        }
        m
    }

    #[test]
    fn factor_solve_and_inverse_reproduce_the_matrix() {
        for n in 1..=8 {
            let a = spd(n, n as u64 + 3);
            let mut l = a.clone();
            // Garbage in the (unread) strict upper triangle must not matter.
            for j in 0..n {
                for i in 0..j {
                    l[i + j * n] = f64::NAN;
                }
            }
            chol_lower_packed(&mut l, n).unwrap(); // ok: unit test
            let tol = 64.0 * n as f64 * f64::EPSILON;
            for j in 0..n {
                for i in 0..n {
                    let r: f64 = (0..n).map(|k| l[i + k * n] * l[j + k * n]).sum();
                    assert!(
                        (r - a[i + j * n]).abs() <= tol * a[j + j * n],
                        "n={n} [{i},{j}]"
                    );
                    if i < j {
                        assert_eq!(l[i + j * n], 0.0);
                    }
                }
            }
            let mut inv = vec![0.0; n * n];
            inverse_from_chol_lower_packed(&l, n, &mut inv);
            for j in 0..n {
                for i in 0..n {
                    let e: f64 = (0..n).map(|k| a[i + k * n] * inv[k + j * n]).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((e - want).abs() < 1e-12, "n={n} [{i},{j}]");
                    assert_eq!(inv[i + j * n], inv[j + i * n]);
                }
            }
        }
    }

    #[test]
    fn larger_factors_reproduce_the_matrix() {
        for n in [9, 16, 20, 33] {
            let a = spd(n, 5 + n as u64);
            let mut l = a.clone();
            chol_lower_packed(&mut l, n).unwrap(); // ok: unit test
            let tol = 64.0 * n as f64 * f64::EPSILON;
            for j in 0..n {
                for i in j..n {
                    let r: f64 = (0..n).map(|k| l[i + k * n] * l[j + k * n]).sum();
                    assert!(
                        (r - a[i + j * n]).abs() <= tol * a[j + j * n],
                        "n={n} [{i},{j}]"
                    );
                }
            }
        }
    }

    #[test]
    fn row_major_solve_is_bit_identical_to_the_column_solve() {
        for n in 1..=7 {
            let mut l = spd(n, 11 + n as u64);
            chol_lower_packed(&mut l, n).unwrap(); // ok: unit test
            let m = 5;
            let cols: Vec<f64> = (0..n * m).map(|x| (x as f64 * 0.37).sin()).collect();
            let mut rows = vec![0.0; n * m];
            for c in 0..m {
                for i in 0..n {
                    rows[i * m + c] = cols[i + c * n];
                }
            }
            let mut cols = cols;
            solve_chol_lower_packed(&l, n, &mut cols);
            solve_chol_lower_rows(&l, n, &mut rows, m);
            // The same operations per entry, in the same order: equal to the last bit (which
            // `inverse_from_chol_lower_packed` relies on).
            for c in 0..m {
                for i in 0..n {
                    assert_eq!(
                        rows[i * m + c].to_bits(),
                        cols[i + c * n].to_bits(),
                        "n={n}"
                    );
                }
            }
        }
    }

    #[test]
    fn indefinite_or_nan_matrix_reports_its_pivot() {
        let mut a = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];
        assert_eq!(chol_lower_packed(&mut a, 3), Err(2));
        let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
        assert_eq!(chol_lower_packed(&mut nan, 2), Err(0));
    }
}
