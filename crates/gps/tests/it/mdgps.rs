//! Conformance with the reference's MDGPS iterations (`mdgps_*.json`; docs/reference.md §8,
//! crates/golden/README.md "mdgps details"): the GMM policy prior and the linearisation with it,
//! the policy variance after each update (with the weight normalisation and the whitening it
//! follows), the C-step (augmented cost, bracket search, new local policy, KL against the
//! linearisation) and the step rule. Every size, iteration and update is taken from the file.
//!
//! The files' "network" is a fixed numpy MLP (ReLU hidden layer, linear output, raw observations)
//! whose weights are recorded after every update (`mlp_params_after`); its outputs on the current
//! samples are inputs (`pol_mu`). The GMM prior in mode 'add' also needs its outputs on the older
//! trajectories of its window, which the files do not store: they come from the recorded weights
//! of the network in use (the entry before the iteration's last update, whose outputs on the
//! current samples are checked to be `pol_mu` first).

use faer::{Col, Mat};
use golden::{assert_close_scalar, f64_of, get, HyperParams, Tol, Value, POLICY_KEYS};
use gps::{
    c_step, linearize, normalize_weights, policy_variance, step_adjust, CStepParams,
    ConstantPolicyPrior, Mlp, PolicyFitData, PolicyPriorGmm, PolicyPriorGmmParams, PriorSamples,
    SStepTargets, SampleMode, StepAdjustCondition, StepAdjustParams, StepRule, Whitening,
};
use kl_lqr::{LqrProblem, PdRetryParams, TrajKlParams};
use lingauss::{Fidelity, LinGaussDynamics, LinGaussPolicy, QuadraticCost};

use crate::common::{flat_steps, mats_of, max_rel, rows_of};

/// Closed-form results from stored inputs (crates/golden/README.md: 1e-6, ~1e-9 floor).
const PLAIN: Tol = Tol::Plain {
    rel: 1e-6,
    abs: 1e-9,
};
/// The bracket search (η and KL per pass; crates/golden/README.md: ~1e-8).
const SEARCH_REL: f64 = 1e-8;
/// GMM EM and what depends on it (crates/golden/README.md: 1e-5 on mu/sigma/logmass and on
/// `mdgps_gmm_*`).
const GMM: Tol = Tol::Plain {
    rel: 1e-5,
    abs: 1e-9,
};

/// The policy prior a file runs.
enum Prior {
    /// The constant prior (its linearisation is checked by `linearize.rs`).
    Constant(ConstantPolicyPrior),
    Gmm(PolicyPriorGmmParams),
}

/// Every hyper-parameter of a file, read key by key ([`HyperParams`]).
struct Settings {
    c_step: CStepParams,
    step: StepAdjustParams,
    prior: Prior,
    init_pol_wt: f64,
    ent_reg: f64,
}

impl Settings {
    fn of(name: &str, v: &Value) -> Self {
        let hp = HyperParams::new(format!("{name}: hyperparams"), get(v, "inputs/hyperparams"));
        let to = hp.child("traj_opt");
        golden::expect_lqr_switches(&to, false);
        let search = TrajKlParams {
            max_ent: hp.f64("max_ent_traj"),
            use_prev_distr: to.bool("use_prev_distr"),
            min_eta: to.f64("min_eta"),
            max_eta: to.f64("max_eta"),
            pd: PdRetryParams {
                del0: to.f64("del0"),
                eta_limit: to.f64("eta_error_threshold"),
                ..PdRetryParams::default()
            },
            record_trace: true,
            ..TrajKlParams::default()
        }
        .with_fidelity(Fidelity::Reference);
        let rule = match hp.str("step_rule") {
            "laplace" => StepRule::Laplace,
            "mc" => StepRule::Mc,
            other => panic!("{name}: step_rule {other}"),
        };
        let mode = match hp.str("policy_sample_mode") {
            "add" => SampleMode::Add,
            "replace" => SampleMode::Replace,
            other => panic!("{name}: policy_sample_mode {other}"),
        };
        let pp = hp.child("policy_prior");
        let prior = match pp.str("kind") {
            "const" => Prior::Constant(ConstantPolicyPrior::new(pp.f64("strength")).unwrap()),
            "gmm" => Prior::Gmm(
                PolicyPriorGmmParams {
                    min_samples_per_cluster: pp.usize("min_samples_per_cluster"),
                    max_clusters: pp.usize("max_clusters"),
                    max_samples: pp.usize("max_samples"),
                    strength: pp.f64("strength"),
                    mode,
                    ..PolicyPriorGmmParams::default()
                }
                .with_fidelity(Fidelity::Reference),
            ),
            other => panic!("{name}: policy prior kind {other}"),
        };
        // Inputs of stages these tests replace by the file's records: the dynamics fit (the
        // recorded traj_info is used) and the stand-in network's training (its recorded weights
        // are used).
        let dynamics = hp.child("dynamics");
        for key in ["kind", "regularization"] {
            dynamics.value(key);
        }
        hp.value("initial_state_var");
        let stub = hp.child("policy_opt_stub");
        for key in ["iterations", "fc_only_iterations", "batch_size"] {
            stub.value(key);
        }
        Settings {
            c_step: CStepParams {
                kl_step: hp.f64("kl_step"),
                search,
            },
            step: StepAdjustParams {
                rule,
                min_step_mult: hp.f64("min_step_mult"),
                max_step_mult: hp.f64("max_step_mult"),
            },
            prior,
            init_pol_wt: hp.f64("init_pol_wt"),
            ent_reg: stub.f64("ent_reg"),
        }
    }
}

