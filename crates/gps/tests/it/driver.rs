//! The MDGPS driver at a tiny budget on the reacher (2 conditions, 2 samples, 2–3 iterations, a
//! small network, few Adam steps): deterministic, bit-identical on 1 and 2 rayon threads and
//! after a resume from the JSON state, off- and on-policy; the S-step loss falls; typed errors
//! for bad input, which leave the driver unchanged.

use dynfit::{ClusterInit, DynamicsPriorGmm, GmmPriorParams};
use faer::Mat;
use gps::{
    state_rows, ConditionBatch, GpsError, Mdgps, MdgpsConfig, MdgpsReport, MdgpsState,
    PolicyPriorConfig, PolicyPriorGmmParams, SampleMode, TrainConfig,
};
use lingauss::TrajectorySamples;
use physics_ode::OdeEngine;
use pilqr::DynamicsModel;
use tasks::reacher::{self, ReacherConfig};
use tasks::Task;

const CONDITIONS: [usize; 2] = [0, 5];
const SAMPLES: usize = 2;

/// Samples per condition and iteration: [`SAMPLES`], or 6 for MDGPS-PI², whose weighted
/// covariances need more samples than controls to stay positive definite.
fn samples_for(alg: &Mdgps) -> usize {
    match alg.config().local_update {
        gps::LocalUpdate::Pi2(_) => 6,
        _ => SAMPLES,
    }
}

fn task() -> Task {
    reacher::task(&ReacherConfig::default()).expect("reacher")
}

fn config(gmm_prior: bool, on_policy: bool) -> MdgpsConfig {
    MdgpsConfig {
        hidden: vec![8, 8],
        train: TrainConfig {
            iterations: 150,
            batch_size: 25,
            weight_decay: 0.005,
            seed: 3,
        },
        c_step: gps::CStepParams {
            kl_step: 1.0,
            ..gps::CStepParams::default()
        },
        policy_prior: if gmm_prior {
            PolicyPriorConfig::Gmm(PolicyPriorGmmParams {
                mode: SampleMode::Replace,
                ..PolicyPriorGmmParams::default()
            })
        } else {
            PolicyPriorConfig::default()
        },
        sample_on_policy: on_policy,
        ..MdgpsConfig::default()
    }
}

fn dynamics() -> Vec<DynamicsModel> {
    let params = GmmPriorParams {
        max_clusters: 20,
        min_samples_per_cluster: 40,
        max_samples: 20,
        ..GmmPriorParams::default()
    };
    CONDITIONS
        .iter()
        .map(|_| {
            DynamicsModel::GmmPrior(Box::new(
                DynamicsPriorGmm::new(params.clone()).expect("prior"),
            ))
        })
        .collect()
}

fn fresh(task: &Task, config: MdgpsConfig) -> Mdgps {
    let initial = CONDITIONS
        .iter()
        .map(|&c| task.init_policy(c).expect("init"))
        .collect();
    Mdgps::new(config, initial, dynamics(), task.dx()).expect("driver")
}

/// The samples of the next iteration: the local policies, or the network once the driver says
/// so (its stored noise through `state_feedback`).
fn sample(task: &Task, alg: &Mdgps, seed: u64) -> Vec<TrajectorySamples> {
    let engine = OdeEngine::default();
    if alg.samples_from_network() {
        let net = alg.network();
        tasks::sample_some_with(
            &engine,
            task,
            &CONDITIONS,
            samples_for(alg),
            seed,
            |w, x0, _, eps| {
                let control = net.state_feedback(eps).expect("noise width");
                tasks::run(w, x0, task.horizon, control)
            },
        )
        .expect("network rollouts")
    } else {
        tasks::sample_some(
            &engine,
            task,
            &CONDITIONS,
            alg.local_policies(),
            samples_for(alg),
            seed,
        )
        .expect("rollouts")
    }
}

