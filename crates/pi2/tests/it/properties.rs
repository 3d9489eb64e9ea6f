//! Properties of PI² on random inputs (`lingauss::strategies`, T 1–6, N 2–12, dX 1–4, dU 1–3,
//! fixed proptest seed): the softmax weights are a distribution whose KL to uniform lies in
//! `[0, ln N]`, falls with the temperature and ignores a constant cost offset; the dual's
//! temperature meets its KL bound exactly or sits at the lower bound; `pi2_update` meets the
//! bound at every step, reweights towards low cost, keeps `K` under the feedforward refit and
//! reduces to the plain sample moments at a huge temperature; and (a seeded Monte-Carlo
//! check) the weighted maximum-likelihood refit recovers the policy that drew the samples.

#![allow(non_snake_case)]

use crate::common::*;
use faer::Mat;
use lingauss::strategies::{matrix, policy, samples};
use lingauss::{LinGaussPolicy, TrajectorySamples};
use pi2::{
    softmax_weights, solve_temperature, ControlSource, CovarianceUpdate, Pi2Params, Refit,
    TemperatureRule,
};
use proptest::collection::vec;
use proptest::prelude::*;

fn cfg(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_214),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A policy, samples (with noise) and per-step costs in `[−scale, scale]`.
type Parts = (LinGaussPolicy, TrajectorySamples, Mat<f64>);

/// Random parts, T 1–6, dX 1–4, dU 1–3, N from `min_n(dU)` to 12, cost scale from `scales`.
fn parts(min_n: fn(usize) -> usize, scales: &'static [f64]) -> impl Strategy<Value = Parts> {
    (1..=6usize, 1..=4usize, 1..=3usize)
        .prop_flat_map(move |(t, dx, du)| {
            (
                Just((t, dx, du)),
                min_n(du)..=12usize,
                proptest::sample::select(scales),
            )
        })
        .prop_flat_map(|((t, dx, du), n, scale)| {
            (
                policy(t, dx, du),
                samples(n, t, dx, du),
                matrix(n, t, -1.0, 1.0).prop_map(move |c| {
                    Mat::from_fn(c.nrows(), c.ncols(), |i, j| scale * c[(i, j)])
                }),
            )
        })
}

fn any_source() -> impl Strategy<Value = ControlSource> {
    prop_oneof![Just(ControlSource::Sampled), Just(ControlSource::Replayed)]
}

/// `10^u` for `u` uniform in `[lo, hi]`.
fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo..=hi).prop_map(|u| 10f64.powf(u))
}

/// Cost-to-go vectors: N 2–12 entries in `[−1, 1]` times a scale of 1e-3 … 1e6.
fn cost_vector() -> impl Strategy<Value = Vec<f64>> {
    (
        (2..=12usize).prop_flat_map(|n| vec(-1.0..=1.0f64, n)),
        proptest::sample::select(&[1e-3, 1.0, 1e3, 1e6][..]),
    )
        .prop_map(|(v, s)| v.into_iter().map(|x| s * x).collect())
}

/// `KL(p(η) ‖ uniform)` computed here: log-weights `a_i − lse(a)` with `a_i = −(s_i − min)/η`,
/// `Σ p_i (log p_i + ln N)` with `0 log 0 = 0`.
fn kl_uniform(s: &[f64], eta: f64) -> f64 {
    let min = s.iter().copied().fold(f64::INFINITY, f64::min);
    let a: Vec<f64> = s.iter().map(|&x| -(x - min) / eta).collect();
    let lse = a.iter().map(|v| v.exp()).sum::<f64>().ln();
    let ln_n = (s.len() as f64).ln();
    a.iter()
        .map(|&v| {
            let lp = v - lse;
            let p = lp.exp();
            if p > 0.0 {
                p * (lp + ln_n)
            } else {
                0.0
            }
        })
        .sum()
}

