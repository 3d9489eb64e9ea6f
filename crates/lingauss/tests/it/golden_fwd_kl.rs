//! Conformance with the reference (`fwd_kl_*.json`, docs/reference.md §1, §3): forward pass, both
//! KL formulas, the Laplace cost, the noise-replay cost model ĉ, the cost expansion, and the
//! replay of the stored noise. Tolerances: crates/golden/README.md (relative 1e-6, absolute 1e-9).

use golden::{assert_close, assert_close_scalar, flat, get, Value};
use lingauss::{
    approximated_cost, estimate_cost, expand_cost, forward, replay_controls, traj_distr_kl,
    traj_distr_kl_alt, CHatStart, LinGaussDynamics, LinGaussPolicy, QuadraticCost,
    StackedCostDerivativesJson, TrajectorySamples,
};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

struct Case {
    prior: LinGaussPolicy,
    new: LinGaussPolicy,
    dynamics: LinGaussDynamics,
    cost: QuadraticCost,
    samples: TrajectorySamples,
}

fn pick(v: &Value, keys: &[&str]) -> Value {
    let mut m = serde_json::Map::new();
    for k in keys {
        m.insert((*k).to_owned(), v[*k].clone());
    }
    Value::Object(m)
}

fn load(v: &Value) -> Case {
    let inputs = get(v, "inputs");
    let ti = get(inputs, "traj_info");
    Case {
        prior: serde_json::from_value(get(inputs, "prior_policy").clone()).unwrap(),
        new: serde_json::from_value(get(inputs, "new_policy").clone()).unwrap(),
        dynamics: serde_json::from_value(pick(ti, &["Fm", "fv", "dyn_covar", "x0mu", "x0sigma"]))
            .unwrap(),
        cost: serde_json::from_value(pick(ti, &["cc", "cv", "Cm"])).unwrap(),
        samples: serde_json::from_value(get(inputs, "samples").clone()).unwrap(),
    }
}

fn mats_flat(ms: &[faer::Mat<f64>]) -> Vec<f64> {
    let mut out = Vec::new();
    for m in ms {
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                out.push(m[(i, j)]);
            }
        }
    }
    out
}

