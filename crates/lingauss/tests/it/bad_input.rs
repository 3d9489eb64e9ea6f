//! Bad input gives typed errors naming the field and the index: mismatched sizes between
//! policy, dynamics, samples and cost; replay without stored noise; malformed JSON (truncated,
//! unknown field, ragged arrays, NaN written as null).

use faer::{Col, Mat};
use lingauss::strategies;
use lingauss::{
    approximated_cost, estimate_cost, expand_cost, forward, replay_controls, traj_distr_kl,
    traj_distr_kl_alt, CHatStart, DynamicsBuilder, LinGaussError, LinGaussPolicy,
    StackedCostDerivativesJson, TrajDistribution, TrajectorySamples,
};
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::TestRunner;

fn draw<S: Strategy>(s: S) -> S::Value {
    let mut runner = TestRunner::deterministic();
    s.new_tree(&mut runner).unwrap().current()
}

fn what_of(e: &LinGaussError) -> String {
    e.to_string()
}

#[test]
fn mismatched_sizes_are_rejected_with_the_offending_object_named() {
    let p = draw(strategies::policy(5, 3, 2));
    let p_short = draw(strategies::policy(4, 3, 2));
    let d = draw(strategies::dynamics(5, 3, 2));
    let d_wide = draw(strategies::dynamics(5, 4, 2));
    let e = forward(&p, &d_wide).unwrap_err();
    assert!(matches!(e, LinGaussError::Shape { .. }), "{e}");
    assert!(what_of(&e).contains("dynamics"), "{e}");
    assert!(
        what_of(&e).contains("(5, 3, 2)") && what_of(&e).contains("(5, 4, 2)"),
        "{e}"
    );

    let m = forward(&p, &d).unwrap();
    for e in [
        traj_distr_kl(&m, &p, &p_short).unwrap_err(),
        traj_distr_kl_alt(&m, &p, &p_short).unwrap_err(),
    ] {
        assert!(what_of(&e).contains("prev policy"), "{e}");
    }
    let m_short = forward(&p_short, &draw(strategies::dynamics(4, 3, 2))).unwrap();
    let e = traj_distr_kl(&m_short, &p, &p).unwrap_err();
    assert!(what_of(&e).contains("marginal"), "{e}");

    let cost = draw(strategies::quadratic_cost(5, 4));
    let e = estimate_cost(&m, &cost).unwrap_err();
    assert!(what_of(&e).contains("cost (T, dX+dU)"), "{e}");

    let s = draw(strategies::samples(3, 5, 3, 1));
    let e = replay_controls(&s, &p).unwrap_err();
    assert!(what_of(&e).contains("samples (T, dX, dU)"), "{e}");
    let good_cost = draw(strategies::quadratic_cost(5, 5));
    let e = approximated_cost(&s, &p, &d, &good_cost, CHatStart::X0Mu).unwrap_err();
    assert!(what_of(&e).contains("samples"), "{e}");
}

#[test]
fn replay_without_noise_names_the_missing_field() {
    let p = draw(strategies::policy(3, 2, 1));
    let d = draw(strategies::dynamics(3, 2, 1));
    let cost = draw(strategies::quadratic_cost(3, 3));
    let s = TrajectorySamples::new(
        vec![Mat::zeros(3, 2); 2],
        vec![Mat::zeros(3, 1); 2],
        None,
        None,
    )
    .unwrap();
    for e in [
        replay_controls(&s, &p).unwrap_err(),
        lingauss::feedforward_controls(&s, &p).unwrap_err(),
        approximated_cost(&s, &p, &d, &cost, CHatStart::X0Mu).unwrap_err(),
    ] {
        assert!(
            matches!(&e, LinGaussError::Invalid { what, .. } if what == "samples.noise[0]"),
            "{e}"
        );
    }
}

#[test]
fn cost_expansion_checks_one_derivative_set_per_sample() {
    let s = draw(strategies::samples(3, 4, 2, 1));
    let d = draw(proptest::collection::vec(
        strategies::cost_derivatives(4, 2, 1),
        2,
    ));
    let e = expand_cost(&s, &d).unwrap_err();
    assert!(what_of(&e).contains("cost_derivs (one per sample)"), "{e}");
    let mut d3 = draw(proptest::collection::vec(
        strategies::cost_derivatives(4, 2, 1),
        3,
    ));
    d3[2] = draw(strategies::cost_derivatives(5, 2, 1));
    let e = expand_cost(&s, &d3).unwrap_err();
    assert!(what_of(&e).contains("cost_derivs[2]"), "{e}");
}

fn policy_json() -> serde_json::Value {
    serde_json::json!({
        "K": [[[1.0, 0.0]], [[0.5, 0.5]]],
        "k": [[0.0], [1.0]],
        "pol_covar": [[[2.0]], [[1.0]]]
    })
}

