//! The MDGPS pieces on small synthetic problems: the GMM policy prior's window, cluster count
//! and warm start, the linearisation through it, the C-step's bound, the step rule's clips, and
//! the typed errors of every entry point.

use dynfit::ClusterInit;
use faer::{col, mat, Col, Mat, MatRef};
use gps::{
    c_step, linearize, policy_variance, step_adjust, train, Adam, CStepParams, GpsError, Mlp,
    NetworkPolicy, PolicyFitData, PolicyPriorGmm, PolicyPriorGmmParams, PriorSamples, SStepTargets,
    SampleMode, StepAdjustCondition, StepAdjustParams, StepRule, TrainConfig, INIT_POL_WT,
    NEW_MULT_CLIP,
};
use lingauss::{LinGaussDynamics, LinGaussPolicy, QuadraticCost};

use crate::common::random_mat;

/// `û = o·[1, −2; 0.5, 1] + [0.3, −0.1]` on two-dimensional observations.
fn linear_action(o: MatRef<'_, f64>) -> gps::Result<Mat<f64>> {
    let w = mat![[1.0, -2.0], [0.5, 1.0]];
    let b = [0.3, -0.1];
    Ok(Mat::from_fn(o.nrows(), 2, |r, j| {
        o[(r, 0)] * w[(0, j)] + o[(r, 1)] * w[(1, j)] + b[j]
    }))
}

fn params(max_samples: usize, mode: SampleMode) -> PolicyPriorGmmParams {
    PolicyPriorGmmParams {
        min_samples_per_cluster: 10,
        max_clusters: 3,
        max_samples,
        mode,
        ..PolicyPriorGmmParams::default()
    }
}

fn samples(m: &Mat<f64>, t_len: usize) -> PriorSamples<'_> {
    PriorSamples {
        horizon: t_len,
        states: m.as_ref(),
        obs: m.as_ref(),
    }
}

#[test]
fn the_window_keeps_exactly_max_samples_in_add_mode_and_the_new_ones_in_replace_mode() {
    let t_len = 5;
    let a = random_mat(3 * t_len, 2, 1);
    let b = random_mat(4 * t_len, 2, 2);
    for (mode, kept) in [(SampleMode::Add, 5), (SampleMode::Replace, 4)] {
        let mut prior = PolicyPriorGmm::new(params(5, mode)).unwrap();
        prior
            .update(&samples(&a, t_len), &ClusterInit::Seeded(3), linear_action)
            .unwrap();
        assert_eq!(prior.num_trajectories(), 3);
        let mut rows_seen = 0;
        prior
            .update(&samples(&b, t_len), &ClusterInit::Seeded(3), |o| {
                rows_seen = o.nrows();
                linear_action(o)
            })
            .unwrap();
        assert_eq!(prior.num_trajectories(), kept, "{mode:?}");
        assert_eq!(rows_seen, kept * t_len, "{mode:?}: û for the whole window");
        // The newest trajectories, oldest first: the last of `a` (in add mode), then `b`.
        let all: Vec<MatRef<'_, f64>> = (0..3)
            .map(|n| a.subrows(n * t_len, t_len))
            .chain((0..4).map(|n| b.subrows(n * t_len, t_len)))
            .collect();
        for k in 0..kept {
            assert_eq!(
                prior.window_states(k).unwrap(),
                all[7 - kept + k],
                "{mode:?}: trajectory {k}"
            );
        }
        assert!(prior.window_states(kept).is_none());
    }
}

