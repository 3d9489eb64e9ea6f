//! Conformance of the whole PILQR iteration with the reference (`pilqr_two_iter_*.json`;
//! REFERENCE.md §7.3, golden/README.md "Integration files"): two iterations of
//! `AlgorithmTrajOptPILQR.iteration` on the recorded samples — dynamics fit (plain regression, or
//! the GMM prior from the recorded initial assignment), all in `Fidelity::Reference`, cost expansion
//! from the synthetic cost, the residual step rule from the second iteration, and the update with
//! the reference's per-step LQR search. Tolerance 1e-4 (the PI² temperature is our exact dual
//! root where the reference ran L-BFGS-B); each iteration is fed the recorded samples, and each
//! later one starts from the recorded controller, LQR duals and step multipliers.

use cost::{eval_samples, CostConfig, SyntheticCostParams};
use dynfit::{ClusterInit, DynamicsPriorGmm, FitParams, GmmPriorParams};
use golden::{assert_close, get, Value};
use kl_lqr::StepKlParams;
use lingauss::{Fidelity, LinGaussPolicy, TrajectorySamples};
use pi2::{CovarianceUpdate, Pi2Params, TemperatureRule};
use pilqr::{
    DynamicsModel, Pilqr, PilqrConfig, PilqrParams, SampleBatch, StepAdjustParams,
    TrajectoryOptimizer,
};

const REL: f64 = 1e-4;
const ABS: f64 = 1e-8;

fn flat_policy(p: &LinGaussPolicy) -> [Vec<f64>; 3] {
    let mut out: [Vec<f64>; 3] = Default::default();
    for t in 0..p.horizon() {
        for (slot, m) in [(0, p.gain(t)), (2, p.covar(t))] {
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    out[slot].push(m[(i, j)]);
                }
            }
        }
        out[1].extend(p.offset(t).iter().copied());
    }
    out
}

/// Policies at 1e-4 relative with an absolute floor of 1e-4 × the field's largest entry: the
/// upstream differences (float32 ramps in the reference's cost, 2e-7; scipy's temperature,
/// ~1e-5) reach the reweighted offsets as an absolute error of ~5e-6 where `|k| ≈ 0.03`.
fn assert_policy(name: &str, p: &LinGaussPolicy, expected: &Value) {
    let f = flat_policy(p);
    for (i, key) in ["K", "k", "pol_covar"].into_iter().enumerate() {
        close(&format!("{name}: {key}"), &f[i], get(expected, key));
    }
}

/// 1e-4 relative with an absolute floor of 1e-4 × the array's largest entry (see
/// [`assert_policy`]; the residual `cs − ĉ` cancels to entries far below its scale).
fn close(name: &str, actual: &[f64], expected: &Value) {
    golden::assert_close_scaled(name, actual, expected, REL, ABS);
}