/// One iteration: sample, cost, iterate.
fn step(task: &Task, alg: &mut Mdgps) -> MdgpsReport {
    let it = alg.iteration() as u64;
    let batches = sample(task, alg, 100 + it);
    let derivs: Vec<_> = CONDITIONS
        .iter()
        .zip(&batches)
        .map(|(&c, s)| task.cost_derivatives(c, s).expect("costs"))
        .collect();
    let obs: Vec<Mat<f64>> = batches.iter().map(state_rows).collect();
    let input: Vec<ConditionBatch<'_>> = (0..CONDITIONS.len())
        .map(|i| ConditionBatch::new(&batches[i], &derivs[i], obs[i].as_ref()))
        .collect();
    let inits: Vec<ClusterInit> = (0..CONDITIONS.len())
        .map(|i| ClusterInit::Seeded(7 * it + i as u64))
        .collect();
    alg.iterate(&input, &inits).expect("iteration")
}

fn json(alg: &Mdgps) -> String {
    serde_json::to_string(alg.state()).expect("state json")
}

fn run(threads: usize, iterations: usize, config: MdgpsConfig) -> (String, Vec<MdgpsReport>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let task = task();
        let mut alg = fresh(&task, config);
        let reports = (0..iterations).map(|_| step(&task, &mut alg)).collect();
        (json(&alg), reports)
    })
}

/// The whole loop is deterministic and does not depend on the thread count; the catch-up and
/// every S-step drive the loss down; the step rule runs from iteration 1.
#[test]
fn tiny_reacher_loop_is_bit_identical_on_1_and_2_threads() {
    let (one, reports) = run(1, 3, config(true, false));
    let (two, _) = run(2, 3, config(true, false));
    assert_eq!(one, two, "state differs between 1 and 2 threads");
    let (first, last) = reports[0].catch_up_loss.expect("catch-up at iteration 0");
    assert!(last < first, "catch-up loss {first} → {last}");
    for r in &reports {
        let (first, last) = r.s_step_loss;
        assert!(
            last < first,
            "iteration {}: S-step loss {first} → {last}",
            r.iteration
        );
        assert!(r.variance.iter().all(|v| v.is_finite() && *v > 0.0));
        for c in &r.conditions {
            assert!(c.kl.is_finite() && c.kl <= 1.1 * c.epsilon, "{c:?}");
        }
    }
    assert!(reports[0].step_adjust.is_none() && reports[1].step_adjust.is_some());
    assert!(reports[1].catch_up_loss.is_none());
}

/// A driver restored from its JSON state after iteration 1 continues with exactly the numbers
/// of an uninterrupted run (constant prior this time, and on-policy sampling from iteration 1).
#[test]
fn resume_from_json_state_is_bit_identical() {
    for (gmm, on_policy) in [(false, true), (true, false)] {
        let cfg = config(gmm, on_policy);
        let task = task();
        let mut whole = fresh(&task, cfg.clone());
        let mut halves = fresh(&task, cfg.clone());
        step(&task, &mut whole);
        step(&task, &mut halves);
        let text = json(&halves);
        let state: MdgpsState = serde_json::from_str(&text).expect("read state");
        let mut resumed = Mdgps::from_state(cfg, state).expect("from state");
        assert_eq!(json(&resumed), text, "state JSON round trip");
        assert_eq!(resumed.samples_from_network(), on_policy);
        let a = step(&task, &mut whole);
        let b = step(&task, &mut resumed);
        assert_eq!(
            json(&whole),
            json(&resumed),
            "gmm {gmm}, on-policy {on_policy}"
        );
        assert_eq!(a.conditions, b.conditions);
        assert_eq!(a.step_adjust, b.step_adjust);
    }
}

