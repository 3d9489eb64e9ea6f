//! Crafted inputs for `pi2_update`: every call returns a typed result and never panics, and
//! every `Ok` policy is finite throughout (`K`, `k`, `Σ`, its factor and precision; checked by
//! `common::update`). Too few samples, non-finite and mis-shaped costs, mismatched samples,
//! missing noise, invalid settings, all-equal and huge costs, collapsing weights and the retry
//! rules, rank-deficient covariances (N ≤ dU) and refits (N < dX + 1).
//!
//! The tests marked "Regression (fixed)" document bugs they found, since fixed; they failed on
//! the code before the fix.

#![allow(non_snake_case)]

use crate::common::*;
use faer::{Col, Mat};
use lingauss::{LinGaussError, LinGaussPolicy, TrajectorySamples};
use pi2::{
    ControlSource, CovarianceUpdate, Pi2Error, Pi2Params, Pi2Update, Refit, RetryRule,
    TemperatureRule,
};

/// `(seed, T, N, dX, dU)` for the generic problems.
const SHAPES: [(u64, usize, usize, usize, usize); 4] = [
    (1, 4, 8, 3, 2),
    (2, 1, 2, 1, 1),
    (3, 6, 5, 2, 3),
    (4, 3, 12, 4, 1),
];

/// A random policy, `N` samples drawn from it (with noise) and per-step costs in `[0, 1]`.
fn problem(
    seed: u64,
    t_len: usize,
    n: usize,
    dx: usize,
    du: usize,
) -> (LinGaussPolicy, TrajectorySamples, Mat<f64>) {
    let mut r = rng(seed);
    let policy = rand_policy(&mut r, t_len, dx, du);
    let samples = draw_samples(&mut r, &policy, n, true);
    let costs = rand_mat(&mut r, n, t_len, 0.0, 1.0);
    (policy, samples, costs)
}

/// Per-step costs `c_{it} = gap · i / T`: sample 0 is the unique best at every step, the
/// cost-to-go gaps between neighbours are `gap (T − t)/T`.
fn ranked_costs(n: usize, t_len: usize, gap: f64) -> Mat<f64> {
    Mat::from_fn(n, t_len, |i, _| gap * i as f64 / t_len as f64)
}

fn fixed(eta: f64, t_len: usize) -> TemperatureRule {
    TemperatureRule::Fixed(vec![eta; t_len])
}

/// Every parameter combination worth trying on a valid problem of horizon `t_len`.
fn param_grid(t_len: usize) -> Vec<Pi2Params> {
    let mut out = Vec::new();
    for temperature in [
        TemperatureRule::Dual { kl_threshold: 1.0 },
        TemperatureRule::Dual { kl_threshold: 0.05 },
        fixed(0.3, t_len),
    ] {
        for covariance in [
            CovarianceUpdate::Damped { damping: 2.0 },
            CovarianceUpdate::WeightedMl,
        ] {
            for controls in [ControlSource::Sampled, ControlSource::Replayed] {
                for refit in [
                    Refit::Feedforward,
                    Refit::WeightedMl {
                        regularization: 1e-6,
                    },
                ] {
                    out.push(Pi2Params {
                        temperature: temperature.clone(),
                        covariance,
                        controls,
                        refit,
                        ..Pi2Params::default()
                    });
                }
            }
        }
    }
    out
}

/// Whether the weighted covariance `C` is rank-deficient for every choice of weights: the
/// feedforward controls of N samples span at most N − 1 directions around their mean, the
/// residuals of a fit on `[x; 1]` at most N − dX − 1.
fn rank_deficient(n: usize, dx: usize, du: usize, params: &Pi2Params) -> bool {
    let dof = match params.refit {
        Refit::Feedforward => n - 1,
        Refit::WeightedMl { .. } => n.saturating_sub(dx + 1),
    };
    params.covariance == CovarianceUpdate::WeightedMl && dof < du
}

fn is_input(r: &Result<Pi2Update, Pi2Error>) -> bool {
    matches!(r, Err(Pi2Error::Input(_)))
}

fn brief(r: &Result<Pi2Update, Pi2Error>) -> String {
    match r {
        Ok(u) => format!("Ok (retries {})", u.n_retries),
        Err(e) => format!("Err({e:?})"),
    }
}

