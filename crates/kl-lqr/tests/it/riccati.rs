//! The analytic limit of KL-constrained LQR: with an effectively unbounded KL step the new
//! policy's mean (`K_t`, `k_t`) is the finite-horizon discrete-time LQR (Riccati) solution of the
//! raw cost on the mean dynamics, computed here independently (own recursion, own Cholesky).
//! The unconstrained pass is that solution exactly. Also the exact identities behind it: at any η the trajectory-level pass is the LQR of the
//! augmented cost `C/η + PKL` with `Σ_t = (Q_uu^{aug})⁻¹`, and the per-step pass is the
//! appendix-8.1 recursion written out by hand.

use crate::common::*;
use kl_lqr::{Dual, StepKlParams, TrajKlParams};
use rand::Rng;

/// Elementwise tolerance, relative to the largest entry of the expected matrix.
const TOL: f64 = 1e-8;

/// `(seed, T, dX, dU)`: two corner cases, then sizes drawn from the seed (T 1–12, dX 3–6,
/// dU 1–3).
fn cases() -> Vec<(u64, usize, usize, usize)> {
    let mut out = vec![(100, 1, 3, 1), (101, 12, 6, 3)];
    for seed in 1..=8u64 {
        let mut r = rng(1000 + seed);
        out.push((
            seed,
            r.random_range(1..=12),
            r.random_range(3..=6),
            r.random_range(1..=3),
        ));
    }
    out
}

fn assert_mean_matches(what: &str, policy: &lingauss::LinGaussPolicy, lqr: &Recursion, tol: f64) {
    for t in 0..policy.horizon() {
        let e_gain = rel_err(policy.gain(t), lqr.K[t].as_ref());
        let e_off = rel_err_col(policy.offset(t), lqr.k[t].as_ref());
        assert!(
            e_gain < tol,
            "{what}: K[{t}] relative error {e_gain:e} (tol {tol:e})"
        );
        assert!(
            e_off < tol,
            "{what}: k[{t}] relative error {e_off:e} (tol {tol:e})"
        );
    }
}

/// `Σ_t / η` against `Q_uu⁻¹` of the raw recursion (the small-η limit of the covariance).
fn assert_covariance_limit(
    what: &str,
    policy: &lingauss::LinGaussPolicy,
    eta: &[f64],
    lqr: &Recursion,
) {
    for t in 0..policy.horizon() {
        let scaled = policy.covar(t).to_owned() * faer::Scale(1.0 / eta[t]);
        let expected = spd_inverse(&lqr.Quu[t]);
        let e = rel_err(scaled.as_ref(), expected.as_ref());
        assert!(e < TOL, "{what}: Σ[{t}]/η vs Q_uu⁻¹ relative error {e:e}");
    }
}

#[test]
fn trajectory_pass_is_the_lqr_of_the_augmented_cost_at_any_eta() {
    // Exact identity (ν = 0): the pass runs LQR on c/η − log p̄, so K, k are that LQR's gains
    // and the policy precision is its Q_uu (Σ_t = (Q_uu^{aug})⁻¹), for every η.
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let mut solver = p.solver();
        for eta in [1e-3, 0.1, 1.0, 10.0, 1e3] {
            let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du}), eta {eta}");
            let (cm, cv) = augmented_cost(&p, eta);
            let lqr = riccati(&p.dynamics, &cm, &cv);
            let policy = solver
                .backward_pass(Dual::Trajectory { eta, max_ent: 0.0 })
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_mean_matches(&what, policy, &lqr, TOL);
            for t in 0..t_len {
                let e = rel_err(policy.precision(t), lqr.Quu[t].as_ref());
                assert!(e < TOL, "{what}: precision[{t}] vs Q_uu^aug: {e:e}");
                let e = rel_err(policy.covar(t), spd_inverse(&lqr.Quu[t]).as_ref());
                assert!(e < TOL, "{what}: Σ[{t}] vs (Q_uu^aug)⁻¹: {e:e}");
            }
        }
    }
}

