//! Conformance with the reference's PILQR update and step rule (`pilqr_*.json`,
//! `pilqr_stepadjust_*.json`; docs/reference.md §7, §13 rows 12, 20–23). The LQR step runs the
//! reference's per-step search (20 bracket + 12 Adam passes here), pass by pass; ĉ, the residual
//! and the step rule are closed form (1e-6); the PI² temperature is our exact dual root (η to
//! 1e-4, the weights' KL to ε within 1e-4) and the final policy agrees to 1e-4, or to 1e-6 when
//! the residual step is rerun with the reference's stored temperatures. Every hyper-parameter is
//! fed into our settings or asserted to be the one behaviour we implement
//! ([`crate::golden_settings`]).
//!
//! Not compared: `pi2_dual_minimize_results` (scipy's L-BFGS-B report; its `x` is
//! `pi2_eta_from_full_cost`, which is compared, and its `fun`, the dual's value, has no
//! counterpart in our API).

use golden::{
    assert_close, assert_close_scalar, assert_fields, get, HyperParams, Tol, Value, Variant,
    POLICY_KEYS,
};
use kl_lqr::StepKlParams;
use lingauss::{
    approximated_cost, forward, traj_distr_kl, Fidelity, LinGaussDynamics, LinGaussPolicy,
    QuadraticCost, TrajectorySamples,
};
use pi2::{pi2_update, ControlSource, Pi2Params, TemperatureRule};
use pilqr::{
    adjust_step_mult, pilqr_update, residual_step, PilqrInput, PilqrParams, StepAdjustParams,
};

use crate::golden_settings::{lqr_params, pi2_params};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
const DUAL_REL: f64 = 1e-4;
/// The LQR search itself (η and KL per pass, crates/golden/README.md: ~1e-8).
const SEARCH_REL: f64 = 1e-8;
/// Closed-form results (crates/golden/README.md: 1e-6 with a ~1e-9 floor).
const PLAIN: Tol = Tol::Plain { rel: REL, abs: ABS };
/// Results downstream of our own PI² temperature: 1e-4 of each array's scale
/// (crates/golden/README.md, medium set: weights near 1e-5 magnify an η difference of 2e-5 into
/// 2e-4 relative).
const DUAL: Tol = Tol::Scaled {
    rel: DUAL_REL,
    abs: ABS,
};

/// The problem all variants of a file share (`variants[0].inputs`).
struct Case {
    samples: TrajectorySamples,
    prior: LinGaussPolicy,
    dynamics: LinGaussDynamics,
    cost: QuadraticCost,
}

impl Case {
    /// The problem of `v`, whose stated sizes (`dims`) must be the arrays' own.
    fn of(v: &Variant) -> Self {
        let (dynamics, cost) = golden::traj_info(get(&v.base, "traj_info"));
        let c = Case {
            samples: golden::parse(get(&v.base, "samples"), "samples"),
            prior: golden::parse(get(&v.base, "prior_policy"), "prior_policy"),
            dynamics,
            cost,
        };
        let (p, n) = (&c.prior, c.samples.len());
        let dims = get(&v.base, "dims");
        golden::assert_dims(&v.name, dims, [p.dx(), p.du(), p.horizon(), n]);
        c
    }
}

/// `m`'s rows in C order.
fn flat(m: &faer::Mat<f64>) -> Vec<f64> {
    golden::flat_mat(m.as_ref())
}

/// The settings of a `pilqr_*.json` variant, every hyper-parameter read, with the reference's
/// LQR search recording its passes.
fn params_of(v: &Variant) -> PilqrParams {
    let hp = HyperParams::new(
        format!("{}: hyperparams", v.name),
        get(&v.value, "hyperparams"),
    );
    let (lqr, pi2) = (hp.child("lqr"), hp.child("pi2"));
    PilqrParams {
        lqr: StepKlParams {
            record_trace: true,
            ..lqr_params(&lqr, &pi2)
        },
        pi2: pi2_params(&pi2),
        ..PilqrParams::default()
    }
    .with_fidelity(Fidelity::Reference)
}