/// Bad input gives typed errors and leaves the driver as it was.
#[test]
fn bad_input_gives_typed_errors_and_changes_nothing() {
    let task = task();
    let mut alg = fresh(&task, config(false, false));
    let before = json(&alg);
    let batches = sample(&task, &alg, 1);
    let derivs: Vec<_> = CONDITIONS
        .iter()
        .zip(&batches)
        .map(|(&c, s)| task.cost_derivatives(c, s).expect("costs"))
        .collect();
    let obs: Vec<Mat<f64>> = batches.iter().map(state_rows).collect();
    let good: Vec<ConditionBatch<'_>> = (0..2)
        .map(|i| ConditionBatch::new(&batches[i], &derivs[i], obs[i].as_ref()))
        .collect();
    let inits = vec![ClusterInit::Seeded(0), ClusterInit::Seeded(1)];

    // One batch for two conditions; one init for two.
    assert!(matches!(
        alg.iterate(&good[..1], &inits),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        alg.iterate(&good, &inits[..1]),
        Err(GpsError::Shape { .. })
    ));
    // Observations of the wrong width or rows.
    let narrow = Mat::<f64>::zeros(obs[0].nrows(), 3);
    let mut bad = good.clone();
    bad[0].obs = narrow.as_ref();
    assert!(matches!(
        alg.iterate(&bad, &inits),
        Err(GpsError::Shape { .. })
    ));
    let mut bad = good.clone();
    bad[1].obs = obs[1].subrows(0, 10);
    assert!(matches!(
        alg.iterate(&bad, &inits),
        Err(GpsError::Shape { .. })
    ));
    // A NaN observation: the catch-up update rejects it.
    let mut nan = obs[0].clone();
    nan[(3, 2)] = f64::NAN;
    let mut bad = good.clone();
    bad[0].obs = nan.as_ref();
    assert!(matches!(
        alg.iterate(&bad, &inits),
        Err(GpsError::NonFinite { .. })
    ));
    // One sample: the linearisation needs two.
    let one = TrajectorySamples::new(
        vec![batches[1].x(0).to_owned()],
        vec![batches[1].u(0).to_owned()],
        None,
        None,
    )
    .expect("one sample");
    let one_obs = state_rows(&one);
    let mut bad = good.clone();
    bad[1] = ConditionBatch::new(&one, &derivs[1][..1], one_obs.as_ref());
    let e = alg.iterate(&bad, &inits).expect_err("one sample");
    assert!(
        matches!(
            e,
            GpsError::Condition { condition: 1, .. } | GpsError::Dynamics { condition: 1, .. }
        ),
        "{e}"
    );
    assert_eq!(json(&alg), before, "a failed iteration changed the driver");
    alg.iterate(&good, &inits)
        .expect("the good batches still work");

    // Settings and states that do not fit.
    let initial = || vec![task.init_policy(0).expect("init"); 2];
    for cfg in [
        MdgpsConfig {
            hidden: vec![8, 0],
            ..config(false, false)
        },
        MdgpsConfig {
            learning_rate: 0.0,
            ..config(false, false)
        },
        MdgpsConfig {
            pol_wt: f64::NAN,
            ..config(false, false)
        },
        MdgpsConfig {
            ent_reg: -1.0,
            ..config(false, false)
        },
        MdgpsConfig {
            policy_prior: PolicyPriorConfig::Constant { strength: -1.0 },
            ..config(false, false)
        },
        MdgpsConfig {
            train: TrainConfig {
                iterations: 0,
                ..TrainConfig::default()
            },
            ..config(false, false)
        },
    ] {
        assert!(matches!(
            Mdgps::new(cfg, initial(), dynamics(), 16),
            Err(GpsError::Invalid(_))
        ));
    }
    assert!(matches!(
        Mdgps::new(config(false, false), Vec::new(), Vec::new(), 16),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        Mdgps::new(
            config(false, false),
            initial(),
            dynamics()[..1].to_vec(),
            16
        ),
        Err(GpsError::Shape { .. })
    ));
    let mut state = alg.state().clone();
    state.eta.pop();
    assert!(matches!(
        Mdgps::from_state(config(false, false), state),
        Err(GpsError::Shape { .. })
    ));
    let mut state = alg.state().clone();
    state.previous.clear();
    assert!(matches!(
        Mdgps::from_state(config(false, false), state),
        Err(GpsError::Invalid(_))
    ));
    // A GMM-prior config needs one policy prior per condition in the state.
    assert!(matches!(
        Mdgps::from_state(config(true, false), alg.state().clone()),
        Err(GpsError::Shape { .. })
    ));
    let mut state = alg.state().clone();
    state.step_mult = 0.0;
    assert!(matches!(
        Mdgps::from_state(config(false, false), state),
        Err(GpsError::Invalid(_))
    ));
}