#[test]
fn augmented_cost_is_the_oracle_s_and_its_lqr_is_the_trajectory_pass() {
    // `LqrProblem::augmented_cost` (the reference's `compute_costs`, written out) is the
    // oracle's `C/η + PKL` scaled by `η/(η+ν)`, and plain LQR on it is the trajectory-level pass
    // at (η, ν).
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let mut solver = p.solver();
        for (eta, max_ent) in [(1e-3, 0.0), (1.0, 0.0), (0.37, 0.5), (1e3, 2.0)] {
            let what =
                format!("seed {seed} (T {t_len}, dX {dx}, dU {du}), eta {eta}, nu {max_ent}");
            let aug = p.lqr().augmented_cost(eta, max_ent).unwrap();
            let (cm, cv) = augmented_cost(&p, eta);
            let s = faer::Scale(eta / (eta + max_ent));
            for t in 0..t_len {
                let e = rel_err(aug.cm(t), (&cm[t] * s).as_ref());
                assert!(e < TOL, "{what}: fCm[{t}]: {e:e}");
                let e = rel_err_col(aug.cv(t), (&cv[t] * s).as_ref());
                assert!(e < TOL, "{what}: fcv[{t}]: {e:e}");
            }
            let lqr = kl_lqr::unconstrained_lqr(&p.dynamics, &aug).unwrap();
            let policy = solver
                .backward_pass(Dual::Trajectory { eta, max_ent })
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            for t in 0..t_len {
                let e = rel_err(policy.gain(t), lqr.gain(t));
                assert!(e < TOL, "{what}: K[{t}]: {e:e}");
                let e = rel_err_col(policy.offset(t), lqr.offset(t));
                assert!(e < TOL, "{what}: k[{t}]: {e:e}");
                let e = rel_err(policy.precision(t), lqr.precision(t));
                assert!(e < TOL, "{what}: precision[{t}]: {e:e}");
            }
        }
        assert!(p.lqr().augmented_cost(0.0, 0.0).is_err());
        assert!(p.lqr().augmented_cost(1.0, -1.0).is_err());
        assert!(p.lqr().augmented_cost(1.0, f64::NAN).is_err());
    }
}

#[test]
fn unconstrained_pass_is_the_riccati_solution_of_the_raw_cost() {
    // No KL term at all: K, k are the raw cost's LQR gains and Σ_t = Q_uu⁻¹ exactly (not in a
    // limit), whether through `unconstrained_lqr` or a solver bound to a problem with a p̄
    // (which the pass must not read: the two give the same bits).
    for (seed, t_len, dx, du) in cases() {
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let p = random_problem(seed, t_len, dx, du);
        let (cm, cv) = raw_cost(&p.cost);
        let lqr = riccati(&p.dynamics, &cm, &cv);
        let policy = kl_lqr::unconstrained_lqr(&p.dynamics, &p.cost)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_mean_matches(&what, &policy, &lqr, TOL);
        for t in 0..t_len {
            let e = rel_err(policy.precision(t), lqr.Quu[t].as_ref());
            assert!(e < TOL, "{what}: precision[{t}] vs Q_uu: {e:e}");
            let e = rel_err(policy.covar(t), spd_inverse(&lqr.Quu[t]).as_ref());
            assert!(e < TOL, "{what}: Σ[{t}] vs Q_uu⁻¹: {e:e}");
        }
        let mut solver = p.solver();
        let bound = solver
            .backward_pass(Dual::Unconstrained)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        for t in 0..t_len {
            for (a, b) in [
                (bound.gain(t), policy.gain(t)),
                (bound.covar(t), policy.covar(t)),
            ] {
                assert!(
                    (0..a.nrows()).all(|i| (0..a.ncols())
                        .all(|j| a[(i, j)].to_bits() == b[(i, j)].to_bits())),
                    "{what}: the bound solver's pass differs at t = {t}"
                );
            }
        }
    }
}

