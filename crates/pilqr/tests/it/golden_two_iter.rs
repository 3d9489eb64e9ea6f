//! Conformance of the whole PILQR iteration with the reference (`pilqr_two_iter_*.json`;
//! docs/reference.md §7.3, crates/golden/README.md "Integration files"): two iterations of
//! `AlgorithmTrajOptPILQR.iteration` on the recorded samples — dynamics fit (plain regression, or
//! the GMM prior from the recorded initial assignment), all in `Fidelity::Reference`, cost
//! expansion from the synthetic cost, the residual step rule from the second iteration, and the
//! update with the reference's per-step LQR search. Tolerance 1e-4 (the PI² temperature is our
//! exact dual root where the reference ran L-BFGS-B); each iteration is fed the recorded samples,
//! and each later one starts from the recorded controller, LQR duals and step multipliers. Every
//! hyper-parameter is fed into our settings or asserted to be the one behaviour we implement
//! ([`crate::golden_settings`]).
//!
//! Not used: `true_system` and `np_random_seed_before_iteration` (how the reference drew the
//! samples and the GMM's initial assignment; both are recorded, and fed as recorded). No dual
//! search trace is stored.

use cost::{eval_samples, CostConfig, SyntheticCostParams};
use dynfit::{ClusterInit, DynamicsPriorGmm, FitParams, GmmPriorParams};
use golden::{
    assert_close, assert_fields, get, HyperParams, Tol, Value, COST_KEYS, DYNAMICS_KEYS,
    POLICY_KEYS,
};
use lingauss::{expand_cost, Fidelity, LinGaussPolicy, TrajectorySamples};
use pilqr::{
    DynamicsModel, Pilqr, PilqrConfig, PilqrParams, SampleBatch, StepAdjustParams,
    TrajectoryOptimizer,
};

use crate::golden_settings::{lqr_params, pi2_params};

const REL: f64 = 1e-4;
const ABS: f64 = 1e-8;
/// 1e-4 relative with an absolute floor of 1e-4 × the array's largest entry: the upstream
/// differences (float32 ramps in the reference's cost, 2e-7; scipy's temperature, ~1e-5) reach
/// the reweighted offsets as an absolute error of ~5e-6 where `|k| ≈ 0.03`, and the residual
/// `cs − ĉ` cancels to entries far below its scale.
const SCALED: Tol = Tol::Scaled { rel: REL, abs: ABS };
/// The cost expansion of the recorded samples: closed form (crates/golden/README.md: 1e-6; the
/// reference's float32 ramps differ from ours by ≤ 2e-7 relative), with the floor scaled to
/// each array because `cc` and `cv` are re-expanded about the origin and cancel.
const EXPANSION: Tol = Tol::Scaled {
    rel: 1e-6,
    abs: 1e-9,
};

/// 1e-4 relative with the scaled floor (see [`SCALED`]).
fn close(name: &str, actual: &[f64], expected: &Value) {
    SCALED.check(name, actual, expected);
}

