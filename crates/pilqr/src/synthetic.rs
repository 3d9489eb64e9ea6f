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
//!
//! [`point_mass`] is the benchmark problem of the behaviour tests and the demo: a planar point
//! mass with a slowly rotating velocity coupling, and two costs — [`smooth_cost`] (quadratic
//! pull to a goal) and [`binary_region_cost`] (a goal region the quadratic model cannot see).

use cost::{
    CostAction, CostBinaryRegion, CostConfig, CostState, CostSum, Loss, Ramp, WeightedCost,
};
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

/// A planar point mass over `t_len` steps of `dt`: state `[p_x, p_y, v_x, v_y]`, action the
/// acceleration, `p' = p + dt v`, `v' = v + dt u` plus a velocity rotation of 0.02·sin(0.7 t);
/// process noise 1e-3 per coordinate, `x_0 ≈ 0` (standard deviation 0.01).
pub fn point_mass(t_len: usize, dt: f64) -> SyntheticSystem {
    let (dx, du) = (4, 2);
    let steps = t_len.saturating_sub(1);
    let A = (0..steps)
        .map(|t| {
            let wobble = 0.02 * (t as f64 * 0.7).sin();
            Mat::from_fn(dx, dx, |i, j| match (i, j) {
                (i, j) if i == j => 1.0,
                (0, 2) | (1, 3) => dt,
                (2, 3) => wobble,
                (3, 2) => -wobble,
                _ => 0.0,
            })
        })
        .collect();
    let B = (0..steps)
        .map(|_| Mat::from_fn(dx, du, |i, j| if i == j + 2 { dt } else { 0.0 }))
        .collect();
    SyntheticSystem {
        A,
        B,
        c: vec![Col::zeros(dx); steps],
        W_chol: vec![Mat::from_fn(dx, dx, |i, j| if i == j { 1e-3 } else { 0.0 }); steps],
        x0_mean: Col::zeros(dx),
        x0_std: Col::from_fn(dx, |_| 0.01),
    }
}

/// The point mass's initial controller: zero gains and offsets, action standard deviation
/// `std` per axis.
pub fn point_mass_initial_policy(t_len: usize, std: f64) -> Result<LinGaussPolicy> {
    Ok(LinGaussPolicy::new(
        vec![Mat::zeros(2, 4); t_len],
        vec![Col::zeros(2); t_len],
        vec![Mat::from_fn(2, 2, |i, j| if i == j { std * std } else { 0.0 }); t_len],
    )?)
}

fn position_cost(goal: [f64; 2], w: f64) -> CostConfig {
    CostConfig::State(CostState {
        indices: Some(vec![0, 1]),
        target: goal.to_vec(),
        wp: vec![w, w],
        ramp: Ramp::Constant,
        wp_final_multiplier: 1.0,
        loss: Loss::l1l2(0.0, 1.0, 1e-5),
    })
}

fn sum(terms: Vec<CostConfig>) -> CostConfig {
    CostConfig::Sum(CostSum {
        terms: terms
            .into_iter()
            .map(|cost| WeightedCost { weight: 1.0, cost })
            .collect(),
    })
}

/// `½‖p − (1, 0.5)‖² + ½·0.01‖u‖²` per step: smooth, what a quadratic model captures.
pub fn smooth_cost() -> CostConfig {
    sum(vec![
        position_cost([1.0, 0.5], 1.0),
        CostConfig::Action(CostAction { wu: vec![1e-2; 2] }),
    ])
}

/// A goal region of L1 radius 0.4 around `p = (1, 0)` costing 2 per step outside it (a step with
/// zero gradient), beside a weak quadratic pull towards `(1.4, 0)` past it and a small action
/// cost: the optimum stays in the region, which the quadratic model cannot see.
pub fn binary_region_cost() -> CostConfig {
    sum(vec![
        position_cost([1.4, 0.0], 0.1),
        CostConfig::BinaryRegion(CostBinaryRegion {
            indices: Some(vec![0, 1]),
            target: vec![1.0, 0.0],
            max_distance: 0.4,
            inside_cost: 0.0,
            outside_cost: 2.0,
        }),
        CostConfig::Action(CostAction { wu: vec![1e-3; 2] }),
    ])
}
