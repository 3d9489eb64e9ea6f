//! Shared helpers of the pi2 integration tests: seeded random policies and sample sets drawn
//! from them, independent recomputations (cost-to-go, feedforward controls, plain means and
//! covariances — deliberately not the crate's) and finiteness checks of returned policies.
#![allow(dead_code, non_snake_case)]

use faer::{Mat, MatRef};
use lingauss::{LinGaussPolicy, TrajectorySamples};
use pi2::{ControlSource, Pi2Error, Pi2Params, Pi2Update};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// Not every test module uses every builder.
#[allow(unused_imports)]
pub use lingauss::strategies::seeded::{rand_col, rand_mat, rand_spd, uniform};
use rand_distr::StandardNormal;

/// The seeded generator of every non-proptest test.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A standard normal draw.
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A random policy: gains and offsets in `[−1, 1]`, `Σ_t = 0.5 A Aᵀ/dU + 0.2 I`.
pub fn rand_policy(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> LinGaussPolicy {
    let K = (0..t_len)
        .map(|_| rand_mat(rng, du, dx, -1.0, 1.0))
        .collect();
    let k = (0..t_len).map(|_| rand_col(rng, du, -1.0, 1.0)).collect();
    let S = (0..t_len)
        .map(|_| rand_spd(rng, du, 0.5 / du as f64, 0.2))
        .collect();
    LinGaussPolicy::new(K, k, S).expect("random SPD policy")
}

/// `N` samples drawn from `policy` at states `x ~ N(0, I)`: `u = K x + k + cholᵀ ε`, with the
/// noise stored (and no costs).
pub fn draw_samples(
    rng: &mut ChaCha8Rng,
    policy: &LinGaussPolicy,
    n: usize,
    with_noise: bool,
) -> TrajectorySamples {
    let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
    let mut X = Vec::with_capacity(n);
    let mut U = Vec::with_capacity(n);
    let mut E = Vec::with_capacity(n);
    for _ in 0..n {
        let mut x = Mat::zeros(t_len, dx);
        let mut u = Mat::zeros(t_len, du);
        let mut e = Mat::zeros(t_len, du);
        for t in 0..t_len {
            for j in 0..dx {
                x[(t, j)] = normal(rng);
            }
            for i in 0..du {
                e[(t, i)] = normal(rng);
            }
            let (K, k, c) = (policy.gain(t), policy.offset(t), policy.chol(t));
            for i in 0..du {
                let mut s = k[i];
                for j in 0..dx {
                    s += K[(i, j)] * x[(t, j)];
                }
                // (cholᵀ ε)_i = Σ_j chol[j, i] ε_j.
                for j in 0..du {
                    s += c[(j, i)] * e[(t, j)];
                }
                u[(t, i)] = s;
            }
        }
        X.push(x);
        U.push(u);
        E.push(e);
    }
    TrajectorySamples::new(X, U, with_noise.then_some(E), None).expect("finite samples")
}

/// The feedforward controls of sample `n` at step `t`, recomputed independently:
/// `u − K x` (sampled) or `k + cholᵀ ε` (replayed).
pub fn ff_control(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
    source: ControlSource,
    n: usize,
    t: usize,
) -> Vec<f64> {
    let (dx, du) = (policy.dx(), policy.du());
    match source {
        ControlSource::Sampled => (0..du)
            .map(|i| {
                let mut s = samples.u(n)[(t, i)];
                for j in 0..dx {
                    s -= policy.gain(t)[(i, j)] * samples.x(n)[(t, j)];
                }
                s
            })
            .collect(),
        ControlSource::Replayed => {
            let e = samples.noise(n).expect("stored noise");
            (0..du)
                .map(|i| {
                    let mut s = policy.offset(t)[i];
                    for j in 0..du {
                        s += policy.chol(t)[(j, i)] * e[(t, j)];
                    }
                    s
                })
                .collect()
        }
    }
}

/// Plain (uniform-weight) mean and ddof-0 covariance of the feedforward controls at step `t`.
pub fn plain_moments(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
    source: ControlSource,
    t: usize,
) -> (Vec<f64>, Mat<f64>) {
    let (n, du) = (samples.len(), policy.du());
    let f: Vec<Vec<f64>> = (0..n)
        .map(|i| ff_control(samples, policy, source, i, t))
        .collect();
    let mut mean = vec![0.0; du];
    for fi in &f {
        for i in 0..du {
            mean[i] += fi[i] / n as f64;
        }
    }
    let mut c = Mat::zeros(du, du);
    for fi in &f {
        for i in 0..du {
            for j in 0..du {
                c[(i, j)] += (fi[i] - mean[i]) * (fi[j] - mean[j]) / n as f64;
            }
        }
    }
    (mean, c)
}

/// Cost-to-go `S_i = Σ_{t' ≥ t} c_{i t'}`.
pub fn cost_to_go(costs: MatRef<'_, f64>, t: usize) -> Vec<f64> {
    (0..costs.nrows())
        .map(|n| (t..costs.ncols()).map(|u| costs[(n, u)]).sum())
        .collect()
}

/// Whether every entry is finite.
pub fn all_finite(a: MatRef<'_, f64>) -> bool {
    (0..a.ncols()).all(|j| (0..a.nrows()).all(|i| a[(i, j)].is_finite()))
}

/// Panics unless every `K`, `k`, `Σ`, factor and precision entry of `policy` is finite and the
/// covariance has a positive diagonal.
pub fn assert_policy_finite(what: &str, policy: &LinGaussPolicy) {
    for t in 0..policy.horizon() {
        assert!(all_finite(policy.gain(t)), "{what}: K[{t}] not finite");
        assert!(
            policy.offset(t).iter().all(|v| v.is_finite()),
            "{what}: k[{t}] not finite"
        );
        assert!(all_finite(policy.covar(t)), "{what}: Σ[{t}] not finite");
        assert!(all_finite(policy.chol(t)), "{what}: chol[{t}] not finite");
        assert!(
            all_finite(policy.precision(t)),
            "{what}: precision[{t}] not finite"
        );
        for i in 0..policy.du() {
            assert!(policy.covar(t)[(i, i)] > 0.0, "{what}: Σ[{t}] diagonal ≤ 0");
        }
    }
}

/// Panics unless the diagnostics of an update are finite and the weights are distributions.
pub fn assert_update_sane(what: &str, up: &Pi2Update, n: usize) {
    assert_policy_finite(what, &up.policy);
    let t_len = up.policy.horizon();
    assert_eq!(up.weights.len(), t_len, "{what}: weights per step");
    assert_eq!(up.weights_kl.len(), t_len, "{what}: KL per step");
    assert_eq!(up.eta_used.len(), t_len, "{what}: η per step");
    assert_eq!(up.eta_returned.len(), t_len, "{what}: returned η per step");
    for t in 0..t_len {
        let w = &up.weights[t];
        assert_eq!(w.len(), n, "{what}: weights[{t}] length");
        assert!(
            w.iter().all(|p| p.is_finite() && *p >= 0.0),
            "{what}: weights[{t}] = {w:?}"
        );
        let sum: f64 = w.iter().sum();
        assert!((sum - 1.0).abs() <= 1e-12, "{what}: Σ weights[{t}] = {sum}");
        assert!(
            up.weights_kl[t].is_finite() && up.weights_kl[t] >= 0.0,
            "{what}: KL[{t}] = {}",
            up.weights_kl[t]
        );
        assert!(
            up.eta_used[t].is_finite() && up.eta_used[t] > 0.0,
            "{what}: η_used[{t}] = {}",
            up.eta_used[t]
        );
        assert!(
            up.eta_returned[t].is_finite(),
            "{what}: η_returned[{t}] = {}",
            up.eta_returned[t]
        );
    }
}

/// `pi2::pi2_update`, checking every `Ok` for finiteness and sane diagnostics.
pub fn update(
    policy: &LinGaussPolicy,
    samples: &TrajectorySamples,
    costs: &Mat<f64>,
    params: &Pi2Params,
) -> Result<Pi2Update, Pi2Error> {
    let r = pi2::pi2_update(policy, samples, costs.as_ref(), params);
    if let Ok(up) = &r {
        assert_update_sane("pi2 update", up, samples.len());
    }
    r
}