/// The same KL without cancellation for near-uniform weights (large η): with the centred
/// log-weights `b_i = a_i − mean(a)`, `log(N p_i) = b_i − log1p(mean(expm1(b)))`. Valid while
/// `|b_i|` is moderate (no overflow of `expm1`).
fn kl_uniform_centred(s: &[f64], eta: f64) -> f64 {
    let n = s.len() as f64;
    let a: Vec<f64> = s.iter().map(|&x| -x / eta).collect();
    let abar = a.iter().sum::<f64>() / n;
    let b: Vec<f64> = a.iter().map(|&v| v - abar).collect();
    let l = (b.iter().map(|&v| v.exp_m1()).sum::<f64>() / n).ln_1p();
    b.iter()
        .map(|&v| {
            let lnp = v - l; // log(N p_i)
            lnp.exp() / n * lnp
        })
        .sum()
}

// ---------------------------------------------------------------------------------------------
// The softmax weights.
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(cfg(64))]

    /// Nonnegative, summing to 1, KL in `[0, ln N]` and equal to our own KL of the weights.
    #[test]
    fn softmax_weights_are_a_distribution(s in cost_vector(), eta in log_uniform(-4.0, 4.0)) {
        let n = s.len();
        let mut w = vec![0.0; n];
        let kl = softmax_weights(&s, eta, &mut w);
        prop_assert!(w.iter().all(|&p| p.is_finite() && p >= 0.0), "{w:?}");
        let sum: f64 = w.iter().sum();
        prop_assert!((sum - 1.0).abs() <= 1e-12, "Σ p = {sum}");
        let ln_n = (n as f64).ln();
        prop_assert!((0.0..=ln_n + 1e-12).contains(&kl), "KL {kl}, ln N {ln_n}");
        // Our KL from the returned weights themselves.
        let mine: f64 = w
            .iter()
            .map(|&p| if p > 0.0 { p * (n as f64 * p).ln() } else { 0.0 })
            .sum();
        prop_assert!((kl - mine.max(0.0)).abs() <= 1e-12, "KL {kl}, from the weights {mine}");
        prop_assert!((kl - kl_uniform(&s, eta)).abs() <= 1e-12);
        // The best sample has the largest weight.
        let best = (0..n).min_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
        prop_assert!(w.iter().all(|&p| p <= w[best]));
    }

    /// KL is non-increasing in η on a grid of 33 temperatures 1e-4 … 1e4 (tolerance: the KL's
    /// own rounding, ~1e-16·ln N, is far below 1e-12).
    #[test]
    fn softmax_kl_falls_with_the_temperature(s in cost_vector()) {
        let mut w = vec![0.0; s.len()];
        let kls: Vec<f64> = (0..=32)
            .map(|k| softmax_weights(&s, 10f64.powf(-4.0 + 0.25 * k as f64), &mut w))
            .collect();
        for k in 1..kls.len() {
            prop_assert!(kls[k] <= kls[k - 1] + 1e-12, "KL {:?}", kls);
        }
    }

    /// Adding a constant to every cost changes nothing. Tolerance: the shifted costs round
    /// (≤ 1.5e-14 for |s + c| ≤ 110), moving the exponents by ≤ 3e-14/η ≤ 3e-13 at η ≥ 0.1.
    #[test]
    fn softmax_ignores_a_constant_offset(
        s in (2..=12usize).prop_flat_map(|n| vec(0.0..=10.0f64, n)),
        c in -100.0..=100.0f64,
        eta in log_uniform(-1.0, 2.0),
    ) {
        let n = s.len();
        let shifted: Vec<f64> = s.iter().map(|&x| x + c).collect();
        let (mut w, mut ws) = (vec![0.0; n], vec![0.0; n]);
        let kl = softmax_weights(&s, eta, &mut w);
        let kls = softmax_weights(&shifted, eta, &mut ws);
        for i in 0..n {
            prop_assert!((w[i] - ws[i]).abs() <= 1e-12, "w {w:?} shifted {ws:?}");
        }
        prop_assert!((kl - kls).abs() <= 1e-12);
    }

    /// Exactly representable offsets (dyadic costs and shifts, so `s + c` and `(s + c) −
    /// (min + c)` are exact): bitwise identical weights at any temperature.
    #[test]
    fn softmax_ignores_an_exact_offset_bitwise(
        k in (2..=12usize).prop_flat_map(|n| vec(0..=4096i32, n)),
        c in -1_000_000..=1_000_000i32,
        eta in log_uniform(-4.0, 4.0),
    ) {
        let s: Vec<f64> = k.iter().map(|&v| v as f64 / 64.0).collect();
        let shifted: Vec<f64> = s.iter().map(|&x| x + c as f64).collect();
        let (mut w, mut ws) = (vec![0.0; s.len()], vec![0.0; s.len()]);
        let kl = softmax_weights(&s, eta, &mut w);
        let kls = softmax_weights(&shifted, eta, &mut ws);
        prop_assert_eq!(&w, &ws);
        prop_assert_eq!(kl.to_bits(), kls.to_bits());
    }
}