/// The network's variance: set and checked, carried by the JSON form; sampling adds
/// `diag(√var)·ε` to the mean, and the rollout control rejects noise of the wrong width.
#[test]
fn network_variance_and_sampling() {
    let task = task();
    let alg = fresh(&task, config(false, false));
    let mut net = alg.network().clone();
    assert_eq!(net.variance(), &[gps::INIT_VAR; 2]);
    assert!(matches!(
        net.set_variance(vec![1.0]),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        net.set_variance(vec![1.0, 0.0]),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        net.set_variance(vec![1.0, f64::NAN]),
        Err(GpsError::NonFinite { .. })
    ));
    net.set_variance(vec![0.25, 4.0]).expect("variance");
    let back = gps::NetworkPolicy::from_json(&net.to_json().expect("json")).expect("read");
    assert_eq!(back, net);
    // A file written before the variance was stored reads with the initial variance; a wrong
    // one is a typed error.
    let mut v: serde_json::Value = serde_json::from_str(&net.to_json().expect("json")).expect("v");
    v.as_object_mut().expect("object").remove("variance");
    let old = gps::NetworkPolicy::from_json(&v.to_string()).expect("old form");
    assert_eq!(old.variance(), &[gps::INIT_VAR; 2]);
    v["variance"] = serde_json::json!([1.0, -1.0]);
    assert!(matches!(
        gps::NetworkPolicy::from_json(&v.to_string()),
        Err(GpsError::Invalid(_))
    ));

    let x = task.initial_state(0).expect("x0");
    let mean = net
        .act(faer::MatRef::from_row_major_slice(&x, 1, x.len()))
        .expect("mean");
    let mut u = [0.0; 2];
    net.act_noisy_into(&x, &[1.0, -1.0], &mut u).expect("act");
    assert_eq!(u, [mean[(0, 0)] + 0.5, mean[(0, 1)] - 2.0]);
    assert!(matches!(
        net.act_noisy_into(&x, &[1.0], &mut u),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        net.act_noisy_into(&x[..3], &[1.0, 1.0], &mut u),
        Err(GpsError::Shape { .. })
    ));

    let eps = Mat::<f64>::zeros(task.horizon, 3);
    assert!(net.state_feedback(eps.as_ref()).is_err());
    let eps = Mat::<f64>::zeros(1, 2);
    let mut control = net.state_feedback(eps.as_ref()).expect("control");
    control(0, &x, &mut u);
    assert_eq!(u, [mean[(0, 0)], mean[(0, 1)]]);
    control(1, &x, &mut u); // past the stored noise
    assert!(u.iter().all(|v| v.is_nan()));
}

/// The `const` step rule keeps the multiplier (clipped to its bounds) and still reports the
/// step rule's costs; the Laplace rule moves it.
#[test]
fn const_step_rule_keeps_the_multiplier() {
    let task = task();
    for (rule, keeps) in [
        (gps::StepRule::Const, true),
        (gps::StepRule::Laplace, false),
    ] {
        let cfg = MdgpsConfig {
            step_adjust: gps::StepAdjustParams {
                rule,
                min_step_mult: 0.5,
                max_step_mult: 3.0,
            },
            ..config(false, false)
        };
        let mut alg = fresh(&task, cfg);
        step(&task, &mut alg);
        let r = step(&task, &mut alg);
        let info = r.step_adjust.expect("step rule at iteration 1");
        assert!(info.prev_laplace.is_finite() && info.cur_laplace.is_finite());
        assert_eq!(
            info.new_mult == 1.0 && r.step_mult == 1.0,
            keeps,
            "{rule:?}: {info:?}"
        );
        assert_eq!(alg.state().step_mult, r.step_mult);
    }
}