#[test]
fn the_cluster_count_follows_the_data_and_a_change_reinitialises() {
    let t_len = 5;
    let mut prior = PolicyPriorGmm::new(params(20, SampleMode::Add)).unwrap();
    // 3·5 = 15 points, ⌊15/10⌋ = 1: K = max(2, 1) = 2.
    let first = random_mat(3 * t_len, 2, 4);
    let info = prior
        .update(
            &samples(&first, t_len),
            &ClusterInit::Seeded(1),
            linear_action,
        )
        .unwrap();
    assert!(info.initialized);
    assert_eq!((info.num_clusters, info.num_points), (2, 15));
    // 6 trajectories, 30 points: K = 3, a new GMM.
    let second = random_mat(3 * t_len, 2, 5);
    let info = prior
        .update(
            &samples(&second, t_len),
            &ClusterInit::Seeded(1),
            linear_action,
        )
        .unwrap();
    assert!(info.initialized);
    assert_eq!((info.num_clusters, info.num_points), (3, 30));
    assert_eq!(prior.gmm().unwrap().n_init(), 30);
    // 9 trajectories, ⌊45/10⌋ = 4 > max_clusters: K stays 3, warm start, N_gmm frozen.
    let third = random_mat(3 * t_len, 2, 6);
    let info = prior
        .update(
            &samples(&third, t_len),
            &ClusterInit::Seeded(1),
            linear_action,
        )
        .unwrap();
    assert!(!info.initialized);
    assert_eq!((info.num_clusters, info.num_points), (3, 45));
    assert_eq!(prior.gmm().unwrap().n_init(), 30);
}

/// With a weak GMM prior the linearisation of an exactly linear network is that network.
#[test]
fn a_weak_gmm_prior_recovers_an_exact_linear_policy() {
    let (n, t_len) = (30, 3);
    let x = random_mat(n * t_len, 2, 9);
    let mut prior = PolicyPriorGmm::new(PolicyPriorGmmParams {
        strength: 1e-9,
        ..params(20, SampleMode::Add)
    })
    .unwrap();
    prior
        .update(&samples(&x, t_len), &ClusterInit::Seeded(2), linear_action)
        .unwrap();
    let u = linear_action(x.as_ref()).unwrap();
    let sig = vec![Mat::<f64>::identity(2, 2) * faer::Scale(0.2); n * t_len];
    let data = PolicyFitData {
        horizon: t_len,
        states: x.as_ref(),
        pol_mu: u.as_ref(),
        pol_sig: &sig,
    };
    let pol = linearize(&data, &prior).unwrap();
    let w = mat![[1.0, -2.0], [0.5, 1.0]];
    for t in 0..t_len {
        for i in 0..2 {
            assert!((pol.offset(t)[i] - [0.3, -0.1][i]).abs() < 1e-6, "t {t}: k");
            assert!((pol.covar(t)[(i, i)] - 0.2).abs() < 1e-6, "t {t}: S");
            for j in 0..2 {
                // K = Wᵀ: û_i = Σ_j o_j W[j][i].
                assert!((pol.gain(t)[(i, j)] - w[(j, i)]).abs() < 1e-6, "t {t}: K");
            }
        }
    }
}

#[test]
fn the_gmm_prior_state_round_trips_bit_for_bit_and_resumes_identically() {
    let t_len = 4;
    let mut prior = PolicyPriorGmm::new(params(5, SampleMode::Add)).unwrap();
    let empty = PolicyPriorGmm::from_json(&prior.to_json().unwrap()).unwrap();
    assert_eq!(empty, prior);
    for seed in [21, 22] {
        let x = random_mat(3 * t_len, 2, seed);
        prior
            .update(
                &samples(&x, t_len),
                &ClusterInit::Seeded(seed),
                linear_action,
            )
            .unwrap();
    }
    let mut back = PolicyPriorGmm::from_json(&prior.to_json().unwrap()).unwrap();
    assert_eq!(back, prior);
    let x = random_mat(3 * t_len, 2, 23);
    let a = prior
        .update(&samples(&x, t_len), &ClusterInit::Seeded(0), linear_action)
        .unwrap();
    let b = back
        .update(&samples(&x, t_len), &ClusterInit::Seeded(0), linear_action)
        .unwrap();
    assert_eq!((a, &back), (b, &prior));

    // Malformed or inconsistent states.
    let good: serde_json::Value = serde_json::from_str(&prior.to_json().unwrap()).unwrap();
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        PolicyPriorGmm::from_json(&v.to_string())
    };
    assert!(matches!(
        PolicyPriorGmm::from_json("{"),
        Err(GpsError::Json(_))
    ));
    assert!(matches!(
        with(&|v| v["extra"] = 1.into()),
        Err(GpsError::Json(_))
    ));
    assert!(matches!(
        with(&|v| v["obs"].as_array_mut().unwrap().truncate(1)),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        with(&|v| v["states"][1][0] = serde_json::json!([1.0])),
        Err(GpsError::LinGauss(_))
    ));
    assert!(matches!(
        with(&|v| v["gmm"] = serde_json::Value::Null),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        with(&|v| v["params"]["max_samples"] = 0.into()),
        Err(GpsError::Invalid(_))
    ));
}

