//! Conformance with the reference's LQR-FLM searches (`lqr_traj_*.json`, `lqr_step_*.json`;
//! docs/reference.md §4–5, §13 rows 11–12). The reference searches are rerun from the stored
//! inputs: the η sequence of every backward pass, the pass counts, the warning flag, the returned η
//! and the final policy must match (crates/golden/README.md: ~1e-8 on the search, 1e-6 on the
//! outputs). The fast per-step search is held to the constraint instead of the reference's η. Every
//! hyper-parameter of a variant is fed into our settings or asserted to be the one behaviour we
//! implement ([`golden::HyperParams`]).

use golden::{
    assert_close, assert_close_scalar, assert_fields, f64_of, get, HyperParams, Tol, Value,
    Variant, POLICY_KEYS,
};
use kl_lqr::{KlLqrSolution, KlLqrSolver, LqrProblem, PdRetryParams, StepKlParams, TrajKlParams};
use lingauss::{Fidelity, LinGaussDynamics, LinGaussPolicy, QuadraticCost};
use serde::Serialize;

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
/// Closed-form results (crates/golden/README.md: 1e-6 with a ~1e-9 floor).
const PLAIN: Tol = Tol::Plain { rel: REL, abs: ABS };
/// The search itself (η per pass, KL per pass).
const SEARCH_REL: f64 = 1e-8;

/// The problem all variants of a file share (`variants[0].inputs`).
struct Case {
    prior: LinGaussPolicy,
    dynamics: LinGaussDynamics,
    cost: QuadraticCost,
}

impl Case {
    /// The problem of `v`, whose stated sizes (`dims`) must be the arrays' own.
    fn of(v: &Variant) -> Self {
        let (dynamics, cost) = golden::traj_info(get(&v.base, "traj_info"));
        let prior: LinGaussPolicy = golden::parse(get(&v.base, "prior_policy"), "prior_policy");
        let n = get(&v.base, "samples/X").as_array().map_or(0, Vec::len);
        let sizes = [prior.dx(), prior.du(), prior.horizon(), n];
        golden::assert_dims(&v.name, get(&v.base, "dims"), sizes);
        Case {
            prior,
            dynamics,
            cost,
        }
    }

    fn solver(&self) -> KlLqrSolver<'_> {
        KlLqrSolver::new(LqrProblem::new(&self.dynamics, &self.cost, &self.prior).unwrap())
    }
}

/// The variant's hyper-parameters, read key by key.
fn hyperparams(v: &Variant) -> HyperParams<'_> {
    HyperParams::new(
        format!("{}: hyperparams", v.name),
        get(&v.value, "hyperparams"),
    )
}

/// The positive-definiteness retries of an LQR hyper-parameter object: the first increment
/// `del0` and the limit `eta_error_threshold` (which the reference at 82fa6cc hard-codes as
/// 1e16, the key's value in every file); the increment rule comes from the fidelity.
fn pd_of(hp: &HyperParams<'_>) -> PdRetryParams {
    PdRetryParams {
        del0: hp.f64("del0"),
        eta_limit: hp.f64("eta_error_threshold"),
        ..PdRetryParams::default()
    }
}

fn policy(v: &Variant) -> &Value {
    get(&v.value, "outputs/policy")
}

/// The outputs both searches have, against `v`'s: every backward pass (η in, η after the PD
/// fix, KL), the pass count, the warning flag, the returned η and the η of the returned policy
/// (the search, ~1e-8), the KL the search compared and the KL per step under the new marginal,
/// and the policy (closed form, 1e-6).
fn assert_solution<E: Serialize>(v: &Variant, sol: &KlLqrSolution<E>) {
    let (name, out) = (&v.name, get(&v.value, "outputs"));
    let what = format!("{name}: dgd_trace");
    golden::assert_trace(
        &what,
        &sol.trace,
        get(&v.value, "dgd_trace"),
        SEARCH_REL,
        ABS,
    );
    let passes = get(out, "n_backward_calls").as_u64();
    assert_eq!(
        Some(sol.n_backward as u64),
        passes,
        "{name}: n_backward_calls"
    );
    let warning = get(out, "final_kl_too_high_warning").as_bool();
    assert_eq!(
        Some(sol.kl_too_high),
        warning,
        "{name}: final_kl_too_high_warning"
    );
    // Our fields under the golden names.
    let ours = serde_json::json!({
        "eta": sol.eta,
        "eta_of_returned_policy": sol.eta_of_returned_policy,
        "kl_used_by_dgd_last": sol.kl_constrained,
        "kl_per_t_under_new": sol.kl_per_t,
    });
    let search = Tol::Plain {
        rel: SEARCH_REL,
        abs: 0.0,
    };
    assert_fields(name, &ours, out, &["eta", "eta_of_returned_policy"], search);
    let kl = ["kl_used_by_dgd_last", "kl_per_t_under_new"];
    assert_fields(name, &ours, out, &kl, PLAIN);
    let what = format!("{name}: policy");
    assert_fields(&what, &sol.policy, policy(v), POLICY_KEYS, PLAIN);
}