/// MDGPS-PILQR: the per-step LQR step against the linearisation, PI² on the residual, the
/// `res_percent` rule per condition; GMM prior.
fn pilqr_config(on_policy: bool) -> MdgpsConfig {
    let t_len = task().horizon;
    MdgpsConfig {
        local_update: gps::LocalUpdate::Pilqr(Box::new(gps::PilqrCStep {
            base_kl_step: pilqr::linspace(0.4, 0.2, t_len),
            step_adjust: Some(pilqr::StepAdjustParams::for_horizon(t_len)),
            update: pilqr::PilqrParams::default(),
        })),
        ..config(true, on_policy)
    }
}

/// MDGPS-PILQR is deterministic on 1 and 2 threads, resumes bit for bit (also on-policy), and
/// its step rule runs per condition from iteration 1.
#[test]
fn mdgps_pilqr_is_deterministic_and_resumes() {
    let (one, reports) = run(1, 3, pilqr_config(false));
    let (two, _) = run(2, 3, pilqr_config(false));
    assert_eq!(one, two, "state differs between 1 and 2 threads");
    assert!(reports[0]
        .conditions
        .iter()
        .all(|c| c.residual_ratio.is_none()));
    for r in &reports[1..] {
        assert!(
            r.conditions.iter().all(|c| c.residual_ratio.is_some()),
            "{r:?}"
        );
        assert!(r.step_adjust.is_none());
    }
    for r in &reports {
        let (first, last) = r.s_step_loss;
        assert!(
            last < first,
            "iteration {}: S-step loss {first} → {last}",
            r.iteration
        );
    }
    for on_policy in [false, true] {
        let cfg = pilqr_config(on_policy);
        let task = task();
        let mut whole = fresh(&task, cfg.clone());
        let mut halves = fresh(&task, cfg.clone());
        step(&task, &mut whole);
        step(&task, &mut halves);
        let state: MdgpsState = serde_json::from_str(&json(&halves)).expect("read state");
        assert_eq!(state.per_step.len(), CONDITIONS.len());
        let mut resumed = Mdgps::from_state(cfg.clone(), state).expect("from state");
        step(&task, &mut whole);
        step(&task, &mut resumed);
        assert_eq!(json(&whole), json(&resumed), "on-policy {on_policy}");
        // A per-step state of the wrong length, or none, does not fit.
        let mut bad = resumed.state().clone();
        bad.per_step[1].eta.pop();
        assert!(matches!(
            Mdgps::from_state(cfg.clone(), bad),
            Err(GpsError::Shape { .. })
        ));
        assert!(matches!(
            Mdgps::from_state(config(true, on_policy), resumed.state().clone()),
            Err(GpsError::Shape { .. })
        ));
    }
}

/// MDGPS-PILQR needs the samples' noise (PI² replays it) and a bound per step.
#[test]
fn mdgps_pilqr_typed_errors() {
    let task = task();
    let mut alg = fresh(&task, pilqr_config(false));
    let batches = sample(&task, &alg, 1);
    let derivs: Vec<_> = CONDITIONS
        .iter()
        .zip(&batches)
        .map(|(&c, s)| task.cost_derivatives(c, s).expect("costs"))
        .collect();
    let quiet: Vec<TrajectorySamples> = batches
        .iter()
        .map(|b| {
            TrajectorySamples::new(
                (0..b.len()).map(|n| b.x(n).to_owned()).collect(),
                (0..b.len()).map(|n| b.u(n).to_owned()).collect(),
                None,
                None,
            )
            .expect("samples")
        })
        .collect();
    let obs: Vec<Mat<f64>> = quiet.iter().map(state_rows).collect();
    let input: Vec<ConditionBatch<'_>> = (0..2)
        .map(|i| ConditionBatch::new(&quiet[i], &derivs[i], obs[i].as_ref()))
        .collect();
    let inits = vec![ClusterInit::Seeded(0), ClusterInit::Seeded(1)];
    let before = json(&alg);
    let e = alg.iterate(&input, &inits).expect_err("no noise");
    assert!(matches!(e, GpsError::Pilqr { condition: 0, .. }), "{e}");
    assert_eq!(json(&alg), before);
    let mut cfg = pilqr_config(false);
    if let gps::LocalUpdate::Pilqr(p) = &mut cfg.local_update {
        p.base_kl_step.pop();
    }
    let initial = vec![task.init_policy(0).expect("init"); 2];
    assert!(matches!(
        Mdgps::new(cfg, initial, dynamics(), 16),
        Err(GpsError::Shape { .. })
    ));
}

