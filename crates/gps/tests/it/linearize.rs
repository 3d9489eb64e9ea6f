//! The policy linearisation (docs/reference.md §8, `PolicyPrior.fit`): conformance against the
//! reference's `mdgps_const_*` files at the deterministic-linear-algebra tolerance of
//! crates/golden/README.md (relative 1e-6, absolute floor 1e-9), recovery of an exact linear
//! policy, and the typed errors.

use crate::common::{flat_steps, mats_of, max_rel, rows_of};
use faer::Mat;
use golden::{get, HyperParams, Tol};
use gps::{linearize, ConstantPolicyPrior, GpsError, PolicyFitData};
use lingauss::LinGaussPolicy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const TOL: Tol = Tol::Plain {
    rel: 1e-6,
    abs: 1e-9,
};

#[test]
fn linearization_matches_reference_on_every_constant_prior_file() {
    let mut checked = 0;
    for (path, v) in &golden::cases("mdgps") {
        let name = path.display().to_string();
        let pp = get(v, "inputs/hyperparams/policy_prior");
        if get(pp, "kind").as_str() != Some("const") {
            eprintln!(
                "{name}: policy prior {}: not the constant prior; skipped",
                get(pp, "kind")
            );
            continue;
        }
        let hp = HyperParams::new(format!("{name}: hyperparams.policy_prior"), pp);
        hp.assert_value(
            "kind",
            "const",
            "this test runs the constant policy prior (PolicyPrior)",
        );
        let prior = ConstantPolicyPrior::new(hp.f64("strength")).expect("strength");
        let iterations = get(v, "iterations").as_array().expect("iterations");
        assert!(!iterations.is_empty(), "{name}: no iteration");
        for (i, it) in iterations.iter().enumerate() {
            let what = format!("{name}: iteration {i}");
            let inputs = get(it, "policy_fit_inputs");
            let (states, n, t_len) = rows_of(get(inputs, "X"));
            let (pol_mu, n_mu, t_mu) = rows_of(get(inputs, "pol_mu"));
            assert_eq!((n_mu, t_mu), (n, t_len), "{what}: pol_mu's [N][T]");
            let pol_sig = mats_of(get(inputs, "pol_sig"));
            golden::assert_dims(
                &what,
                get(v, "inputs/dims"),
                [states.ncols(), pol_mu.ncols(), t_len, n],
            );
            let data = PolicyFitData {
                horizon: t_len,
                states: states.as_ref(),
                pol_mu: pol_mu.as_ref(),
                pol_sig: &pol_sig,
            };
            let pol = linearize(&data, &prior).unwrap_or_else(|e| panic!("{what}: {e}"));
            let fields: [(&str, Vec<f64>); 4] = [
                ("pol_K", flat_steps(t_len, |t| pol.gain(t))),
                ("pol_k", flat_steps(t_len, |t| pol.offset(t).as_mat())),
                ("pol_S", flat_steps(t_len, |t| pol.covar(t))),
                ("chol_pol_S", flat_steps(t_len, |t| pol.chol(t))),
            ];
            for (key, ours) in &fields {
                for group in ["policy_fit_outputs", "pol_info"] {
                    if *key == "chol_pol_S" && group == "policy_fit_outputs" {
                        continue;
                    }
                    let e = get(it, &format!("{group}/{key}"));
                    eprintln!(
                        "{what}: {group}.{key}: max relative error {:.2e}",
                        max_rel(ours, e)
                    );
                    TOL.check(&format!("{what}: {group}.{key}"), ours, e);
                }
            }
            checked += 1;
        }
    }
    if golden::dir().canonicalize().ok()
        == std::path::Path::new(golden::DATA_DIR).canonicalize().ok()
    {
        assert!(
            checked > 0,
            "the crate's own folder has no constant-prior mdgps file"
        );
    }
}

/// States `x ~ N(0, I)` of `N` samples of `T` steps (rows `n·T + t`) with the actions of a random
/// exact linear policy `u = K_t x + k_t` and a constant diagonal network covariance.
fn exact_linear(seed: u64, n: usize, t_len: usize, dx: usize, du: usize) -> Linear {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let g = Normal::new(0.0, 1.0).expect("normal");
    let gains: Vec<Mat<f64>> = (0..t_len)
        .map(|_| Mat::from_fn(du, dx, |_, _| g.sample(&mut rng)))
        .collect();
    let offsets: Vec<Vec<f64>> = (0..t_len)
        .map(|_| (0..du).map(|_| g.sample(&mut rng)).collect())
        .collect();
    let states = Mat::from_fn(n * t_len, dx, |_, _| g.sample(&mut rng));
    let pol_mu = Mat::from_fn(n * t_len, du, |r, i| {
        let t = r % t_len;
        offsets[t][i]
            + (0..dx)
                .map(|j| gains[t][(i, j)] * states[(r, j)])
                .sum::<f64>()
    });
    let sig = Mat::from_fn(
        du,
        du,
        |i, j| if i == j { 0.1 * (i + 1) as f64 } else { 0.0 },
    );
    Linear {
        states,
        pol_mu,
        pol_sig: vec![sig; n * t_len],
        gains,
        offsets,
    }
}

/// Samples of an exact linear policy ([`exact_linear`]).
struct Linear {
    states: Mat<f64>,
    pol_mu: Mat<f64>,
    pol_sig: Vec<Mat<f64>>,
    gains: Vec<Mat<f64>>,
    offsets: Vec<Vec<f64>>,
}

