//! Properties (proptest, modest case counts) and fixed-seed statistical checks.

use crate::common::*;
use dynfit::{
    fit_lr, fit_posterior, fit_with_prior, ClusterInit, DynamicsPriorGmm, EmParams, EmStop,
    FitParams, Gmm, GmmPriorParams, NiwPrior, RegressionForm, Regularization,
};
use faer::{Col, Mat};
use proptest::prelude::*;

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 32,
        // Fixed seed: the same cases on every run (failures still shrink and persist).
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_214),
        ..ProptestConfig::default()
    }
}

fn random_prior(seed: u64, d: usize, scale: f64) -> NiwPrior {
    let mut r = rng(seed);
    let l = randn_mat(&mut r, d, d, 1.0);
    let mut phi = Mat::<f64>::zeros(d, d);
    for i in 0..d {
        for j in 0..d {
            phi[(i, j)] = scale * (0..d).map(|k| l[(i, k)] * l[(j, k)]).sum::<f64>() / d as f64;
        }
    }
    NiwPrior::new(
        Col::from_fn(d, |_| randn(&mut r)),
        phi,
        0.7 * scale,
        1.3 * scale,
    )
    .unwrap()
}

proptest! {
    #![proptest_config(cfg())]

    /// Noise-free data from a random linear system are recovered exactly (N > dX+dU, reg = 0):
    /// Fm = [A B], fv = c, dyn_covar = 0.
    #[test]
    fn noise_free_system_is_recovered(seed in any::<u64>(), dx in 1usize..6, du in 1usize..4, extra in 1usize..6, t_len in 2usize..5) {
        let mut r = rng(seed);
        let sys = System::random(&mut r, t_len, dx, du);
        let s = sys.rollout(&mut r, dx + du + extra, 0.0);
        let d = fit_lr(&s, &FitParams { regularization: 0.0, ..FitParams::default() }).unwrap();
        for t in 0..t_len - 1 {
            for i in 0..dx {
                for j in 0..dx {
                    prop_assert!((d.fm(t)[(i, j)] - sys.A[t][(i, j)]).abs() < 1e-8, "A t={t} ({i},{j})");
                }
                for j in 0..du {
                    prop_assert!((d.fm(t)[(i, dx + j)] - sys.B[t][(i, j)]).abs() < 1e-8, "B t={t} ({i},{j})");
                }
                prop_assert!((d.fv(t)[i] - sys.c[t][i]).abs() < 1e-8, "c t={t} {i}");
                for j in 0..dx {
                    prop_assert!(d.dyn_covar(t)[(i, j)].abs() < 1e-10, "dyn_covar t={t}");
                }
            }
        }
    }

    /// The sample (Gram) form of ridge regression, taken when N ≤ dX+dU, gives the fit of the
    /// covariance form (the reference's arithmetic) to the round-off that the conditioning of
    /// Σ_yy (up to ~1/reg) allows.
    #[test]
    fn sample_form_equals_covariance_form(seed in any::<u64>(), dx in 1usize..8, du in 1usize..4, pick in 0usize..64, reg_exp in -6i32..-1, noise in prop::sample::select(vec![0.0, 0.05])) {
        let n = 2 + pick % (dx + du - 1);
        let mut r = rng(seed);
        let sys = System::random(&mut r, 3, dx, du);
        let s = sys.rollout(&mut r, n, noise);
        let auto = FitParams { regularization: 10f64.powi(reg_exp), regularization_kind: Regularization::Diagonal, ..FitParams::default() };
        let cov = FitParams { form: RegressionForm::Covariance, ..auto.clone() };
        let a = fit_lr(&s, &auto).unwrap();
        let b = fit_lr(&s, &cov).unwrap();
        let diff = max_rel_diff(&a, &b);
        prop_assert!(diff < 1e-8, "n = {n}, reg = 1e{reg_exp}: {diff}");
    }

    /// Results do not depend on the order of the samples (plain regression and posterior).
    #[test]
    fn sample_order_does_not_matter(seed in any::<u64>(), dx in 1usize..5, du in 1usize..3, n in 2usize..12) {
        let mut r = rng(seed);
        let sys = System::random(&mut r, 4, dx, du);
        let s = sys.rollout(&mut r, n, 0.05);
        let mut perm: Vec<usize> = (0..n).collect();
        perm.reverse();
        perm.rotate_left(seed as usize % n);
        let p = permuted(&s, &perm);
        let params = FitParams { regularization_kind: Regularization::Diagonal, ..FitParams::default() };
        let a = fit_lr(&s, &params).unwrap();
        let b = fit_lr(&p, &params).unwrap();
        // With N ≤ dX+dU only the 1e-6 diagonal regulariser makes Σ_yy invertible, so its
        // condition number (~1e6) amplifies the order-dependent round-off of the sums.
        let tol = if n > dx + du { 1e-9 } else { 1e-6 };
        prop_assert!(max_rel_diff(&a, &b) < tol, "lr: {}", max_rel_diff(&a, &b));
        let d = 2 * dx + du;
        let priors: Vec<NiwPrior> = (0..3).map(|t| random_prior(seed ^ t, d, 0.5)).collect();
        let x0p = random_prior(seed ^ 99, dx, 0.5);
        let a = fit_posterior(&s, &priors, Some(&x0p), &FitParams::default()).unwrap();
        let b = fit_posterior(&p, &priors, Some(&x0p), &FitParams::default()).unwrap();
        prop_assert!(max_rel_diff(&a, &b) < 1e-9, "posterior: {}", max_rel_diff(&a, &b));
    }

    /// A vanishing prior (m, n0 → 0, Φ → 0) gives plain regression: exactly at 0, and within
    /// O(ε) at ε.
    #[test]
    fn vanishing_prior_is_plain_regression(seed in any::<u64>(), dx in 1usize..5, du in 1usize..3, extra in 2usize..8) {
        let mut r = rng(seed);
        let sys = System::random(&mut r, 3, dx, du);
        let s = sys.rollout(&mut r, dx + du + extra, 0.05);
        let params = FitParams::default();
        let lr = fit_lr(&s, &params).unwrap();
        let d = 2 * dx + du;
        let zero: Vec<NiwPrior> = (0..2).map(|t| { let mut p = NiwPrior::vanishing(d); p.mu0 = Col::from_fn(d, |i| (i + t) as f64); p }).collect();
        let post = fit_posterior(&s, &zero, None, &params).unwrap();
        prop_assert!(max_rel_diff(&post, &lr) < 1e-12, "exact: {}", max_rel_diff(&post, &lr));
        let eps = 1e-10;
        let tiny: Vec<NiwPrior> = (0..2).map(|t| random_prior(seed ^ t, d, eps)).collect();
        let post = fit_posterior(&s, &tiny, None, &params).unwrap();
        prop_assert!(max_rel_diff(&post, &lr) < 1e-5, "eps: {}", max_rel_diff(&post, &lr));
    }

    /// GMM inference does not depend on the order of the query points.
    #[test]
    fn gmm_inference_is_order_free(seed in any::<u64>()) {
        let mut r = rng(seed);
        let data = randn_mat(&mut r, 60, 3, 1.0);
        let mut g = Gmm::initialize(data.as_ref(), 3, &ClusterInit::Seeded(seed)).unwrap();
        g.em(data.as_ref(), &EmParams { max_iterations: 5, ..EmParams::default() }).unwrap();
        let pts = randn_mat(&mut r, 7, 3, 1.0);
        let rev = Mat::from_fn(7, 3, |i, j| pts[(6 - i, j)]);
        let a = g.inference(pts.as_ref()).unwrap();
        let b = g.inference(rev.as_ref()).unwrap();
        for i in 0..3 {
            prop_assert!((a.mu0[i] - b.mu0[i]).abs() < 1e-12);
            for j in 0..3 {
                prop_assert!((a.Phi[(i, j)] - b.Phi[(i, j)]).abs() < 1e-12);
            }
        }
    }
}

