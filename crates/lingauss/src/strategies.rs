//! Shared [`proptest`] strategies for the property tests of the workspace (feature
//! `proptest-strategies`): SPD matrices, TVLG policies, dynamics, sample sets and cost models of
//! given sizes. Every random number is drawn by proptest, so failures shrink and replay.
//!
//! * [`spd_matrix`]`(n, eps)` — `A Aᵀ + eps·I`, entries of `A` in `[−1, 1]` (`n × n`);
//! * [`policy`]`(T, dX, dU)` — gains and offsets in `[−1, 1]`, `Σ_t = A Aᵀ/dU + 0.1 I`;
//! * [`dynamics`]`(T, dX, dU)` — `Fm_t = [I + 0.2 R | 0.5 R']`, `fv_t`, `Σ_dyn = 0.01 (A Aᵀ/dX +
//!   0.1 I)`, `x0sigma` likewise; the horizon is short enough for these to stay bounded;
//! * [`samples`]`(N, T, dX, dU)` — states, actions, noise and costs in `[−1, 1]`;
//! * [`cost_derivatives`]`(T, dX, dU)`, [`quadratic_cost`]`(T, n)` — symmetric Hessians
//!   (PSD + small ridge), all other terms in `[−1, 1]`.

use faer::{Col, Mat};
use proptest::collection::vec;
use proptest::prelude::*;

use crate::dynamics::LinGaussDynamics;
use crate::policy::LinGaussPolicy;
use crate::quadcost::{CostDerivatives, QuadraticCost};
use crate::samples::TrajectorySamples;

/// A `rows × cols` matrix with entries uniform in `[lo, hi]`.
pub fn matrix(rows: usize, cols: usize, lo: f64, hi: f64) -> impl Strategy<Value = Mat<f64>> {
    vec(lo..=hi, rows * cols).prop_map(move |v| Mat::from_fn(rows, cols, |i, j| v[i * cols + j]))
}

/// A vector of length `n` with entries uniform in `[lo, hi]`.
pub fn vector(n: usize, lo: f64, hi: f64) -> impl Strategy<Value = Col<f64>> {
    vec(lo..=hi, n).prop_map(move |v| Col::from_fn(n, |i| v[i]))
}

/// `scale · A Aᵀ + eps·I` for `A` (`n × n`) uniform in `[−1, 1]`.
fn spd_scaled(n: usize, scale: f64, eps: f64) -> impl Strategy<Value = Mat<f64>> {
    matrix(n, n, -1.0, 1.0).prop_map(move |a| {
        let mut s = &a * a.transpose();
        for j in 0..n {
            for i in 0..n {
                s[(i, j)] *= scale;
            }
        }
        crate::linalg::symmetrize_in_place(s.as_mut());
        for i in 0..n {
            s[(i, i)] += eps;
        }
        s
    })
}

/// A symmetric positive-definite `n × n` matrix `A Aᵀ + eps·I`, `A` uniform in `[−1, 1]`.
pub fn spd_matrix(n: usize, eps: f64) -> impl Strategy<Value = Mat<f64>> {
    spd_scaled(n, 1.0, eps)
}

/// Unwraps a constructor whose inputs the strategy made valid (SPD covariances, finite entries,
/// consistent shapes): a failure here is a bug in the strategy, not in the code under test.
fn by_construction<T>(built: crate::Result<T>) -> T {
    match built {
        Ok(v) => v,
        Err(e) => panic!("a proptest strategy built invalid input: {e}"), // ok: test-only strategy
    }
}

/// A TVLG policy of `T` steps (module docs).
pub fn policy(t_len: usize, dx: usize, du: usize) -> impl Strategy<Value = LinGaussPolicy> {
    (
        vec(matrix(du, dx, -1.0, 1.0), t_len),
        vec(vector(du, -1.0, 1.0), t_len),
        vec(spd_scaled(du, 1.0 / du.max(1) as f64, 0.1), t_len),
    )
        .prop_map(|(K, k, S)| by_construction(LinGaussPolicy::new(K, k, S)))
}