#[test]
fn malformed_json_is_a_typed_error() {
    // Sanity: the well-formed document parses.
    let ok: LinGaussPolicy = serde_json::from_value(policy_json()).unwrap();
    assert_eq!((ok.horizon(), ok.dx(), ok.du()), (2, 2, 1));

    let text = policy_json().to_string();
    let e = serde_json::from_str::<LinGaussPolicy>(&text[..text.len() / 2]).unwrap_err();
    assert!(e.is_eof(), "truncated: {e}");

    let mut v = policy_json();
    v["gain"] = serde_json::json!(1.0);
    let e = serde_json::from_value::<LinGaussPolicy>(v).unwrap_err();
    assert!(e.to_string().contains("unknown field `gain`"), "{e}");

    let mut v = policy_json();
    v["K"][1][0] = serde_json::json!([0.5]);
    let e = serde_json::from_value::<LinGaussPolicy>(v).unwrap_err();
    assert!(e.to_string().contains("policy.K[1][0]"), "ragged: {e}");

    let mut v = policy_json();
    v["k"][1] = serde_json::json!([1.0, 2.0]);
    let e = serde_json::from_value::<LinGaussPolicy>(v).unwrap_err();
    assert!(e.to_string().contains("policy.k[1]"), "ragged: {e}");

    // NaN is written as null by most JSON writers.
    let nan_text = text.replacen("2.0", "null", 1);
    let e = serde_json::from_str::<LinGaussPolicy>(&nan_text).unwrap_err();
    assert!(
        e.to_string().contains("null") && e.line() == 1 && e.column() > 0,
        "{e}"
    );

    // Through `lingauss::json`, the error names the path of the null entry.
    let e = lingauss::json::from_str::<LinGaussPolicy>(&nan_text).unwrap_err();
    match &e {
        LinGaussError::Json { path, .. } => assert!(path.ends_with("][0]"), "{e}"),
        other => panic!("expected a JSON error, got {other}"),
    }
    // Trailing garbage after the document is rejected too.
    let e = lingauss::json::from_str::<LinGaussPolicy>(&format!("{text} x")).unwrap_err();
    assert!(matches!(e, LinGaussError::Json { .. }), "{e}");

    // Stacked cost derivatives: ragged per-sample arrays name the sample.
    let stacked = serde_json::json!({
        "l": [[0.0, 0.0], [0.0, 0.0]],
        "lx": [[[0.0], [0.0]], [[0.0], [0.0]]],
        "lu": [[[0.0], [0.0]], [[0.0], [0.0]]],
        "lxx": [[[[1.0]], [[1.0]]], [[[1.0]], [[1.0, 2.0]]]],
        "luu": [[[[1.0]], [[1.0]]], [[[1.0]], [[1.0]]]],
        "lux": [[[[0.0]], [[0.0]]], [[[0.0]], [[0.0]]]]
    });
    let s: StackedCostDerivativesJson = serde_json::from_value(stacked).unwrap();
    let e = s.into_per_sample().unwrap_err();
    assert!(
        e.to_string().contains("cost_derivs[1]: cost.lxx[1][0]"),
        "{e}"
    );

    // Trajectory distributions: dX beyond dX+dU and asymmetric covariances.
    let e = serde_json::from_value::<TrajDistribution>(serde_json::json!({
        "dX": 3, "mu": [[0.0, 0.0]], "sigma": [[[1.0, 0.0], [0.0, 1.0]]]
    }))
    .unwrap_err();
    assert!(e.to_string().contains("traj_distr.dX"), "{e}");
    let e = serde_json::from_value::<TrajDistribution>(serde_json::json!({
        "dX": 1, "mu": [[0.0, 0.0]], "sigma": [[[1.0, 0.5], [0.0, 1.0]]]
    }))
    .unwrap_err();
    assert!(e.to_string().contains("traj_distr.sigma[0]"), "{e}");
}

#[test]
fn trajectory_distribution_json_round_trips() {
    let p = draw(strategies::policy(3, 2, 2));
    let d = draw(strategies::dynamics(3, 2, 2));
    let m = forward(&p, &d).unwrap();
    let text = serde_json::to_string(&m).unwrap();
    let back: TrajDistribution = serde_json::from_str(&text).unwrap();
    // Numbers are written with round-trip precision and parsed with correct rounding.
    assert_eq!(back.mu_flat(), m.mu_flat());
    assert_eq!(back.sigma_flat(), m.sigma_flat());
    assert_eq!(back.horizon(), 3);
    assert_eq!(back.dx(), 2);
}

/// Regression (found by the `parse_policy` fuzz target): a subnormal covariance passed the
/// Cholesky test but its precision overflowed to infinity, so the policy wrote JSON (`null`)
/// that it could not read back. It is now rejected as numerically singular.
#[test]
fn regression_subnormal_covariance_is_rejected() {
    let text = r#"{"K":[[[0.0]]],"k":[[0.0]],"pol_covar":[[[1e-310]]]}"#;
    let e = lingauss::json::from_str::<LinGaussPolicy>(text).unwrap_err();
    assert!(e.to_string().contains("numerically singular"), "{e}");
}