/// The dynamics model and the driver's settings from the file's hyper-parameters `hp` (every
/// key read) for horizon `t_len`.
fn setup(hp: &HyperParams<'_>, t_len: usize) -> (DynamicsModel, PilqrConfig) {
    let alg = hp.child("algorithm");
    let traj_opt = hp.child("traj_opt");
    let (lqr, pi2) = (traj_opt.child("lqr"), traj_opt.child("pi2"));
    let d = hp.child("dynamics");
    alg.assert_value(
        "step_rule",
        "res_percent",
        "our PILQR driver adjusts the step multipliers by the residual rule only",
    );
    alg.assert_value(
        "max_ent_traj",
        0.0,
        "our per-step LQR step has no max-entropy term (the reference adds max_ent_traj only \
         to the trajectory-level cost)",
    );
    alg.assert_value(
        "inner_iterations",
        1,
        "our driver runs one update per iteration (the reference's default)",
    );
    let config = PilqrConfig {
        base_kl_step: alg.numbers("kl_step"),
        step_adjust: StepAdjustParams {
            min_step_mult: alg.numbers("min_step_mult"),
            max_step_mult: alg.numbers("max_step_mult"),
            ratio_dec: alg.f64("step_rule_res_ratio_dec"),
            ratio_inc: alg.f64("step_rule_res_ratio_inc"),
            // The LQR object's cons_per_step, asserted true by `lqr_params`.
            per_step: true,
        },
        update: PilqrParams {
            lqr: lqr_params(&lqr, &pi2),
            pi2: pi2_params(&pi2),
            ..PilqrParams::default()
        },
        fit: FitParams {
            regularization: d.f64("regularization"),
            initial_state_var: alg.f64("initial_state_var"),
            ..FitParams::default()
        },
        ..PilqrConfig::for_horizon(t_len)
    }
    .with_fidelity(Fidelity::Reference);
    let model = match d.str("kind") {
        "lr" => DynamicsModel::Lr,
        "gmm" => DynamicsModel::GmmPrior(Box::new(
            DynamicsPriorGmm::new(
                GmmPriorParams {
                    max_clusters: d.usize("max_clusters"),
                    min_samples_per_cluster: d.usize("min_samples_per_cluster"),
                    max_samples: d.usize("max_samples"),
                    strength: d.f64("strength"),
                    ..GmmPriorParams::default()
                }
                .with_fidelity(Fidelity::Reference),
            )
            .unwrap(),
        )),
        other => panic!("{}: unknown dynamics kind {other:?}", d.what()),
    };
    (model, config)
}

