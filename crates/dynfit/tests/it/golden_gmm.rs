//! Conformance: GMM prior + NIW posterior against the reference (`dyn_gmm_*.json`,
//! docs/reference.md §2.2), two stages, stage 1 warm-started on stage 0's GMM with a window of 19
//! trajectories. Tolerances from crates/golden/README.md: GMM parameters 1e-5 relative; the
//! posterior from the stored priors and the downstream dynamics 1e-6.

use crate::common::*;
use dynfit::{
    fit_posterior, fit_with_prior, ClusterInit, DynamicsPriorGmm, EmInfo, EmParams, EmStop,
    EmStopReason, FitParams, Gmm, GmmPriorParams, NiwPrior, PriorStateJson,
};
use golden::{assert_close, assert_close_scalar, f64_of, flat, get, HyperParams, Value};
use lingauss::Fidelity;

/// The file's prior and fit parameters under `fidelity`, every hyper-parameter read: those our
/// GMM has only one way of asserted (the reference's `GMM(init_sequential, eigreg, warmstart)`
/// flags), the others fed into our settings.
fn params_of(name: &str, v: &Value, fidelity: Fidelity) -> (GmmPriorParams, FitParams) {
    let h = HyperParams::new(format!("{name}: hyperparams"), get(v, "inputs/hyperparams"));
    let gmm = h.child("gmm");
    gmm.assert_value(
        "init_sequential",
        false,
        "our GMM starts EM from a random (or injected) cluster assignment of every point",
    );
    gmm.assert_value(
        "eigreg",
        false,
        "our GMM has no eigenvalue regularisation of the cluster covariances (its M-step \
         adds 1e-6·I, as the reference's does)",
    );
    gmm.assert_value(
        "warmstart",
        true,
        "our prior always warm-starts EM from the previous mixture when K is unchanged",
    );
    let gp = GmmPriorParams {
        min_samples_per_cluster: h.usize("min_samples_per_cluster"),
        max_clusters: h.usize("max_clusters"),
        max_samples: h.usize("max_samples"),
        strength: h.f64("strength"),
        em: EmParams {
            max_iterations: gmm.usize("max_iterations"),
            ..EmParams::default()
        },
        ..GmmPriorParams::default()
    }
    .with_fidelity(fidelity);
    let fp = FitParams {
        regularization: h.f64("regularization"),
        initial_state_var: h.f64("initial_state_var"),
        ..FitParams::default()
    }
    .with_fidelity(fidelity);
    (gp, fp)
}

fn init_of(stage: &Value) -> ClusterInit {
    match stage.get("gmm_init_cluster_idx") {
        Some(idx) => {
            let (a, _) = flat(idx);
            ClusterInit::Assignment(a.iter().map(|&x| x as usize).collect())
        }
        // Warm-started stage: the seed must not be used.
        None => ClusterInit::Seeded(12345),
    }
}

/// The stop reason the reference logged (`em_stop_reason`, its log messages): a decrease, the
/// convergence test, or the iteration cap (panics on anything else).
fn stop_of(stage: &Value) -> EmStopReason {
    let msgs = get(stage, "em_stop_reason")
        .as_array()
        .expect("em_stop_reason is a list");
    let text: Vec<String> = msgs
        .iter()
        .map(|m| {
            m.as_str()
                .expect("em_stop_reason entries are strings")
                .to_lowercase()
        })
        .collect();
    let text = text.join(" | ");
    if text.contains("log-likelihood decreased") {
        EmStopReason::Decreased
    } else if text.contains("converged") {
        EmStopReason::Converged
    } else if text.contains("reached max_iterations") {
        EmStopReason::MaxIterations
    } else {
        panic!("unrecognised em_stop_reason {text:?}")
    }
}

fn check_prior_eval(what: &str, priors: &[NiwPrior], g: &Value, rel: f64) {
    let gl = g.as_array().expect("prior_eval_per_t is a list");
    assert_eq!(priors.len(), gl.len(), "{what}: number of per-step priors");
    for (t, (p, e)) in priors.iter().zip(gl).enumerate() {
        assert_close(
            &format!("{what}[{t}].mu0"),
            &flat_col(&p.mu0),
            get(e, "mu0"),
            rel,
            1e-10,
        );
        assert_close(
            &format!("{what}[{t}].Phi"),
            &flat_mat(p.Phi.as_ref()),
            get(e, "Phi"),
            rel,
            1e-10,
        );
        assert_close_scalar(
            &format!("{what}[{t}].m"),
            p.m,
            f64_of(get(e, "m"), "m"),
            1e-12,
            0.0,
        );
        assert_close_scalar(
            &format!("{what}[{t}].n0"),
            p.n0,
            f64_of(get(e, "n0"), "n0"),
            1e-12,
            0.0,
        );
    }
}