#[test]
fn the_gmm_prior_gives_typed_errors() {
    let t_len = 4;
    let x = random_mat(3 * t_len, 2, 11);
    let bad = |p: PolicyPriorGmmParams| matches!(PolicyPriorGmm::new(p), Err(GpsError::Invalid(_)));
    let ok = params(20, SampleMode::Add);
    assert!(bad(PolicyPriorGmmParams {
        max_clusters: 0,
        ..ok.clone()
    }));
    assert!(bad(PolicyPriorGmmParams {
        max_samples: 0,
        ..ok.clone()
    }));
    assert!(bad(PolicyPriorGmmParams {
        min_samples_per_cluster: 0,
        ..ok.clone()
    }));
    assert!(bad(PolicyPriorGmmParams {
        strength: 0.0,
        ..ok.clone()
    }));
    assert!(bad(PolicyPriorGmmParams {
        strength: f64::NAN,
        ..ok.clone()
    }));

    let mut prior = PolicyPriorGmm::new(ok).unwrap();
    assert!(matches!(prior.eval(x.as_ref()), Err(GpsError::Invalid(_))));
    let init = ClusterInit::Seeded(0);
    let update =
        |prior: &mut PolicyPriorGmm, s: &PriorSamples<'_>| prior.update(s, &init, linear_action);
    let short = x.subrows(0, 3 * t_len - 1);
    let s = PriorSamples {
        obs: short,
        ..samples(&x, t_len)
    };
    assert!(matches!(
        update(&mut prior, &s),
        Err(GpsError::Shape { .. })
    ));
    let s = PriorSamples {
        horizon: 0,
        ..samples(&x, t_len)
    };
    assert!(matches!(update(&mut prior, &s), Err(GpsError::Invalid(_))));
    let s = PriorSamples {
        horizon: 5,
        ..samples(&x, t_len)
    };
    assert!(matches!(update(&mut prior, &s), Err(GpsError::Invalid(_))));
    let no_cols = Mat::<f64>::zeros(3 * t_len, 0);
    let s = PriorSamples {
        states: no_cols.as_ref(),
        ..samples(&x, t_len)
    };
    assert!(matches!(update(&mut prior, &s), Err(GpsError::Invalid(_))));
    let mut nan = x.clone();
    nan[(2, 1)] = f64::NAN;
    assert!(matches!(
        update(&mut prior, &samples(&nan, t_len)),
        Err(GpsError::NonFinite { .. })
    ));
    let r = prior.update(&samples(&x, t_len), &init, |o| {
        Ok(Mat::zeros(o.nrows() - 1, 2))
    });
    assert!(matches!(r, Err(GpsError::Shape { .. })));
    let r = prior.update(&samples(&x, t_len), &init, |o| {
        Ok(Mat::from_fn(o.nrows(), 2, |_, _| f64::INFINITY))
    });
    assert!(matches!(r, Err(GpsError::NonFinite { .. })));
    let r = prior.update(
        &samples(&x, t_len),
        &ClusterInit::Assignment(vec![7; 12]),
        linear_action,
    );
    assert!(matches!(r, Err(GpsError::DynFit(_))));
    // Nothing above changed the prior.
    assert_eq!(prior.num_trajectories(), 0);
    assert!(prior.gmm().is_none());

    prior
        .update(&samples(&x, t_len), &init, linear_action)
        .unwrap();
    // Another horizon or width than the window's.
    let longer = random_mat(2 * (t_len + 1), 2, 12);
    assert!(matches!(
        update(&mut prior, &samples(&longer, t_len + 1)),
        Err(GpsError::Shape { .. })
    ));
    let wide = random_mat(3 * t_len, 3, 13);
    assert!(matches!(
        update(&mut prior, &samples(&wide, t_len)),
        Err(GpsError::Shape { .. })
    ));
    // Points of the wrong width.
    assert!(matches!(prior.eval(x.as_ref()), Err(GpsError::DynFit(_))));
}