#[test]
fn two_pilqr_iterations_match_reference() {
    for (path, v) in golden::cases("pilqr_two_iter") {
        let name = path.display().to_string();
        let inputs = get(&v, "inputs");
        let hp = HyperParams::new(format!("{name}: hyperparams"), get(inputs, "hyperparams"));
        let initial: LinGaussPolicy =
            golden::parse(get(inputs, "initial_policy"), "initial_policy");
        let t_len = initial.horizon();
        let cost_params: SyntheticCostParams =
            golden::parse(get(inputs, "cost_params"), "cost_params");
        let cost: CostConfig = cost_params.to_config();
        let (model, config) = setup(&hp, t_len);
        let its = get(&v, "iterations").as_array().unwrap();
        let n = get(&its[0], "samples/X").as_array().map_or(0, Vec::len);
        let sizes = [initial.dx(), initial.du(), t_len, n];
        golden::assert_dims(&name, get(inputs, "dims"), sizes);
        let gmm_kind = matches!(model, DynamicsModel::GmmPrior(_));
        let mut driver = Pilqr::new(initial, model, config.clone());
        for (i, it) in its.iter().enumerate() {
            let w = format!("{name}: iteration {i}");
            assert_fields(
                &format!("{w}: policy_used_for_sampling"),
                driver.policy(),
                get(it, "policy_used_for_sampling"),
                POLICY_KEYS,
                SCALED,
            );
            // Every iteration starts from the recorded inputs (crates/golden/README.md: a change of
            // 1e-6 in iteration 0's PI² temperature moves iteration 1's LQR η by up to
            // 6e-3), with our own dynamics prior (its GMM is compared below).
            let mut state = driver.state();
            state.policy = golden::parse(
                get(it, "policy_used_for_sampling"),
                "policy_used_for_sampling",
            );
            state.eta = golden::per_step(get(it, "eta_before"), t_len);
            state.step_mult = golden::per_step(get(it, "step_mult_before"), t_len);
            driver = Pilqr::from_state(state, config.clone()).unwrap();
            let samples: TrajectorySamples = golden::parse(get(it, "samples"), "samples");
            let derivs = eval_samples(&cost, &samples).unwrap();
            let init = match it.get("gmm_init_cluster_idx") {
                Some(idx) => ClusterInit::Assignment(
                    idx.as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_u64().unwrap() as usize)
                        .collect(),
                ),
                None => ClusterInit::Seeded(0),
            };
            let report = driver
                .iterate(
                    &SampleBatch {
                        samples: &samples,
                        derivs: &derivs,
                    },
                    &init,
                )
                .unwrap();
            assert_eq!(
                it.get("gmm_after_em").is_some(),
                gmm_kind,
                "{w}: gmm_after_em"
            );
            if let (Some(ge), DynamicsModel::GmmPrior(prior)) =
                (it.get("gmm_after_em"), &driver.state().dynamics)
            {
                let g = prior.gmm().unwrap();
                assert_eq!(
                    g.n_init() as f64,
                    get(ge, "N").as_f64().unwrap(),
                    "{w}: gmm N"
                );
                let sigma: Vec<f64> = (0..g.num_clusters())
                    .flat_map(|k| golden::flat_mat(g.sigma(k)))
                    .collect();
                for (key, ours) in [
                    ("mu", golden::flat_mat(g.means())),
                    ("sigma", sigma),
                    ("logmass", g.logmass().to_vec()),
                ] {
                    assert_close(&format!("{w}: gmm.{key}"), &ours, get(ge, key), 1e-5, 1e-10);
                }
            }
            let (dyn_, adj, update) = driver.last_stages().unwrap();
            // The fitted dynamics, and the cost model: the expansion the driver computes of
            // the same samples and derivatives (`DynamicsModel::fit_and_expand`), which it does
            // not keep.
            let ti = get(it, "traj_info");
            assert_fields(&format!("{w}: traj_info"), dyn_, ti, DYNAMICS_KEYS, SCALED);
            let expansion = expand_cost(&samples, &derivs).unwrap();
            let what = format!("{w}: traj_info");
            assert_fields(&what, &expansion.cost, ti, COST_KEYS, EXPANSION);
            assert_close(
                &format!("{w}: step_mult_after_adjust"),
                &report.step_mult,
                &Value::from(golden::per_step(get(it, "step_mult_after_adjust"), t_len)),
                REL,
                ABS,
            );
            close(
                &format!("{w}: kl_step_per_t"),
                &report.epsilon,
                get(it, "kl_step_per_t"),
            );
            assert_eq!(
                adj.is_some(),
                it.get("stepadjust_ratio_per_t").is_some(),
                "{w}: step adjustment"
            );
            if let Some(adj) = adj {
                close(
                    &format!("{w}: stepadjust ratio"),
                    &adj.ratio_per_t,
                    get(it, "stepadjust_ratio_per_t"),
                );
                // The rule's ĉ is the update's (the sampling controller under the new
                // dynamics, docs/reference.md §7.1–7.2), and its residual ĉ − cs the update's
                // negated.
                close(
                    &format!("{w}: stepadjust c_approx"),
                    &golden::flat_mat(update.c_hat.as_ref()),
                    get(it, "stepadjust_c_approx_cur_policy_cur_dyn"),
                );
                let cur_res: Vec<f64> = golden::flat_mat(update.residual.as_ref())
                    .iter()
                    .map(|r| -r)
                    .collect();
                close(
                    &format!("{w}: stepadjust cur_res"),
                    &cur_res,
                    get(it, "stepadjust_cur_res"),
                );
            }
            close(
                &format!("{w}: c_approx"),
                &golden::flat_mat(update.c_hat.as_ref()),
                get(it, "pilqr_c_approx"),
            );
            close(
                &format!("{w}: residual"),
                &golden::flat_mat(update.residual.as_ref()),
                get(it, "pilqr_residual"),
            );
            assert_close(
                &format!("{w}: lqr_eta"),
                &report.eta,
                get(it, "lqr_eta"),
                REL,
                0.0,
            );
            assert_close(
                &format!("{w}: cs"),
                &golden::flat_mat(update.residual.as_ref())
                    .iter()
                    .zip(golden::flat_mat(update.c_hat.as_ref()))
                    .map(|(a, b)| a + b)
                    .collect::<Vec<_>>(),
                get(it, "cs"),
                1e-6,
                1e-9,
            );

            assert_fields(
                &format!("{w}: new_policy"),
                driver.policy(),
                get(it, "new_policy"),
                POLICY_KEYS,
                SCALED,
            );
        }
    }
}