#[test]
fn dyn_gmm_two_stages_match_reference() {
    for (path, v) in &golden::cases("dyn_gmm") {
        let name = path.display().to_string();
        let (gp, fp) = params_of(&name, v, Fidelity::Reference);
        let mut prior = DynamicsPriorGmm::new(gp).unwrap();
        let stages = get(v, "stages").as_array().expect("stages");
        for (si, st) in stages.iter().enumerate() {
            let what = format!("{name} stage {si}");
            let s = samples_from(get(st, "samples"));
            if si == 0 {
                let dims = get(v, "inputs/dims");
                golden::assert_dims(&name, dims, [s.dx(), s.du(), s.horizon(), s.len()]);
            }
            let before = prior.clone();
            let info = prior
                .update(&s, &init_of(st))
                .unwrap_or_else(|e| panic!("{what}: {e}"));

            // Window, K, initialisation.
            assert_eq!(
                info.initialized,
                get(st, "gmm_initialized_this_stage").as_bool().unwrap(),
                "{what}: initialised?"
            );
            assert_eq!(
                info.num_clusters,
                f64_of(get(st, "K_clusters"), "K") as usize,
                "{what}: K"
            );
            let wx = get(st, "prior_data_X").as_array().unwrap();
            assert_eq!(prior.num_trajectories(), wx.len(), "{what}: window length");
            let ours: Vec<f64> = (0..prior.num_trajectories())
                .flat_map(|i| flat_mat(prior.window_x(i)))
                .collect();
            assert_close(
                &format!("{what} prior_data_X"),
                &ours,
                get(st, "prior_data_X"),
                0.0,
                1e-300,
            );
            let ours: Vec<f64> = (0..prior.num_trajectories())
                .flat_map(|i| flat_mat(prior.window_u(i)))
                .collect();
            assert_close(
                &format!("{what} prior_data_U"),
                &ours,
                get(st, "prior_data_U"),
                0.0,
                1e-300,
            );

            // EM trace.
            let (lls, _) = flat(get(st, "em_loglik_per_iter"));
            check_em_stop(&what, &info, &lls, lls.len(), stop_of(st));
            if info.iterations != lls.len() {
                // Round-off moved the stop by one E-step: compare the parameters after as many
                // M-steps as the reference made (and go on from there).
                let m_steps = reference_m_steps(&lls, stop_of(st));
                let em = prior.params().em.clone();
                let forced = EmParams {
                    max_iterations: m_steps,
                    stop: EmStop::Never,
                    ..em.clone()
                };
                prior = with_em(before, forced);
                prior.update(&s, &init_of(st)).unwrap();
                prior = with_em(prior, em);
            }

            // GMM after EM.
            let g = prior.gmm().expect("fitted");
            let ge = get(st, "gmm_after_em");
            assert_close(
                &format!("{what} gmm.mu"),
                &flat_mat(g.means()),
                get(ge, "mu"),
                1e-5,
                1e-10,
            );
            let sig: Vec<f64> = (0..g.num_clusters())
                .flat_map(|k| flat_mat(g.sigma(k)))
                .collect();
            assert_close(
                &format!("{what} gmm.sigma"),
                &sig,
                get(ge, "sigma"),
                1e-5,
                1e-10,
            );
            assert_close(
                &format!("{what} gmm.logmass"),
                g.logmass(),
                get(ge, "logmass"),
                1e-5,
                1e-10,
            );
            assert_eq!(
                g.n_init(),
                f64_of(get(ge, "N"), "N") as usize,
                "{what}: frozen N_gmm"
            );

            // Prior evaluation per step and for the initial state.
            let pe = prior.eval_samples(&s).unwrap();
            check_prior_eval(
                &format!("{what} prior_eval_per_t"),
                &pe,
                get(st, "prior_eval_per_t"),
                1e-5,
            );
            // The single-step evaluation agrees with the batched one at every step.
            for (t, pt) in pe.iter().enumerate() {
                let p = prior.eval(step_points(&s, t).as_ref()).unwrap();
                assert!(
                    max_abs_diff(&p.Phi, &pt.Phi) < 1e-12 * (1.0 + max_abs(&pt.Phi)),
                    "{what}: single-step prior at t = {t}"
                );
            }
            let p0 = prior.initial_state().unwrap();
            let ge0 = get(st, "prior_initial_state");
            assert_close(
                &format!("{what} x0 prior mu0"),
                &flat_col(&p0.mu0),
                get(ge0, "mu0"),
                1e-12,
                1e-14,
            );
            assert_close(
                &format!("{what} x0 prior Phi"),
                &flat_mat(p0.Phi.as_ref()),
                get(ge0, "Phi"),
                1e-12,
                1e-14,
            );
            assert_close_scalar(
                &format!("{what} x0 prior m"),
                p0.m,
                f64_of(get(ge0, "m"), "m"),
                1e-15,
                0.0,
            );
            assert_close_scalar(
                &format!("{what} x0 prior n0"),
                p0.n0,
                f64_of(get(ge0, "n0"), "n0"),
                1e-15,
                0.0,
            );

            // Posterior from the stored priors (closed form: 1e-6).
            let stored: Vec<NiwPrior> = get(st, "prior_eval_per_t")
                .as_array()
                .unwrap()
                .iter()
                .map(niw_from)
                .collect();
            let stored0 = niw_from(ge0);
            let d = fit_posterior(&s, &stored, Some(&stored0), &fp).unwrap();
            assert_dynamics(
                &format!("{what} posterior(stored priors)"),
                &d,
                st,
                1e-6,
                1e-9,
            );

            // Downstream, from our own GMM.
            let d = fit_with_prior(&s, &prior, &fp).unwrap();
            assert_dynamics(&format!("{what} fit_with_prior"), &d, st, 1e-6, 1e-9);
        }
    }
}

