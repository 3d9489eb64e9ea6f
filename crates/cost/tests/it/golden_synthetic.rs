//! The golden synthetic cost (`crates/golden/README.md`, "Synthetic problem"): recompute
//! `inputs/cost_derivs_per_sample` of every `fwd_kl` file from `inputs/cost_params` and the
//! samples (rel 1e-6, with an absolute floor of 1e-6 × each array's largest entry), and the
//! sampled costs `cs` of every golden file that carries `cost_params` with samples.

use cost::{eval_samples, sampled_costs, CostConfig, CostFunction, SyntheticCostParams};
use faer::Mat;
use golden::{get, Value};
use lingauss::{CostDerivatives, TrajectorySamples};

use crate::common::{close, flat_col, flat_mat, mats3};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

fn samples(v: &Value) -> TrajectorySamples {
    TrajectorySamples::new(mats3(get(v, "X")), mats3(get(v, "U")), None, None).unwrap()
}

fn params(v: &Value) -> SyntheticCostParams {
    serde_json::from_value(get(v, "inputs/cost_params").clone()).unwrap()
}

/// [`close`] with an absolute floor of `rel` × the array's largest entry: the reference's ramp is
/// float32 (crates/golden/README.md: ≤ 2e-7 relative on the ramped state term), and where the unramped
/// bilinear term cancels it an entry is left far below that term's scale.
fn close_scaled(what: &str, actual: &[f64], expected: &Value, rel: f64, abs: f64) {
    let (e, _) = golden::flat(expected);
    if let Some((i, _, _, r)) = golden::worst(actual, &e, rel, abs) {
        eprintln!("{what}: worst ratio {r:.3e} at flat {i} (before the scaled floor)");
    }
    golden::assert_close_scaled(what, actual, expected, rel, abs);
}

fn stack(derivs: &[CostDerivatives], f: impl Fn(&CostDerivatives, usize) -> Vec<f64>) -> Vec<f64> {
    derivs
        .iter()
        .flat_map(|d| (0..d.horizon()).flat_map(|t| f(d, t)).collect::<Vec<_>>())
        .collect()
}

#[test]
fn synthetic_cost_derivatives_match_fwd_kl() {
    let files = golden::cases("fwd_kl");
    for (path, v) in &files {
        let name = path.display().to_string();
        let cost = params(v).to_config();
        let s = samples(get(v, "inputs/samples"));
        let derivs = eval_samples(&cost, &s).unwrap();
        assert_eq!(
            derivs.len(),
            s.len(),
            "{name}: one derivative set per sample"
        );
        let e = get(v, "inputs/cost_derivs_per_sample");
        close_scaled(
            &format!("{name} l"),
            &stack(&derivs, |d, t| vec![d.l()[t]]),
            get(e, "l"),
            REL,
            ABS,
        );
        close_scaled(
            &format!("{name} lx"),
            &stack(&derivs, |d, t| flat_col(d.lx(t))),
            get(e, "lx"),
            REL,
            ABS,
        );
        close_scaled(
            &format!("{name} lu"),
            &stack(&derivs, |d, t| flat_col(d.lu(t))),
            get(e, "lu"),
            REL,
            ABS,
        );
        close_scaled(
            &format!("{name} lxx"),
            &stack(&derivs, |d, t| flat_mat(d.lxx(t))),
            get(e, "lxx"),
            REL,
            ABS,
        );
        close_scaled(
            &format!("{name} luu"),
            &stack(&derivs, |d, t| flat_mat(d.luu(t))),
            get(e, "luu"),
            REL,
            ABS,
        );
        close_scaled(
            &format!("{name} lux"),
            &stack(&derivs, |d, t| flat_mat(d.lux(t))),
            get(e, "lux"),
            REL,
            ABS,
        );
        // cs = l
        let cs = sampled_costs(&derivs).unwrap();
        close_scaled(
            &format!("{name} cs"),
            &flat_mat(cs.as_ref()),
            get(v, "inputs/cs"),
            REL,
            ABS,
        );
    }
}

/// The same cost written by hand as a JSON configuration evaluates identically.
#[test]
fn synthetic_cost_as_json_config() {
    for (_, v) in &golden::cases("fwd_kl") {
        let p = get(v, "inputs/cost_params");
        let text = format!(
            r#"{{"type": "sum", "terms": [
                 {{"weight": 1.0, "cost": {{"type": "state", "target": {tgt}, "wp": {w},
                   "ramp": "RAMP_LINEAR",
                   "loss": {{"shape": "evall1l2term", "l1": {l1}, "l2": {l2}, "alpha": {a}}}}}}},
                 {{"cost": {{"type": "action", "wu": {wu}}}}},
                 {{"cost": {{"type": "bilinear", "S": {S}, "target": {tgt}}}}}]}}"#,
            tgt = get(p, "tgt"),
            w = get(p, "wdiag"),
            l1 = get(p, "l1"),
            l2 = get(p, "l2"),
            a = get(p, "alpha"),
            wu = get(p, "wu"),
            S = get(p, "S"),
        );
        let cfg: CostConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(cfg, params(v).to_config());
        let s = samples(get(v, "inputs/samples"));
        let a = cfg.eval(s.x(0), s.u(0)).unwrap();
        let b = params(v).to_config().eval(s.x(0), s.u(0)).unwrap();
        assert_eq!(a.l(), b.l());
    }
}

/// Every golden file with `inputs/cost_params` and per-iteration samples: `cs` = our `l`.
#[test]
fn synthetic_cost_reproduces_sampled_costs_of_iteration_files() {
    let mut checked = 0;
    for case in ["pilqr_two_iter", "mdgps"] {
        for (path, v) in &golden::cases(case) {
            let cost = params(v).to_config();
            let iters = get(v, "iterations").as_array().expect("iterations array");
            for (i, it) in iters.iter().enumerate() {
                let s = samples(get(it, "samples"));
                let cs: Mat<f64> = sampled_costs(&eval_samples(&cost, &s).unwrap()).unwrap();
                close(
                    &format!("{} iteration {i} cs", path.display()),
                    &flat_mat(cs.as_ref()),
                    get(it, "cs"),
                    REL,
                    ABS,
                );
                checked += 1;
            }
        }
    }
    eprintln!("checked {checked} sampled-cost arrays");
}
