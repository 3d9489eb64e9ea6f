//! Conformance with the reference's PI² (`pi2_*.json`; REFERENCE.md §6, §13 rows 15, 21).
//! Tolerances from golden/README.md: with the stored temperatures (fixed-η variants, and the
//! dual variants rerun at their `eta_used`) 1e-6; with our own exact dual root, the weights' KL
//! meets ε within 1e-4 and η, the policy and the weights agree to 1e-4 relative.

use golden::{assert_close, get, Tol, Value};
use lingauss::{Fidelity, LinGaussPolicy, TrajectorySamples};
use pi2::{pi2_update, ControlSource, CovarianceUpdate, Pi2Params, Pi2Update, TemperatureRule};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
const DUAL_REL: f64 = 1e-4;

struct Case {
    samples: TrajectorySamples,
    policy: LinGaussPolicy,
    costs: faer::Mat<f64>,
}

fn load(inputs: &Value) -> Case {
    let samples: TrajectorySamples =
        serde_json::from_value(get(inputs, "samples").clone()).unwrap();
    let cs = get(inputs, "cs").as_array().unwrap();
    let costs = faer::Mat::from_fn(cs.len(), cs[0].as_array().unwrap().len(), |n, t| {
        cs[n][t].as_f64().unwrap()
    });
    Case {
        samples,
        policy: serde_json::from_value(get(inputs, "prior_policy").clone()).unwrap(),
        costs,
    }
}

fn params_of(var: &Value, temperature: TemperatureRule) -> Pi2Params {
    let hp = get(var, "hyperparams");
    let inputs = get(var, "inputs");
    Pi2Params {
        temperature,
        min_temperature: get(hp, "min_temperature").as_f64().unwrap(),
        covariance: CovarianceUpdate::from_reference_damping(
            get(hp, "covariance_damping").as_f64(),
        ),
        controls: if get(inputs, "use_lqr_actions").as_bool().unwrap() {
            ControlSource::Replayed
        } else {
            ControlSource::Sampled
        },
        ..Pi2Params::default()
    }
    .with_fidelity(Fidelity::Reference)
}

fn policy_flat(p: &LinGaussPolicy) -> [Vec<f64>; 5] {
    let mut out: [Vec<f64>; 5] = Default::default();
    for t in 0..p.horizon() {
        for (slot, m) in [
            (0, p.gain(t)),
            (2, p.covar(t)),
            (3, p.chol(t)),
            (4, p.precision(t)),
        ] {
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

/// The update's policy, weights and their KL against `out` at `tol`, the feedforward controls
/// at 1e-6.
fn assert_update(name: &str, u: &Pi2Update, out: &Value, tol: Tol) {
    let f = policy_flat(&u.policy);
    for (i, key) in ["K", "k", "pol_covar", "chol_pol_covar", "inv_pol_covar"]
        .into_iter()
        .enumerate()
    {
        tol.check(
            &format!("{name}: policy.{key}"),
            &f[i],
            get(get(out, "policy"), key),
        );
    }
    let w: Vec<f64> = u.weights.iter().flatten().copied().collect();
    tol.check(&format!("{name}: weights_TxN"), &w, get(out, "weights_TxN"));
    tol.check(
        &format!("{name}: weights_kl_vs_uniform"),
        &u.weights_kl,
        get(out, "weights_kl_vs_uniform"),
    );
    let mut ff = Vec::new();
    for m in &u.feedforward {
        for t in 0..m.nrows() {
            ff.extend((0..m.ncols()).map(|i| m[(t, i)]));
        }
    }
    assert_close(
        &format!("{name}: ffw_controls"),
        &ff,
        get(out, "ffw_controls"),
        REL,
        ABS,
    );
}

fn variants() -> Vec<(String, Case, Value)> {
    let mut out = Vec::new();
    for (path, v) in golden::cases("pi2") {
        let vars = get(&v, "variants").as_array().unwrap();
        for var in vars {
            let name = format!("{}: {}", path.display(), get(var, "name").as_str().unwrap());
            out.push((name, load(get(&vars[0], "inputs")), var.clone()));
        }
    }
    out
}

#[test]
fn fixed_temperature_updates_match_reference() {
    for (name, c, var) in variants() {
        let inputs = get(&var, "inputs");
        if !get(inputs, "use_fixed_eta").as_bool().unwrap() {
            continue;
        }
        let eta = match &inputs["fixed_eta"] {
            Value::Array(_) => golden::numbers(&inputs["fixed_eta"]),
            v => vec![v.as_f64().unwrap(); c.policy.horizon()],
        };
        let params = params_of(&var, TemperatureRule::Fixed(eta.clone()));
        let u = pi2_update(&c.policy, &c.samples, c.costs.as_ref(), &params).unwrap();
        let out = get(&var, "outputs");
        assert_update(&name, &u, out, Tol::Plain { rel: REL, abs: ABS });
        assert_close(
            &format!("{name}: eta_returned"),
            &u.eta_returned,
            get(out, "eta_returned"),
            REL,
            ABS,
        );
        assert_close(
            &format!("{name}: eta_used"),
            &u.eta_used,
            get(out, "eta_used"),
            REL,
            ABS,
        );
    }
}

#[test]
fn dual_temperature_updates_match_reference() {
    for (name, c, var) in variants() {
        let inputs = get(&var, "inputs");
        if get(inputs, "use_fixed_eta").as_bool().unwrap() {
            continue;
        }
        let out = get(&var, "outputs");
        let eps = get(get(&var, "hyperparams"), "kl_threshold")
            .as_f64()
            .unwrap();
        // Our exact root: the weights meet ε, η and the policy agree with scipy's to 1e-4.
        let params = params_of(&var, TemperatureRule::Dual { kl_threshold: eps });
        let u = pi2_update(&c.policy, &c.samples, c.costs.as_ref(), &params).unwrap();
        // Where the reference's weights meet ε (the KL to uniform cannot exceed ln N, and a
        // temperature held at its floor leaves it below ε), ours do too.
        let ref_kl = golden::numbers(get(out, "weights_kl_vs_uniform"));
        for (t, kl) in u.weights_kl.iter().enumerate() {
            if (ref_kl[t] - eps).abs() < 1e-4 {
                assert!(
                    (kl - eps).abs() < 1e-4,
                    "{name}: t = {t}: weights' KL {kl} vs ε {eps}"
                );
            }
        }
        assert_close(
            &format!("{name}: eta_returned"),
            &u.eta_returned,
            get(out, "eta_returned"),
            DUAL_REL,
            0.0,
        );
        assert_update(
            &name,
            &u,
            out,
            Tol::Scaled {
                rel: DUAL_REL,
                abs: ABS,
            },
        );
        // The reference's own temperatures as fixed ones: the closed-form rest at 1e-6.
        let fixed = params_of(
            &var,
            TemperatureRule::Fixed(golden::numbers(get(out, "eta_used"))),
        );
        let u = pi2_update(&c.policy, &c.samples, c.costs.as_ref(), &fixed).unwrap();
        assert_update(
            &format!("{name} (stored η)"),
            &u,
            out,
            Tol::Plain { rel: REL, abs: ABS },
        );
    }
}