/// Relative size of a log-likelihood change below which whether a stop test fires on it is
/// round-off (crates/golden/README.md, medium set: a decrease of 1.2e-9 at ll ≈ −50.6 decides the
/// reference's own stop, and perturbing the samples by 1e-15 moves it by one E-step).
const ROUNDOFF_LL: f64 = 1e-10;

/// Our EM run against the reference's trace `lls`, expected to stop after `expected` E-steps
/// for `reason`: the same E-step, or one either way where the change that decides it is below
/// [`ROUNDOFF_LL`]; the log-likelihoods of the common E-steps agree to 1e-6.
fn check_em_stop(what: &str, info: &EmInfo, lls: &[f64], expected: usize, reason: EmStopReason) {
    let ours = info.iterations;
    assert_eq!(
        info.log_likelihoods.len(),
        ours,
        "{what}: one ll per E-step"
    );
    if ours == expected {
        assert_eq!(info.stop, reason, "{what}: stop reason");
    } else {
        assert_eq!(
            ours.abs_diff(expected),
            1,
            "{what}: EM stopped after {ours} E-steps, the reference's trace says {expected}"
        );
        // The E-step whose stop test came out differently here and in the reference: its
        // change is at round-off from the decrease test's threshold (0) or the convergence
        // test's (1e-5·|prev ll|).
        let d = ours.min(expected) - 1;
        let change = lls[d] - lls[d - 1];
        let margin = change
            .abs()
            .min((change.abs() - 1e-5 * lls[d - 1].abs()).abs());
        assert!(
            margin <= ROUNDOFF_LL * lls[d].abs(),
            "{what}: EM stopped after {ours} E-steps, expected {expected}; the deciding change \
             {change:e} at E-step {d} is not within round-off of a stop threshold (ll {})",
            lls[d]
        );
        eprintln!(
            "{what}: EM stopped after {ours} E-steps, the reference after {expected}: the \
             deciding change at E-step {d} is {change:e} (ll {}), below round-off",
            lls[d]
        );
    }
    let m_steps = if info.stop == EmStopReason::MaxIterations {
        ours
    } else {
        ours - 1
    };
    assert_eq!(info.m_steps, m_steps, "{what}: M-steps");
    let common = ours.min(expected);
    assert_close(
        &format!("{what} em_loglik"),
        &info.log_likelihoods[..common],
        &Value::from(lls[..common].to_vec()),
        1e-6,
        1e-8,
    );
}