/// Whether a symmetric matrix is positive definite with a condition number below `max_cond`,
/// by our own Cholesky (pivot ratio test).
fn well_conditioned_pd(s: faer::MatRef<'_, f64>, max_cond: f64) -> bool {
    let n = s.nrows();
    let mut l = Mat::<f64>::zeros(n, n);
    let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
    for j in 0..n {
        let mut d = s[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        lo = lo.min(d);
        hi = hi.max(d);
        l[(j, j)] = d.sqrt();
        for i in j + 1..n {
            let mut v = s[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / l[(j, j)];
        }
    }
    hi / lo < max_cond
}

// ---------------------------------------------------------------------------------------------
// Invalid input: typed errors.
// ---------------------------------------------------------------------------------------------

#[test]
fn one_sample_is_too_few_and_zero_samples_cannot_be_built() {
    for &(seed, t_len, _, dx, du) in &SHAPES {
        let (policy, samples, _) = problem(seed, t_len, 1, dx, du);
        let costs = Mat::from_fn(1, t_len, |_, t| t as f64);
        for params in param_grid(t_len) {
            let r = update(&policy, &samples, &costs, &params);
            assert!(
                matches!(r, Err(Pi2Error::TooFewSamples { n: 1 })),
                "T {t_len}: {}",
                brief(&r)
            );
        }
    }
    // N = 0 is rejected by the sample set itself: pi2_update can never see it.
    let empty = TrajectorySamples::new(Vec::new(), Vec::new(), None, None);
    assert!(matches!(empty, Err(LinGaussError::Invalid { .. })));
    let empty = TrajectorySamples::new(vec![Mat::zeros(0, 2)], vec![Mat::zeros(0, 1)], None, None);
    assert!(empty.is_err(), "zero time steps");
}

#[test]
fn non_finite_costs_are_input_errors() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, samples, costs) = problem(seed, t_len, n, dx, du);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for (i, t) in [(0, 0), (n - 1, t_len - 1), (n / 2, t_len / 2)] {
                let mut c = costs.clone();
                c[(i, t)] = bad;
                for params in param_grid(t_len) {
                    let r = update(&policy, &samples, &c, &params);
                    assert!(
                        matches!(r, Err(Pi2Error::Input(LinGaussError::NonFinite { .. }))),
                        "{bad} at [{i}, {t}]: {}",
                        brief(&r)
                    );
                }
            }
        }
    }
}

#[test]
fn costs_of_the_wrong_shape_are_input_errors() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, samples, _) = problem(seed, t_len, n, dx, du);
        let mut shapes = vec![(n + 1, t_len), (n - 1, t_len), (n, t_len + 1), (0, 0)];
        if t_len > 1 {
            shapes.push((n, t_len - 1));
        }
        if n != t_len {
            shapes.push((t_len, n)); // transposed
        }
        for (r, c) in shapes {
            let costs = Mat::from_fn(r, c, |i, j| (i + j) as f64);
            let res = update(&policy, &samples, &costs, &Pi2Params::default());
            assert!(
                matches!(res, Err(Pi2Error::Input(LinGaussError::Shape { .. }))),
                "costs {r}×{c} for N {n}, T {t_len}: {}",
                brief(&res)
            );
        }
    }
}

#[test]
fn samples_of_another_shape_than_the_policy_are_input_errors() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, _, costs) = problem(seed, t_len, n, dx, du);
        let mut r = rng(seed + 100);
        let mut others = vec![
            (t_len + 1, dx, du),
            (t_len, dx + 1, du),
            (t_len, dx, du + 1),
        ];
        if t_len > 1 {
            others.push((t_len - 1, dx, du));
        }
        if dx > 1 {
            others.push((t_len, dx - 1, du));
        }
        if du > 1 {
            others.push((t_len, dx, du - 1));
        }
        for (t2, dx2, du2) in others {
            let other = rand_policy(&mut r, t2, dx2, du2);
            let samples = draw_samples(&mut r, &other, n, true);
            // Costs shaped for the samples, so that only the policy mismatch is wrong.
            let c = Mat::from_fn(n, t2, |i, t| costs[(i, t.min(t_len - 1))]);
            for params in param_grid(t_len) {
                let res = update(&policy, &samples, &c, &params);
                assert!(
                    is_input(&res),
                    "samples (T {t2}, dX {dx2}, dU {du2}) for policy (T {t_len}, dX {dx}, \
                     dU {du}): {}",
                    brief(&res)
                );
            }
        }
    }
}

#[test]
fn replayed_controls_need_stored_noise() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let mut r = rng(seed);
        let policy = rand_policy(&mut r, t_len, dx, du);
        let without = draw_samples(&mut r, &policy, n, false);
        let with = draw_samples(&mut r, &policy, n, true);
        let costs = rand_mat(&mut r, n, t_len, 0.0, 1.0);
        let params = Pi2Params {
            controls: ControlSource::Replayed,
            ..Pi2Params::default()
        };
        let res = update(&policy, &without, &costs, &params);
        assert!(
            matches!(res, Err(Pi2Error::Input(LinGaussError::Invalid { .. }))),
            "{}",
            brief(&res)
        );
        // The control group: with noise, or with sampled controls, it works.
        assert!(update(&policy, &with, &costs, &params).is_ok());
        assert!(update(&policy, &without, &costs, &Pi2Params::default()).is_ok());
    }
}