// ---------------------------------------------------------------------------------------------
// The dual's temperature.
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(cfg(64))]

    /// Off the bound the KL meets ε to 1e-9 relative (by its own and by our computation) and
    /// the bound is active (KL(η_min) > ε); on the bound η = η_min and KL ≤ ε.
    #[test]
    fn solved_temperature_meets_the_bound(
        s in cost_vector(),
        eps in log_uniform(-3.0, 0.5),
        min_t in log_uniform(-6.0, 0.0),
    ) {
        let mut scratch = vec![0.0; s.len()];
        let sol = solve_temperature(&s, eps, min_t, &mut scratch);
        prop_assert!(sol.eta.is_finite() && sol.kl.is_finite(), "{sol:?}");
        let kl_min = kl_uniform(&s, min_t);
        if sol.at_bound {
            prop_assert_eq!(sol.eta, min_t);
            prop_assert!(sol.kl <= eps, "{sol:?}, ε {eps}");
            prop_assert!(kl_min <= eps + 1e-12, "our KL(η_min) {kl_min}, ε {eps}");
        } else {
            prop_assert!(sol.eta >= min_t, "{sol:?} below η_min {min_t}");
            prop_assert!((sol.kl - eps).abs() <= 1e-9 * eps, "{sol:?}, ε {eps}");
            let mine = kl_uniform(&s, sol.eta);
            prop_assert!((mine - eps).abs() <= 1e-9 * eps, "our KL {mine}, ε {eps}");
            prop_assert!(kl_min > eps - 1e-12, "bound inactive: KL(η_min) {kl_min}, ε {eps}");
        }
        // The reported KL is that of the weights at the reported η.
        let again = softmax_weights(&s, sol.eta, &mut scratch);
        prop_assert!((again - sol.kl).abs() <= 1e-12 * (1.0 + eps));
    }
}

/// Small KL bounds: the returned η should still put the (accurately computed) KL at ε to
/// 1e-9 relative, as the docs' `|KL − ε| ≤ 1e-12 ε` stopping rule promises.
#[test]
/// Regression (fixed): softmax_weights evaluates KL as Σ p ln p + ln N, which cancels to an
/// absolute error ~1e-16·ln N; for ε ≲ 1e-7 the root misses ε by more than 1e-9·ε (ε = 1e-6:
/// 4e-10 relative, fine; 1e-8: 5e-8; 1e-10: 3e-6), the reported kl alike
fn solved_temperature_meets_small_bounds() {
    let mut r = rng(77);
    let mut worst = 0.0_f64;
    for _ in 0..20 {
        let n = 8;
        let s: Vec<f64> = (0..n).map(|_| uniform(&mut r, 0.0, 3.0)).collect();
        for eps in [1e-6, 1e-8, 1e-10] {
            let sol = solve_temperature(&s, eps, 1e-3, &mut vec![0.0; n]);
            assert!(!sol.at_bound);
            let kl = kl_uniform_centred(&s, sol.eta);
            worst = worst.max((kl - eps).abs() / eps);
        }
    }
    assert!(worst <= 1e-9, "worst relative KL error {worst:e}");
}