#[test]
fn forward_kl_costs_match_reference() {
    for (path, v) in golden::cases("fwd_kl") {
        let name = path.display().to_string();
        let c = load(&v);
        let out = get(&v, "outputs");

        let fwd_new = forward(&c.new, &c.dynamics).unwrap();
        let fwd_prev = forward(&c.prior, &c.dynamics).unwrap();
        assert_close(
            &format!("{name}: forward_new.mu"),
            &fwd_new.mu_flat(),
            get(out, "forward_new/mu"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: forward_new.sigma"),
            &fwd_new.sigma_flat(),
            get(out, "forward_new/sigma"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: forward_prev.mu"),
            &fwd_prev.mu_flat(),
            get(out, "forward_prev/mu"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: forward_prev.sigma"),
            &fwd_prev.sigma_flat(),
            get(out, "forward_prev/sigma"),
            REL,
            ABS,
        );

        let kl = traj_distr_kl(&fwd_new, &c.new, &c.prior).unwrap();
        assert_close(
            &format!("{name}: kl per t"),
            &kl.per_t,
            get(out, "kl_new_vs_prev_under_new_per_t"),
            REL,
            ABS,
        );
        let total = get(out, "kl_new_vs_prev_under_new_total").as_f64().unwrap();
        assert_close_scalar(&format!("{name}: kl total"), kl.total, total, REL, ABS);
        assert!(
            kl.total > 0.1,
            "the golden case must exercise a non-trivial KL"
        );
        let (e, _) = flat(get(out, "kl_new_vs_prev_under_new_per_t"));
        let worst = golden::worst(&kl.per_t, &e, 1.0, 1e-300).map_or(f64::NAN, |w| w.3);
        eprintln!("{name}: KL per t, worst relative error {worst:e}");

        let alt_new = traj_distr_kl_alt(&fwd_new, &c.new, &c.prior).unwrap();
        assert_close(
            &format!("{name}: kl_alt under new"),
            &alt_new.per_t,
            get(out, "kl_alt_under_new_per_t"),
            REL,
            ABS,
        );
        let alt_prev = traj_distr_kl_alt(&fwd_prev, &c.new, &c.prior).unwrap();
        assert_close(
            &format!("{name}: kl_alt under prev"),
            &alt_prev.per_t,
            get(out, "kl_alt_under_prev_per_t"),
            REL,
            ABS,
        );

        let ec_new = estimate_cost(&fwd_new, &c.cost).unwrap();
        assert_close(
            &format!("{name}: estimate_cost_new"),
            &ec_new,
            get(out, "estimate_cost_new"),
            REL,
            ABS,
        );
        let ec_prev = estimate_cost(&fwd_prev, &c.cost).unwrap();
        assert_close(
            &format!("{name}: estimate_cost_prev"),
            &ec_prev,
            get(out, "estimate_cost_prev"),
            REL,
            ABS,
        );

        let ac =
            approximated_cost(&c.samples, &c.prior, &c.dynamics, &c.cost, CHatStart::X0Mu).unwrap();
        assert_close(
            &format!("{name}: approximated_cost.mu_all"),
            &mats_flat(&ac.mu_all),
            get(out, "approximated_cost_prev/mu_all"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: approximated_cost.predicted_cost"),
            &mats_flat(std::slice::from_ref(&ac.predicted_cost)),
            get(out, "approximated_cost_prev/predicted_cost"),
            REL,
            ABS,
        );
        // The other start differs (the samples' x0 are not x0mu), so the switch is live.
        let own = approximated_cost(
            &c.samples,
            &c.prior,
            &c.dynamics,
            &c.cost,
            CHatStart::SampleX0,
        )
        .unwrap();
        let (e, _) = flat(get(out, "approximated_cost_prev/predicted_cost"));
        let d = mats_flat(std::slice::from_ref(&own.predicted_cost))
            .iter()
            .zip(&e)
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            d > 1e-6,
            "{name}: SampleX0 should differ from the reference start, max diff {d}"
        );
    }
}

#[test]
fn cost_expansion_matches_reference() {
    for (path, v) in golden::cases("fwd_kl") {
        let name = path.display().to_string();
        let c = load(&v);
        let stacked: StackedCostDerivativesJson =
            serde_json::from_value(get(&v, "inputs/cost_derivs_per_sample").clone()).unwrap();
        let derivs = stacked.into_per_sample().unwrap();
        assert_eq!(derivs.len(), c.samples.len());
        let ex = expand_cost(&c.samples, &derivs).unwrap();
        let ti = get(&v, "inputs/traj_info");
        assert_close(
            &format!("{name}: cc"),
            ex.cost.cc(),
            get(ti, "cc"),
            REL,
            ABS,
        );
        let cv: Vec<f64> = (0..ex.cost.horizon())
            .flat_map(|t| (0..ex.cost.dxu()).map(move |i| (t, i)))
            .map(|(t, i)| ex.cost.cv(t)[i])
            .collect();
        assert_close(&format!("{name}: cv"), &cv, get(ti, "cv"), REL, ABS);
        let cm: Vec<faer::Mat<f64>> = (0..ex.cost.horizon())
            .map(|t| ex.cost.cm(t).to_owned())
            .collect();
        assert_close(
            &format!("{name}: Cm"),
            &mats_flat(&cm),
            get(ti, "Cm"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: cs"),
            &mats_flat(std::slice::from_ref(&ex.cs)),
            get(&v, "inputs/cs"),
            REL,
            ABS,
        );
    }
}

#[test]
fn replaying_stored_noise_reproduces_the_recorded_actions() {
    for (path, v) in golden::cases("fwd_kl") {
        let name = path.display().to_string();
        let c = load(&v);
        // The samples were drawn with the prior controller: u = K x + k + cholᵀ ε.
        let u = replay_controls(&c.samples, &c.prior).unwrap();
        assert_close(
            &format!("{name}: replayed U"),
            &mats_flat(&u),
            get(&v, "inputs/samples/U"),
            REL,
            ABS,
        );
        // Under another policy the same noise gives other controls.
        let u_new = replay_controls(&c.samples, &c.new).unwrap();
        let d = mats_flat(&u_new)
            .iter()
            .zip(mats_flat(&u))
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            d > 1e-3,
            "{name}: new policy replay should differ (max diff {d})"
        );
    }
}