fn iterations(v: &Value) -> &[Value] {
    let its = get(v, "iterations").as_array().expect("iterations");
    assert!(!its.is_empty(), "no iteration");
    its
}

/// `[T][r][c]` as `T` matrices.
fn steps(v: &Value) -> Vec<Mat<f64>> {
    let (x, shape) = golden::flat(v);
    assert_eq!(shape.len(), 3, "expected [T][r][c], shape {shape:?}");
    let (r, c) = (shape[1], shape[2]);
    (0..shape[0])
        .map(|t| Mat::from_fn(r, c, |i, j| x[(t * r + i) * c + j]))
        .collect()
}

/// `[T][r]` as `T` columns.
fn cols(v: &Value) -> Vec<Col<f64>> {
    let (x, shape) = golden::flat(v);
    assert_eq!(shape.len(), 2, "expected [T][r], shape {shape:?}");
    let r = shape[1];
    (0..shape[0])
        .map(|t| Col::from_fn(r, |i| x[t * r + i]))
        .collect()
}

/// The network linearisation of an iteration as recorded (`pol_info`).
fn recorded_linearisation(it: &Value) -> LinGaussPolicy {
    let pi = get(it, "pol_info");
    LinGaussPolicy::new(
        steps(get(pi, "pol_K")),
        cols(get(pi, "pol_k")),
        steps(get(pi, "pol_S")),
    )
    .unwrap()
}

fn traj_info(it: &Value) -> (LinGaussDynamics, QuadraticCost) {
    golden::traj_info(get(it, "traj_info"))
}

/// The stand-in network of an update from its recorded weights `W1, b1, W2, b2, …`
/// (`W_l` stored `[n_in][n_out]`, so that `y = x W_l + b_l`), as an [`Mlp`].
fn stand_in(update: &Value) -> Mlp {
    let p = get(update, "mlp_params_after");
    let mut sizes = Vec::new();
    let mut params = Vec::new();
    let mut l = 1;
    while let Some(w) = p.get(format!("W{l}")) {
        let (w, shape) = golden::flat(w);
        let (n_in, n_out) = (shape[0], shape[1]);
        if sizes.is_empty() {
            sizes.push(n_in);
        }
        sizes.push(n_out);
        // Mlp: W_l is n_out × n_in column-major, i.e. the stored [n_in][n_out] row-major.
        params.extend(w);
        params.extend(golden::numbers(get(p, &format!("b{l}"))));
        l += 1;
    }
    Mlp::from_params(&sizes, params).unwrap()
}

/// Every update of every iteration in order, with its iteration index.
fn all_updates(v: &Value) -> Vec<(usize, &Value)> {
    iterations(v)
        .iter()
        .enumerate()
        .flat_map(|(i, it)| {
            get(it, "policy_opt_updates")
                .as_array()
                .expect("policy_opt_updates")
                .iter()
                .map(move |u| (i, u))
        })
        .collect()
}

