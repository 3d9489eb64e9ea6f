//! Conformance with the reference's PILQR update and step rule (`pilqr_*.json`,
//! `pilqr_stepadjust_*.json`; REFERENCE.md §7, §13 rows 12, 20–23). The LQR step runs the
//! reference's per-step search (20 bracket + 12 Adam passes here); ĉ, the residual and the
//! step rule are closed form (1e-6); the PI² temperature is our exact dual root (η to 1e-4, the
//! weights' KL to ε within 1e-4) and the final policy agrees to 1e-4, or to 1e-6 when the
//! residual step is rerun with the reference's stored temperatures.

use golden::{assert_close, assert_close_scalar, get, Tol, Value};
use lingauss::{
    forward, traj_distr_kl, Fidelity, LinGaussDynamics, LinGaussPolicy, QuadraticCost,
    TrajectorySamples,
};
use pi2::{CovarianceUpdate, Pi2Params, TemperatureRule};
use pilqr::{
    adjust_step_mult, pilqr_update, residual_step, PilqrInput, PilqrParams, StepAdjustParams,
};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
const DUAL_REL: f64 = 1e-4;
/// Closed-form results (golden/README.md: 1e-6 with a ~1e-9 floor).
const PLAIN: Tol = Tol::Plain { rel: REL, abs: ABS };
/// Results downstream of our own PI² temperature: 1e-4 of each array's scale (golden/README.md,
/// medium set: weights near 1e-5 magnify an η difference of 2e-5 into 2e-4 relative).
const DUAL: Tol = Tol::Scaled {
    rel: DUAL_REL,
    abs: ABS,
};

struct Case {
    samples: TrajectorySamples,
    prior: LinGaussPolicy,
    dynamics: LinGaussDynamics,
    cost: QuadraticCost,
}

fn pick(v: &Value, keys: &[&str]) -> Value {
    let mut m = serde_json::Map::new();
    for k in keys {
        m.insert((*k).to_owned(), v[*k].clone());
    }
    Value::Object(m)
}

fn load(inputs: &Value) -> Case {
    let ti = get(inputs, "traj_info");
    Case {
        samples: serde_json::from_value(get(inputs, "samples").clone()).unwrap(),
        prior: serde_json::from_value(get(inputs, "prior_policy").clone()).unwrap(),
        dynamics: serde_json::from_value(pick(ti, &["Fm", "fv", "dyn_covar", "x0mu", "x0sigma"]))
            .unwrap(),
        cost: serde_json::from_value(pick(ti, &["cc", "cv", "Cm"])).unwrap(),
    }
}

fn mat_of(v: &Value) -> faer::Mat<f64> {
    let rows = v.as_array().unwrap();
    faer::Mat::from_fn(rows.len(), rows[0].as_array().unwrap().len(), |i, j| {
        rows[i][j].as_f64().unwrap()
    })
}

fn flat(m: faer::MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
}

fn assert_policy(name: &str, p: &LinGaussPolicy, expected: &Value, tol: Tol) {
    let mut f: [Vec<f64>; 5] = Default::default();
    for t in 0..p.horizon() {
        for (slot, m) in [
            (0, p.gain(t)),
            (2, p.covar(t)),
            (3, p.chol(t)),
            (4, p.precision(t)),
        ] {
            f[slot].extend(flat(m));
        }
        f[1].extend(p.offset(t).iter().copied());
    }
    for (i, key) in ["K", "k", "pol_covar", "chol_pol_covar", "inv_pol_covar"]
        .into_iter()
        .enumerate()
    {
        tol.check(&format!("{name}: {key}"), &f[i], get(expected, key));
    }
}

fn pi2_params(hp: &Value) -> Pi2Params {
    let pi2 = get(hp, "pi2");
    Pi2Params {
        temperature: TemperatureRule::Dual {
            kl_threshold: get(pi2, "kl_threshold").as_f64().unwrap(),
        },
        min_temperature: get(pi2, "min_temperature").as_f64().unwrap(),
        covariance: CovarianceUpdate::from_reference_damping(
            get(pi2, "covariance_damping").as_f64(),
        ),
        ..Pi2Params::default()
    }
}