#[test]
fn trajectory_search_with_unbounded_kl_step_gives_the_riccati_solution() {
    // With ε = 1e12 the KL is never near the bound, so the bracket only ever lowers η: it
    // approaches min_eta geometrically (never reaching it exactly), the search is exhausted
    // (not converged) and — the KL being *below* ε — no "KL too high" warning.
    //
    // At η the pass solves LQR on C/η + PKL, i.e. on C + η·PKL: the gains deviate from the raw
    // LQR's by O(η·‖P̄‖/λ_min(Q_uu)). Here ‖P̄‖ ≤ 1/0.2 = 5 and λ_min(Q_uu) ≥ 0.5, so the
    // default min_eta = 1e-8 leaves a deviation up to ~1e-7 — above the 1e-8 target. With
    // min_eta = 1e-14 the deviation is ~1e-13, and the pass is still accurate: its Q is
    // ~1e14·Q_raw + O(1), so the PKL terms are merely rounded away.
    let params = TrajKlParams {
        min_eta: 1e-14,
        ..TrajKlParams::default()
    };
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let (cm, cv) = raw_cost(&p.cost);
        let lqr = riccati(&p.dynamics, &cm, &cv);

        let mut solver = p.solver();
        let sol = solver
            .solve_trajectory(1.0, 1e12, &params)
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(
            !sol.converged,
            "{what}: converged with KL {} ≪ ε",
            sol.kl_constrained
        );
        assert!(
            !sol.kl_too_high,
            "{what}: KL {} flagged too high",
            sol.kl_constrained
        );
        assert!(sol.kl_constrained < 1e12 && sol.kl_constrained.is_finite());
        let eta = sol.eta_of_returned_policy;
        assert!(
            (1e-14..1.001e-14).contains(&eta),
            "{what}: η of the policy {eta:e}, expected just above min_eta 1e-14"
        );
        assert_eq!(sol.n_pd_retries, 0, "{what}: SPD cost needs no PD retry");
        assert_mean_matches(&what, &sol.policy, &lqr, TOL);
        // (c) Σ_t = (Q_uu^{aug})⁻¹ exactly, and η·Q_uu^{aug} = Q_uu^{raw} + O(η): Σ_t/η → Q_uu⁻¹.
        assert_covariance_limit(&what, &sol.policy, &vec![eta; t_len], &lqr);

        // The default min_eta: the limit holds only to O(1e-8·‖P̄‖/λ_min(Q_uu)).
        let mut solver = p.solver();
        let sol = solver
            .solve_trajectory(1.0, 1e12, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(
            !sol.converged && !sol.kl_too_high,
            "{what}: default min_eta"
        );
        assert!(
            sol.eta_of_returned_policy < 1.001e-8,
            "{what}: η {}",
            sol.eta_of_returned_policy
        );
        assert_mean_matches(&format!("{what}, default min_eta"), &sol.policy, &lqr, 1e-5);
    }
}

#[test]
fn per_step_pass_matches_the_recursion_written_out() {
    // Exact identity at finite, step-varying η.
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let mut r = rng(seed + 77);
        let eta: Vec<f64> = (0..t_len)
            .map(|_| 10f64.powf(uniform(&mut r, -2.0, 2.0)))
            .collect();
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du}), eta {eta:?}");
        let expected = per_step_recursion(&p, &eta);
        let mut solver = p.solver();
        let policy = solver
            .backward_pass(Dual::PerStep { eta: &eta })
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_mean_matches(&what, policy, &expected, TOL);
        for t in 0..t_len {
            let e = rel_err(policy.precision(t), expected.Quu[t].as_ref());
            assert!(e < TOL, "{what}: precision[{t}] vs M_t: {e:e}");
            let e = rel_err(policy.covar(t), spd_inverse(&expected.Quu[t]).as_ref());
            assert!(e < TOL, "{what}: Σ[{t}] vs M_t⁻¹: {e:e}");
        }
    }
}

