//! A synthetic time-varying linear-Gaussian system to run the algorithms on without a physics
//! engine (tests, benchmarks, examples):
//!
//! ```text
//! x_0 ~ N(x0_mean, diag(x0_std²)),   x_{t+1} = A_t x_t + B_t u_t + c_t + L_tᵀ w_t,   w_t ~ N(0, I),
//! u_t = K_t x_t + k_t + chol_tᵀ ε_t,  ε_t ~ N(0, I)  (stored with the sample),
//! ```
//!
//! with `L_t` the upper Cholesky factor of the process covariance `W_t`. Every draw comes from one
//! `ChaCha8Rng` seeded by the caller, sample after sample, so the same seed gives the same
//! samples.

use faer::{Col, Mat};
use lingauss::{LinGaussError, LinGaussPolicy, TrajectorySamples};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::Result;

/// The system (module docs). `A[T−1]`, `B[T−1]`, `c[T−1]`, `W[T−1]`: one transition per step
/// but the last.
#[derive(Clone, Debug)]
pub struct SyntheticSystem {
    /// `A_t` (`dX × dX`).
    pub A: Vec<Mat<f64>>,
    /// `B_t` (`dX × dU`).
    pub B: Vec<Mat<f64>>,
    /// `c_t` (`dX`).
    pub c: Vec<Col<f64>>,
    /// Upper Cholesky factors of the process covariances `W_t`.
    pub W_chol: Vec<Mat<f64>>,
    /// Mean of `x_0`.
    pub x0_mean: Col<f64>,
    /// Per-dimension standard deviation of `x_0`.
    pub x0_std: Col<f64>,
}

impl SyntheticSystem {
    /// Horizon `T` (number of states of a sample).
    pub fn horizon(&self) -> usize {
        self.A.len() + 1
    }

    /// `n` samples of `policy` (same `T`, `dX`, `dU`), stored noise included, from `seed`.
    pub fn rollout(
        &self,
        policy: &LinGaussPolicy,
        n: usize,
        seed: u64,
    ) -> Result<TrajectorySamples> {
        let t_len = self.horizon();
        let (dx, du) = (self.x0_mean.nrows(), policy.du());
        if (policy.horizon(), policy.dx()) != (t_len, dx) {
            return Err(LinGaussError::Shape {
                what: "policy (T, dX) against the synthetic system".to_owned(),
                expected: format!("{:?}", (t_len, dx)),
                found: format!("{:?}", (policy.horizon(), policy.dx())),
            }
            .into());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
        let (mut X, mut U, mut E) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n {
            let mut x = Mat::<f64>::zeros(t_len, dx);
            let mut u = Mat::<f64>::zeros(t_len, du);
            let mut e = Mat::<f64>::zeros(t_len, du);
            for j in 0..dx {
                x[(0, j)] = self.x0_mean[j] + self.x0_std[j] * normal();
            }
            for t in 0..t_len {
                for i in 0..du {
                    e[(t, i)] = normal();
                }
                let mut ut = Col::<f64>::zeros(du);
                policy.act_into(t, x.row(t).transpose(), e.row(t).transpose(), ut.as_mut());
                for i in 0..du {
                    u[(t, i)] = ut[i];
                }
                if t + 1 < t_len {
                    let w: Vec<f64> = (0..dx).map(|_| normal()).collect();
                    for i in 0..dx {
                        let mut s = self.c[t][i];
                        for j in 0..dx {
                            s += self.A[t][(i, j)] * x[(t, j)] + self.W_chol[t][(j, i)] * w[j];
                        }
                        for j in 0..du {
                            s += self.B[t][(i, j)] * ut[j];
                        }
                        x[(t + 1, i)] = s;
                    }
                }
            }
            X.push(x);
            U.push(u);
            E.push(e);
        }
        Ok(TrajectorySamples::new(X, U, Some(E), None)?)
    }
}