/// The centred KL used above agrees with the plain one where both are accurate.
#[test]
fn centred_kl_agrees_with_the_plain_kl() {
    let mut r = rng(78);
    for _ in 0..20 {
        let s: Vec<f64> = (0..6).map(|_| uniform(&mut r, 0.0, 3.0)).collect();
        for eta in [0.5, 3.0, 30.0] {
            let (a, b) = (kl_uniform(&s, eta), kl_uniform_centred(&s, eta));
            assert!((a - b).abs() <= 1e-13 + 1e-10 * a, "η {eta}: {a} vs {b}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// pi2_update.
// ---------------------------------------------------------------------------------------------

fn any_n(_du: usize) -> usize {
    2
}

fn n_above_du(du: usize) -> usize {
    du + 2
}

proptest! {
    #![proptest_config(cfg(48))]

    /// Per step: the weights' KL ≤ ε, and = ε (to 1e-6) when the dual's root is interior and the
    /// step needed no retry (a retry raises η and lowers the KL on purpose); η_returned is the
    /// dual's root of this step's cost-to-go, the weights are the softmax at η_used; with no
    /// retries at all η_returned = η_used everywhere.
    #[test]
    fn dual_update_meets_the_kl_bound_at_every_step(
        (policy, samples, costs) in parts(any_n, &[1e-2, 1.0, 1e3]),
        eps in log_uniform(-1.3, 0.4),
        controls in any_source(),
        ml in any::<bool>(),
    ) {
        let params = Pi2Params {
            temperature: TemperatureRule::Dual { kl_threshold: eps },
            controls,
            refit: if ml { Refit::WeightedMl { regularization: 1e-6 } } else { Refit::Feedforward },
            ..Pi2Params::default()
        };
        let up = update(&policy, &samples, &costs, &params).map_err(|e| {
            TestCaseError::fail(format!("{e:?}"))
        })?;
        let n = samples.len();
        let mut w = vec![0.0; n];
        for t in 0..policy.horizon() {
            let s = cost_to_go(costs.as_ref(), t);
            let kl = up.weights_kl[t];
            prop_assert!(kl <= eps + 1e-9, "t {t}: KL {kl} > ε {eps}");
            let root = solve_temperature(&s, eps, params.min_temperature, &mut w);
            prop_assert_eq!(up.eta_returned[t], root.eta, "t {}", t);
            prop_assert!(up.eta_used[t] >= up.eta_returned[t]);
            if up.eta_used[t] == up.eta_returned[t] && up.eta_used[t] != params.min_temperature {
                prop_assert!((kl - eps).abs() < 1e-6, "t {t}: KL {kl}, ε {eps}");
            }
            let kl_again = softmax_weights(&s, up.eta_used[t], &mut w);
            prop_assert_eq!(&up.weights[t], &w, "t {}", t);
            prop_assert_eq!(kl.to_bits(), kl_again.to_bits());
        }
        if up.n_retries == 0 {
            prop_assert_eq!(&up.eta_returned, &up.eta_used);
        }
    }

    /// PI² tilts the weights towards low cost: the weighted mean cost-to-go is at most the
    /// uniform mean, at every step (ε = 0.5).
    #[test]
    fn weighted_cost_to_go_is_at_most_the_uniform_mean(
        (policy, samples, costs) in parts(any_n, &[1e-2, 1.0, 1e3]),
        controls in any_source(),
    ) {
        let params = Pi2Params {
            temperature: TemperatureRule::Dual { kl_threshold: 0.5 },
            controls,
            ..Pi2Params::default()
        };
        let up = update(&policy, &samples, &costs, &params).map_err(|e| {
            TestCaseError::fail(format!("{e:?}"))
        })?;
        for t in 0..policy.horizon() {
            let s = cost_to_go(costs.as_ref(), t);
            let scale = s.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            let weighted: f64 = up.weights[t].iter().zip(&s).map(|(p, v)| p * v).sum();
            let uniform = s.iter().sum::<f64>() / s.len() as f64;
            prop_assert!(
                weighted <= uniform + 1e-12 * scale,
                "t {t}: weighted {weighted} > uniform {uniform}"
            );
        }
    }

    /// The feedforward refit keeps every gain bit for bit, whatever the temperature, damping
    /// and control source. (Damped covariance only: the WeightedMl one can be rank-deficient
    /// for N ≤ dU, which robustness.rs covers.)
    #[test]
    fn feedforward_refit_keeps_the_gains_bitwise(
        (policy, samples, costs) in parts(any_n, &[1.0]),
        eta in log_uniform(-2.0, 3.0),
        dual in any::<bool>(),
        controls in any_source(),
        damping in 0.5..4.0f64,
    ) {
        let t_len = policy.horizon();
        let params = Pi2Params {
            temperature: if dual {
                TemperatureRule::Dual { kl_threshold: 0.5 }
            } else {
                TemperatureRule::Fixed(vec![eta; t_len])
            },
            covariance: CovarianceUpdate::Damped { damping },
            controls,
            ..Pi2Params::default()
        };
        let up = update(&policy, &samples, &costs, &params).map_err(|e| {
            TestCaseError::fail(format!("{e:?}"))
        })?;
        for t in 0..t_len {
            let (a, b) = (up.policy.gain(t), policy.gain(t));
            for i in 0..policy.du() {
                for j in 0..policy.dx() {
                    prop_assert_eq!(a[(i, j)].to_bits(), b[(i, j)].to_bits());
                }
            }
        }
    }

    /// At η = 1e12 the weights are uniform (to ~1e-11: cost-to-go ≤ 6), so the feedforward
    /// refit gives the plain mean of the feedforward controls and the WeightedMl covariance
    /// their plain (ddof 0) covariance; the damped one scales the old Σ by
    /// `(tr(Σ_old⁻¹ C)/dU)^(1/damping)`. Needs N ≥ dU + 2 for a well-posed C.
    #[test]
    fn huge_temperature_gives_the_plain_sample_moments(
        (policy, samples, costs) in parts(n_above_du, &[1.0]),
        controls in any_source(),
        damped in any::<bool>(),
    ) {
        let (t_len, du) = (policy.horizon(), policy.du());
        let params = Pi2Params {
            temperature: TemperatureRule::Fixed(vec![1e12; t_len]),
            covariance: if damped {
                CovarianceUpdate::Damped { damping: 2.0 }
            } else {
                CovarianceUpdate::WeightedMl
            },
            controls,
            ..Pi2Params::default()
        };
        let up = update(&policy, &samples, &costs, &params).map_err(|e| {
            TestCaseError::fail(format!("{e:?}"))
        })?;
        prop_assert_eq!(up.n_retries, 0);
        let n = samples.len();
        for t in 0..t_len {
            for &p in &up.weights[t] {
                prop_assert!((p * n as f64 - 1.0).abs() <= 1e-10, "t {t}: weight {p}");
            }
            let (mean, c) = plain_moments(&samples, &policy, controls, t);
            for i in 0..du {
                let k = up.policy.offset(t)[i];
                prop_assert!((k - mean[i]).abs() <= 1e-9, "k[{t}][{i}] {k} vs {}", mean[i]);
            }
            let expect = if damped {
                let p = policy.precision(t);
                let mut tr = 0.0;
                for i in 0..du {
                    for j in 0..du {
                        tr += p[(i, j)] * c[(j, i)];
                    }
                }
                let m = (tr / du as f64).sqrt();
                Mat::from_fn(du, du, |i, j| m * policy.covar(t)[(i, j)])
            } else {
                c
            };
            for i in 0..du {
                for j in 0..du {
                    let (a, b) = (up.policy.covar(t)[(i, j)], expect[(i, j)]);
                    prop_assert!((a - b).abs() <= 1e-9, "Σ[{t}][{i},{j}] {a} vs {b}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Monte-Carlo: the weighted maximum-likelihood refit recovers the sampling policy.
// ---------------------------------------------------------------------------------------------

/// Inverse of a small SPD matrix by Gauss–Jordan (ours, not the crate's).
fn inverse(a: &Mat<f64>) -> Mat<f64> {
    let n = a.nrows();
    let mut m = Mat::from_fn(n, 2 * n, |i, j| {
        if j < n {
            a[(i, j)]
        } else if j - n == i {
            1.0
        } else {
            0.0
        }
    });
    for c in 0..n {
        let piv = (c..n)
            .max_by(|&x, &y| m[(x, c)].abs().total_cmp(&m[(y, c)].abs()))
            .unwrap();
        for j in 0..2 * n {
            let tmp = m[(c, j)];
            m[(c, j)] = m[(piv, j)];
            m[(piv, j)] = tmp;
        }
        let d = m[(c, c)];
        assert!(d.abs() > 1e-12, "singular");
        for j in 0..2 * n {
            m[(c, j)] /= d;
        }
        for r in 0..n {
            if r != c {
                let f = m[(r, c)];
                for j in 0..2 * n {
                    m[(r, j)] -= f * m[(c, j)];
                }
            }
        }
    }
    Mat::from_fn(n, n, |i, j| m[(i, n + j)])
}

/// N = 400 samples of a known TVLG policy (T 4, dX 3, dU 2) at states x ~ N(0, I); uniform
/// weights (η = 1e12), unridged WeightedMl refit, WeightedMl covariance. Checks:
/// * `[K k]` is our own least-squares fit of u on `[x; 1]` (1e-8: same estimator);
/// * it is within 4 standard errors of the truth, `SE(β_ij) = √(Σ_ii [A⁻¹]_jj / N)` with
///   `A = (1/N) Σ x̃x̃ᵀ` (the OLS sampling covariance `Σ_ii (X̃ᵀX̃)⁻¹`);
/// * every entry of Σ is within 4 sampling s.d. of the truth, `s.d.(Σ̂_ij) = √((Σ_ii Σ_jj +
///   Σ_ij²)/N)` (Wishart), after allowing for the ML bias `(dX + 1)/N · |Σ_ij|`;
/// * Σ is within 4 % (relative Frobenius) of the covariance of the noise that actually drew
///   the actions — the sensitive check of the refit itself.
///
/// Not used: "Σ within 15 % of the truth". At N = 400 the sampling s.d. of a variance is
/// √(2/N) ≈ 7 %, so 15 % per entry is only ~2.1 s.d. (over 40 other seeds the variance
/// z-scores have mean −0.2 and s.d. 0.95, as they should); this seed has an entry at 2.5 s.d.
/// (17.7 %) and a step at 15.7 % in relative Frobenius norm — the noise's own sample
/// covariance is that far off, not the refit.
#[test]
fn weighted_ml_refit_recovers_the_sampling_policy() {
    let (t_len, dx, du, n) = (4, 3, 2, 400);
    let mut r = rng(20_261_214);
    let truth = rand_policy(&mut r, t_len, dx, du);
    let samples = draw_samples(&mut r, &truth, n, true);
    let costs = rand_mat(&mut r, n, t_len, 0.0, 1.0);
    let params = Pi2Params {
        temperature: TemperatureRule::Fixed(vec![1e12; t_len]),
        covariance: CovarianceUpdate::WeightedMl,
        refit: Refit::WeightedMl {
            regularization: 0.0,
        },
        ..Pi2Params::default()
    };
    // The refit should not depend on the policy passed in: start from another one.
    let start = rand_policy(&mut r, t_len, dx, du);
    let up = update(&start, &samples, &costs, &params).expect("well-posed refit");
    assert_eq!(up.n_retries, 0);
    let m = dx + 1;
    let (mut worst_se, mut worst_sigma, mut worst_sigma_sd) = (0.0_f64, 0.0_f64, 0.0_f64);
    for t in 0..t_len {
        // A = (1/N) Σ x̃x̃ᵀ, B = (1/N) Σ u x̃ᵀ, β = B A⁻¹.
        let xt = |i: usize, j: usize| if j < dx { samples.x(i)[(t, j)] } else { 1.0 };
        let mut a = Mat::<f64>::zeros(m, m);
        let mut b = Mat::<f64>::zeros(du, m);
        for i in 0..n {
            for j in 0..m {
                for l in 0..m {
                    a[(j, l)] += xt(i, j) * xt(i, l) / n as f64;
                }
                for l in 0..du {
                    b[(l, j)] += samples.u(i)[(t, l)] * xt(i, j) / n as f64;
                }
            }
        }
        let ainv = inverse(&a);
        let beta = &b * &ainv;
        let sigma = truth.covar(t);
        for i in 0..du {
            for j in 0..m {
                let (got, want) = if j < dx {
                    (up.policy.gain(t)[(i, j)], truth.gain(t)[(i, j)])
                } else {
                    (up.policy.offset(t)[i], truth.offset(t)[i])
                };
                assert!(
                    (got - beta[(i, j)]).abs() <= 1e-8 * (1.0 + beta[(i, j)].abs()),
                    "t {t}: [K k][{i},{j}] = {got}, our least squares {}",
                    beta[(i, j)]
                );
                let se = (sigma[(i, i)] * ainv[(j, j)] / n as f64).sqrt();
                let z = (got - want).abs() / se;
                worst_se = worst_se.max(z);
                assert!(
                    z <= 4.0,
                    "t {t}: [K k][{i},{j}] = {got}, truth {want}, {z:.2} SE"
                );
            }
        }
        // Σ against the truth: every entry within 4 sampling s.d., after allowing for the ML
        // bias (dX + 1)/N · |Σ_ij|.
        for i in 0..du {
            for j in 0..du {
                let (got, want) = (up.policy.covar(t)[(i, j)], sigma[(i, j)]);
                let sd = ((sigma[(i, i)] * sigma[(j, j)] + want * want) / n as f64).sqrt();
                let bias = (m as f64 / n as f64) * want.abs();
                let z = ((got - want).abs() - bias).max(0.0) / sd;
                worst_sigma_sd = worst_sigma_sd.max(z);
                assert!(
                    z <= 4.0,
                    "t {t}: Σ[{i},{j}] = {got}, truth {want}, {z:.2} s.d."
                );
            }
        }
        // Σ against the oracle (1/N) Σ e eᵀ of the noise e = cholᵀ ε that drew the actions:
        // the ML residual covariance differs from it only by the projection of the noise on
        // the dX + 1 regressors, ~(dX + 1)/N ≈ 1 % of Σ; allow 4 % (relative Frobenius).
        let mut oracle = Mat::<f64>::zeros(du, du);
        for k in 0..n {
            let e: Vec<f64> = (0..du)
                .map(|i| {
                    (0..du)
                        .map(|j| truth.chol(t)[(j, i)] * samples.noise(k).unwrap()[(t, j)])
                        .sum()
                })
                .collect();
            for i in 0..du {
                for j in 0..du {
                    oracle[(i, j)] += e[i] * e[j] / n as f64;
                }
            }
        }
        let (mut diff2, mut norm2) = (0.0, 0.0);
        for i in 0..du {
            for j in 0..du {
                diff2 += (up.policy.covar(t)[(i, j)] - oracle[(i, j)]).powi(2);
                norm2 += sigma[(i, j)].powi(2);
            }
        }
        let rel = (diff2 / norm2).sqrt();
        worst_sigma = worst_sigma.max(rel);
        assert!(
            rel <= 0.04,
            "t {t}: Σ {:?} vs the noise's own {oracle:?}",
            up.policy.covar(t)
        );
    }
    // Printed for the record (`--nocapture`): how close to the limits this seed is.
    println!(
        "worst [K k] error {worst_se:.2} SE; worst Σ entry {worst_sigma_sd:.2} s.d.; worst Σ \
         against the noise's own covariance {worst_sigma:.4}"
    );
}