#[test]
fn invalid_settings_are_input_errors() {
    let (seed, t_len, n, dx, du) = SHAPES[0];
    let (policy, samples, costs) = problem(seed, t_len, n, dx, du);
    let base = Pi2Params::default;
    assert!(
        update(&policy, &samples, &costs, &base()).is_ok(),
        "baseline"
    );
    let bad_reals = [0.0, -1.0, -0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut cases: Vec<(String, Pi2Params)> = Vec::new();
    for &v in &bad_reals {
        cases.push((
            format!("kl_threshold {v}"),
            Pi2Params {
                temperature: TemperatureRule::Dual { kl_threshold: v },
                ..base()
            },
        ));
        cases.push((
            format!("min_temperature {v}"),
            Pi2Params {
                min_temperature: v,
                ..base()
            },
        ));
        cases.push((
            format!("damping {v}"),
            Pi2Params {
                covariance: CovarianceUpdate::Damped { damping: v },
                ..base()
            },
        ));
        cases.push((format!("del0 {v}"), Pi2Params { del0: v, ..base() }));
        for t in [0, t_len - 1] {
            let mut eta = vec![0.5; t_len];
            eta[t] = v;
            cases.push((
                format!("fixed η[{t}] {v}"),
                Pi2Params {
                    temperature: TemperatureRule::Fixed(eta),
                    ..base()
                },
            ));
        }
    }
    // min_temperature is checked even when the temperature is fixed.
    cases.push((
        "min_temperature 0 with fixed η".into(),
        Pi2Params {
            temperature: fixed(0.5, t_len),
            min_temperature: 0.0,
            ..base()
        },
    ));
    for len in [0, t_len - 1, t_len + 1] {
        cases.push((
            format!("fixed η of length {len}"),
            Pi2Params {
                temperature: fixed(0.5, len),
                ..base()
            },
        ));
    }
    for v in [-1e-12, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        cases.push((
            format!("regularization {v}"),
            Pi2Params {
                refit: Refit::WeightedMl { regularization: v },
                ..base()
            },
        ));
    }
    for (what, params) in cases {
        let r = update(&policy, &samples, &costs, &params);
        assert!(
            matches!(r, Err(Pi2Error::Input(LinGaussError::Invalid { .. })))
                || matches!(r, Err(Pi2Error::Input(LinGaussError::Shape { .. }))),
            "{what}: {}",
            brief(&r)
        );
    }
    // Zero regularization and zero retries are valid.
    for params in [
        Pi2Params {
            refit: Refit::WeightedMl {
                regularization: 0.0,
            },
            ..base()
        },
        Pi2Params {
            max_retries: 0,
            ..base()
        },
    ] {
        let r = update(&policy, &samples, &costs, &params);
        assert!(r.is_ok(), "{params:?}: {}", brief(&r));
    }
}

// ---------------------------------------------------------------------------------------------
// Degenerate but valid input.
// ---------------------------------------------------------------------------------------------

#[test]
fn all_equal_costs_give_uniform_weights_and_the_plain_mean() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, samples, _) = problem(seed, t_len, n, dx, du);
        for level in [0.0, -3.5, 1e6] {
            let costs = Mat::from_fn(n, t_len, |_, _| level);
            for params in param_grid(t_len) {
                let what = format!("N {n}, T {t_len}, costs {level}, {params:?}");
                let r = update(&policy, &samples, &costs, &params);
                if rank_deficient(n, dx, du, &params) {
                    // C has rank < dU whatever the weights: covered below.
                    continue;
                }
                let up = r.unwrap_or_else(|e| panic!("{what}: {e:?}"));
                assert_eq!(up.n_retries, 0, "{what}");
                for t in 0..t_len {
                    for (i, &p) in up.weights[t].iter().enumerate() {
                        assert!(
                            (p - 1.0 / n as f64).abs() <= 1e-12,
                            "{what}: weights[{t}][{i}] = {p}"
                        );
                    }
                    assert!(
                        up.weights_kl[t].abs() <= 1e-12,
                        "{what}: KL {}",
                        up.weights_kl[t]
                    );
                    match &params.temperature {
                        TemperatureRule::Dual { .. } => {
                            assert_eq!(up.eta_used[t], params.min_temperature, "{what}");
                            assert_eq!(up.eta_returned[t], params.min_temperature, "{what}");
                        }
                        TemperatureRule::Fixed(eta) => {
                            assert_eq!(up.eta_used[t], eta[t], "{what}");
                            assert_eq!(up.eta_returned[t], 0.0, "{what}");
                        }
                    }
                    if params.refit != Refit::Feedforward {
                        continue;
                    }
                    let (mean, c) = plain_moments(&samples, &policy, params.controls, t);
                    for i in 0..du {
                        let k = up.policy.offset(t)[i];
                        assert!(
                            (k - mean[i]).abs() <= 1e-12 * (1.0 + mean[i].abs()),
                            "{what}: k[{t}][{i}] = {k}, plain mean {}",
                            mean[i]
                        );
                    }
                    // The new covariance: C itself, or the damped scaling of the old one.
                    let expect = match params.covariance {
                        CovarianceUpdate::WeightedMl => c,
                        CovarianceUpdate::Damped { damping } => {
                            let p = policy.precision(t);
                            let mut tr = 0.0;
                            for i in 0..du {
                                for j in 0..du {
                                    tr += p[(i, j)] * c[(j, i)];
                                }
                            }
                            let m = (tr / du as f64).powf(1.0 / damping);
                            Mat::from_fn(du, du, |i, j| m * policy.covar(t)[(i, j)])
                        }
                    };
                    for i in 0..du {
                        for j in 0..du {
                            let (a, b) = (up.policy.covar(t)[(i, j)], expect[(i, j)]);
                            assert!(
                                (a - b).abs() <= 1e-10 * (1.0 + b.abs()),
                                "{what}: Σ[{t}][{i},{j}] = {a}, expected {b}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn huge_costs_neither_overflow_nor_give_nan() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, samples, _) = problem(seed, t_len, n, dx, du);
        let mut r = rng(seed + 7);
        // Magnitude 1e6, spread 1e6: cost-to-go up to ~1.2e7, gaps ~1e5 ≫ η = 1e-3.
        let costs = rand_mat(&mut r, n, t_len, 1e6, 2e6);
        for refit in [
            Refit::Feedforward,
            Refit::WeightedMl {
                regularization: 1e-6,
            },
        ] {
            for temperature in [
                TemperatureRule::Dual { kl_threshold: 0.5 },
                TemperatureRule::Dual { kl_threshold: 1.0 },
                fixed(1e-3, t_len),
            ] {
                let params = Pi2Params {
                    temperature: temperature.clone(),
                    min_temperature: 1e-3,
                    refit,
                    ..Pi2Params::default()
                };
                let what = format!("N {n}, T {t_len}, {params:?}");
                let up = update(&policy, &samples, &costs, &params)
                    .unwrap_or_else(|e| panic!("{what}: {e:?}"));
                for t in 0..t_len {
                    let s = cost_to_go(costs.as_ref(), t);
                    let best = (0..n).min_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
                    let w = &up.weights[t];
                    let wmax = w.iter().copied().fold(0.0, f64::max);
                    assert_eq!(w[best], wmax, "{what}: the best sample has the top weight");
                    match &temperature {
                        TemperatureRule::Fixed(_) => {
                            // η (raised by at most the retries) ≪ the gaps: all weight on the best.
                            assert!(w[best] >= 1.0 - 1e-12, "{what}: w_best[{t}] = {}", w[best]);
                        }
                        TemperatureRule::Dual { kl_threshold } => {
                            assert!(up.weights_kl[t] <= kl_threshold + 1e-9, "{what}");
                            // Interior dual root and no retry at this step: KL = ε.
                            if up.eta_returned[t] > params.min_temperature
                                && up.eta_used[t] == up.eta_returned[t]
                            {
                                assert!(
                                    (up.weights_kl[t] - kl_threshold).abs() <= 1e-6,
                                    "{what}: KL[{t}] = {}",
                                    up.weights_kl[t]
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn extreme_but_valid_settings_are_handled() {
    let (seed, t_len, n, dx, du) = SHAPES[0];
    let (policy, samples, costs) = problem(seed, t_len, n, dx, du);
    let base = Pi2Params::default;
    let cases = [
        Pi2Params {
            temperature: fixed(1e-300, t_len),
            ..base()
        },
        Pi2Params {
            temperature: fixed(1e300, t_len),
            ..base()
        },
        Pi2Params {
            temperature: fixed(f64::MAX, t_len),
            ..base()
        },
        Pi2Params {
            temperature: TemperatureRule::Dual {
                kl_threshold: 1e-300,
            },
            ..base()
        },
        Pi2Params {
            temperature: TemperatureRule::Dual {
                kl_threshold: 1e300,
            },
            min_temperature: 1e-300,
            ..base()
        },
        Pi2Params {
            min_temperature: 1e300,
            ..base()
        },
        Pi2Params {
            covariance: CovarianceUpdate::Damped { damping: 1e300 },
            ..base()
        },
        Pi2Params {
            del0: 1e300,
            ..base()
        },
    ];
    for params in cases {
        let r = update(&policy, &samples, &costs, &params);
        // Ok (finite, checked by `update`) or a singular covariance; never bad input.
        assert!(
            r.is_ok() || matches!(r, Err(Pi2Error::SingularCovariance { .. })),
            "{params:?}: {}",
            brief(&r)
        );
    }
}

/// A tiny damping exponent makes the damped multiplier `(tr(Σ_old⁻¹C)/dU)^(1/damping)`
/// underflow (or overflow): for damping 1e-3 and a ratio of ~0.5, `0.5^1000 ≈ 1e-301`, a Σ the
/// PD test accepts but whose inverse overflows. Expected: Ok or SingularCovariance (or an
/// Err(Input) naming the *damping* if such values are to be rejected up front); observed:
/// Err(Input(Invalid "policy.pol_covar[0]: numerically singular: its inverse is not finite")).
#[test]
/// Regression (fixed): same root cause as subnormal_weighted_covariance_is_not_an_input_error — a
/// damped Σ of ~1e-301 passes pi2's PD test, then LinGaussPolicy::new rejects it
fn tiny_damping_exponent_is_not_an_opaque_input_error() {
    let (seed, t_len, n, dx, du) = SHAPES[0];
    let (policy, samples, costs) = problem(seed, t_len, n, dx, du);
    let params = Pi2Params {
        covariance: CovarianceUpdate::Damped { damping: 1e-3 },
        ..Pi2Params::default()
    };
    let r = update(&policy, &samples, &costs, &params);
    let names_damping = matches!(&r, Err(Pi2Error::Input(LinGaussError::Invalid { what, .. }))
        if what.contains("damping"));
    assert!(
        r.is_ok() || matches!(r, Err(Pi2Error::SingularCovariance { .. })) || names_damping,
        "{}",
        brief(&r)
    );
}

// ---------------------------------------------------------------------------------------------
// Collapsing weights and the singular-covariance retries.
// ---------------------------------------------------------------------------------------------

/// With a fixed η = 1e-8 and cost-to-go gaps ≥ 3e-4 every weight but the best is exp(−3e4) = 0:
/// C = 0 exactly. One retry (η = 1e-8 + del0 = 1.0001e-4) gives the runner-up exp(−gap/η) ≥
/// exp(−10) and the next exp(−20): a proper (if elongated) covariance, so one retry per step.
#[test]
fn collapsed_weights_are_retried_at_a_higher_temperature() {
    for du in 1..=3 {
        let (t_len, n, dx) = (3, 6, 2);
        let (policy, samples, _) = problem(40 + du as u64, t_len, n, dx, du);
        let costs = ranked_costs(n, t_len, 1e-3);
        for covariance in [
            CovarianceUpdate::WeightedMl,
            CovarianceUpdate::Damped { damping: 2.0 },
        ] {
            let params = Pi2Params {
                temperature: fixed(1e-8, t_len),
                covariance,
                ..Pi2Params::default()
            };
            let what = format!("dU {du}, {covariance:?}");
            let up = update(&policy, &samples, &costs, &params)
                .unwrap_or_else(|e| panic!("{what}: {e:?}"));
            assert_eq!(up.n_retries, t_len, "{what}: one retry per step");
            for t in 0..t_len {
                assert_eq!(up.eta_used[t], 1e-8 + params.del0, "{what}: η_used[{t}]");
                assert_eq!(up.eta_returned[t], 0.0, "{what}: fixed η reports 0");
                assert!(
                    up.weights[t][0] > 0.9,
                    "{what}: w[{t}] = {:?}",
                    up.weights[t]
                );
                assert!(up.weights[t][1] > 0.0, "{what}: the runner-up has weight");
                assert!(
                    well_conditioned_pd(up.policy.covar(t), 1e12),
                    "{what}: Σ[{t}] = {:?}",
                    up.policy.covar(t)
                );
            }
            // No retries allowed: the collapse is reported at the first step, at the given η.
            let params = Pi2Params {
                max_retries: 0,
                ..params
            };
            let r = update(&policy, &samples, &costs, &params);
            assert!(
                matches!(
                    r,
                    Err(Pi2Error::SingularCovariance { t: 0, eta, retries: 0 }) if eta == 1e-8
                ),
                "{what}: {}",
                brief(&r)
            );
            // Too few retries to reach a useful temperature: typed error after exactly that many.
            let params = Pi2Params {
                temperature: fixed(1e-12, t_len),
                del0: 1e-12,
                max_retries: 3,
                ..params
            };
            let r = update(&policy, &samples, &costs, &params);
            assert!(
                matches!(r, Err(Pi2Error::SingularCovariance { t: 0, retries: 3, eta })
                    if (eta - 8e-12).abs() < 1e-24),
                "{what}: {}",
                brief(&r)
            );
        }
    }
}

/// The dual with ε ≥ log N sits at η_min = 1e-12, where the weights collapse (C = 0, and the
/// damped Σ = 0). The reference's rule re-solves the dual on every retry and loses the
/// increment: the same η every time, a typed error after `max_retries`. Keeping the increment
/// reaches a usable temperature after one retry.
#[test]
fn the_reference_retry_rule_loses_the_increment_in_dual_mode() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        let (policy, samples, _) = problem(seed, t_len, n, dx, du);
        let costs = ranked_costs(n, t_len, 1e-3);
        let eps = (n as f64).ln() + 0.5;
        for max_retries in [0, 1, 7, 50] {
            let reference = Pi2Params {
                temperature: TemperatureRule::Dual { kl_threshold: eps },
                min_temperature: 1e-12,
                retry: RetryRule::Reference,
                max_retries,
                ..Pi2Params::default()
            };
            let r = update(&policy, &samples, &costs, &reference);
            assert!(
                matches!(r, Err(Pi2Error::SingularCovariance { t: 0, eta, retries })
                    if eta == 1e-12 && retries == max_retries),
                "N {n}, max_retries {max_retries}: {}",
                brief(&r)
            );
            let keep = Pi2Params {
                retry: RetryRule::Keep,
                ..reference.clone()
            };
            let r = update(&policy, &samples, &costs, &keep);
            if max_retries == 0 {
                assert!(
                    matches!(
                        r,
                        Err(Pi2Error::SingularCovariance {
                            t: 0,
                            retries: 0,
                            ..
                        })
                    ),
                    "{}",
                    brief(&r)
                );
                continue;
            }
            let up = r.unwrap_or_else(|e| panic!("N {n}, Keep: {e:?}"));
            assert_eq!(up.n_retries, t_len, "N {n}: one retry per step");
            for t in 0..t_len {
                assert_eq!(up.eta_returned[t], 1e-12, "the dual's own η");
                assert_eq!(up.eta_used[t], 1e-12 + keep.del0, "η after one retry");
                assert!(up.weights_kl[t] < eps);
            }
            // With a fixed temperature the reference rule keeps the increment too.
            let fixed_ref = Pi2Params {
                temperature: fixed(1e-12, t_len),
                ..reference
            };
            let r = update(&policy, &samples, &costs, &fixed_ref);
            assert!(r.is_ok(), "fixed η, Reference rule: {}", brief(&r));
        }
    }
}

/// N ≤ dU: the weighted covariance of N samples has rank ≤ N − 1 < dU whatever the weights.
/// Exact cases: feedforward controls whose last coordinate is 0 in every sample (so the last
/// row and column of C are exactly 0 and so is its last Cholesky pivot, for any weights), with
/// N = 2, dU = 2 and N = 3, dU = 3. Retrying cannot help: SingularCovariance after all retries.
/// The damped update keeps the old covariance's shape and succeeds.
#[test]
fn fewer_samples_than_action_dimensions_exact() {
    let t_len = 2;
    let cases: [(usize, &[[f64; 3]]); 2] = [
        (2, &[[1.0, 0.0, 0.0], [-0.5, 0.0, 0.0]]),
        (3, &[[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [-1.0, -0.75, 0.0]]),
    ];
    for (du, rows) in cases {
        let n = rows.len();
        let policy = LinGaussPolicy::new(
            vec![Mat::zeros(du, 1); t_len],
            vec![Col::zeros(du); t_len],
            vec![Mat::from_fn(du, du, |i, j| if i == j { 1.0 } else { 0.25 }); t_len],
        )
        .unwrap();
        // K = 0: the sampled feedforward controls are the actions themselves.
        let U = rows
            .iter()
            .map(|r| Mat::from_fn(t_len, du, |_, i| r[i]))
            .collect();
        let X = (0..n)
            .map(|i| Mat::from_fn(t_len, 1, |t, _| (i + t) as f64 - 0.5))
            .collect();
        let samples = TrajectorySamples::new(X, U, None, None).unwrap();
        for costs in [Mat::zeros(n, t_len), ranked_costs(n, t_len, 1.0)] {
            for temperature in [
                TemperatureRule::Dual { kl_threshold: 0.3 },
                fixed(1e12, t_len),
                fixed(0.1, t_len),
            ] {
                for max_retries in [0, 5] {
                    let params = Pi2Params {
                        temperature: temperature.clone(),
                        covariance: CovarianceUpdate::WeightedMl,
                        max_retries,
                        ..Pi2Params::default()
                    };
                    let what = format!("dU {du}, N {n}, {temperature:?}");
                    let r = update(&policy, &samples, &costs, &params);
                    assert!(
                        matches!(r, Err(Pi2Error::SingularCovariance { t: 0, retries, .. })
                            if retries == max_retries),
                        "{what}: {}",
                        brief(&r)
                    );
                    let params = Pi2Params {
                        covariance: CovarianceUpdate::Damped { damping: 2.0 },
                        ..params
                    };
                    let up = update(&policy, &samples, &costs, &params)
                        .unwrap_or_else(|e| panic!("{what}, damped: {e:?}"));
                    for t in 0..t_len {
                        assert!(well_conditioned_pd(up.policy.covar(t), 1e3), "{what}");
                    }
                }
            }
        }
    }
}

/// N ≤ dU with random samples and uniform weights: C has rank N − 1 < dU, so the only correct
/// answers are SingularCovariance (or an Ok whose Σ is well conditioned, which cannot happen).
#[test]
/// Regression (fixed): the retry loop's PD test (exact Cholesky pivots > 0, no tolerance, on the
/// unsymmetrised C) accepts round-off-positive pivots of a rank-deficient C: Ok with precision
/// ~1e16–1e21, or Err(Input) from LinGaussPolicy::new disagreeing
fn fewer_samples_than_action_dimensions_random() {
    let mut failures = Vec::new();
    for seed in 0..60 {
        let du = 2 + seed as usize % 2;
        let n = 2 + (seed as usize / 2) % (du - 1);
        let (policy, samples, costs) = problem(1000 + seed, 2, n, 2, du);
        let params = Pi2Params {
            temperature: fixed(1e12, 2),
            covariance: CovarianceUpdate::WeightedMl,
            ..Pi2Params::default()
        };
        let r = update(&policy, &samples, &costs, &params);
        if !matches!(r, Err(Pi2Error::SingularCovariance { t: 0, .. })) {
            failures.push(format!("seed {seed} (N {n}, dU {du}): {}", brief(&r)));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 60:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Minimal reproducers of the bug above: T = 1, dX = 1, x = 0, K = 0, Σ = I, two samples with
/// actions u₁ = (0.1, 0.1) and u₂, all-zero costs (uniform weights), WeightedMl covariance:
/// C = ¼ (u₁ − u₂)(u₁ − u₂)ᵀ has rank 1. u₂ = (0.2, 0.3): Ok with Σ = [[0.0025, 0.005],
/// [0.005, 0.01]] (det 0) and a precision of ~1.4e18; u₂ = (0.2, 0.5): Err(Input(
/// NotPositiveDefinite { what: "policy.pol_covar[0]", pivot: 1 })). Expected: SingularCovariance.
#[test]
/// Regression (fixed): rank-1 C from N = 2 ≤ dU = 2 accepted as PD by round-off (Ok, precision
/// 1.4e18) or rejected later by LinGaussPolicy::new (Err(Input)); expected SingularCovariance
fn rank_one_covariance_minimal_reproducer() {
    let policy = LinGaussPolicy::new(
        vec![Mat::zeros(2, 1)],
        vec![Col::zeros(2)],
        vec![Mat::identity(2, 2)],
    )
    .unwrap();
    for u2 in [[0.2, 0.3], [0.2, 0.5]] {
        let samples = TrajectorySamples::new(
            vec![Mat::zeros(1, 1); 2],
            [[0.1, 0.1], u2]
                .iter()
                .map(|r| Mat::from_fn(1, 2, |_, i| r[i]))
                .collect(),
            None,
            None,
        )
        .unwrap();
        let params = Pi2Params {
            covariance: CovarianceUpdate::WeightedMl,
            ..Pi2Params::default()
        };
        let r = update(&policy, &samples, &Mat::zeros(2, 1), &params);
        assert!(
            matches!(r, Err(Pi2Error::SingularCovariance { t: 0, .. })),
            "u₂ = {u2:?}: {}",
            brief(&r)
        );
    }
}

/// The brief's collapse scenario over many seeds: WeightedMl covariance, fixed η = 1e-8,
/// costs in [0, 1] (unique best). The retries raise η until the runner-ups get weight; the
/// outcome must be Ok or SingularCovariance — the inputs are valid, so never Err(Input).
#[test]
/// Regression (fixed): after the retries the first accepted C is often numerically singular
/// (weights ~1e-300, or rank-deficient + round-off): it passes pi2's PD test but
/// LinGaussPolicy::new rejects it → Err(Input(NotPositiveDefinite / NotSymmetric / 'inverse is
/// not finite')) for valid input (71 of 180 seeds)
fn collapsed_weights_never_give_an_input_error() {
    let mut failures = Vec::new();
    for du in 1..=3 {
        for seed in 0..60 {
            let (policy, samples, costs) = problem(2000 + seed, 3, 6, 2, du);
            let params = Pi2Params {
                temperature: fixed(1e-8, 3),
                covariance: CovarianceUpdate::WeightedMl,
                ..Pi2Params::default()
            };
            let r = update(&policy, &samples, &costs, &params);
            if is_input(&r) {
                failures.push(format!("dU {du}, seed {seed}: {}", brief(&r)));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 180:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Minimal reproducer of the bug above (dU = 1): N = 2, f = (0, 1), costs (0, 720), fixed η = 1:
/// p₂ = e⁻⁷²⁰ ≈ 2e-313, C = p₁p₂ ≈ 2e-313 > 0 passes the PD test, 1/C overflows.
/// Expected: Ok (after raising η) or SingularCovariance; observed: Err(Input(Invalid
/// "policy.pol_covar[0]: numerically singular: its inverse is not finite")).
#[test]
/// Regression (fixed): a subnormal weighted covariance passes pi2's PD test and is then rejected
/// by LinGaussPolicy::new as Err(Input) instead of being retried
fn subnormal_weighted_covariance_is_not_an_input_error() {
    let policy = LinGaussPolicy::new(
        vec![Mat::zeros(1, 1)],
        vec![Col::zeros(1)],
        vec![Mat::identity(1, 1)],
    )
    .unwrap();
    let samples = TrajectorySamples::new(
        vec![Mat::zeros(1, 1); 2],
        vec![Mat::zeros(1, 1), Mat::from_fn(1, 1, |_, _| 1.0)],
        None,
        None,
    )
    .unwrap();
    let costs = Mat::from_fn(2, 1, |i, _| 720.0 * i as f64);
    let params = Pi2Params {
        temperature: fixed(1.0, 1),
        covariance: CovarianceUpdate::WeightedMl,
        ..Pi2Params::default()
    };
    let r = update(&policy, &samples, &costs, &params);
    assert!(
        r.is_ok() || matches!(r, Err(Pi2Error::SingularCovariance { .. })),
        "{}",
        brief(&r)
    );
}

// ---------------------------------------------------------------------------------------------
// Weighted maximum-likelihood refit with too few samples.
// ---------------------------------------------------------------------------------------------

/// A state coordinate that is 0 in every sample (never excited; or all samples at the origin):
/// the weighted moments of `[x; 1]` have an exactly zero row and column, so without a ridge the
/// refit is singular at the first step whatever the weights; with a ridge it is fine.
#[test]
fn weighted_ml_refit_on_unexcited_states() {
    for &(seed, t_len, n, dx, du) in &SHAPES {
        for zero_cols in [1, dx] {
            let mut r = rng(seed);
            let policy = rand_policy(&mut r, t_len, dx, du);
            let X = (0..n)
                .map(|_| {
                    let x = rand_mat(&mut r, t_len, dx, -1.0, 1.0);
                    Mat::from_fn(
                        t_len,
                        dx,
                        |t, j| if j < zero_cols { 0.0 } else { x[(t, j)] },
                    )
                })
                .collect();
            let U = (0..n)
                .map(|_| rand_mat(&mut r, t_len, du, -1.0, 1.0))
                .collect();
            let samples = TrajectorySamples::new(X, U, None, None).unwrap();
            let costs = rand_mat(&mut r, n, t_len, 0.0, 1.0);
            let ml = |regularization| Pi2Params {
                refit: Refit::WeightedMl { regularization },
                ..Pi2Params::default()
            };
            let what = format!("N {n}, dX {dx}, {zero_cols} zero coordinates");
            let res = update(&policy, &samples, &costs, &ml(0.0));
            assert!(
                matches!(res, Err(Pi2Error::SingularRefit { t: 0 })),
                "{what}: {}",
                brief(&res)
            );
            let res = update(&policy, &samples, &costs, &ml(1e-6));
            assert!(res.is_ok(), "{what}, ridge 1e-6: {}", brief(&res));
        }
    }
}

/// N < dX + 1 random samples and a ridge of 1e-6: the ridge makes the moments PD; Ok and
/// finite (checked by `update`).
#[test]
fn weighted_ml_refit_underdetermined_with_ridge_is_ok() {
    for seed in 0..60 {
        let dx = 2 + seed as usize % 3;
        let n = 2 + (seed as usize / 3) % (dx - 1);
        let (policy, samples, costs) = problem(3000 + seed, 3, n, dx, 2);
        let params = Pi2Params {
            refit: Refit::WeightedMl {
                regularization: 1e-6,
            },
            ..Pi2Params::default()
        };
        let r = update(&policy, &samples, &costs, &params);
        assert!(r.is_ok(), "seed {seed} (N {n}, dX {dx}): {}", brief(&r));
    }
}

/// N < dX + 1 random samples and no ridge: the weighted moments of `[x; 1]` (rank ≤ N) are
/// singular, the fit underdetermined: SingularRefit at step 0 is the only right answer.
#[test]
/// Regression (fixed): the refit's Cholesky has no pivot tolerance; round-off makes the rank-
/// deficient moment matrix 'PD' at step 0 for 40 of 200 random inputs: an arbitrary [K k] is
/// returned as Ok, or SingularRefit comes only at a later step
fn weighted_ml_refit_underdetermined_without_ridge_is_singular() {
    let mut failures = Vec::new();
    for seed in 0..200 {
        let dx = 2 + seed as usize % 3;
        let n = 2 + (seed as usize / 3) % (dx - 1);
        let (policy, samples, costs) = problem(3000 + seed, 3, n, dx, 2);
        let params = Pi2Params {
            refit: Refit::WeightedMl {
                regularization: 0.0,
            },
            ..Pi2Params::default()
        };
        let r = update(&policy, &samples, &costs, &params);
        if !matches!(r, Err(Pi2Error::SingularRefit { t: 0 })) {
            failures.push(format!("seed {seed} (N {n}, dX {dx}): {}", brief(&r)));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 200:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Finite costs whose cost-to-go overflows.
// ---------------------------------------------------------------------------------------------

/// Per-step costs of 1e308 are finite, but their sum over two steps is +∞ for every sample:
/// `S − min S = ∞ − ∞ = NaN`. There is no meaningful update; expected Err(Input) naming the
/// costs. Observed: NaN weights internally, 50 futile retries, then SingularCovariance (η ~1e11,
/// "the weights collapse onto too few samples").
#[test]
/// Regression (fixed): a cost-to-go that overflows to ±∞ (finite per-step costs) is not detected:
/// NaN weights, 50 retries and a misleading SingularCovariance instead of Err(Input)
fn overflowing_cost_to_go_is_an_input_error() {
    let (seed, t_len, n, dx, du) = (5, 2, 4, 2, 1);
    let (policy, samples, _) = problem(seed, t_len, n, dx, du);
    let costs = Mat::from_fn(n, t_len, |i, _| if i == 0 { 1e308 } else { 1.7e308 });
    for params in param_grid(t_len) {
        let r = update(&policy, &samples, &costs, &params);
        assert!(is_input(&r), "{params:?}: {}", brief(&r));
    }
}

/// The part of the above that holds today: no panic, and no Ok carrying NaN (checked by
/// `update`), for overflowing cost-to-go of either sign.
#[test]
fn overflowing_cost_to_go_never_gives_a_nan_policy() {
    let (seed, t_len, n, dx, du) = (5, 2, 4, 2, 1);
    let (policy, samples, _) = problem(seed, t_len, n, dx, du);
    for (lo, hi) in [(1e308, 1.7e308), (-1.7e308, 1.0), (-1.7e308, 1.7e308)] {
        let costs = Mat::from_fn(n, t_len, |i, _| if i % 2 == 0 { lo } else { hi });
        for params in param_grid(t_len) {
            let _ = update(&policy, &samples, &costs, &params);
        }
    }
}
