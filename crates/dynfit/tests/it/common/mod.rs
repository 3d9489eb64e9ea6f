//! Shared test helpers: golden-file decoding, flattening in C order, a random TVLG system.
#![allow(dead_code, non_snake_case)]

use dynfit::NiwPrior;
use faer::{Col, Mat};
use golden::Value;
use lingauss::{LinGaussDynamics, TrajectorySamples};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub fn samples_from(v: &Value) -> TrajectorySamples {
    serde_json::from_value(v.clone()).expect("golden samples decode")
}

pub use golden::flat_mat;

pub fn flat_col(c: &Col<f64>) -> Vec<f64> {
    (0..c.nrows()).map(|i| c[i]).collect()
}

pub fn flat_fm(d: &LinGaussDynamics) -> Vec<f64> {
    (0..d.horizon()).flat_map(|t| flat_mat(d.fm(t))).collect()
}
pub fn flat_fv(d: &LinGaussDynamics) -> Vec<f64> {
    (0..d.horizon())
        .flat_map(|t| (0..d.dx()).map(move |i| d.fv(t)[i]))
        .collect()
}
pub fn flat_cov(d: &LinGaussDynamics) -> Vec<f64> {
    (0..d.horizon())
        .flat_map(|t| flat_mat(d.dyn_covar(t)))
        .collect()
}
pub fn flat_x0mu(d: &LinGaussDynamics) -> Vec<f64> {
    (0..d.dx()).map(|i| d.x0mu()[i]).collect()
}

/// Compares all five outputs of a dynamics fit with a golden object holding them.
#[track_caller]
pub fn assert_dynamics(what: &str, d: &LinGaussDynamics, g: &Value, rel: f64, abs: f64) {
    let tol = golden::Tol::Plain { rel, abs };
    golden::assert_fields(what, d, g, golden::DYNAMICS_KEYS, tol);
}

pub fn niw_from(v: &Value) -> NiwPrior {
    serde_json::from_value(v.clone()).expect("golden NIW prior decodes")
}

pub fn max_rel_diff(a: &LinGaussDynamics, b: &LinGaussDynamics) -> f64 {
    let pairs = [
        (flat_fm(a), flat_fm(b)),
        (flat_fv(a), flat_fv(b)),
        (flat_cov(a), flat_cov(b)),
        (flat_x0mu(a), flat_x0mu(b)),
        (flat_mat(a.x0sigma()), flat_mat(b.x0sigma())),
    ];
    let mut worst = 0.0_f64;
    for (x, y) in pairs {
        let scale = y.iter().fold(1e-300_f64, |m, v| m.max(v.abs()));
        for (p, q) in x.iter().zip(&y) {
            worst = worst.max((p - q).abs() / scale);
        }
    }
    worst
}

pub fn randn(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

pub fn randn_mat(rng: &mut ChaCha8Rng, r: usize, c: usize, s: f64) -> Mat<f64> {
    Mat::from_fn(r, c, |_, _| s * randn(rng))
}

/// A random time-varying linear-Gaussian system `x' = A x + B u + c + w`, `w ~ N(0, noise²I)`,
/// rolled out with random (independent Gaussian) actions from random `x0`.
pub struct System {
    pub A: Vec<Mat<f64>>,
    pub B: Vec<Mat<f64>>,
    pub c: Vec<Col<f64>>,
}

impl System {
    pub fn random(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> Self {
        let A = (0..t_len)
            .map(|_| {
                Mat::from_fn(
                    dx,
                    dx,
                    |i, j| if i == j { 1.0 } else { 0.0 } + 0.1 * randn(rng),
                )
            })
            .collect();
        let B = (0..t_len).map(|_| randn_mat(rng, dx, du, 0.3)).collect();
        let c = (0..t_len)
            .map(|_| Col::from_fn(dx, |_| 0.1 * randn(rng)))
            .collect();
        Self { A, B, c }
    }

    pub fn rollout(&self, rng: &mut ChaCha8Rng, n: usize, noise: f64) -> TrajectorySamples {
        let t_len = self.A.len();
        let (dx, du) = (self.A[0].nrows(), self.B[0].ncols());
        let mut X = Vec::new();
        let mut U = Vec::new();
        for _ in 0..n {
            let mut x = Mat::<f64>::zeros(t_len, dx);
            let mut u = Mat::<f64>::zeros(t_len, du);
            for j in 0..dx {
                x[(0, j)] = 0.5 + 0.3 * randn(rng);
            }
            for t in 0..t_len {
                for j in 0..du {
                    u[(t, j)] = randn(rng);
                }
                if t + 1 < t_len {
                    for i in 0..dx {
                        let mut v = self.c[t][i] + noise * randn(rng);
                        for j in 0..dx {
                            v += self.A[t][(i, j)] * x[(t, j)];
                        }
                        for j in 0..du {
                            v += self.B[t][(i, j)] * u[(t, j)];
                        }
                        x[(t + 1, i)] = v;
                    }
                }
            }
            X.push(x);
            U.push(u);
        }
        TrajectorySamples::new(X, U, None, None).expect("valid samples")
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// The same samples in another order.
pub fn permuted(s: &TrajectorySamples, perm: &[usize]) -> TrajectorySamples {
    let X = perm.iter().map(|&i| s.x(i).to_owned()).collect();
    let U = perm.iter().map(|&i| s.u(i).to_owned()).collect();
    TrajectorySamples::new(X, U, None, None).expect("valid samples")
}