#[test]
fn pilqr_update_matches_reference() {
    for (path, v) in golden::cases("pilqr") {
        let vars = get(&v, "variants").as_array().unwrap();
        let c = load(get(&vars[0], "inputs"));
        let cs = mat_of(get(get(&vars[0], "inputs"), "cs"));
        for var in vars {
            let name = format!("{}: {}", path.display(), get(var, "name").as_str().unwrap());
            let (inputs, out, hp) = (
                get(var, "inputs"),
                get(var, "outputs"),
                get(var, "hyperparams"),
            );
            let t_len = c.prior.horizon();
            let base = golden::numbers(get(inputs, "base_kl_step"));
            let mult = golden::per_step(get(inputs, "step_mult"), t_len);
            let eps: Vec<f64> = base.iter().zip(&mult).map(|(b, m)| b * m).collect();
            // The bounds the reference's LQR step used are `base_kl_step · step_mult`.
            assert_close(
                &format!("{name}: lqr_kl_step_per_t"),
                &eps,
                get(out, "lqr_kl_step_per_t"),
                1e-15,
                0.0,
            );
            let eta0 = golden::per_step(get(inputs, "eta_init"), t_len);
            let params = PilqrParams {
                pi2: pi2_params(hp),
                ..PilqrParams::default()
            }
            .with_fidelity(Fidelity::Reference);
            let input = PilqrInput {
                samples: &c.samples,
                costs: cs.as_ref(),
                prev: &c.prior,
                dynamics: &c.dynamics,
                cost_model: &c.cost,
                eta: &eta0,
                epsilon: &eps,
            };
            let mut ws = None;
            let u = pilqr_update(&input, &params, &mut ws).unwrap();
            // LQR step (the reference search).
            assert_policy(
                &format!("{name}: lqr_policy"),
                &u.lqr.policy,
                get(out, "lqr_policy"),
                PLAIN,
            );
            assert_close(
                &format!("{name}: lqr_eta_per_t"),
                &u.lqr.eta,
                get(out, "lqr_eta_per_t"),
                1e-8,
                0.0,
            );
            assert_close(
                &format!("{name}: lqr_eta_of_returned_policy"),
                &u.lqr.eta_of_returned_policy,
                get(out, "lqr_eta_of_returned_policy"),
                1e-8,
                0.0,
            );
            assert_close(
                &format!("{name}: lqr_kl_per_t"),
                &u.lqr.kl_per_t,
                get(out, "lqr_kl_per_t"),
                REL,
                ABS,
            );
            assert_eq!(
                u.lqr.n_backward as u64,
                get(out, "lqr_n_backward_calls").as_u64().unwrap(),
                "{name}"
            );
            // ĉ and the residual.
            assert_close(
                &format!("{name}: c_approx"),
                &flat(u.c_hat.as_ref()),
                get(out, "approx_cost_c_approx"),
                REL,
                ABS,
            );
            assert_close(
                &format!("{name}: residual"),
                &flat(u.residual.as_ref()),
                get(out, "residual_cost"),
                REL,
                ABS,
            );
            // The temperature from the full cost, and the residual step.
            assert_close(
                &format!("{name}: pi2_eta_from_full_cost"),
                &u.pi2_eta,
                get(out, "pi2_eta_from_full_cost"),
                DUAL_REL,
                0.0,
            );
            let w: Vec<f64> = u.pi2.weights.iter().flatten().copied().collect();
            DUAL.check(
                &format!("{name}: weights on the residual"),
                &w,
                get(out, "pi2_weights_on_residual_TxN"),
            );
            DUAL.check(
                &format!("{name}: residual weights' KL"),
                &u.pi2.weights_kl,
                get(out, "pi2_weights_on_residual_kl"),
            );
            assert_policy(
                &format!("{name}: final_policy"),
                &u.policy,
                get(out, "final_policy"),
                DUAL,
            );
            // With the reference's stored temperatures the residual step is closed form.
            let eta_ref = golden::numbers(get(out, "pi2_eta_from_full_cost"));
            let step = residual_step(
                &u.lqr.policy,
                &c.samples,
                u.residual.as_ref(),
                &eta_ref,
                &params.pi2,
            )
            .unwrap();
            assert_policy(
                &format!("{name}: final_policy (stored η)"),
                &step.policy,
                get(out, "final_policy"),
                PLAIN,
            );
            let w: Vec<f64> = step.weights.iter().flatten().copied().collect();
            assert_close(
                &format!("{name}: weights on the residual (stored η)"),
                &w,
                get(out, "pi2_weights_on_residual_TxN"),
                REL,
                ABS,
            );
            // The final policy's KL to the prior, under its own marginal.
            let m = forward(&step.policy, &c.dynamics).unwrap();
            let kl = traj_distr_kl(&m, &step.policy, &c.prior).unwrap();
            assert_close(
                &format!("{name}: final_kl_vs_prev_per_t"),
                &kl.per_t,
                get(out, "final_kl_vs_prev_per_t"),
                REL,
                ABS,
            );
        }
    }
}

