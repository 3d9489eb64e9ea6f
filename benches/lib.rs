//! Criterion benchmarks of pilqr live in this package's `[[bench]]` targets; run them with
//! `make bench` or `cargo bench -p pilqr-benches`. This library holds the fixed-seed problem
//! generators the benchmark targets share.
#![allow(non_snake_case)]

use faer::{Col, Mat};
use lingauss::{LinGaussDynamics, LinGaussPolicy, QuadraticCost};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The gripper-pusher and door sizes `(T, dX, dU)` of the reference tasks.
pub const TASK_SIZES: [(usize, usize, usize); 2] = [(100, 36, 4), (100, 38, 6)];

/// `T{T}_dX{dX}_dU{dU}`, the size tag of benchmark names.
pub fn size_tag(t_len: usize, dx: usize, du: usize) -> String {
    format!("T{t_len}_dX{dx}_dU{du}")
}

/// `scale·A·Aᵀ + eps·I`, `A` uniform in `[−1, 1]`, exactly symmetric.
pub fn spd(rng: &mut ChaCha8Rng, n: usize, scale: f64, eps: f64) -> Mat<f64> {
    let a = Mat::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let s = &a * a.transpose();
    Mat::from_fn(n, n, |i, j| {
        scale * 0.5 * (s[(i, j)] + s[(j, i)]) + if i == j { eps } else { 0.0 }
    })
}

/// A TVLG policy with small gains, offsets in `[−1, 1]` and covariances `0.2·AAᵀ + 0.1·I`.
pub fn policy(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> LinGaussPolicy {
    let K = (0..t_len)
        .map(|_| Mat::from_fn(du, dx, |_, _| rng.random_range(-0.1..0.1)))
        .collect();
    let k = (0..t_len)
        .map(|_| Col::from_fn(du, |_| rng.random_range(-1.0..1.0)))
        .collect();
    let S = (0..t_len).map(|_| spd(rng, du, 0.2, 0.1)).collect();
    LinGaussPolicy::new(K, k, S).expect("bench input") // ok: fixed bench input
}

/// Near-identity TVLG dynamics with small noise.
pub fn dynamics(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> LinGaussDynamics {
    let Fm = (0..t_len)
        .map(|_| {
            Mat::from_fn(
                dx,
                dx + du,
                |i, j| if i == j { 1.0 } else { 0.0 } + rng.random_range(-0.02..0.02),
            )
        })
        .collect();
    let fv = (0..t_len)
        .map(|_| Col::from_fn(dx, |_| rng.random_range(-0.1..0.1)))
        .collect();
    let W = (0..t_len)
        .map(|_| spd(rng, dx, 1e-3 / dx as f64, 1e-4))
        .collect();
    let x0mu = Col::from_fn(dx, |_| rng.random_range(-1.0..1.0));
    let x0sigma = spd(rng, dx, 1e-3 / dx as f64, 1e-6);
    LinGaussDynamics::new(Fm, fv, W, x0mu, x0sigma).expect("bench input") // ok: fixed bench input
}

/// A quadratic cost over `y = [x; u]`: state weights `0.1·AAᵀ/n + 0.01·I`, action weights
/// `1e-2·I` on top, linear terms in `[−1, 1]`.
pub fn cost(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> QuadraticCost {
    let n = dx + du;
    let cc = (0..t_len).map(|_| rng.random_range(0.0..1.0)).collect();
    let cv = (0..t_len)
        .map(|_| Col::from_fn(n, |_| rng.random_range(-1.0..1.0)))
        .collect();
    let Cm = (0..t_len)
        .map(|_| {
            let mut m = spd(rng, n, 0.1 / n as f64, 0.01);
            for i in dx..n {
                m[(i, i)] += 1e-2;
            }
            m
        })
        .collect();
    QuadraticCost::new(cc, cv, Cm).expect("bench input") // ok: fixed bench input
}

/// A fixed-seed generator for benchmark inputs.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
