//! Bad input: every failure is a typed error naming what and where, never a panic.

use crate::common::*;
use dynfit::{
    fit_lr, fit_posterior, fit_with_prior, ClusterInit, DynFitError, DynamicsPriorGmm, EmParams,
    FitParams, Gmm, GmmPriorParams, NiwPrior, Regularization,
};
use faer::Mat;

fn small() -> (System, lingauss::TrajectorySamples) {
    let mut r = rng(1);
    let sys = System::random(&mut r, 5, 3, 2);
    let s = sys.rollout(&mut r, 10, 0.05);
    (sys, s)
}

#[test]
fn one_sample_is_rejected() {
    let (sys, _) = small();
    let one = sys.rollout(&mut rng(2), 1, 0.05);
    let e = fit_lr(&one, &FitParams::default()).unwrap_err();
    assert!(
        matches!(
            e,
            DynFitError::TooFewSamples {
                found: 1,
                min: 2,
                ..
            }
        ),
        "{e}"
    );
    let priors = vec![NiwPrior::vanishing(8); 4];
    let e = fit_posterior(&one, &priors, None, &FitParams::default()).unwrap_err();
    assert!(matches!(e, DynFitError::TooFewSamples { .. }), "{e}");
    let mut prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    prior
        .update(&sys.rollout(&mut rng(3), 10, 0.05), &ClusterInit::Seeded(0))
        .unwrap();
    let e = fit_with_prior(&one, &prior, &FitParams::default()).unwrap_err();
    assert!(matches!(e, DynFitError::TooFewSamples { .. }), "{e}");
}

#[test]
fn singular_regression_names_the_step() {
    let (sys, _) = small();
    let few = sys.rollout(&mut rng(4), 4, 0.05); // N = 4 < dX + dU = 5
    let e = fit_lr(&few, &FitParams::default()).unwrap_err();
    match &e {
        DynFitError::Singular { what, .. } | DynFitError::NotPositiveDefinite { what, .. } => {
            assert!(what.contains("t = 0"), "{e}")
        }
        other => panic!("unexpected {other}"),
    }
    let ok = fit_lr(
        &few,
        &FitParams {
            regularization_kind: Regularization::Diagonal,
            ..FitParams::default()
        },
    );
    assert!(ok.is_ok(), "diagonal regulariser handles N ≤ dX+dU");
}

#[test]
fn wrong_shapes_are_rejected() {
    let (_, s) = small();
    let e = fit_posterior(
        &s,
        &vec![NiwPrior::vanishing(8); 3],
        None,
        &FitParams::default(),
    )
    .unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    let mut priors = vec![NiwPrior::vanishing(8); 4];
    priors[2] = NiwPrior::vanishing(7);
    let e = fit_posterior(&s, &priors, None, &FitParams::default()).unwrap_err();
    assert!(
        matches!(&e, DynFitError::Shape { what, .. } if what.contains("priors[2]")),
        "{e}"
    );
    let e = fit_posterior(
        &s,
        &vec![NiwPrior::vanishing(8); 4],
        Some(&NiwPrior::vanishing(2)),
        &FitParams::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&e, DynFitError::Shape { what, .. } if what.contains("x0_prior")),
        "{e}"
    );

    let mut prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    prior.update(&s, &ClusterInit::Seeded(0)).unwrap();
    let other = System::random(&mut rng(9), 5, 4, 2).rollout(&mut rng(9), 10, 0.05);
    let before = serde_json::to_string(&prior).unwrap();
    let e = prior.update(&other, &ClusterInit::Seeded(0)).unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    assert_eq!(
        before,
        serde_json::to_string(&prior).unwrap(),
        "a failed update leaves the prior unchanged"
    );
    let e = fit_with_prior(&other, &prior, &FitParams::default()).unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    let e = prior.eval(Mat::<f64>::zeros(3, 7).as_ref()).unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    let g = prior.gmm().unwrap().clone();
    let mut g2 = g.clone();
    let e = g2
        .em(Mat::<f64>::zeros(30, 5).as_ref(), &EmParams::default())
        .unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
}