/// Regression (found by `parse_policy`): an asymmetric off-diagonal pair (0.5 vs 5.5) passed the
/// symmetry test because the tolerance was relative to the largest entry (a diagonal of 1e18);
/// the policy then wrote a precision inconsistent with its covariance and could not read its
/// own JSON back. Symmetry is now judged per pair, relative to √(a_ii a_jj).
#[test]
fn regression_asymmetry_hidden_by_a_huge_diagonal_is_rejected() {
    let text = r#"{"K": [[[1.0], [-5.0]]], "k": [[0.0, 3.0]], "pol_covar": [[[2.0, 0.5], [5.5, 1111777777777777000]]]}"#;
    let e = lingauss::json::from_str::<LinGaussPolicy>(text).unwrap_err();
    assert!(e.to_string().contains("not symmetric"), "{e}");
    // Round-off asymmetry is still accepted, and stored symmetrised so the round trip is exact.
    let text = r#"{"K": [[[1.0], [-5.0]]], "k": [[0.0, 3.0]], "pol_covar": [[[2.0, 0.5], [0.5000000000000001, 3.0]]]}"#;
    let p = lingauss::json::from_str::<LinGaussPolicy>(text).unwrap();
    assert_eq!(p.covar(0)[(0, 1)], p.covar(0)[(1, 0)]);
    let again: LinGaussPolicy =
        lingauss::json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(
        serde_json::to_string(&again).unwrap(),
        serde_json::to_string(&p).unwrap()
    );
}

/// The step-wise builder names the rejected step, does not append it, and keeps the steps
/// already pushed; finishing without a step is an error.
#[test]
fn dynamics_builder_rejects_a_bad_step_and_keeps_the_rest() {
    let (dx, du) = (3, 2);
    let good = || {
        (
            Mat::<f64>::identity(dx, dx + du),
            Col::<f64>::zeros(dx),
            Mat::<f64>::identity(dx, dx),
        )
    };
    let mut b = DynamicsBuilder::new(dx, du, 3);
    let (fm, fv, s) = good();
    b.push(fm, fv, s).unwrap();
    let (fm, fv, mut s) = good();
    s[(2, 1)] = f64::NAN;
    let e = b.push(fm, fv, s).unwrap_err();
    assert!(
        matches!(&e, LinGaussError::NonFinite { what, row: 2, col: 1, .. } if what == "dynamics.dyn_covar[1]"),
        "{e}"
    );
    let (fm, fv, mut s) = good();
    s[(0, 2)] = 0.5;
    let e = b.push(fm, fv, s).unwrap_err();
    assert!(what_of(&e).contains("dynamics.dyn_covar[1]"), "{e}");
    let (_, fv, s) = good();
    let e = b.push(Mat::zeros(dx, dx), fv, s).unwrap_err();
    assert!(what_of(&e).contains("dynamics.Fm[1]"), "{e}");
    assert_eq!(b.len(), 1);
    let (fm, fv, s) = good();
    b.push(fm, fv, s).unwrap();
    let d = b
        .finish_psd_unchecked(Col::zeros(dx), Mat::identity(dx, dx))
        .unwrap();
    assert_eq!(d.horizon(), 2);
    let e = DynamicsBuilder::new(dx, du, 0)
        .finish_psd_unchecked(Col::zeros(dx), Mat::identity(dx, dx))
        .unwrap_err();
    assert!(what_of(&e).contains("at least one time step"), "{e}");
}

/// `push_lower` takes the lower triangle only: garbage above the diagonal is replaced by the
/// mirror image; a non-finite entry in the lower triangle is still rejected with its step named.
#[test]
fn dynamics_builder_push_lower_mirrors_the_lower_triangle() {
    let (dx, du) = (3, 1);
    let lower = |bad_lower: bool| {
        let mut s = Mat::<f64>::from_fn(dx, dx, |i, j| {
            if i >= j {
                1.0 + (i * dx + j) as f64
            } else {
                f64::NAN
            }
        });
        if bad_lower {
            s[(2, 0)] = f64::INFINITY;
        }
        s
    };
    let mut b = DynamicsBuilder::new(dx, du, 2);
    b.push_lower(Mat::zeros(dx, dx + du), Col::zeros(dx), lower(false))
        .unwrap();
    let e = b
        .push_lower(Mat::zeros(dx, dx + du), Col::zeros(dx), lower(true))
        .unwrap_err();
    assert!(what_of(&e).contains("dynamics.dyn_covar[1]"), "{e}");
    let e = b
        .push_lower(
            Mat::zeros(dx, dx + du),
            Col::zeros(dx),
            Mat::zeros(dx, dx + 1),
        )
        .unwrap_err();
    assert!(
        matches!(&e, LinGaussError::Shape { what, .. } if what == "dynamics.dyn_covar[1]"),
        "{e}"
    );
    let d = b
        .finish_psd_unchecked(Col::zeros(dx), Mat::identity(dx, dx))
        .unwrap();
    let s = d.dyn_covar(0);
    for i in 0..dx {
        for j in 0..dx {
            assert_eq!(s[(i, j)], 1.0 + (i.max(j) * dx + i.min(j)) as f64);
        }
    }
}