/// The update whose network the linearisation of iteration `i` used: each iteration's last
/// update is its S-step, after the linearisation; those before it (iteration 0's catch-up
/// S-step) came before.
fn update_before(v: &Value, i: usize) -> &Value {
    let ups = all_updates(v);
    let through = ups.iter().filter(|(j, _)| *j <= i).count();
    assert!(
        through >= 2,
        "iteration {i}: no update before its linearisation"
    );
    ups[through - 2].1
}

#[test]
fn gmm_policy_prior_and_linearization_match_reference() {
    let mut checked = 0;
    for (path, v) in &golden::cases("mdgps") {
        let name = path.display().to_string();
        let Prior::Gmm(params) = Settings::of(&name, v).prior else {
            eprintln!("{name}: constant policy prior; the GMM prior is not run");
            continue;
        };
        let mut prior = PolicyPriorGmm::new(params).unwrap();
        for (i, it) in iterations(v).iter().enumerate() {
            let what = format!("{name}: iteration {i}");
            let inputs = get(it, "policy_fit_inputs");
            let (states, n, t_len) = rows_of(get(inputs, "X"));
            let (pol_mu, ..) = rows_of(get(inputs, "pol_mu"));
            let pol_sig = mats_of(get(inputs, "pol_sig"));
            golden::assert_dims(
                &what,
                get(v, "inputs/dims"),
                [states.ncols(), pol_mu.ncols(), t_len, n],
            );
            assert_eq!(
                get(it, "samples/obs_is_X").as_bool(),
                Some(true),
                "{what}: the observations are the states"
            );
            assert_eq!(get(it, "samples/X"), get(inputs, "X"), "{what}: samples.X");
            let net = stand_in(update_before(v, i));
            let ours_mu = net.forward(states.as_ref()).unwrap();
            let ours_mu: Vec<f64> = golden::flat_mat(ours_mu.as_ref());
            let tight = Tol::Plain {
                rel: 1e-12,
                abs: 1e-14,
            };
            tight.check(
                &format!("{what}: stand-in network on X vs pol_mu"),
                &ours_mu,
                get(inputs, "pol_mu"),
            );

            let idx = it.get("policy_gmm_init_cluster_idx");
            let init = match idx {
                Some(a) => dynfit::ClusterInit::Assignment(
                    golden::numbers(a).iter().map(|&c| c as usize).collect(),
                ),
                None => dynfit::ClusterInit::Seeded(0),
            };
            let samples = PriorSamples {
                horizon: t_len,
                states: states.as_ref(),
                obs: states.as_ref(),
            };
            let before = prior.clone();
            let info = prior
                .update(&samples, &init, |o| net.forward(o))
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(
                info.initialized,
                idx.is_some(),
                "{what}: GMM initialised exactly when the file records an initial assignment"
            );
            // The window.
            let window: Vec<f64> = (0..prior.num_trajectories())
                .flat_map(|k| golden::flat_mat(prior.window_states(k).unwrap()))
                .collect();
            let (e, shape) = golden::flat(get(it, "policy_prior_data_X"));
            assert_eq!(
                (window.len(), shape[0]),
                (e.len(), prior.num_trajectories()),
                "{what}: policy_prior_data_X's size"
            );
            assert!(
                window == e,
                "{what}: policy_prior_data_X, the window's states"
            );
            // The GMM after EM.
            let g = prior.gmm().unwrap();
            let e = get(it, "policy_gmm_after_em");
            let k = g.num_clusters();
            let sigma: Vec<f64> = (0..k).flat_map(|c| golden::flat_mat(g.sigma(c))).collect();
            let mass: Vec<f64> = g.logmass().iter().map(|l| l.exp()).collect();
            for (key, ours) in [
                ("mu", golden::flat_mat(g.means())),
                ("sigma", sigma),
                ("logmass", g.logmass().to_vec()),
                ("mass", mass),
            ] {
                let w = format!("{what}: policy_gmm_after_em.{key}");
                eprintln!(
                    "{w}: max relative error {:.2e}",
                    max_rel(&ours, get(e, key))
                );
                GMM.check(&w, &ours, get(e, key));
            }
            assert_eq!(
                Some(g.n_init() as u64),
                get(e, "N").as_u64(),
                "{what}: policy_gmm_after_em.N"
            );
            // The linearisation with the prior.
            let data = PolicyFitData {
                horizon: t_len,
                states: states.as_ref(),
                pol_mu: pol_mu.as_ref(),
                pol_sig: &pol_sig,
            };
            // Iteration 0 linearises under the GMM just fitted. The later iterations' recorded
            // linearisations are those under the GMM as it stood *before* the iteration's update
            // (to round-off), not under the updated GMM the same iteration records (matched
            // above), although the reference's `_update_policy_fit` updates the prior before it
            // fits. This looks like an artefact of the generator, not of the reference: a
            // recording wrapper bound to the iteration-0 GMM object outlives the deep copy
            // `_advance_iteration_variables` makes of `pol_info`, so the update (and the record)
            // goes to the old object while `fit` evaluates the copy. `PolicyPriorGmm` follows the
            // reference code (update, then fit); this test holds the file's numbers against the
            // prior before the update and reports the other.
            let lin_prior = if i == 0 { &prior } else { &before };
            let pol = linearize(&data, lin_prior).unwrap_or_else(|e| panic!("{what}: {e}"));
            if i > 0 {
                let updated = linearize(&data, &prior).unwrap();
                let k = flat_steps(t_len, |t| updated.gain(t));
                eprintln!(
                    "{what}: pol_K under the updated GMM: max relative error {:.2e} (not the \
                     file's)",
                    max_rel(&k, get(it, "pol_info/pol_K"))
                );
            }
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
                    let w = format!("{what}: {group}.{key}");
                    let e = get(it, &format!("{group}/{key}"));
                    eprintln!("{w}: max relative error {:.2e}", max_rel(ours, e));
                    GMM.check(&w, ours, e);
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
            "the crate's own folder has no GMM-prior mdgps file"
        );
    }
}