/// Fixed seed: with many noisy samples, the fit is within a few standard errors of the truth
/// (Fm, fv) and `dyn_covar` estimates the noise covariance.
#[test]
fn large_sample_fit_is_consistent() {
    let mut r = rng(7);
    let (dx, du, noise) = (3, 2, 0.1);
    let sys = System::random(&mut r, 3, dx, du);
    let s = sys.rollout(&mut r, 4000, noise);
    let d = fit_lr(&s, &FitParams::default()).unwrap();
    for t in 0..2 {
        for i in 0..dx {
            for j in 0..dx {
                assert!((d.fm(t)[(i, j)] - sys.A[t][(i, j)]).abs() < 0.01, "A");
                let w = if i == j { noise * noise } else { 0.0 };
                assert!(
                    (d.dyn_covar(t)[(i, j)] - w).abs() < 0.1 * noise * noise,
                    "W t={t} ({i},{j})"
                );
            }
            for j in 0..du {
                assert!((d.fm(t)[(i, dx + j)] - sys.B[t][(i, j)]).abs() < 0.01, "B");
            }
            assert!((d.fv(t)[i] - sys.c[t][i]).abs() < 0.02, "c");
        }
    }
}

/// Fixed seed: from a rough start (means ±1, unit covariances) EM separates two well-separated
/// Gaussian blobs; the log-likelihood never drops by more than round-off plus the `1e-6 I`
/// regularisation effect; a seeded init is reproducible. (The reference's initialisation —
/// random labels, `Σ_k` = scatter/K — starts every cluster near the overall mean with an inflated
/// covariance, a saddle EM leaves only slowly; the golden test covers that path.)
#[test]
fn em_recovers_two_blobs() {
    let mut r = rng(11);
    let n = 400;
    let data = Mat::from_fn(n, 2, |i, j| {
        let centre = if i < n / 2 { -3.0 } else { 3.0 };
        centre * (j as f64 + 1.0) + 0.5 * randn(&mut r)
    });
    let a = Gmm::initialize(data.as_ref(), 2, &ClusterInit::Seeded(3)).unwrap();
    let b = Gmm::initialize(data.as_ref(), 2, &ClusterInit::Seeded(3)).unwrap();
    assert_eq!(a, b, "seeded initialisation is deterministic");
    let eye = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 0.0 });
    let mu = Mat::from_fn(2, 2, |k, _| if k == 0 { -1.0 } else { 1.0 });
    let mut g = Gmm::from_parts(mu, vec![eye.clone(), eye], vec![0.5_f64.ln(); 2], n).unwrap();
    let info = g
        .em(
            data.as_ref(),
            &EmParams {
                stop: EmStop::Never,
                max_iterations: 60,
                ..EmParams::default()
            },
        )
        .unwrap();
    for w in info.log_likelihoods.windows(2) {
        assert!(
            w[1] >= w[0] - 1e-6 * w[0].abs(),
            "ll decreased: {} -> {}",
            w[0],
            w[1]
        );
    }
    let mut centres: Vec<(f64, f64)> = (0..2)
        .map(|k| (g.means()[(k, 0)], g.means()[(k, 1)]))
        .collect();
    centres.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert!(
        (centres[0].0 + 3.0).abs() < 0.15 && (centres[0].1 + 6.0).abs() < 0.15,
        "{centres:?}"
    );
    assert!(
        (centres[1].0 - 3.0).abs() < 0.15 && (centres[1].1 - 6.0).abs() < 0.15,
        "{centres:?}"
    );
    for k in 0..2 {
        assert!((g.logmass()[k].exp() - 0.5).abs() < 0.02);
        assert!(
            (g.sigma(k)[(0, 0)] - 0.25).abs() < 0.06,
            "variance {}",
            g.sigma(k)[(0, 0)]
        );
    }
}