#[test]
fn per_step_pass_tends_to_the_riccati_solution_as_eta_vanishes() {
    // M = Q_uu/η + P̄, K = −M⁻¹(Q_ux/η − P̄K̄) = −(Q_uu + ηP̄)⁻¹(Q_ux − ηP̄K̄): at η = 1e-12 the
    // deviation from the raw LQR is ~1e-11. The per-step value is the raw cost-to-go of the new
    // policy, which equals the Riccati value up to second order in that deviation.
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let (cm, cv) = raw_cost(&p.cost);
        let lqr = riccati(&p.dynamics, &cm, &cv);
        let eta = vec![1e-12; t_len];
        let mut solver = p.solver();
        let policy = solver
            .backward_pass(Dual::PerStep { eta: &eta })
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_mean_matches(&what, policy, &lqr, TOL);
        // Σ = (Q_uu/η + P̄)⁻¹ = η (Q_uu + ηP̄)⁻¹ → η Q_uu⁻¹.
        assert_covariance_limit(&what, policy, &eta, &lqr);
    }
}

#[test]
fn per_step_searches_with_unbounded_kl_step_give_the_riccati_solution() {
    // min_eta = 1e-14 for the same reason as at the trajectory level. (Note exp(ln 1e-14) ≤
    // 1e-14, so the fast search's inactive-constraint test `η_t ≤ min_eta` can pass; see
    // robustness.rs for a min_eta where it cannot.)
    let eps_huge = 1e12;
    for (seed, t_len, dx, du) in cases() {
        let p = random_problem(seed, t_len, dx, du);
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let (cm, cv) = raw_cost(&p.cost);
        let lqr = riccati(&p.dynamics, &cm, &cv);
        let eta0 = vec![1.0; t_len];
        let eps = vec![eps_huge; t_len];

        // Fast search: every constraint inactive at min_eta, which it accepts (KKT).
        let params = StepKlParams {
            min_eta: 1e-14,
            ..StepKlParams::default()
        };
        let mut solver = p.solver();
        let sol = solver
            .solve_per_step(&eta0, &eps, &params)
            .unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert!(
            sol.converged,
            "{what}: fast search: inactive constraints not accepted, η {:?}",
            sol.eta
        );
        assert!(!sol.kl_too_high);
        for t in 0..t_len {
            assert!(
                sol.eta_of_returned_policy[t] <= 1e-14,
                "{what}: fast η[{t}] = {:e}",
                sol.eta[t]
            );
            assert!(sol.kl_per_t[t] < eps_huge);
        }
        assert_mean_matches(&format!("{what}, fast"), &sol.policy, &lqr, TOL);
        assert_covariance_limit(
            &format!("{what}, fast"),
            &sol.policy,
            &sol.eta_of_returned_policy,
            &lqr,
        );

        // Reference search: bracket (20) then Adam (200), which clips η[:−1] to min_eta; the
        // last step stays where the bracket left it, just above min_eta. The reference never
        // accepts an inactive constraint, so it is exhausted, without the "too high" warning.
        let params = StepKlParams {
            min_eta: 1e-14,
            ..StepKlParams::reference()
        };
        let mut solver = p.solver();
        let sol = solver
            .solve_per_step(&eta0, &eps, &params)
            .unwrap_or_else(|e| panic!("{what}: reference: {e}"));
        assert!(
            !sol.converged && !sol.kl_too_high,
            "{what}: reference flags"
        );
        assert_eq!(
            (sol.n_bracket, sol.n_adam),
            (20, 200),
            "{what}: reference pass counts"
        );
        for t in 0..t_len {
            let e = sol.eta_of_returned_policy[t];
            assert!(
                (1e-14..1.05e-14).contains(&e),
                "{what}: reference η[{t}] = {e:e}"
            );
        }
        assert_mean_matches(&format!("{what}, reference"), &sol.policy, &lqr, TOL);
        assert_covariance_limit(
            &format!("{what}, reference"),
            &sol.policy,
            &sol.eta_of_returned_policy,
            &lqr,
        );
    }
}
