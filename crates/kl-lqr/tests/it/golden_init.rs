//! Conformance of the initial controllers with the reference (`lin_gauss_init*.json`,
//! docs/reference.md §9): all five policy fields at relative 1e-6.

use golden::{assert_fields, get, HyperParams, Tol, POLICY_KEYS};
use kl_lqr::{init_lqr, init_pd, InitLqrParams, InitPdParams};

/// All five policy fields at relative 1e-6 (closed form).
const PLAIN: Tol = Tol::Plain {
    rel: 1e-6,
    abs: 1e-9,
};

#[test]
fn init_lqr_and_init_pd_match_reference() {
    let mut n_cases = 0;
    for (path, v) in golden::cases("lin_gauss_init") {
        let cases = get(&v, "cases").as_array().unwrap();
        for (ci, c) in cases.iter().enumerate() {
            let name = format!("{}: case {ci}", path.display());
            let h = HyperParams::new(
                format!("{name}: init_lqr.hyperparams"),
                get(c, "init_lqr/hyperparams"),
            );
            let params = InitLqrParams {
                init_var: h.f64("init_var"),
                stiffness: h.f64("stiffness"),
                stiffness_vel: h.f64("stiffness_vel"),
                final_weight: h.f64("final_weight"),
                init_acc: h.numbers("init_acc"),
                init_gains: h.numbers("init_gains"),
                indices: None,
            };
            let x0 = h.numbers("x0");
            let p = init_lqr(&params, &x0, h.usize("dU"), h.f64("dt"), h.usize("T")).unwrap();
            assert_eq!(p.dx(), h.usize("dX"), "{name}: init_lqr dX");
            let what = format!("{name} init_lqr");
            assert_fields(&what, &p, get(c, "init_lqr/policy"), POLICY_KEYS, PLAIN);

            let h = HyperParams::new(
                format!("{name}: init_pd_dU_eq_dQ.hyperparams"),
                get(c, "init_pd_dU_eq_dQ/hyperparams"),
            );
            let params = InitPdParams {
                init_var: h.f64("init_var"),
                pos_gains: h.f64("pos_gains"),
                vel_gains_mult: h.f64("vel_gains_mult"),
                indices: Some(kl_lqr::ActuatedIndices::reference_pd(
                    h.usize("dU"),
                    h.usize("dQ"),
                )),
            };
            let p = init_pd(&params, &h.numbers("x0"), h.usize("dU"), h.usize("T")).unwrap();
            assert_eq!(p.dx(), h.usize("dX"), "{name}: init_pd dX");
            let what = format!("{name} init_pd");
            assert_fields(
                &what,
                &p,
                get(c, "init_pd_dU_eq_dQ/policy"),
                POLICY_KEYS,
                PLAIN,
            );
            n_cases += 1;
        }
    }
    eprintln!("lin_gauss_init: {n_cases} cases checked");
}