/// M-steps the reference made over its trace `lls` (the last E-step's on an early stop is not
/// followed by one).
fn reference_m_steps(lls: &[f64], reason: EmStopReason) -> usize {
    match reason {
        EmStopReason::MaxIterations => lls.len(),
        _ => lls.len() - 1,
    }
}

/// `prior` with other EM parameters.
fn with_em(prior: DynamicsPriorGmm, em: EmParams) -> DynamicsPriorGmm {
    let mut j = PriorStateJson::from(prior);
    j.params.em = em;
    DynamicsPriorGmm::try_from(j).unwrap()
}

/// `prior` with the reference's GMM `ge` (a stage's `gmm_after_em`).
fn with_gmm(prior: DynamicsPriorGmm, ge: &Value) -> DynamicsPriorGmm {
    let (mu, shape) = flat(get(ge, "mu"));
    let (k, d) = (shape[0], shape[1]);
    let (sigma, _) = flat(get(ge, "sigma"));
    let (logmass, _) = flat(get(ge, "logmass"));
    let gmm = Gmm::from_parts(
        faer::Mat::from_fn(k, d, |i, j| mu[i * d + j]),
        (0..k)
            .map(|c| faer::Mat::from_fn(d, d, |i, j| sigma[(c * d + i) * d + j]))
            .collect(),
        logmass,
        f64_of(get(ge, "N"), "N") as usize,
    )
    .unwrap();
    let mut j = PriorStateJson::from(prior);
    j.gmm = Some(gmm);
    DynamicsPriorGmm::try_from(j).unwrap()
}

/// §13 row 9: the fixed (absolute) stop test `|Δll| < 1e-5·|prev_ll|` stops where it, or the
/// decrease test, first holds on the reference's own trace; where the reference's relative test
/// cannot fire (ll < 0) that is before the reference stops. Each warm-started stage starts from
/// the reference's GMM of the stage before, so that its trace applies.
#[test]
fn fixed_stop_rule_stops_where_it_first_holds_on_the_reference_trace() {
    for (path, v) in &golden::cases("dyn_gmm") {
        let name = path.display().to_string();
        let (gp, _) = params_of(&name, v, Fidelity::Fixed);
        let mut prior = DynamicsPriorGmm::new(gp).unwrap();
        let stages = get(v, "stages").as_array().unwrap();
        for (si, st) in stages.iter().enumerate() {
            let what = format!("{name} stage {si} (fixed rule)");
            let s = samples_from(get(st, "samples"));
            if si > 0 {
                prior = with_gmm(prior, get(&stages[si - 1], "gmm_after_em"));
            }
            let info = prior.update(&s, &init_of(st)).unwrap();
            let (lls, _) = flat(get(st, "em_loglik_per_iter"));
            let fires = (1..lls.len()).find_map(|i| {
                if lls[i] < lls[i - 1] {
                    Some((i, EmStopReason::Decreased))
                } else if (lls[i] - lls[i - 1]).abs() < 1e-5 * lls[i - 1].abs() {
                    Some((i, EmStopReason::Converged))
                } else {
                    None
                }
            });
            let (expected, reason) = match fires {
                Some((i, r)) => (i + 1, r),
                None => (lls.len(), stop_of(st)),
            };
            check_em_stop(&what, &info, &lls, expected, reason);
            eprintln!(
                "{what}: stops after {} E-steps ({:?}), the reference's rule after {} ({:?})",
                info.iterations,
                info.stop,
                lls.len(),
                stop_of(st)
            );
        }
    }
}

fn step_points(s: &lingauss::TrajectorySamples, t: usize) -> faer::Mat<f64> {
    let (dx, du) = (s.dx(), s.du());
    faer::Mat::from_fn(s.len(), 2 * dx + du, |n, j| {
        if j < dx {
            s.x(n)[(t, j)]
        } else if j < dx + du {
            s.u(n)[(t, j - dx)]
        } else {
            s.x(n)[(t + 1, j - dx - du)]
        }
    })
}

fn max_abs(a: &faer::Mat<f64>) -> f64 {
    flat_mat(a.as_ref())
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()))
}

fn max_abs_diff(a: &faer::Mat<f64>, b: &faer::Mat<f64>) -> f64 {
    flat_mat(a.as_ref())
        .iter()
        .zip(flat_mat(b.as_ref()))
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}
