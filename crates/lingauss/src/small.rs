//! Unblocked kernels for the tiny `dU × dU` symmetric positive-definite systems of per-step
//! policy updates (an LQR backward pass factors `Q_uu` at every step, PI² refits `Σ_t`).
//!
//! At `dU = 2 … 7` a blocked library factorisation spends most of its time in dispatch (a few
//! hundred nanoseconds per call, `benches/README.md`); these loops do the same arithmetic in
//! tens. Everything works in place on caller-owned views and never allocates. The factor is the
//! **upper** Cholesky factor `U`, `A = Uᵀ U`, as in the reference (scipy's default).

use faer::{MatMut, MatRef};

/// Overwrites the symmetric matrix `a` (`n × n`, only its upper triangle is read) with its upper
/// Cholesky factor `U` (`a = Uᵀ U`, strictly lower part set to 0).
///
/// Fails with the index of the first pivot that is not positive (or not finite); `a` is then
/// partially overwritten.
pub fn chol_upper_in_place(mut a: MatMut<'_, f64>) -> Result<(), usize> {
    let n = a.nrows();
    debug_assert_eq!(a.ncols(), n);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(k, j)] * a[(k, j)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let r = d.sqrt();
        a[(j, j)] = r;
        for i in j + 1..n {
            let mut s = a[(j, i)];
            for k in 0..j {
                s -= a[(k, j)] * a[(k, i)];
            }
            a[(j, i)] = s / r;
        }
        for i in j + 1..n {
            a[(i, j)] = 0.0;
        }
    }
    Ok(())
}

/// Overwrites `b` (`n × m`) with `(Uᵀ U)⁻¹ b` for an upper Cholesky factor `u` (`n × n`): the
/// forward solve `Uᵀ y = b`, then the back solve `U x = y` (the reference's two
/// `solve_triangular` calls).
pub fn solve_chol_upper_in_place(u: MatRef<'_, f64>, mut b: MatMut<'_, f64>) {
    let n = u.nrows();
    debug_assert_eq!(b.nrows(), n);
    for c in 0..b.ncols() {
        for i in 0..n {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= u[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / u[(i, i)];
        }
        for i in (0..n).rev() {
            let mut s = b[(i, c)];
            for k in i + 1..n {
                s -= u[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / u[(i, i)];
        }
    }
}

/// Writes `(Uᵀ U)⁻¹` for an upper Cholesky factor `u` into `out` (`n × n`), symmetrised.
pub fn inverse_from_chol_upper_into(u: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    let n = u.nrows();
    out.fill(0.0);
    for i in 0..n {
        out[(i, i)] = 1.0;
    }
    solve_chol_upper_in_place(u, out.as_mut());
    crate::linalg::symmetrize_in_place(out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn spd(n: usize, seed: u64) -> Mat<f64> {
        // A·Aᵀ + n·I from a deterministic pseudo-random A.
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a = Mat::from_fn(n, n, |_, _| next());
        let mut m = &a * a.transpose();
        for i in 0..n {
            m[(i, i)] += n as f64;
        }
        m
    }

    #[test]
    fn factor_solve_and_inverse_reproduce_the_matrix() {
        for n in 1..=8 {
            let a = spd(n, n as u64 + 3);
            let mut u = a.clone();
            chol_upper_in_place(u.as_mut()).unwrap();
            let recon = u.transpose() * &u;
            let scale = n as f64 * f64::EPSILON * 64.0;
            for j in 0..n {
                for i in 0..n {
                    assert!((recon[(i, j)] - a[(i, j)]).abs() <= scale * a[(j, j)].abs());
                    if i > j {
                        assert_eq!(u[(i, j)], 0.0);
                    }
                }
            }
            let mut inv = Mat::zeros(n, n);
            inverse_from_chol_upper_into(u.as_ref(), inv.as_mut());
            let eye = &a * &inv;
            for j in 0..n {
                for i in 0..n {
                    let e = if i == j { 1.0 } else { 0.0 };
                    assert!((eye[(i, j)] - e).abs() < 1e-12, "n={n} [{i},{j}]");
                }
            }
        }
    }

    #[test]
    fn indefinite_matrix_reports_its_pivot() {
        let mut a = Mat::<f64>::identity(3, 3);
        a[(2, 2)] = -1.0;
        assert_eq!(chol_upper_in_place(a.as_mut()), Err(2));
        let mut nan = Mat::<f64>::identity(2, 2);
        nan[(0, 0)] = f64::NAN;
        assert_eq!(chol_upper_in_place(nan.as_mut()), Err(0));
    }
}