#[test]
fn pilqr_update_matches_reference() {
    for v in golden::variants("pilqr") {
        let (name, c) = (&v.name, Case::of(&v));
        let cs = golden::mat(get(&v.base, "cs"));
        let params = params_of(&v);
        let (inputs, out) = (get(&v.value, "inputs"), get(&v.value, "outputs"));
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
        // LQR step (the reference search), pass by pass.
        golden::assert_trace(
            &format!("{name}: lqr_dgd_trace"),
            &u.lqr.trace,
            get(&v.value, "lqr_dgd_trace"),
            SEARCH_REL,
            ABS,
        );
        let what = format!("{name}: lqr_policy");
        assert_fields(
            &what,
            &u.lqr.policy,
            get(out, "lqr_policy"),
            POLICY_KEYS,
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
            &flat(&u.c_hat),
            get(out, "approx_cost_c_approx"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: residual"),
            &flat(&u.residual),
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
        let what = format!("{name}: final_policy");
        assert_fields(
            &what,
            &u.policy,
            get(out, "final_policy"),
            POLICY_KEYS,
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
        let what = format!("{name}: final_policy (stored η)");
        assert_fields(
            &what,
            &step.policy,
            get(out, "final_policy"),
            POLICY_KEYS,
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
        // ĉ's noise replays (y_t = [x_t; u_t] per sample), from the function the update calls.
        let replay = approximated_cost(
            &c.samples,
            &c.prior,
            &c.dynamics,
            &c.cost,
            params.c_hat_start,
        )
        .unwrap();
        let mu_all: Vec<f64> = replay.mu_all.iter().flat_map(flat).collect();
        PLAIN.check(
            &format!("{name}: approx_cost_mu_all"),
            &mu_all,
            get(out, "approx_cost_mu_all"),
        );
        // The reference's first PI² call: the dual on the full sampled cost, reweighting the
        // LQR policy's replayed controls; it keeps only the temperature (our update computes
        // only that, `pilqr::dual_temperatures`), so its weights come from the same PI² step.
        let full = Pi2Params {
            controls: ControlSource::Replayed,
            ..params.pi2.clone()
        };
        let pi2_full = pi2_update(&u.lqr.policy, &c.samples, cs.as_ref(), &full).unwrap();
        assert_close(
            &format!("{name}: full-cost temperature, PI² update and PILQR update"),
            &pi2_full.eta_returned,
            &Value::from(u.pi2_eta.clone()),
            1e-12,
            0.0,
        );
        let w: Vec<f64> = pi2_full.weights.iter().flatten().copied().collect();
        DUAL.check(
            &format!("{name}: weights on the full cost"),
            &w,
            get(out, "pi2_weights_on_full_cost_TxN"),
        );
        DUAL.check(
            &format!("{name}: full-cost weights' KL"),
            &pi2_full.weights_kl,
            get(out, "pi2_weights_on_full_cost_kl"),
        );
        let stored = Pi2Params {
            temperature: TemperatureRule::Fixed(eta_ref),
            ..full
        };
        let pi2_full = pi2_update(&u.lqr.policy, &c.samples, cs.as_ref(), &stored).unwrap();
        let w: Vec<f64> = pi2_full.weights.iter().flatten().copied().collect();
        PLAIN.check(
            &format!("{name}: weights on the full cost (stored η)"),
            &w,
            get(out, "pi2_weights_on_full_cost_TxN"),
        );
        PLAIN.check(
            &format!("{name}: full-cost weights' KL (stored η)"),
            &pi2_full.weights_kl,
            get(out, "pi2_weights_on_full_cost_kl"),
        );
    }
}

#[test]
fn step_adjustment_matches_reference() {
    for v in golden::variants("pilqr_stepadjust") {
        let (name, c) = (&v.name, Case::of(&v));
        let (inputs, out) = (get(&v.value, "inputs"), get(&v.value, "outputs"));
        let hp = HyperParams::new(
            format!("{name}: inputs.hyperparams"),
            get(inputs, "hyperparams"),
        );
        let params = StepAdjustParams {
            min_step_mult: hp.numbers("min_step_mult"),
            max_step_mult: hp.numbers("max_step_mult"),
            ratio_dec: hp.f64("step_rule_res_ratio_dec"),
            ratio_inc: hp.f64("step_rule_res_ratio_inc"),
            per_step: hp.bool("cons_per_step"),
        };
        let t_len = c.prior.horizon();
        let before = golden::per_step(get(inputs, "step_mult_before"), t_len);
        let cs = golden::mat(get(inputs, "cs"));
        let c_hat = approximated_cost(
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
            &flat(&c_hat),
            get(out, "c_approx"),
            REL,
            ABS,
        );
        let cur_res: Vec<f64> = flat(&c_hat)
            .iter()
            .zip(flat(&cs))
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
            golden::f64_of(get(out, "total_ratio"), "total_ratio"),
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

/// The improvement rule of the LQR-FLM driver (`_set_new_mult`, shared with MDGPS) on the recorded
/// predicted and actual improvements of the MDGPS files (docs/reference.md §8, §13 row 23).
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
