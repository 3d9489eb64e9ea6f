//! Conformance of the initial controllers with the reference (`lin_gauss_init*.json`,
//! REFERENCE.md §9): all five policy fields at relative 1e-6.

use golden::{assert_close, get, Value};
use kl_lqr::{init_lqr, init_pd, InitLqrParams, InitPdParams};
use lingauss::LinGaussPolicy;

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

fn f(v: &Value, k: &str) -> f64 {
    get(v, k).as_f64().unwrap()
}
fn u(v: &Value, k: &str) -> usize {
    get(v, k).as_u64().unwrap() as usize
}
fn fv(v: &Value, k: &str) -> Vec<f64> {
    golden::flat(get(v, k)).0
}

fn flat_mats(ms: Vec<faer::MatRef<'_, f64>>) -> Vec<f64> {
    let mut out = Vec::new();
    for a in ms {
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                out.push(a[(i, j)]);
            }
        }
    }
    out
}

fn fields(p: &LinGaussPolicy) -> [(&'static str, Vec<f64>); 5] {
    let ts = 0..p.horizon();
    [
        ("K", flat_mats(ts.clone().map(|t| p.gain(t)).collect())),
        (
            "k",
            ts.clone()
                .flat_map(|t| (0..p.du()).map(move |i| p.offset(t)[i]))
                .collect(),
        ),
        (
            "pol_covar",
            flat_mats(ts.clone().map(|t| p.covar(t)).collect()),
        ),
        (
            "chol_pol_covar",
            flat_mats(ts.clone().map(|t| p.chol(t)).collect()),
        ),
        (
            "inv_pol_covar",
            flat_mats(ts.map(|t| p.precision(t)).collect()),
        ),
    ]
}

fn check(name: &str, p: &LinGaussPolicy, golden_policy: &Value) {
    for (field, actual) in fields(p) {
        assert_close(
            &format!("{name}.{field}"),
            &actual,
            get(golden_policy, field),
            REL,
            ABS,
        );
    }
}

#[test]
fn init_lqr_and_init_pd_match_reference() {
    let mut n_cases = 0;
    for (path, v) in golden::cases("lin_gauss_init") {
        let cases = get(&v, "cases").as_array().unwrap();
        for (ci, c) in cases.iter().enumerate() {
            let name = format!("{}: case {ci}", path.display());
            let h = get(c, "init_lqr/hyperparams");
            let params = InitLqrParams {
                init_var: f(h, "init_var"),
                stiffness: f(h, "stiffness"),
                stiffness_vel: f(h, "stiffness_vel"),
                final_weight: f(h, "final_weight"),
                init_acc: fv(h, "init_acc"),
                init_gains: fv(h, "init_gains"),
                indices: None,
            };
            let x0 = fv(h, "x0");
            assert_eq!(x0.len(), u(h, "dX"));
            let p = init_lqr(&params, &x0, u(h, "dU"), f(h, "dt"), u(h, "T")).unwrap();
            check(&format!("{name} init_lqr"), &p, get(c, "init_lqr/policy"));

            let h = get(c, "init_pd_dU_eq_dQ/hyperparams");
            let params = InitPdParams {
                init_var: f(h, "init_var"),
                pos_gains: f(h, "pos_gains"),
                vel_gains_mult: f(h, "vel_gains_mult"),
                indices: Some(kl_lqr::ActuatedIndices::reference_pd(
                    u(h, "dU"),
                    u(h, "dQ"),
                )),
            };
            let p = init_pd(&params, &fv(h, "x0"), u(h, "dU"), u(h, "T")).unwrap();
            check(
                &format!("{name} init_pd"),
                &p,
                get(c, "init_pd_dU_eq_dQ/policy"),
            );
            n_cases += 1;
        }
    }
    eprintln!("lin_gauss_init: {n_cases} cases checked");
}