/// With a vanishing prior the fit is least squares, exact on noise-free linear data: `K`, `k`
/// come back and `S_t` is the network's covariance. The samples are many and well conditioned,
/// so the t = 0 regulariser (`sig_reg·11ᵀ`, 1e-8) moves `K_0` by far less than the tolerance.
#[test]
fn an_exact_linear_policy_is_recovered() {
    for (seed, (n, t_len, dx, du)) in [(12, 5, 3, 2), (30, 4, 6, 3), (40, 3, 7, 1)]
        .into_iter()
        .enumerate()
    {
        let Linear {
            states,
            pol_mu,
            pol_sig,
            gains,
            offsets,
        } = exact_linear(seed as u64, n, t_len, dx, du);
        let data = PolicyFitData {
            horizon: t_len,
            states: states.as_ref(),
            pol_mu: pol_mu.as_ref(),
            pol_sig: &pol_sig,
        };
        let pol: LinGaussPolicy =
            linearize(&data, &ConstantPolicyPrior::new(1e-10).expect("strength")).expect("fit");
        assert_eq!((pol.horizon(), pol.dx(), pol.du()), (t_len, dx, du));
        for t in 0..t_len {
            for i in 0..du {
                let k = pol.offset(t)[i];
                assert!(
                    (k - offsets[t][i]).abs() < 1e-6,
                    "seed {seed} t {t}: k {k} vs {}",
                    offsets[t][i]
                );
                for j in 0..dx {
                    let g = pol.gain(t)[(i, j)];
                    assert!(
                        (g - gains[t][(i, j)]).abs() < 1e-6,
                        "seed {seed} t {t}: K[{i},{j}] {g} vs {}",
                        gains[t][(i, j)]
                    );
                }
                // No residual: the covariance is the network's.
                for j in 0..du {
                    let s = pol.covar(t)[(i, j)];
                    assert!(
                        (s - pol_sig[0][(i, j)]).abs() < 1e-6,
                        "seed {seed} t {t}: S[{i},{j}] {s}"
                    );
                }
            }
        }
    }
}

#[test]
fn bad_inputs_give_typed_errors() {
    let (n, t_len, dx, du) = (6, 3, 2, 2);
    let Linear {
        states,
        pol_mu,
        pol_sig,
        ..
    } = exact_linear(7, n, t_len, dx, du);
    let prior = ConstantPolicyPrior::default();
    let ok = PolicyFitData {
        horizon: t_len,
        states: states.as_ref(),
        pol_mu: pol_mu.as_ref(),
        pol_sig: &pol_sig,
    };
    assert!(linearize(&ok, &prior).is_ok());

    // Shapes: too few covariances, pol_mu rows, a horizon that does not divide the rows.
    let short = &pol_sig[1..];
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_sig: short,
                ..ok
            },
            &prior
        ),
        Err(GpsError::Shape { .. })
    ));
    let mu_short = pol_mu.subrows(0, n * t_len - 1);
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_mu: mu_short,
                ..ok
            },
            &prior
        ),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        linearize(&PolicyFitData { horizon: 4, ..ok }, &prior),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        linearize(&PolicyFitData { horizon: 0, ..ok }, &prior),
        Err(GpsError::Invalid(_))
    ));
    let wrong_du: Vec<Mat<f64>> = vec![Mat::identity(3, 3); n * t_len];
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_sig: &wrong_du,
                ..ok
            },
            &prior
        ),
        Err(GpsError::Shape { .. })
    ));
    // One sample is not enough (the reference raises too).
    let one = PolicyFitData {
        horizon: t_len,
        states: states.subrows(0, t_len),
        pol_mu: pol_mu.subrows(0, t_len),
        pol_sig: &pol_sig[..t_len],
    };
    assert!(matches!(linearize(&one, &prior), Err(GpsError::Invalid(_))));

    // Non-finite values.
    let mut bad = states.clone();
    bad[(4, 1)] = f64::NAN;
    assert!(matches!(
        linearize(
            &PolicyFitData {
                states: bad.as_ref(),
                ..ok
            },
            &prior
        ),
        Err(GpsError::NonFinite { .. })
    ));
    let mut bad_mu = pol_mu.clone();
    bad_mu[(2, 0)] = f64::INFINITY;
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_mu: bad_mu.as_ref(),
                ..ok
            },
            &prior
        ),
        Err(GpsError::NonFinite { .. })
    ));

    // A strongly negative network covariance leaves S_t not positive definite.
    let neg: Vec<Mat<f64>> =
        vec![Mat::from_fn(du, du, |i, j| if i == j { -1.0 } else { 0.0 }); n * t_len];
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_sig: &neg,
                ..ok
            },
            &prior
        ),
        Err(GpsError::FitNotPositiveDefinite { .. })
    ));
    // A state that never varies, without a prior, leaves Σ_xx singular at t > 0.
    let mut flat_x = states.clone();
    for r in 0..n * t_len {
        flat_x[(r, 1)] = 0.5;
    }
    let zero = ConstantPolicyPrior::new(0.0).expect("strength 0");
    assert!(matches!(
        linearize(
            &PolicyFitData {
                states: flat_x.as_ref(),
                ..ok
            },
            &zero
        ),
        Err(GpsError::FitNotPositiveDefinite { .. })
    ));
    // An asymmetric network covariance.
    let asym: Vec<Mat<f64>> = vec![
        Mat::from_fn(du, du, |i, j| if i == j {
            1.0
        } else if i < j {
            0.3
        } else {
            0.0
        });
        n * t_len
    ];
    assert!(matches!(
        linearize(
            &PolicyFitData {
                pol_sig: &asym,
                ..ok
            },
            &prior
        ),
        Err(GpsError::LinGauss(_))
    ));
    // Bad strengths.
    assert!(matches!(
        ConstantPolicyPrior::new(-1e-4),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        ConstantPolicyPrior::new(f64::NAN),
        Err(GpsError::Invalid(_))
    ));
}
