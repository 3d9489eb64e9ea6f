//! Conformance with the reference's LQR-FLM searches (`lqr_traj_*.json`, `lqr_step_*.json`;
//! REFERENCE.md §4–5, §13 rows 11–12). The reference searches are rerun from the stored inputs:
//! the η sequence of every backward pass, the pass counts, the warning flag, the returned η
//! and the final policy must match (golden/README.md: ~1e-8 on the search, 1e-6 on the outputs).
//! The fast per-step search is held to the constraint instead of the reference's η.

use golden::{assert_close, assert_close_scalar, get, Value};
use kl_lqr::{KlLqrSolver, LqrProblem, StepKlParams, StepSearch, TrajKlParams};
use lingauss::{Fidelity, LinGaussDynamics, LinGaussPolicy, QuadraticCost};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
/// The search itself (η per pass, KL per pass).
const SEARCH_REL: f64 = 1e-8;

struct Case {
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

fn load(base_inputs: &Value) -> Case {
    let ti = get(base_inputs, "traj_info");
    Case {
        prior: serde_json::from_value(get(base_inputs, "prior_policy").clone()).unwrap(),
        dynamics: serde_json::from_value(pick(ti, &["Fm", "fv", "dyn_covar", "x0mu", "x0sigma"]))
            .unwrap(),
        cost: serde_json::from_value(pick(ti, &["cc", "cv", "Cm"])).unwrap(),
    }
}

fn policy_flat(p: &LinGaussPolicy) -> [Vec<f64>; 5] {
    let mut out: [Vec<f64>; 5] = Default::default();
    for t in 0..p.horizon() {
        let mats = [p.gain(t), p.covar(t), p.chol(t), p.precision(t)];
        for (slot, m) in [0, 2, 3, 4].into_iter().zip(mats) {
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

fn assert_policy(name: &str, p: &LinGaussPolicy, expected: &Value) {
    let f = policy_flat(p);
    for (i, key) in ["K", "k", "pol_covar", "chol_pol_covar", "inv_pol_covar"]
        .into_iter()
        .enumerate()
    {
        assert_close(
            &format!("{name}: policy.{key}"),
            &f[i],
            get(expected, key),
            REL,
            ABS,
        );
    }
}

fn as_f64(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn trajectory_level_search_matches_reference() {
    for (path, v) in golden::cases("lqr_traj") {
        let variants = get(&v, "variants").as_array().unwrap();
        let case = load(get(&variants[0], "inputs"));
        let problem = LqrProblem::new(&case.dynamics, &case.cost, &case.prior).unwrap();
        for var in variants {
            let name = format!("{}: {}", path.display(), as_str(get(var, "name")));
            let hp = get(var, "hyperparams");
            let inputs = get(var, "inputs");
            let params = TrajKlParams {
                max_ent: as_f64(get(hp, "max_ent_traj")),
                use_prev_distr: get(hp, "use_prev_distr").as_bool().unwrap(),
                min_eta: as_f64(get(hp, "min_eta")),
                max_eta: as_f64(get(hp, "max_eta")),
                record_trace: true,
                ..TrajKlParams::default()
            }
            .with_fidelity(Fidelity::Reference);
            let eps = as_f64(get(hp, "kl_step_total"));
            let mut solver = KlLqrSolver::new(problem);
            let sol = solver
                .solve_trajectory(as_f64(get(inputs, "eta_init")), eps, &params)
                .unwrap();
            let out = get(var, "outputs");
            let trace = get(var, "dgd_trace").as_array().unwrap();
            assert_eq!(sol.trace.len(), trace.len(), "{name}: passes");
            for (i, (mine, theirs)) in sol.trace.iter().zip(trace).enumerate() {
                let w = format!("{name}: trace[{i}]");
                assert_close_scalar(
                    &format!("{w}.eta_in"),
                    mine.eta_in,
                    as_f64(get(theirs, "eta_in")),
                    SEARCH_REL,
                    0.0,
                );
                assert_close_scalar(
                    &format!("{w}.eta_after_pd_fix"),
                    mine.eta_after_pd_fix,
                    as_f64(get(theirs, "eta_after_pd_fix")),
                    SEARCH_REL,
                    0.0,
                );
                assert_close_scalar(
                    &format!("{w}.kl"),
                    mine.kl,
                    as_f64(get(theirs, "kl")),
                    SEARCH_REL,
                    ABS,
                );
            }
            assert_eq!(
                sol.n_backward as u64,
                get(out, "n_backward_calls").as_u64().unwrap(),
                "{name}"
            );
            assert_eq!(
                sol.kl_too_high,
                get(out, "final_kl_too_high_warning").as_bool().unwrap(),
                "{name}"
            );
            assert_close_scalar(
                &format!("{name}: eta"),
                sol.eta,
                as_f64(get(out, "eta")),
                SEARCH_REL,
                0.0,
            );
            assert_close_scalar(
                &format!("{name}: eta_of_returned_policy"),
                sol.eta_of_returned_policy,
                as_f64(get(out, "eta_of_returned_policy")),
                SEARCH_REL,
                0.0,
            );
            assert_close_scalar(
                &format!("{name}: kl_used_by_dgd_last"),
                sol.kl_constrained,
                as_f64(get(out, "kl_used_by_dgd_last")),
                REL,
                ABS,
            );
            assert_close(
                &format!("{name}: kl_per_t_under_new"),
                &sol.kl_per_t,
                get(out, "kl_per_t_under_new"),
                REL,
                ABS,
            );
            assert_close_scalar(
                &format!("{name}: kl_total_under_new"),
                sol.kl_total,
                as_f64(get(out, "kl_total_under_new")),
                REL,
                ABS,
            );
            assert_policy(&name, &sol.policy, get(out, "policy"));
        }
    }
}

fn as_str(v: &Value) -> &str {
    v.as_str().unwrap()
}

fn step_variants() -> Vec<(String, Case, Value)> {
    let mut out = Vec::new();
    for (path, v) in golden::cases("lqr_step") {
        let variants = get(&v, "variants").as_array().unwrap();
        for var in variants {
            let name = format!("{}: {}", path.display(), as_str(get(var, "name")));
            out.push((name, load(get(&variants[0], "inputs")), var.clone()));
        }
    }
    out
}

#[test]
fn per_step_reference_search_matches_reference() {
    for (name, case, var) in step_variants() {
        let problem = LqrProblem::new(&case.dynamics, &case.cost, &case.prior).unwrap();
        let hp = get(&var, "hyperparams");
        let params = StepKlParams {
            use_prev_distr: get(hp, "use_prev_distr").as_bool().unwrap(),
            min_eta: as_f64(get(hp, "min_eta")),
            max_eta: as_f64(get(hp, "max_eta")),
            record_trace: true,
            ..StepKlParams::default()
        }
        .with_fidelity(Fidelity::Reference);
        let eps = golden::numbers(get(hp, "kl_step_per_t"));
        let t_len = eps.len();
        let eta0 = golden::per_step(get(get(&var, "inputs"), "eta_init"), t_len);
        let mut solver = KlLqrSolver::new(problem);
        let sol = solver.solve_per_step(&eta0, &eps, &params).unwrap();
        let out = get(&var, "outputs");
        let trace = get(&var, "dgd_trace").as_array().unwrap();
        assert_eq!(sol.trace.len(), trace.len(), "{name}: passes");
        for (i, (mine, theirs)) in sol.trace.iter().zip(trace).enumerate() {
            let w = format!("{name}: trace[{i}]");
            assert_close(
                &format!("{w}.eta_in"),
                &mine.eta_in,
                get(theirs, "eta_in"),
                SEARCH_REL,
                0.0,
            );
            assert_close(
                &format!("{w}.eta_after_pd_fix"),
                &mine.eta_after_pd_fix,
                get(theirs, "eta_after_pd_fix"),
                SEARCH_REL,
                0.0,
            );
            assert_close(
                &format!("{w}.kl"),
                &mine.kl,
                get(theirs, "kl"),
                SEARCH_REL,
                ABS,
            );
        }
        assert_eq!(
            sol.n_backward as u64,
            get(out, "n_backward_calls").as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            sol.n_bracket as u64,
            get(out, "n_bracket_iters").as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            sol.n_adam as u64,
            get(out, "n_adam_iters").as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            sol.kl_too_high,
            get(out, "final_kl_too_high_warning").as_bool().unwrap(),
            "{name}"
        );
        assert_close(
            &format!("{name}: eta"),
            &sol.eta,
            get(out, "eta"),
            SEARCH_REL,
            0.0,
        );
        assert_close(
            &format!("{name}: eta_of_returned_policy"),
            &sol.eta_of_returned_policy,
            get(out, "eta_of_returned_policy"),
            SEARCH_REL,
            0.0,
        );
        assert_close(
            &format!("{name}: kl_used_by_dgd_last"),
            &sol.kl_constrained,
            get(out, "kl_used_by_dgd_last"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: kl_per_t_under_new"),
            &sol.kl_per_t,
            get(out, "kl_per_t_under_new"),
            REL,
            ABS,
        );
        assert_policy(&name, &sol.policy, get(out, "policy"));
    }
}

/// A backward pass at the returned policy's η reproduces the policy (the closed-form part,
/// golden/README.md: 1e-6).
#[test]
fn backward_pass_at_stored_eta_matches_reference() {
    for (name, case, var) in step_variants() {
        let problem = LqrProblem::new(&case.dynamics, &case.cost, &case.prior).unwrap();
        let eta = golden::numbers(get(get(&var, "outputs"), "eta_of_returned_policy"));
        let mut solver = KlLqrSolver::new(problem);
        let p = solver
            .backward_pass(kl_lqr::Dual::PerStep { eta: &eta })
            .unwrap();
        assert_policy(&name, p, get(get(&var, "outputs"), "policy"));
    }
}

/// The fast per-step search meets the same constraint as the reference search
/// (golden/README.md: with a different solver, check |KL_t − ε_t| < 0.1 ε_t, not η).
#[test]
fn per_step_fast_search_meets_the_constraint() {
    for (name, case, var) in step_variants() {
        let problem = LqrProblem::new(&case.dynamics, &case.cost, &case.prior).unwrap();
        let hp = get(&var, "hyperparams");
        let params = StepKlParams {
            use_prev_distr: get(hp, "use_prev_distr").as_bool().unwrap(),
            min_eta: as_f64(get(hp, "min_eta")),
            max_eta: as_f64(get(hp, "max_eta")),
            search: StepSearch::Fast,
            ..StepKlParams::default()
        };
        let eps = golden::numbers(get(hp, "kl_step_per_t"));
        let eta0 = golden::per_step(get(get(&var, "inputs"), "eta_init"), eps.len());
        let mut solver = KlLqrSolver::new(problem);
        let sol = solver.solve_per_step(&eta0, &eps, &params).unwrap();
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
