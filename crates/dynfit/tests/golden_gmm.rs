//! Conformance: GMM prior + NIW posterior against the reference (`dyn_gmm_*.json`, REFERENCE.md
//! §2.2), two stages, stage 1 warm-started on stage 0's GMM with a window of 19 trajectories.
//! Tolerances from golden/README.md: GMM parameters 1e-5 relative; the posterior from the stored
//! priors and the downstream dynamics 1e-6.

mod common;

use common::*;
use dynfit::{
    fit_posterior, fit_with_prior, ClusterInit, DynamicsPriorGmm, EmParams, EmStop, EmStopReason,
    FitParams, GmmPriorParams, NiwPrior,
};
use golden::{assert_close, assert_close_scalar, f64_of, flat, get, Value};

fn params_of(v: &Value, stop: EmStop) -> (GmmPriorParams, FitParams) {
    let h = get(v, "inputs/hyperparams");
    let u = |k: &str| f64_of(get(h, k), k) as usize;
    let gp = GmmPriorParams {
        min_samples_per_cluster: u("min_samples_per_cluster"),
        max_clusters: u("max_clusters"),
        max_samples: u("max_samples"),
        strength: f64_of(get(h, "strength"), "strength"),
        em: EmParams {
            max_iterations: u("gmm/max_iterations"),
            stop,
            ..EmParams::default()
        },
        ..GmmPriorParams::default()
    };
    let fp = FitParams {
        regularization: f64_of(get(h, "regularization"), "regularization"),
        initial_state_var: f64_of(get(h, "initial_state_var"), "initial_state_var"),
        ..FitParams::default()
    };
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

fn stop_of(stage: &Value) -> EmStopReason {
    let r = get(stage, "em_stop_reason/0")
        .as_str()
        .unwrap_or("")
        .to_lowercase();
    if r.contains("converged") {
        EmStopReason::Converged
    } else if r.contains("decreased") {
        EmStopReason::Decreased
    } else {
        EmStopReason::MaxIterations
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
    for (path, v) in &golden::files("dyn_gmm_") {
        let name = path.display().to_string();
        let (gp, fp) = params_of(v, EmStop::Reference);
        let mut prior = DynamicsPriorGmm::new(gp).unwrap();
        let stages = get(v, "stages").as_array().expect("stages");
        for (si, st) in stages.iter().enumerate() {
            let what = format!("{name} stage {si}");
            let s = samples_from(get(st, "samples"));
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
            let lls = get(st, "em_loglik_per_iter").as_array().unwrap();
            assert_eq!(
                info.iterations,
                lls.len(),
                "{what}: EM iterations (E-steps) vs em_loglik_per_iter"
            );
            assert_eq!(info.log_likelihoods.len(), lls.len());
            assert_eq!(info.stop, stop_of(st), "{what}: stop reason");
            assert_eq!(info.m_steps, lls.len() - 1, "{what}: M-steps");
            assert_close(
                &format!("{what} em_loglik"),
                &info.log_likelihoods,
                get(st, "em_loglik_per_iter"),
                1e-6,
                1e-8,
            );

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
            // The single-step evaluation agrees with the batched one.
            let p3 = prior.eval(step_points(&s, 3).as_ref()).unwrap();
            assert!(max_abs_diff(&p3.Phi, &pe[3].Phi) < 1e-12 * (1.0 + max_abs(&pe[3].Phi)));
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

/// §13 row 9: with the fixed (absolute) stop test, stage 1 (negative log-likelihood) converges
/// where `|Δll| < 1e-5·|prev_ll|` first holds on the reference's own trace, before the
/// reference's decrease at E-step 45; stage 0 (positive log-likelihood) is unchanged.
#[test]
fn fixed_stop_rule_stops_earlier_on_stage_1() {
    for (path, v) in &golden::files("dyn_gmm_") {
        let name = path.display().to_string();
        let (gp, _) = params_of(v, EmStop::Fixed);
        let mut prior = DynamicsPriorGmm::new(gp).unwrap();
        let stages = get(v, "stages").as_array().unwrap();
        for (si, st) in stages.iter().enumerate() {
            let s = samples_from(get(st, "samples"));
            let info = prior.update(&s, &init_of(st)).unwrap();
            let (lls, _) = flat(get(st, "em_loglik_per_iter"));
            // Where an absolute test would have stopped on the reference's trace.
            let expected =
                (1..lls.len()).find(|&i| (lls[i] - lls[i - 1]).abs() < 1e-5 * lls[i - 1].abs());
            match expected {
                Some(i) => {
                    assert_eq!(info.stop, EmStopReason::Converged, "{name} stage {si}");
                    assert_eq!(
                        info.iterations,
                        i + 1,
                        "{name} stage {si}: stopping E-step index"
                    );
                    assert_close(
                        &format!("{name} stage {si} lls (fixed rule)"),
                        &info.log_likelihoods,
                        &Value::from(lls[..=i].to_vec()),
                        1e-6,
                        1e-8,
                    );
                }
                None => assert_eq!(info.iterations, lls.len(), "{name} stage {si}"),
            }
            if si == 0 {
                assert_eq!(
                    info.iterations,
                    lls.len(),
                    "{name}: stage 0 (ll > 0) stops where the reference does"
                );
            } else {
                assert!(
                    info.iterations < lls.len(),
                    "{name}: the fixed rule must stop before the reference's {} E-steps (got {})",
                    lls.len(),
                    info.iterations
                );
                eprintln!(
                    "{name} stage {si}: fixed rule stops after {} E-steps (index {}), reference after {} (index {}, {:?})",
                    info.iterations,
                    info.iterations - 1,
                    lls.len(),
                    lls.len() - 1,
                    stop_of(st)
                );
            }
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