#[test]
fn policy_variance_and_update_inputs_match_reference() {
    for (path, v) in &golden::cases("mdgps") {
        let name = path.display().to_string();
        let s = Settings::of(&name, v);
        let mut whitening = Whitening::new();
        let updates = all_updates(v);
        for (u, &(i, up)) in updates.iter().enumerate() {
            let what = format!("{name}: update {u} (iteration {i})");
            // The targets: the iteration's new local policy for its own S-step (its last
            // update), the policy it sampled with (iteration 0: the initial controller) for
            // the catch-up update before it.
            let it = &iterations(v)[i];
            let last = updates.get(u + 1).is_none_or(|&(j, _)| j != i);
            let local = if last {
                "new_policy"
            } else {
                "policy_used_for_sampling"
            };
            let policy: LinGaussPolicy = golden::parse(get(it, local), local);
            let (states, ..) = rows_of(get(it, "samples/X"));
            let pol_wt = vec![s.init_pol_wt; policy.horizon()];
            let targets = SStepTargets::new(&policy, states.as_ref(), &pol_wt).unwrap();
            let mu = golden::flat_mat(targets.target_mu.as_ref());
            let prc: Vec<f64> = targets
                .target_prc
                .iter()
                .flat_map(|p| golden::flat_mat(p.as_ref()))
                .collect();
            for (key, ours) in [
                ("tgt_mu", mu),
                ("tgt_prc", prc),
                ("tgt_wt", targets.weights.clone()),
            ] {
                let w = format!("{what}: {key} (from {local})");
                eprintln!(
                    "{w}: max relative error {:.2e}",
                    max_rel(&ours, get(up, key))
                );
                PLAIN.check(&w, &ours, get(up, key));
            }
            let wt = golden::flat(get(up, "tgt_wt")).0;
            let normalized = normalize_weights(&wt).unwrap();
            PLAIN.check(
                &format!("{what}: normalized_wt"),
                &normalized,
                get(up, "normalized_wt"),
            );
            let prc = mats_of(get(up, "tgt_prc"));
            let var = policy_variance(&prc, &normalized, s.ent_reg).unwrap();
            eprintln!(
                "{what}: var_after: max relative error {:.2e}",
                max_rel(&var, get(up, "var_after"))
            );
            PLAIN.check(&format!("{what}: var_after"), &var, get(up, "var_after"));
            // The whitening: fitted on the first update's observations (the samples' states
            // here), then frozen.
            let (obs, ..) = rows_of(get(&iterations(v)[i], "samples/X"));
            whitening.fit_once(obs.as_ref()).unwrap();
            let scale = whitening.scale().unwrap();
            let d = scale.len();
            let scale_mat: Vec<f64> = (0..d * d)
                .map(|r| if r / d == r % d { scale[r / d] } else { 0.0 })
                .collect();
            PLAIN.check(
                &format!("{what}: obs_scale"),
                &scale_mat,
                get(up, "obs_scale"),
            );
            PLAIN.check(
                &format!("{what}: obs_bias"),
                whitening.bias().unwrap(),
                get(up, "obs_bias"),
            );
        }
        // The network's covariance in a linearisation is diag(var) of the update before it.
        for (i, it) in iterations(v).iter().enumerate() {
            let up = update_before(v, i);
            let var = golden::numbers(get(up, "var_after"));
            let sig = mats_of(get(it, "policy_fit_inputs/pol_sig"));
            for (r, m) in sig.iter().enumerate() {
                for a in 0..m.nrows() {
                    for b in 0..m.ncols() {
                        let e = if a == b { var[a] } else { 0.0 };
                        assert_eq!(
                            m[(a, b)],
                            e,
                            "{name}: iteration {i}: pol_sig[{r}][{a}][{b}]"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn c_step_matches_reference() {
    for (path, v) in &golden::cases("mdgps") {
        let name = path.display().to_string();
        let s = Settings::of(&name, v);
        for (i, it) in iterations(v).iter().enumerate() {
            let what = format!("{name}: iteration {i}");
            let (dynamics, cost) = traj_info(it);
            let nn_lin = recorded_linearisation(it);
            let t_len = nn_lin.horizon();
            // compute_costs at every η the file records.
            let problem = LqrProblem::new(&dynamics, &cost, &nn_lin).unwrap();
            let obj = it.as_object().unwrap();
            let mut etas = 0;
            for (key, cc) in obj
                .iter()
                .filter(|(k, _)| k.starts_with("compute_costs_eta_"))
            {
                let eta: f64 = key["compute_costs_eta_".len()..].parse().unwrap();
                let aug = problem
                    .augmented_cost(eta, s.c_step.search.max_ent)
                    .unwrap();
                let fcm = flat_steps(t_len, |t| aug.cm(t));
                let fcv = flat_steps(t_len, |t| aug.cv(t).as_mat());
                for (k, ours) in [("fCm", fcm), ("fcv", fcv)] {
                    let w = format!("{what}: {key}.{k}");
                    eprintln!("{w}: max relative error {:.2e}", max_rel(&ours, get(cc, k)));
                    PLAIN.check(&w, &ours, get(cc, k));
                }
                etas += 1;
            }
            assert!(etas > 0, "{what}: no compute_costs entry");
            // The search.
            let f = |k: &str| f64_of(get(it, k), k);
            assert_eq!(f("eta_init"), f("eta_before"), "{what}: warm start");
            let step_mult = f("step_mult_used");
            let sol = c_step(
                &dynamics,
                &cost,
                &nn_lin,
                f("eta_init"),
                step_mult,
                &s.c_step,
            )
            .unwrap_or_else(|e| panic!("{what}: {e}"));
            // ε = kl_step · step_mult · T.
            assert_close_scalar(
                &format!("{what}: kl_step_total"),
                sol.epsilon,
                f("kl_step_total"),
                1e-14,
                0.0,
            );
            // The same search against our own linearisation with the constant prior (the GMM
            // file's recorded one is the pre-update GMM's, see the GMM test).
            if let Prior::Constant(prior) = &s.prior {
                let inputs = get(it, "policy_fit_inputs");
                let (states, _, t_len) = rows_of(get(inputs, "X"));
                let (pol_mu, ..) = rows_of(get(inputs, "pol_mu"));
                let pol_sig = mats_of(get(inputs, "pol_sig"));
                let data = PolicyFitData {
                    horizon: t_len,
                    states: states.as_ref(),
                    pol_mu: pol_mu.as_ref(),
                    pol_sig: &pol_sig,
                };
                let ours = linearize(&data, prior).unwrap();
                let chained =
                    c_step(&dynamics, &cost, &ours, f("eta_init"), step_mult, &s.c_step).unwrap();
                golden::assert_trace(
                    &format!("{what}: lqr_dgd_trace (our linearisation)"),
                    &chained.trace,
                    get(it, "lqr_dgd_trace"),
                    SEARCH_REL,
                    1e-9,
                );
                golden::assert_fields(
                    &format!("{what}: new_policy (our linearisation)"),
                    &chained.policy,
                    get(it, "new_policy"),
                    POLICY_KEYS,
                    PLAIN,
                );
            }
            assert!(sol.converged, "{what}: the reference's search converged");
            golden::assert_trace(
                &format!("{what}: lqr_dgd_trace"),
                &sol.trace,
                get(it, "lqr_dgd_trace"),
                SEARCH_REL,
                1e-9,
            );
            assert_close_scalar(&format!("{what}: eta"), sol.eta, f("eta"), SEARCH_REL, 0.0);
            let kl = get(it, "kl_new_vs_nn_lin_per_t");
            eprintln!(
                "{what}: kl_new_vs_nn_lin_per_t: max relative error {:.2e}",
                max_rel(&sol.kl_per_t, kl)
            );
            PLAIN.check(
                &format!("{what}: kl_new_vs_nn_lin_per_t"),
                &sol.kl_per_t,
                kl,
            );
            golden::assert_fields(
                &format!("{what}: new_policy"),
                &sol.policy,
                get(it, "new_policy"),
                POLICY_KEYS,
                PLAIN,
            );
        }
    }
}

#[test]
fn step_adjust_matches_reference() {
    let mut checked = 0;
    for (path, v) in &golden::cases("mdgps") {
        let name = path.display().to_string();
        let s = Settings::of(&name, v);
        let its = iterations(v);
        for (i, it) in its.iter().enumerate() {
            let what = format!("{name}: iteration {i}");
            let f = |k: &str| f64_of(get(it, k), k);
            let Some(e) = it.get("mdgps_stepadjust") else {
                assert!(i == 0, "{what}: no mdgps_stepadjust after iteration 0");
                assert_eq!(
                    f("step_mult_used"),
                    f("step_mult_before"),
                    "{what}: step_mult"
                );
                continue;
            };
            let prev = &its[i - 1];
            let (prev_nn, cur_nn) = (recorded_linearisation(prev), recorded_linearisation(it));
            let prev_lg: LinGaussPolicy = golden::parse(get(prev, "new_policy"), "new_policy");
            let ((prev_dyn, prev_cost), (cur_dyn, cur_cost)) = (traj_info(prev), traj_info(it));
            let (prev_cs, cur_cs) = (golden::mat(get(prev, "cs")), golden::mat(get(it, "cs")));
            let cond = StepAdjustCondition {
                prev_nn: &prev_nn,
                prev_lg: &prev_lg,
                prev_dynamics: &prev_dyn,
                prev_cost: &prev_cost,
                prev_cs: prev_cs.as_ref(),
                cur_nn: &cur_nn,
                cur_dynamics: &cur_dyn,
                cur_cost: &cur_cost,
                cur_cs: cur_cs.as_ref(),
            };
            let info = step_adjust(&[cond], f("step_mult_before"), &s.step).unwrap();
            for (key, ours) in [
                ("prev_laplace", info.prev_laplace),
                ("prev_mc", info.prev_mc),
                ("prev_predicted", info.prev_predicted),
                ("cur_laplace", info.cur_laplace),
                ("cur_mc", info.cur_mc),
                ("predicted_impr", info.predicted_impr),
                ("actual_impr", info.actual_impr),
                ("new_mult_clipped_0.1_5", info.new_mult),
                ("step_mult_after", info.step_mult),
            ] {
                let theirs = f64_of(get(e, key), key);
                eprintln!(
                    "{what}: mdgps_stepadjust.{key}: relative error {:.2e}",
                    (ours - theirs).abs() / theirs.abs()
                );
                assert_close_scalar(
                    &format!("{what}: mdgps_stepadjust.{key}"),
                    ours,
                    theirs,
                    1e-6,
                    1e-9,
                );
            }
            assert_close_scalar(
                &format!("{what}: step_mult_used"),
                info.step_mult,
                f("step_mult_used"),
                1e-6,
                0.0,
            );
            checked += 1;
        }
    }
    if golden::dir().canonicalize().ok()
        == std::path::Path::new(golden::DATA_DIR).canonicalize().ok()
    {
        assert!(
            checked > 0,
            "the crate's own folder has no mdgps step adjustment"
        );
    }
}