#[test]
fn non_finite_values_are_rejected() {
    let (_, s) = small();
    let mut p = NiwPrior::vanishing(8);
    p.Phi[(3, 4)] = f64::NAN;
    let e = fit_posterior(
        &s,
        &[
            NiwPrior::vanishing(8),
            NiwPrior::vanishing(8),
            p,
            NiwPrior::vanishing(8),
        ],
        None,
        &FitParams::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&e, DynFitError::NonFinite { what, row: 3, col: 4, .. } if what.contains("priors[2].Phi")),
        "{e}"
    );
    let mut p = NiwPrior::vanishing(8);
    p.n0 = f64::INFINITY;
    assert!(matches!(
        fit_posterior(&s, &vec![p; 4], None, &FitParams::default()),
        Err(DynFitError::NonFinite { .. })
    ));

    let mut data = Mat::<f64>::from_fn(40, 3, |i, j| (i * 3 + j) as f64 * 0.01);
    data[(17, 1)] = f64::INFINITY;
    let e = Gmm::initialize(data.as_ref(), 2, &ClusterInit::Seeded(0)).unwrap_err();
    assert!(
        matches!(
            e,
            DynFitError::NonFinite {
                row: 17,
                col: 1,
                ..
            }
        ),
        "{e}"
    );
    data[(17, 1)] = 0.3;
    let mut g = Gmm::initialize(data.as_ref(), 2, &ClusterInit::Seeded(0)).unwrap();
    data[(5, 0)] = f64::NAN;
    assert!(matches!(
        g.em(data.as_ref(), &EmParams::default()),
        Err(DynFitError::NonFinite { row: 5, col: 0, .. })
    ));
    assert!(matches!(
        g.inference(data.as_ref()),
        Err(DynFitError::NonFinite { .. })
    ));

    // NaN in samples is caught by the sample type itself (lingauss), before any fit.
    let mut x = s.x(0).to_owned();
    x[(2, 1)] = f64::NAN;
    let bad = lingauss::TrajectorySamples::new(
        vec![x, s.x(1).to_owned()],
        vec![s.u(0).to_owned(), s.u(1).to_owned()],
        None,
        None,
    );
    assert!(bad.is_err());

    let e = fit_lr(
        &s,
        &FitParams {
            regularization: f64::NAN,
            ..FitParams::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, DynFitError::InvalidParameter { .. }), "{e}");
}

#[test]
fn bad_injected_assignments_are_rejected() {
    let data = Mat::<f64>::from_fn(30, 2, |i, j| ((i * 7 + j * 3) % 11) as f64);
    let e = Gmm::initialize(data.as_ref(), 3, &ClusterInit::Assignment(vec![0; 29])).unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    let mut a: Vec<usize> = (0..30).map(|i| i % 3).collect();
    a[12] = 3;
    let e = Gmm::initialize(data.as_ref(), 3, &ClusterInit::Assignment(a)).unwrap_err();
    assert!(
        matches!(
            e,
            DynFitError::AssignmentOutOfRange {
                index: 12,
                cluster: 3,
                k: 3,
                ..
            }
        ),
        "{e}"
    );
    let a: Vec<usize> = (0..30).map(|i| i % 2).collect();
    let e = Gmm::initialize(data.as_ref(), 3, &ClusterInit::Assignment(a)).unwrap_err();
    assert!(
        matches!(e, DynFitError::EmptyCluster { cluster: 2, .. }),
        "{e}"
    );
    let e = Gmm::initialize(data.as_ref(), 31, &ClusterInit::Seeded(0)).unwrap_err();
    assert!(matches!(e, DynFitError::TooFewSamples { .. }), "{e}");

    // Through the dynamics prior (K = 2 here: 10·4/20).
    let (_, s) = small();
    let mut prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    let e = prior
        .update(&s, &ClusterInit::Assignment(vec![0; 7]))
        .unwrap_err();
    assert!(matches!(e, DynFitError::Shape { .. }), "{e}");
    let e = prior
        .update(&s, &ClusterInit::Assignment(vec![5; 40]))
        .unwrap_err();
    assert!(
        matches!(e, DynFitError::AssignmentOutOfRange { k: 2, .. }),
        "{e}"
    );
    assert!(prior.gmm().is_none() && prior.num_trajectories() == 0);
}

#[test]
fn invalid_parameters_and_missing_data() {
    let e = DynamicsPriorGmm::new(GmmPriorParams {
        max_samples: 1,
        ..GmmPriorParams::default()
    })
    .unwrap_err();
    assert!(matches!(e, DynFitError::InvalidParameter { .. }), "{e}");
    let e = DynamicsPriorGmm::new(GmmPriorParams {
        strength: 0.0,
        ..GmmPriorParams::default()
    })
    .unwrap_err();
    assert!(matches!(e, DynFitError::InvalidParameter { .. }), "{e}");
    let e = DynamicsPriorGmm::new(GmmPriorParams {
        em: EmParams {
            max_iterations: 0,
            ..EmParams::default()
        },
        ..GmmPriorParams::default()
    })
    .unwrap_err();
    assert!(matches!(e, DynFitError::InvalidParameter { .. }), "{e}");
    let prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    assert!(matches!(
        prior.initial_state(),
        Err(DynFitError::NoPriorData { .. })
    ));
    assert!(matches!(
        prior.eval(Mat::<f64>::zeros(2, 8).as_ref()),
        Err(DynFitError::NoPriorData { .. })
    ));
    let (_, s) = small();
    assert!(matches!(
        fit_with_prior(&s, &prior, &FitParams::default()),
        Err(DynFitError::NoPriorData { .. })
    ));
    // A state file with a wrong GMM dimension is rejected on load.
    let mut prior = DynamicsPriorGmm::new(GmmPriorParams::default()).unwrap();
    prior.update(&s, &ClusterInit::Seeded(0)).unwrap();
    let mut v: serde_json::Value = serde_json::to_value(&prior).unwrap();
    v["X"][0][0].as_array_mut().unwrap().pop();
    assert!(serde_json::from_value::<DynamicsPriorGmm>(v).is_err());
}