/// Linear-Gaussian dynamics of `T` steps (module docs).
pub fn dynamics(t_len: usize, dx: usize, du: usize) -> impl Strategy<Value = LinGaussDynamics> {
    (
        vec(matrix(dx, dx + du, -1.0, 1.0), t_len),
        vec(vector(dx, -1.0, 1.0), t_len),
        vec(spd_scaled(dx, 0.01 / dx.max(1) as f64, 0.001), t_len),
        vector(dx, -1.0, 1.0),
        spd_scaled(dx, 0.01 / dx.max(1) as f64, 0.001),
    )
        .prop_map(move |(R, fv, W, x0mu, x0sigma)| {
            let Fm = R
                .into_iter()
                .map(|r| {
                    Mat::from_fn(dx, dx + du, |i, j| {
                        if j < dx {
                            (if i == j { 1.0 } else { 0.0 }) + 0.2 * r[(i, j)]
                        } else {
                            0.5 * r[(i, j)]
                        }
                    })
                })
                .collect();
            by_construction(LinGaussDynamics::new(Fm, fv, W, x0mu, x0sigma))
        })
}

/// `N` samples of `T` steps with noise and costs, entries in `[−1, 1]`.
pub fn samples(
    n: usize,
    t_len: usize,
    dx: usize,
    du: usize,
) -> impl Strategy<Value = TrajectorySamples> {
    (
        vec(matrix(t_len, dx, -1.0, 1.0), n),
        vec(matrix(t_len, du, -1.0, 1.0), n),
        vec(matrix(t_len, du, -1.0, 1.0), n),
        matrix(n, t_len, -1.0, 1.0),
    )
        .prop_map(|(X, U, e, cs)| by_construction(TrajectorySamples::new(X, U, Some(e), Some(cs))))
}

/// Cost derivatives along one trajectory of `T` steps (module docs).
pub fn cost_derivatives(
    t_len: usize,
    dx: usize,
    du: usize,
) -> impl Strategy<Value = CostDerivatives> {
    (
        vec(-1.0..=1.0f64, t_len),
        vec(vector(dx, -1.0, 1.0), t_len),
        vec(vector(du, -1.0, 1.0), t_len),
        vec(spd_scaled(dx, 1.0, 0.01), t_len),
        vec(spd_scaled(du, 1.0, 0.01), t_len),
        vec(matrix(du, dx, -0.3, 0.3), t_len),
    )
        .prop_map(|(l, lx, lu, lxx, luu, lux)| {
            by_construction(CostDerivatives::new(l, lx, lu, lxx, luu, lux))
        })
}

/// A quadratic cost of `T` steps over `y` of dimension `n` (module docs).
pub fn quadratic_cost(t_len: usize, n: usize) -> impl Strategy<Value = QuadraticCost> {
    (
        vec(-1.0..=1.0f64, t_len),
        vec(vector(n, -1.0, 1.0), t_len),
        vec(spd_scaled(n, 1.0, 0.01), t_len),
    )
        .prop_map(|(cc, cv, Cm)| by_construction(QuadraticCost::new(cc, cv, Cm)))
}

/// Seeded random builders for tests that draw from a fixed-seed generator instead of proptest
/// (statistical checks, crafted problems): every entry comes from the caller's `rng`, row-major.
pub mod seeded {
    use faer::{Col, Mat};
    use rand::Rng;

    /// Uniform in `[lo, hi]`.
    pub fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * rng.random::<f64>()
    }

    /// `r × c`, entries uniform in `[lo, hi]`, drawn row by row.
    pub fn rand_mat(rng: &mut impl Rng, r: usize, c: usize, lo: f64, hi: f64) -> Mat<f64> {
        let v: Vec<f64> = (0..r * c).map(|_| uniform(rng, lo, hi)).collect();
        Mat::from_fn(r, c, |i, j| v[i * c + j])
    }

    /// Length `n`, entries uniform in `[lo, hi]`.
    pub fn rand_col(rng: &mut impl Rng, n: usize, lo: f64, hi: f64) -> Col<f64> {
        let v: Vec<f64> = (0..n).map(|_| uniform(rng, lo, hi)).collect();
        Col::from_fn(n, |i| v[i])
    }

    /// `scale · A Aᵀ + ridge · I`, `A` uniform in `[−1, 1]`, exactly symmetric.
    pub fn rand_spd(rng: &mut impl Rng, n: usize, scale: f64, ridge: f64) -> Mat<f64> {
        let a = rand_mat(rng, n, n, -1.0, 1.0);
        let mut s = Mat::zeros(n, n);
        for i in 0..n {
            for j in 0..=i {
                let acc: f64 = (0..n).map(|l| a[(i, l)] * a[(j, l)]).sum();
                s[(i, j)] = scale * acc;
                s[(j, i)] = scale * acc;
            }
            s[(i, i)] += ridge;
        }
        s
    }
}