#[test]
fn step_adjustment_matches_reference() {
    for (path, v) in golden::cases("pilqr_stepadjust") {
        let vars = get(&v, "variants").as_array().unwrap();
        let c = load(get(&vars[0], "inputs"));
        for var in vars {
            let name = format!("{}: {}", path.display(), get(var, "name").as_str().unwrap());
            let (inputs, out) = (get(var, "inputs"), get(var, "outputs"));
            let hp = get(inputs, "hyperparams");
            let params = StepAdjustParams {
                min_step_mult: golden::numbers(get(hp, "min_step_mult")),
                max_step_mult: golden::numbers(get(hp, "max_step_mult")),
                ratio_dec: get(hp, "step_rule_res_ratio_dec").as_f64().unwrap(),
                ratio_inc: get(hp, "step_rule_res_ratio_inc").as_f64().unwrap(),
                per_step: get(hp, "cons_per_step").as_bool().unwrap(),
            };
            let t_len = c.prior.horizon();
            let before = match &inputs["step_mult_before"] {
                Value::Array(_) => golden::numbers(&inputs["step_mult_before"]),
                s => vec![s.as_f64().unwrap(); t_len],
            };
            let cs = mat_of(get(inputs, "cs"));
            let c_hat = lingauss::approximated_cost(
                &c.samples,
                &c.prior,
                &c.dynamics,
                &c.cost,
                lingauss::CHatStart::X0Mu,
            )
            .unwrap()
            .predicted_cost;
            assert_close(
                &format!("{name}: c_approx"),
                &flat(c_hat.as_ref()),
                get(out, "c_approx"),
                REL,
                ABS,
            );
            let cur_res: Vec<f64> = flat(c_hat.as_ref())
                .iter()
                .zip(flat(cs.as_ref()))
                .map(|(a, b)| a - b)
                .collect();
            assert_close(
                &format!("{name}: cur_res"),
                &cur_res,
                get(out, "cur_res"),
                REL,
                ABS,
            );
            let adj = adjust_step_mult(cs.as_ref(), c_hat.as_ref(), &before, &params).unwrap();
            assert_close(
                &format!("{name}: ratio_per_t"),
                &adj.ratio_per_t,
                get(out, "ratio_per_t"),
                REL,
                ABS,
            );
            assert_close_scalar(
                &format!("{name}: total_ratio"),
                adj.total_ratio,
                get(out, "total_ratio").as_f64().unwrap(),
                REL,
                ABS,
            );
            assert_close(
                &format!("{name}: step_mult_after"),
                &adj.step_mult,
                get(out, "step_mult_after"),
                REL,
                ABS,
            );
        }
    }
}

#[test]
fn generated_step_bounds_are_the_reference_arrays() {
    // ALG_PILQR's arrays for T = 100 are linspace(0.01, 0.5, 100) and linspace(10, 5, 100); the
    // golden files carry arrays of their own horizon with the same endpoints.
    for (path, v) in golden::cases("pilqr_stepadjust") {
        let hp = get(get(&get(&v, "variants")[0], "inputs"), "hyperparams");
        let horizon = get(hp, "min_step_mult").as_array().unwrap().len();
        let p = StepAdjustParams::for_horizon(horizon);
        assert_eq!(p.min_step_mult.first(), Some(&0.01));
        assert_eq!(p.max_step_mult.last(), Some(&5.0));
        assert_close(
            &format!("{}: min", path.display()),
            &p.min_step_mult,
            get(hp, "min_step_mult"),
            1e-15,
            1e-15,
        );
        assert_close(
            &format!("{}: max", path.display()),
            &p.max_step_mult,
            get(hp, "max_step_mult"),
            1e-15,
            1e-15,
        );
    }
}

/// The improvement rule of the LQR-FLM driver (`_set_new_mult`, shared with MDGPS) on the
/// recorded predicted and actual improvements of the MDGPS files (REFERENCE.md §8, §13 row 23).
#[test]
fn improvement_multiplier_matches_reference() {
    for (path, v) in golden::cases("mdgps") {
        for it in get(&v, "iterations").as_array().unwrap() {
            let Some(adj) = it.get("mdgps_stepadjust") else {
                continue;
            };
            let f = |k: &str| get(adj, k).as_f64().unwrap();
            assert_close_scalar(
                &format!("{}: predicted_impr", path.display()),
                f("prev_laplace") - f("prev_predicted"),
                f("predicted_impr"),
                REL,
                ABS,
            );
            assert_close_scalar(
                &format!("{}: new_mult_clipped_0.1_5", path.display()),
                pilqr::improvement_multiplier(f("predicted_impr"), f("actual_impr")),
                f("new_mult_clipped_0.1_5"),
                REL,
                ABS,
            );
        }
    }
    // The hard-coded clip.
    assert_eq!(pilqr::improvement_multiplier(1.0, 0.99), 5.0);
    assert_eq!(pilqr::improvement_multiplier(1.0, -1e9), 0.1);
}