fn flat_mat(m: faer::MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

fn config(hp: &Value, t_len: usize) -> PilqrConfig {
    let alg = get(hp, "algorithm");
    let pi2 = get(get(hp, "traj_opt"), "pi2");
    let lqr = get(get(hp, "traj_opt"), "lqr");
    let f = |v: &Value, k: &str| get(v, k).as_f64().unwrap();
    PilqrConfig {
        base_kl_step: golden::numbers(get(alg, "kl_step")),
        step_adjust: StepAdjustParams {
            min_step_mult: golden::numbers(get(alg, "min_step_mult")),
            max_step_mult: golden::numbers(get(alg, "max_step_mult")),
            ratio_dec: get(alg, "step_rule_res_ratio_dec").as_f64().unwrap(),
            ratio_inc: get(alg, "step_rule_res_ratio_inc").as_f64().unwrap(),
            per_step: get(lqr, "cons_per_step").as_bool().unwrap(),
        },
        update: PilqrParams {
            lqr: StepKlParams {
                use_prev_distr: get(lqr, "use_prev_distr").as_bool().unwrap(),
                min_eta: f(lqr, "min_eta"),
                max_eta: f(lqr, "max_eta"),
                ..StepKlParams::default()
            },
            pi2: Pi2Params {
                temperature: TemperatureRule::Dual {
                    kl_threshold: get(pi2, "kl_threshold").as_f64().unwrap(),
                },
                min_temperature: get(pi2, "min_temperature").as_f64().unwrap(),
                covariance: CovarianceUpdate::from_reference_damping(
                    get(pi2, "covariance_damping").as_f64(),
                ),
                ..Pi2Params::default()
            },
            ..PilqrParams::default()
        },
        fit: FitParams {
            regularization: f(get(hp, "dynamics"), "regularization"),
            initial_state_var: f(alg, "initial_state_var"),
            ..FitParams::default()
        },
        ..PilqrConfig::for_horizon(t_len)
    }
    .with_fidelity(Fidelity::Reference)
}

fn dynamics_model(hp: &Value) -> DynamicsModel {
    let d = get(hp, "dynamics");
    match get(d, "kind").as_str().unwrap() {
        "lr" => DynamicsModel::Lr,
        "gmm" => DynamicsModel::GmmPrior(Box::new(
            DynamicsPriorGmm::new(
                GmmPriorParams {
                    max_clusters: get(d, "max_clusters").as_u64().unwrap() as usize,
                    min_samples_per_cluster: get(d, "min_samples_per_cluster").as_u64().unwrap()
                        as usize,
                    max_samples: get(d, "max_samples").as_u64().unwrap() as usize,
                    strength: get(d, "strength").as_f64().unwrap(),
                    ..GmmPriorParams::default()
                }
                .with_fidelity(Fidelity::Reference),
            )
            .unwrap(),
        )),
        other => panic!("unknown dynamics kind {other:?}"),
    }
}

#[test]
fn two_pilqr_iterations_match_reference() {
    for (path, v) in golden::cases("pilqr_two_iter") {
        let name = path.display().to_string();
        let inputs = get(&v, "inputs");
        let hp = get(inputs, "hyperparams");
        let initial: LinGaussPolicy =
            serde_json::from_value(get(inputs, "initial_policy").clone()).unwrap();
        let t_len = initial.horizon();
        let cost_params: SyntheticCostParams =
            serde_json::from_value(get(inputs, "cost_params").clone()).unwrap();
        let cost: CostConfig = cost_params.to_config();
        let mut driver = Pilqr::new(initial, dynamics_model(hp), config(hp, t_len));
        for (i, it) in get(&v, "iterations").as_array().unwrap().iter().enumerate() {
            let w = format!("{name}: iteration {i}");
            assert_policy(
                &format!("{w}: policy_used_for_sampling"),
                driver.policy(),
                get(it, "policy_used_for_sampling"),
            );
            // Every iteration starts from the recorded inputs (golden/README.md: a change of
            // 1e-6 in iteration 0's PI² temperature moves iteration 1's LQR η by up to
            // 6e-3), with our own dynamics prior (its GMM is compared below).
            let mut state = driver.state();
            state.policy =
                serde_json::from_value(get(it, "policy_used_for_sampling").clone()).unwrap();
            state.eta = golden::per_step(get(it, "eta_before"), t_len);
            state.step_mult = golden::per_step(get(it, "step_mult_before"), t_len);
            driver = Pilqr::from_state(state, config(hp, t_len)).unwrap();
            let samples: TrajectorySamples =
                serde_json::from_value(get(it, "samples").clone()).unwrap();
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
            let gmm_kind = get(get(hp, "dynamics"), "kind") == "gmm";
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
                    .flat_map(|k| flat_mat(g.sigma(k)))
                    .collect();
                for (key, ours) in [
                    ("mu", flat_mat(g.means())),
                    ("sigma", sigma),
                    ("logmass", g.logmass().to_vec()),
                ] {
                    assert_close(&format!("{w}: gmm.{key}"), &ours, get(ge, key), 1e-5, 1e-10);
                }
            }
            let (dyn_, adj, update) = driver.last_stages().unwrap();
            let ti = get(it, "traj_info");
            let fm: Vec<f64> = (0..t_len).flat_map(|t| flat_mat(dyn_.fm(t))).collect();
            close(&format!("{w}: Fm"), &fm, get(ti, "Fm"));
            let dc: Vec<f64> = (0..t_len)
                .flat_map(|t| flat_mat(dyn_.dyn_covar(t)))
                .collect();
            close(&format!("{w}: dyn_covar"), &dc, get(ti, "dyn_covar"));
            close(
                &format!("{w}: x0sigma"),
                &flat_mat(dyn_.x0sigma()),
                get(ti, "x0sigma"),
            );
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
            }
            close(
                &format!("{w}: c_approx"),
                &flat_mat(update.c_hat.as_ref()),
                get(it, "pilqr_c_approx"),
            );
            close(
                &format!("{w}: residual"),
                &flat_mat(update.residual.as_ref()),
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
                &flat_mat(update.residual.as_ref())
                    .iter()
                    .zip(flat_mat(update.c_hat.as_ref()))
                    .map(|(a, b)| a + b)
                    .collect::<Vec<_>>(),
                get(it, "cs"),
                1e-6,
                1e-9,
            );

            assert_policy(
                &format!("{w}: new_policy"),
                driver.policy(),
                get(it, "new_policy"),
            );
        }
    }
}