/// With few samples (N ≤ dX+dU) the GMM prior makes the fit well-posed and closer to the truth
/// than ridge regression; the prior state survives a JSON round trip unchanged.
#[test]
fn prior_helps_with_few_samples_and_round_trips() {
    let mut r = rng(5);
    let (dx, du, t_len) = (4, 2, 12);
    let sys = System::random(&mut r, t_len, dx, du);
    let gp = GmmPriorParams {
        max_clusters: 4,
        ..GmmPriorParams::default()
    };
    let mut prior = DynamicsPriorGmm::new(gp).unwrap();
    prior
        .update(&sys.rollout(&mut r, 20, 0.02), &ClusterInit::Seeded(1))
        .unwrap();
    let few = sys.rollout(&mut r, 4, 0.02);
    prior.update(&few, &ClusterInit::Seeded(2)).unwrap();
    let fp = FitParams::default();
    assert!(
        fit_lr(&few, &fp).is_err(),
        "rank-one regression with N ≤ dX+dU must fail"
    );
    let ridge = fit_lr(
        &few,
        &FitParams {
            regularization_kind: Regularization::Diagonal,
            ..fp.clone()
        },
    )
    .unwrap();
    let post = fit_with_prior(&few, &prior, &fp).unwrap();
    let err = |d: &lingauss::LinGaussDynamics| -> f64 {
        (0..t_len - 1)
            .map(|t| {
                let mut e = 0.0;
                for i in 0..dx {
                    for j in 0..dx + du {
                        let truth = if j < dx {
                            sys.A[t][(i, j)]
                        } else {
                            sys.B[t][(i, j - dx)]
                        };
                        e += (d.fm(t)[(i, j)] - truth).powi(2);
                    }
                }
                e.sqrt()
            })
            .sum::<f64>()
    };
    assert!(
        err(&post) < 0.5 * err(&ridge),
        "posterior {} vs ridge {}",
        err(&post),
        err(&ridge)
    );
    let json = serde_json::to_string(&prior).unwrap();
    let back: DynamicsPriorGmm = serde_json::from_str(&json).unwrap();
    let again = fit_with_prior(&few, &back, &fp).unwrap();
    // Numbers are written with round-trip precision and parsed exactly (`float_roundtrip`),
    // so the state file reproduces the fit bit for bit.
    assert_eq!(
        serde_json::to_string(&back).unwrap(),
        json,
        "state JSON not identical"
    );
    assert_eq!(
        max_rel_diff(&post, &again),
        0.0,
        "state round trip changed the fit"
    );
    // The warm-started clone continues identically.
    let mut a = prior.clone();
    let mut b = back;
    let more = sys.rollout(&mut r, 5, 0.02);
    let ia = a.update(&more, &ClusterInit::Seeded(9)).unwrap();
    let ib = b.update(&more, &ClusterInit::Seeded(9)).unwrap();
    assert_eq!(
        (ia.iterations, ia.stop, ia.initialized),
        (ib.iterations, ib.stop, false)
    );
    assert_eq!(ia.log_likelihoods, ib.log_likelihoods);
}

/// The sample form at the pusher size (N = 20 < dX+dU = 40), where the benchmark runs it, agrees
/// with the covariance form.
#[test]
fn sample_form_at_pusher_size() {
    let mut r = rng(2017);
    let sys = System::random(&mut r, 4, 36, 4);
    let s = sys.rollout(&mut r, 20, 0.05);
    let auto = FitParams {
        regularization_kind: Regularization::Diagonal,
        ..FitParams::default()
    };
    let cov = FitParams {
        form: RegressionForm::Covariance,
        ..auto.clone()
    };
    let diff = max_rel_diff(&fit_lr(&s, &auto).unwrap(), &fit_lr(&s, &cov).unwrap());
    assert!(diff < 1e-8, "{diff}");
}
