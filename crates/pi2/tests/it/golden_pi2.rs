//! Conformance with the reference's PI² (`pi2_*.json`; docs/reference.md §6, §13 rows 15, 21).
//! Tolerances from crates/golden/README.md: with the stored temperatures (fixed-η variants, and the
//! dual variants rerun at their `eta_used`) 1e-6; with our own exact dual root, the weights' KL
//! meets ε within 1e-4 and η, the policy and the weights agree to 1e-4 relative. Every
//! hyper-parameter of a variant is fed into our settings or asserted to be the one behaviour we
//! implement ([`golden::HyperParams`], [`golden::expect_pi2_switches`]).
//!
//! Not compared: `dual_minimize_results` (scipy's L-BFGS-B report per step). Its `x` is
//! `eta_returned`, which is compared; its `fun` (the dual's value at `x`) has no counterpart in
//! our API (the temperature solver returns η and the weights' KL, not the dual's value); `nit`,
//! `nfev`, `success` and `message` describe scipy's iterations, not ours.

use golden::{assert_close, assert_fields, get, HyperParams, Tol, Variant, POLICY_KEYS};
use lingauss::{Fidelity, LinGaussPolicy, TrajectorySamples};
use pi2::{pi2_update, ControlSource, CovarianceUpdate, Pi2Params, Pi2Update, TemperatureRule};

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;
const DUAL_REL: f64 = 1e-4;

/// The problem all variants of a file share (`variants[0].inputs`).
struct Case {
    samples: TrajectorySamples,
    policy: LinGaussPolicy,
    costs: faer::Mat<f64>,
}

impl Case {
    /// The problem of `v`, whose stated sizes (`dims`) must be the arrays' own.
    fn of(v: &Variant) -> Self {
        let c = Case {
            samples: golden::parse(get(&v.base, "samples"), "samples"),
            policy: golden::parse(get(&v.base, "prior_policy"), "prior_policy"),
            costs: golden::mat(get(&v.base, "cs")),
        };
        let (p, n) = (&c.policy, c.samples.len());
        let dims = get(&v.base, "dims");
        golden::assert_dims(&v.name, dims, [p.dx(), p.du(), p.horizon(), n]);
        c
    }
}

/// The settings of `v`, every hyper-parameter read, with the dual temperature of its
/// `kl_threshold` (the fixed-η test replaces the rule: the reference reads `kl_threshold` only
/// in the dual).
fn params_of(v: &Variant) -> Pi2Params {
    let hp = HyperParams::new(
        format!("{}: hyperparams", v.name),
        get(&v.value, "hyperparams"),
    );
    golden::expect_pi2_switches(&hp);
    let inputs = get(&v.value, "inputs");
    Pi2Params {
        temperature: TemperatureRule::Dual {
            kl_threshold: hp.f64("kl_threshold"),
        },
        min_temperature: hp.f64("min_temperature"),
        covariance: CovarianceUpdate::from_reference_damping(hp.opt_f64("covariance_damping")),
        del0: hp.f64("del0"),
        controls: if get(inputs, "use_lqr_actions").as_bool().unwrap() {
            ControlSource::Replayed
        } else {
            ControlSource::Sampled
        },
        ..Pi2Params::default()
    }
    .with_fidelity(Fidelity::Reference)
}

/// The update's policy, weights and their KL against `out` at `tol`, the feedforward controls
/// at 1e-6.
fn assert_update(name: &str, u: &Pi2Update, out: &golden::Value, tol: Tol) {
    let what = format!("{name}: policy");
    assert_fields(&what, &u.policy, get(out, "policy"), POLICY_KEYS, tol);
    let w: Vec<f64> = u.weights.iter().flatten().copied().collect();
    tol.check(&format!("{name}: weights_TxN"), &w, get(out, "weights_TxN"));
    tol.check(
        &format!("{name}: weights_kl_vs_uniform"),
        &u.weights_kl,
        get(out, "weights_kl_vs_uniform"),
    );
    let mut ff = Vec::new();
    for m in &u.feedforward {
        ff.extend(golden::flat_mat(m.as_ref()));
    }
    assert_close(
        &format!("{name}: ffw_controls"),
        &ff,
        get(out, "ffw_controls"),
        REL,
        ABS,
    );
}

#[test]
fn fixed_temperature_updates_match_reference() {
    for v in golden::variants("pi2") {
        let (name, c) = (&v.name, Case::of(&v));
        let params = params_of(&v);
        let inputs = get(&v.value, "inputs");
        if !get(inputs, "use_fixed_eta").as_bool().unwrap() {
            continue;
        }
        let eta = golden::per_step(get(inputs, "fixed_eta"), c.policy.horizon());
        let params = Pi2Params {
            temperature: TemperatureRule::Fixed(eta),
            ..params
        };
        let u = pi2_update(&c.policy, &c.samples, c.costs.as_ref(), &params).unwrap();
        let out = get(&v.value, "outputs");
        assert_update(name, &u, out, Tol::Plain { rel: REL, abs: ABS });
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
    for v in golden::variants("pi2") {
        let (name, c) = (&v.name, Case::of(&v));
        // Our exact root: the weights meet ε, η and the policy agree with scipy's to 1e-4.
        let params = params_of(&v);
        if get(&v.value, "inputs/use_fixed_eta").as_bool().unwrap() {
            continue;
        }
        let out = get(&v.value, "outputs");
        let TemperatureRule::Dual { kl_threshold: eps } = params.temperature else {
            unreachable!("params_of gives the dual rule")
        };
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
            name,
            &u,
            out,
            Tol::Scaled {
                rel: DUAL_REL,
                abs: ABS,
            },
        );
        // The reference's own temperatures as fixed ones: the closed-form rest at 1e-6.
        let fixed = Pi2Params {
            temperature: TemperatureRule::Fixed(golden::numbers(get(out, "eta_used"))),
            ..params
        };
        let u = pi2_update(&c.policy, &c.samples, c.costs.as_ref(), &fixed).unwrap();
        assert_update(
            &format!("{name} (stored η)"),
            &u,
            out,
            Tol::Plain { rel: REL, abs: ABS },
        );
    }
}
