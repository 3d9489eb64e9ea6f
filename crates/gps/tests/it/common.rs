//! Shared helpers: seeded random networks, batches and precisions; golden arrays as the
//! crate's row layouts.

use faer::Mat;
use golden::Value;
use gps::Mlp;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

/// A network with the given sizes and parameters of order one (so that every ReLU pattern and
/// every gradient block matters), biases included.
pub fn random_net(sizes: &[usize], seed: u64) -> Mlp {
    let n = Mlp::new(sizes, 0).expect("sizes").params().len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, 0.7).expect("normal");
    Mlp::from_params(sizes, (0..n).map(|_| normal.sample(&mut rng)).collect()).expect("params")
}

/// A `rows × cols` matrix of uniform draws in `[-1, 1]`.
pub fn random_mat(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let uni = Uniform::new(-1.0, 1.0).expect("uniform");
    let mut m = Mat::zeros(rows, cols);
    for j in 0..cols {
        for i in 0..rows {
            m[(i, j)] = uni.sample(&mut rng);
        }
    }
    m
}

/// `n` random symmetric positive definite `d × d` matrices `A Aᵀ + 0.5 I`.
pub fn random_spd(n: usize, d: usize, seed: u64) -> Vec<Mat<f64>> {
    (0..n)
        .map(|k| {
            let a = random_mat(d, d, seed.wrapping_add(1000 + k as u64));
            let mut p = &a * a.transpose();
            for i in 0..d {
                p[(i, i)] += 0.5;
            }
            p
        })
        .collect()
}

/// Bit patterns of a slice, for bit-exact comparisons (`-0.0 ≠ 0.0`, NaN equal to itself).
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// A nested array `[N][T][d]` as an `N·T × d` matrix (row `n·T + t`) with `(N, T)`.
pub fn rows_of(v: &Value) -> (Mat<f64>, usize, usize) {
    let (flat, shape) = golden::flat(v);
    assert_eq!(shape.len(), 3, "expected [N][T][d], shape {shape:?}");
    let (n, t_len, d) = (shape[0], shape[1], shape[2]);
    (Mat::from_fn(n * t_len, d, |r, j| flat[r * d + j]), n, t_len)
}

/// A nested array `[N][T][d][d]` as `N·T` matrices (index `n·T + t`).
pub fn mats_of(v: &Value) -> Vec<Mat<f64>> {
    let (flat, shape) = golden::flat(v);
    assert_eq!(shape.len(), 4, "expected [N][T][d][d], shape {shape:?}");
    let (nt, r, c) = (shape[0] * shape[1], shape[2], shape[3]);
    (0..nt)
        .map(|k| Mat::from_fn(r, c, |i, j| flat[(k * r + i) * c + j]))
        .collect()
}

/// `f(t)` for every step, flattened row-major (the golden layout `[T][rows][cols]`).
pub fn flat_steps<'a>(t_len: usize, f: impl Fn(usize) -> faer::MatRef<'a, f64>) -> Vec<f64> {
    let mut out = Vec::new();
    for t in 0..t_len {
        let m = f(t);
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                out.push(m[(i, j)]);
            }
        }
    }
    out
}

/// Largest `|a − e| / max(|e|, 1e-3)`: the relative error, measured against the tolerance's
/// absolute floor over its relative part (`1e-9 / 1e-6`) for entries near zero.
pub fn max_rel(a: &[f64], e: &Value) -> f64 {
    let (e, _) = golden::flat(e);
    a.iter()
        .zip(&e)
        .map(|(a, e)| (a - e).abs() / e.abs().max(1e-3))
        .fold(0.0, f64::max)
}
