//! Shared helpers: seeded random networks, batches and precisions.

use faer::Mat;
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