#[test]
fn the_policy_variance_gives_typed_errors() {
    let p = vec![mat![[2.0, 0.1], [0.1, 4.0]]; 3];
    let w = [1.0, 0.5, 1.5];
    // A = Σ P / Σ w: diag (6, 12) / 3.
    let var = policy_variance(&p, &w, 0.0).unwrap();
    assert_eq!(var, [0.5, 0.25]);
    // + 2·NT·ent_reg on the diagonal: (6 + 6, 12 + 6) / 3.
    let var = policy_variance(&p, &w, 1.0).unwrap();
    assert!((var[0] - 0.25).abs() < 1e-15 && (var[1] - 1.0 / 6.0).abs() < 1e-15);

    assert!(matches!(
        policy_variance(&[], &[], 0.0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        policy_variance(&p, &w[..2], 0.0),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        policy_variance(&p, &[0.0; 3], 0.0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        policy_variance(&p, &w, -1.0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        policy_variance(&p, &[1.0, f64::NAN, 1.0], 0.0),
        Err(GpsError::NonFinite { .. })
    ));
    let rect = vec![Mat::<f64>::zeros(2, 3); 3];
    assert!(matches!(
        policy_variance(&rect, &w, 0.0),
        Err(GpsError::Invalid(_))
    ));
    let mixed = vec![p[0].clone(), Mat::identity(3, 3), p[0].clone()];
    assert!(matches!(
        policy_variance(&mixed, &w, 0.0),
        Err(GpsError::Shape { .. })
    ));
    let neg = vec![mat![[-2.0, 0.0], [0.0, 1.0]]; 3];
    assert!(matches!(
        policy_variance(&neg, &w, 0.0),
        Err(GpsError::Invalid(_))
    ));
}

/// A scalar integrator `x' = x + u + N(0, 0.01)`, `x0 ~ N(1, 0.01)`, cost `½x² + 0.05u²`.
struct Scalar {
    dynamics: LinGaussDynamics,
    cost: QuadraticCost,
    broad: LinGaussPolicy,
}

fn scalar(t_len: usize) -> Scalar {
    Scalar {
        dynamics: LinGaussDynamics::new(
            vec![mat![[1.0, 1.0]]; t_len],
            vec![Col::zeros(1); t_len],
            vec![mat![[0.01]]; t_len],
            col![1.0],
            mat![[0.01]],
        )
        .unwrap(),
        cost: QuadraticCost::new(
            vec![0.0; t_len],
            vec![Col::zeros(2); t_len],
            vec![mat![[1.0, 0.0], [0.0, 0.1]]; t_len],
        )
        .unwrap(),
        broad: LinGaussPolicy::new(
            vec![mat![[0.0]]; t_len],
            vec![col![0.0]; t_len],
            vec![mat![[1.0]]; t_len],
        )
        .unwrap(),
    }
}

#[test]
fn the_c_step_meets_its_bound_and_lowers_the_cost() {
    let t_len = 6;
    let p = scalar(t_len);
    let params = CStepParams {
        kl_step: 0.05,
        ..CStepParams::default()
    };
    let step_mult = 1.5;
    let sol = c_step(&p.dynamics, &p.cost, &p.broad, 1.0, step_mult, &params).unwrap();
    let eps = 0.05 * step_mult * t_len as f64;
    assert!((sol.epsilon - eps).abs() < 1e-15);
    assert!(
        sol.converged && (sol.kl_total - eps).abs() < 0.1 * eps,
        "KL {}",
        sol.kl_total
    );
    let before = gps::laplace_cost(&p.broad, &p.dynamics, &p.cost).unwrap();
    let after = gps::laplace_cost(&sol.policy, &p.dynamics, &p.cost).unwrap();
    assert!(after < before, "{after} ≥ {before}");

    let bad = |kl_step: f64, step_mult: f64| {
        let params = CStepParams {
            kl_step,
            ..CStepParams::default()
        };
        c_step(&p.dynamics, &p.cost, &p.broad, 1.0, step_mult, &params)
    };
    assert!(matches!(bad(0.0, 1.0), Err(GpsError::Invalid(_))));
    assert!(matches!(bad(0.2, f64::NAN), Err(GpsError::Invalid(_))));
    assert!(matches!(
        c_step(&p.dynamics, &p.cost, &p.broad, 0.0, 1.0, &params),
        Err(GpsError::KlLqr(_))
    ));
    let other = scalar(t_len + 1);
    assert!(matches!(
        c_step(&p.dynamics, &p.cost, &other.broad, 1.0, 1.0, &params),
        Err(GpsError::KlLqr(_))
    ));
}

#[test]
fn the_step_rule_clips_and_gives_typed_errors() {
    let t_len = 6;
    let p = scalar(t_len);
    let better = c_step(
        &p.dynamics,
        &p.cost,
        &p.broad,
        1.0,
        1.0,
        &CStepParams::default(),
    )
    .unwrap()
    .policy;
    let cs = Mat::from_fn(3, t_len, |i, t| (i + t) as f64);
    let cond = |prev_lg, cur_nn| StepAdjustCondition {
        prev_nn: &p.broad,
        prev_lg,
        prev_dynamics: &p.dynamics,
        prev_cost: &p.cost,
        prev_cs: cs.as_ref(),
        cur_nn,
        cur_dynamics: &p.dynamics,
        cur_cost: &p.cost,
        cur_cs: cs.as_ref(),
    };
    let params = StepAdjustParams::default();
    // Nothing predicted, nothing gained: 0/(2·1e-4) = 0, clipped up to 0.1.
    let info = step_adjust(&[cond(&p.broad, &p.broad)], 2.0, &params).unwrap();
    assert_eq!((info.predicted_impr, info.actual_impr), (0.0, 0.0));
    assert_eq!(info.new_mult, NEW_MULT_CLIP.0);
    assert!((info.step_mult - 0.2).abs() < 1e-15);
    // Gained all that was predicted: the gap floor makes the factor huge, clipped to 5, then
    // the multiplier to max_step_mult.
    let info = step_adjust(&[cond(&better, &better)], 3.0, &params).unwrap();
    assert!(info.predicted_impr > 0.0);
    assert_eq!(info.new_mult, NEW_MULT_CLIP.1);
    assert_eq!(info.step_mult, params.max_step_mult);
    // Two conditions: the costs are averaged.
    let two = step_adjust(
        &[cond(&better, &better), cond(&p.broad, &p.broad)],
        3.0,
        &params,
    )
    .unwrap();
    assert!((two.predicted_impr - 0.5 * info.predicted_impr).abs() < 1e-12);
    // 'mc' compares the sampled costs.
    let mc = StepAdjustParams {
        rule: StepRule::Mc,
        ..params
    };
    let info = step_adjust(&[cond(&better, &better)], 1.0, &mc).unwrap();
    let sampled = (0..3)
        .map(|i| (0..t_len).map(|t| (i + t) as f64).sum::<f64>())
        .sum::<f64>()
        / 3.0;
    assert_eq!((info.prev_mc, info.cur_mc), (sampled, sampled));
    assert!((info.predicted_impr - (sampled - info.prev_predicted)).abs() < 1e-12);
    assert_eq!(info.actual_impr, 0.0);

    let c = cond(&better, &better);
    assert!(matches!(
        step_adjust(&[], 1.0, &params),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        step_adjust(&[c], 0.0, &params),
        Err(GpsError::Invalid(_))
    ));
    let inverted = StepAdjustParams {
        min_step_mult: 2.0,
        max_step_mult: 1.0,
        ..params
    };
    assert!(matches!(
        step_adjust(&[c], 1.0, &inverted),
        Err(GpsError::Invalid(_))
    ));
    let mut nan = cs.clone();
    nan[(1, 1)] = f64::NAN;
    let c_nan = StepAdjustCondition {
        cur_cs: nan.as_ref(),
        ..c
    };
    assert!(matches!(
        step_adjust(&[c_nan], 1.0, &params),
        Err(GpsError::NonFinite { .. })
    ));
    let empty = Mat::<f64>::zeros(0, t_len);
    let c_empty = StepAdjustCondition {
        prev_cs: empty.as_ref(),
        ..c
    };
    assert!(matches!(
        step_adjust(&[c_empty], 1.0, &params),
        Err(GpsError::Invalid(_))
    ));
    let other = scalar(t_len + 1);
    let c_other = StepAdjustCondition {
        cur_nn: &other.broad,
        ..c
    };
    assert!(matches!(
        step_adjust(&[c_other], 1.0, &params),
        Err(GpsError::LinGauss(_))
    ));
}

#[test]
fn the_s_step_targets_feed_training_and_give_typed_errors() {
    let t_len = 6;
    let p = scalar(t_len);
    let local = c_step(
        &p.dynamics,
        &p.cost,
        &p.broad,
        1.0,
        1.0,
        &CStepParams::default(),
    )
    .unwrap()
    .policy;
    let states = random_mat(4 * t_len, 1, 31);
    let pol_wt = vec![INIT_POL_WT; t_len];
    let targets = SStepTargets::new(&local, states.as_ref(), &pol_wt).unwrap();
    for r in 0..4 * t_len {
        let t = r % t_len;
        let mu = local.gain(t)[(0, 0)] * states[(r, 0)] + local.offset(t)[0];
        assert!((targets.target_mu[(r, 0)] - mu).abs() < 1e-15, "row {r}");
        assert_eq!(targets.target_prc[r], local.precision(t).to_owned());
        assert_eq!(targets.weights[r], INIT_POL_WT);
    }
    // The targets train a network directly.
    let mut policy = NetworkPolicy::new(Mlp::new(&[1, 4, 1], 3).unwrap());
    let mut adam = Adam::new(policy.net().params().len(), 1e-2).unwrap();
    let cfg = TrainConfig {
        iterations: 20,
        batch_size: 8,
        weight_decay: 0.0,
        seed: 1,
    };
    let report = train(
        &mut policy,
        &mut adam,
        &targets.train_data(states.as_ref()),
        &cfg,
    )
    .unwrap();
    assert_eq!(report.losses.len(), 20);

    let wide = random_mat(4 * t_len, 2, 32);
    assert!(matches!(
        SStepTargets::new(&local, wide.as_ref(), &pol_wt),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        SStepTargets::new(&local, states.as_ref(), &pol_wt[1..]),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        SStepTargets::new(&local, states.subrows(0, 4 * t_len - 1), &pol_wt),
        Err(GpsError::Invalid(_))
    ));
    let mut nan = states.clone();
    nan[(3, 0)] = f64::NAN;
    assert!(matches!(
        SStepTargets::new(&local, nan.as_ref(), &pol_wt),
        Err(GpsError::NonFinite { .. })
    ));
}