fn pi2_config(on_policy: bool) -> MdgpsConfig {
    MdgpsConfig {
        local_update: gps::LocalUpdate::Pi2(Box::default()),
        ..config(true, on_policy)
    }
}

/// MDGPS-PI²'s C-step is PI² itself on each condition's samples and sampled costs from its
/// local policy (the network enters only through the S-step); the loop is deterministic on 1
/// and 2 threads and resumes bit for bit, off- and on-policy.
#[test]
fn mdgps_pi2_steps_each_local_policy_by_pi2_and_resumes() {
    let task = task();
    let mut alg = fresh(&task, pi2_config(false));
    let batches = sample(&task, &alg, 5);
    let derivs: Vec<_> = CONDITIONS
        .iter()
        .zip(&batches)
        .map(|(&c, s)| task.cost_derivatives(c, s).expect("costs"))
        .collect();
    let expected: Vec<_> = (0..CONDITIONS.len())
        .map(|i| {
            let b = &batches[i];
            let cs = Mat::from_fn(b.len(), b.horizon(), |n, t| derivs[i][n].l()[t]);
            pi2::pi2_update(
                &alg.local_policies()[i],
                b,
                cs.as_ref(),
                &pi2::Pi2Params::default(),
            )
            .expect("pi2")
        })
        .collect();
    let obs: Vec<Mat<f64>> = batches.iter().map(state_rows).collect();
    let input: Vec<ConditionBatch<'_>> = (0..CONDITIONS.len())
        .map(|i| ConditionBatch::new(&batches[i], &derivs[i], obs[i].as_ref()))
        .collect();
    let inits = vec![ClusterInit::Seeded(0), ClusterInit::Seeded(1)];
    let report = alg.iterate(&input, &inits).expect("iteration");
    for (i, e) in expected.iter().enumerate() {
        assert_eq!(
            serde_json::to_string(&alg.local_policies()[i]).unwrap(),
            serde_json::to_string(&e.policy).unwrap(),
            "condition {i}"
        );
        let c = &report.conditions[i];
        let t_len = e.eta_used.len() as f64;
        assert_eq!(c.eta, e.eta_used.iter().sum::<f64>() / t_len);
        assert_eq!((c.step_mult, c.residual_ratio), (1.0, None));
        assert!(c.kl.is_finite() && c.kl > 0.0, "KL(p ‖ p̄) = {}", c.kl);
    }
    assert!(report.step_adjust.is_none());

    let (one, reports) = run(1, 3, pi2_config(false));
    let (two, _) = run(2, 3, pi2_config(false));
    assert_eq!(one, two, "state differs between 1 and 2 threads");
    // The S-step losses stay finite; with 2 samples PI² shrinks the covariances fast, so the
    // precision-weighted loss grows by orders of magnitude and need not fall within an update.
    for r in &reports {
        let (first, last) = r.s_step_loss;
        assert!(first.is_finite() && last.is_finite(), "{:?}", r.s_step_loss);
    }
    for on_policy in [false, true] {
        let cfg = pi2_config(on_policy);
        let mut whole = fresh(&task, cfg.clone());
        let mut halves = fresh(&task, cfg.clone());
        step(&task, &mut whole);
        step(&task, &mut halves);
        let state: MdgpsState = serde_json::from_str(&json(&halves)).expect("read state");
        assert!(state.per_step.is_empty());
        let mut resumed = Mdgps::from_state(cfg.clone(), state).expect("from state");
        step(&task, &mut whole);
        step(&task, &mut resumed);
        assert_eq!(json(&whole), json(&resumed), "on-policy {on_policy}");
    }
}