/// Regression (found by `fit_dynamics_gmm`): a cluster whose responsibilities all underflowed got
/// a log mass of −∞, which JSON writes as `null`, so the saved prior state could not be read
/// back. A log mass of −∞ is now held at `LOGMASS_FLOOR`, a finite one kept as it is (however
/// small, as the reference keeps it), and a non-finite one is rejected on input.
#[test]
fn regression_gmm_state_with_an_empty_cluster_stays_finite() {
    use dynfit::{Gmm, LOGMASS_FLOOR};
    let mu = faer::Mat::<f64>::zeros(2, 1);
    let sigma = vec![faer::Mat::<f64>::identity(1, 1); 2];
    let e = Gmm::from_parts(mu.clone(), sigma.clone(), vec![0.0, f64::NEG_INFINITY], 10);
    assert!(e.is_err());
    // Two far-apart blobs, a third cluster where no point is (its squared Mahalanobis distances
    // overflow: log-responsibilities −∞) and a fourth far out but finite: after EM the third's
    // log mass is the floor, the fourth's its own value far below ln(f64::MIN_POSITIVE), and the
    // state round-trips.
    let data = faer::Mat::from_fn(
        40,
        1,
        |i, _| if i < 20 { -1.0 } else { 1.0 } + 1e-3 * i as f64,
    );
    let mu = faer::Mat::from_fn(4, 1, |k, _| [-1.0, 1.0, 1e160, 7.0][k]);
    let sigma = vec![faer::Mat::<f64>::identity(1, 1) * 0.01; 4];
    let mut g = Gmm::from_parts(mu, sigma, vec![0.25f64.ln(); 4], 40).unwrap();
    let one = dynfit::EmParams {
        max_iterations: 1,
        ..dynfit::EmParams::default()
    };
    g.em(data.as_ref(), &one).unwrap();
    assert_eq!(g.logmass()[2], LOGMASS_FLOOR);
    assert!(g.logmass()[3] < f64::MIN_POSITIVE.ln(), "{:?}", g.logmass());
    assert!(g.logmass()[3] > LOGMASS_FLOOR);
    let text = serde_json::to_string(&g).unwrap();
    let back: Gmm = serde_json::from_str(&text).unwrap();
    assert_eq!(serde_json::to_string(&back).unwrap(), text);
    // EM goes on from that state without a non-finite log-likelihood.
    g.em(data.as_ref(), &dynfit::EmParams::default()).unwrap();
    assert!(g.logmass().iter().all(|l| l.is_finite()));
}

/// Data so large that the Gram matrix of the sample form overflows gives a typed error naming
/// the step, in both forms, never a non-finite fit.
#[test]
fn overflowing_data_in_the_sample_form_is_a_typed_error() {
    let (sys, _) = small();
    let s = sys.rollout(&mut rng(5), 4, 0.05); // N = 4 ≤ dX + dU = 5: the sample form
    let huge = lingauss::TrajectorySamples::new(
        (0..s.len())
            .map(|i| s.x(i).to_owned() * faer::Scale(1e160))
            .collect(),
        (0..s.len())
            .map(|i| s.u(i).to_owned() * faer::Scale(1e160))
            .collect(),
        None,
        None,
    )
    .unwrap();
    for form in [
        dynfit::RegressionForm::Auto,
        dynfit::RegressionForm::Covariance,
    ] {
        let params = FitParams {
            regularization_kind: Regularization::Diagonal,
            form,
            ..FitParams::default()
        };
        let e = fit_lr(&huge, &params).unwrap_err();
        match &e {
            DynFitError::NotPositiveDefinite { what, .. } | DynFitError::Singular { what, .. } => {
                assert!(what.contains("t = 0"), "{form:?}: {e}")
            }
            other => panic!("{form:?}: unexpected {other}"),
        }
    }
}