#[test]
fn trajectory_level_search_matches_reference() {
    for v in golden::variants("lqr_traj") {
        let (name, case) = (&v.name, Case::of(&v));
        let hp = hyperparams(&v);
        golden::expect_lqr_switches(&hp, false);
        let params = TrajKlParams {
            max_ent: hp.f64("max_ent_traj"),
            use_prev_distr: hp.bool("use_prev_distr"),
            min_eta: hp.f64("min_eta"),
            max_eta: hp.f64("max_eta"),
            pd: pd_of(&hp),
            record_trace: true,
            ..TrajKlParams::default()
        }
        .with_fidelity(Fidelity::Reference);
        let eps = hp.f64("kl_step_total");
        let inputs = get(&v.value, "inputs");
        // The trajectory-level bound is base_kl_step · step_mult · T (docs/reference.md §4).
        let f = |k: &str| f64_of(get(inputs, k), k);
        let t_len = case.prior.horizon() as f64;
        assert_close_scalar(
            &format!("{name}: kl_step_total"),
            f("base_kl_step") * f("step_mult") * t_len,
            eps,
            1e-14,
            0.0,
        );
        let sol = case
            .solver()
            .solve_trajectory(f("eta_init"), eps, &params)
            .unwrap();
        assert_solution(&v, &sol);
        assert_close_scalar(
            &format!("{name}: kl_total_under_new"),
            sol.kl_total,
            f64_of(
                get(&v.value, "outputs/kl_total_under_new"),
                "kl_total_under_new",
            ),
            REL,
            ABS,
        );
    }
}

/// The per-step search settings of `v` under `fidelity` (its hyper-parameters, every key read),
/// the bounds `ε_t`, which must be the variant's `base_kl_step · step_mult`, and the warm
/// start `η_t`.
fn step_setup(v: &Variant, case: &Case, fidelity: Fidelity) -> (StepKlParams, Vec<f64>, Vec<f64>) {
    let hp = hyperparams(v);
    golden::expect_lqr_switches(&hp, true);
    let params = StepKlParams {
        use_prev_distr: hp.bool("use_prev_distr"),
        min_eta: hp.f64("min_eta"),
        max_eta: hp.f64("max_eta"),
        pd: pd_of(&hp),
        record_trace: true,
        ..StepKlParams::default()
    }
    .with_fidelity(fidelity);
    let eps = hp.numbers("kl_step_per_t");
    let t_len = case.prior.horizon();
    let inputs = get(&v.value, "inputs");
    let bounds: Vec<f64> = golden::per_step(get(inputs, "base_kl_step"), t_len)
        .iter()
        .zip(golden::per_step(get(inputs, "step_mult"), t_len))
        .map(|(b, m)| b * m)
        .collect();
    assert_close(
        &format!("{}: kl_step_per_t", v.name),
        &bounds,
        hp.value("kl_step_per_t"),
        1e-15,
        0.0,
    );
    let eta0 = golden::per_step(get(inputs, "eta_init"), t_len);
    (params, eps, eta0)
}

#[test]
fn per_step_reference_search_matches_reference() {
    for v in golden::variants("lqr_step") {
        let (name, case) = (&v.name, Case::of(&v));
        let (params, eps, eta0) = step_setup(&v, &case, Fidelity::Reference);
        let sol = case.solver().solve_per_step(&eta0, &eps, &params).unwrap();
        assert_solution(&v, &sol);
        let out = get(&v.value, "outputs");
        for (ours, key) in [
            (sol.n_bracket, "n_bracket_iters"),
            (sol.n_adam, "n_adam_iters"),
        ] {
            assert_eq!(
                ours as u64,
                get(out, key).as_u64().unwrap(),
                "{name}: {key}"
            );
        }
    }
}

/// A backward pass at the returned policy's η reproduces the policy (the closed-form part,
/// crates/golden/README.md: 1e-6).
#[test]
fn backward_pass_at_stored_eta_matches_reference() {
    for v in golden::variants("lqr_step") {
        let case = Case::of(&v);
        let eta = golden::numbers(get(&v.value, "outputs/eta_of_returned_policy"));
        let mut solver = case.solver();
        let p = solver
            .backward_pass(kl_lqr::Dual::PerStep { eta: &eta })
            .unwrap();
        let what = format!("{}: policy", v.name);
        assert_fields(&what, p, policy(&v), POLICY_KEYS, PLAIN);
    }
}

/// The fast per-step search meets the same constraint as the reference search
/// (crates/golden/README.md: with a different solver, check |KL_t − ε_t| < 0.1 ε_t, not η).
#[test]
fn per_step_fast_search_meets_the_constraint() {
    for v in golden::variants("lqr_step") {
        let (name, case) = (&v.name, Case::of(&v));
        let (params, eps, eta0) = step_setup(&v, &case, Fidelity::Fixed);
        assert_eq!(params.search, kl_lqr::StepSearch::Fast);
        let sol = case.solver().solve_per_step(&eta0, &eps, &params).unwrap();
        assert!(
            sol.converged,
            "{name}: fast search did not converge: {:?}",
            sol.kl_constrained
        );
        for t in 0..eps.len() {
            let (k, e) = (sol.kl_constrained[t], eps[t]);
            let inactive = sol.eta_of_returned_policy[t] <= params.min_eta && k < e;
            assert!(
                (k - e).abs() < 0.1 * e || inactive,
                "{name}: t = {t}: KL {k} vs ε {e}"
            );
        }
        eprintln!(
            "{name}: fast search: {} sweeps, {} passes, {} step evaluations",
            sol.n_sweeps, sol.n_backward, sol.n_step_evaluations
        );
    }
}
