//! Crafted inputs: every call returns a typed result, never panics, and every returned policy
//! is finite throughout (`K`, `k`, `Σ`, its factor and precision). Indefinite and hopeless
//! cost expansions, ill-conditioned costs, noiseless dynamics, extreme KL steps, T = 1, invalid
//! arguments, mismatched shapes, the reference's t = 0 failure mode and overflow.

use crate::common::*;
use faer::{Col, Mat};
use kl_lqr::{
    Dual, KlLqrError, LqrProblem, PdRetryParams, PdT0, StepKlParams, StepKlSolution, TrajKlParams,
    TrajKlSolution,
};
use lingauss::{LinGaussDynamics, LinGaussPolicy, QuadraticCost};

/// `(seed, T, dX, dU)` for the crafted problems.
const SHAPES: [(u64, usize, usize, usize); 4] =
    [(5, 5, 4, 2), (11, 8, 3, 1), (12, 3, 6, 3), (13, 1, 2, 2)];

/// `p`'s cost with `Cm_uu,t` replaced by `s_t·I` wherever `f(t) = Some(s_t)`.
fn with_action_block(p: &Problem, f: impl Fn(usize) -> Option<f64>) -> QuadraticCost {
    let (dx, du, t_len) = (p.dx(), p.du(), p.horizon());
    let cm = (0..t_len)
        .map(|t| {
            let mut m = p.cost.cm(t).to_owned();
            if let Some(s) = f(t) {
                for i in 0..du {
                    for j in 0..du {
                        m[(dx + i, dx + j)] = if i == j { s } else { 0.0 };
                    }
                }
            }
            m
        })
        .collect();
    let cv = (0..t_len).map(|t| p.cost.cv(t).to_owned()).collect();
    QuadraticCost::new(p.cost.cc().to_vec(), cv, cm).expect("symmetric, finite cost")
}

fn with_cost(p: &Problem, cost: QuadraticCost) -> Problem {
    Problem {
        dynamics: p.dynamics.clone(),
        cost,
        prev: p.prev.clone(),
        prev_precision: p.prev_precision.clone(),
    }
}

fn traj(
    p: &Problem,
    eta0: f64,
    eps_total: f64,
    params: &TrajKlParams,
) -> Result<TrajKlSolution, KlLqrError> {
    let r = p.solver().solve_trajectory(eta0, eps_total, params);
    if let Ok(s) = &r {
        assert_policy_finite("trajectory solution", &s.policy);
        assert!(
            s.kl_total.is_finite() && s.predicted_cost.is_finite(),
            "non-finite diagnostics"
        );
    }
    r
}

fn step(
    p: &Problem,
    eta0: f64,
    eps: f64,
    params: &StepKlParams,
) -> Result<StepKlSolution, KlLqrError> {
    let t_len = p.horizon();
    let r = p
        .solver()
        .solve_per_step(&vec![eta0; t_len], &vec![eps; t_len], params);
    if let Ok(s) = &r {
        assert_policy_finite("per-step solution", &s.policy);
        assert!(
            s.kl_total.is_finite() && s.predicted_cost.is_finite(),
            "non-finite diagnostics"
        );
        assert!(s.kl_per_t.iter().all(|k| k.is_finite()));
    }
    r
}

/// Every stored number of two policies agrees bit for bit.
fn assert_same_policy(what: &str, a: &LinGaussPolicy, b: &LinGaussPolicy) {
    let bits = |m: faer::MatRef<'_, f64>| {
        (0..m.ncols())
            .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)].to_bits()))
            .collect::<Vec<_>>()
    };
    for t in 0..a.horizon() {
        assert_eq!(bits(a.gain(t)), bits(b.gain(t)), "{what}: K at t = {t}");
        assert_eq!(
            bits(a.offset(t).as_mat()),
            bits(b.offset(t).as_mat()),
            "{what}: k at t = {t}"
        );
        assert_eq!(bits(a.covar(t)), bits(b.covar(t)), "{what}: Σ at t = {t}");
        assert_eq!(
            bits(a.chol(t)),
            bits(b.chol(t)),
            "{what}: chol Σ at t = {t}"
        );
    }
}

/// Our own Cholesky of every step's stored precision `M_t`.
fn assert_precisions_pd(what: &str, policy: &LinGaussPolicy) {
    for t in 0..policy.horizon() {
        let m = policy.precision(t).to_owned();
        assert!(
            chol_lower(&m).is_some(),
            "{what}: precision[{t}] not positive definite"
        );
    }
}

fn assert_traj_met(what: &str, s: &TrajKlSolution) {
    assert!(
        s.converged,
        "{what}: not converged (KL {} vs ε {})",
        s.kl_constrained, s.epsilon
    );
    assert!(
        (s.kl_total - s.epsilon).abs() < 0.1 * s.epsilon,
        "{what}: KL {} vs ε {}",
        s.kl_total,
        s.epsilon
    );
}

fn assert_step_met(what: &str, s: &StepKlSolution, min_eta: f64) {
    assert!(
        s.converged,
        "{what}: not converged (KL {:?} vs ε {:?})",
        s.kl_per_t, s.epsilon
    );
    for t in 0..s.epsilon.len() {
        let (k, e) = (s.kl_per_t[t], s.epsilon[t]);
        assert!(
            (k - e).abs() < 0.1 * e || (s.eta_of_returned_policy[t] <= min_eta && k < e),
            "{what}: KL[{t}] = {k} vs ε = {e}"
        );
    }
}

fn expect_err(what: &str, r: Result<impl std::fmt::Debug, KlLqrError>) -> KlLqrError {
    match r {
        Ok(v) => panic!("{what}: expected an error, got Ok({v:?})"),
        Err(e) => e,
    }
}

fn expect_input(what: &str, r: Result<impl std::fmt::Debug, KlLqrError>, mentions: &str) {
    let e = expect_err(what, r);
    assert!(
        matches!(e, KlLqrError::Input(_)),
        "{what}: expected Input, got {} ({e})",
        variant(&e)
    );
    let msg = e.to_string();
    assert!(
        msg.contains(mentions),
        "{what}: message {msg:?} does not mention {mentions:?}"
    );
}

#[test]
fn indefinite_action_cost_is_repaired_by_raising_eta() {
    // Cm_uu = −I at every step. Trajectory level: Q_uu^{aug} = −I/η + P̄ + (PSD-ish terms), PD
    // once η exceeds ~1/λ_min(P̄), which the PD retry finds (η ← η₀ + δ, δ doubling). The
    // reference per-step search retries the same way. The fast per-step search never retries:
    // it treats a non-PD M_t as KL = ∞ inside its root bracket, so it succeeds with
    // n_pd_retries = 0.
    for (seed, t_len, dx, du) in SHAPES {
        let base = random_problem(seed, t_len, dx, du);
        let p = with_cost(&base, with_action_block(&base, |_| Some(-1.0)));
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let eps = 0.5;

        let s = traj(&p, 1e-2, eps * t_len as f64, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: trajectory: {e}"));
        assert!(s.n_pd_retries > 0, "{what}: trajectory: no PD retry");
        assert_precisions_pd(&format!("{what}: trajectory"), &s.policy);
        assert_traj_met(&format!("{what}: trajectory"), &s);

        let s = step(&p, 1e-2, eps, &StepKlParams::reference())
            .unwrap_or_else(|e| panic!("{what}: reference: {e}"));
        assert!(s.n_pd_retries > 0, "{what}: reference: no PD retry");
        assert_precisions_pd(&format!("{what}: reference"), &s.policy);
        // A retry resumes the pass at the failed step on the value the steps after it left: a
        // fresh pass at the final η reproduces the returned policy to the last bit.
        let mut fresh = p.solver();
        let eta = s.eta_of_returned_policy.clone();
        let again = fresh
            .backward_pass(Dual::PerStep { eta: &eta })
            .unwrap_or_else(|e| panic!("{what}: fresh pass: {e}"));
        assert_same_policy(&format!("{what}: resumed vs fresh"), &s.policy, again);

        let params = StepKlParams::default();
        let s = step(&p, 1e-2, eps, &params).unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert_eq!(
            s.n_pd_retries, 0,
            "{what}: fast: the root search handles PD itself"
        );
        assert_precisions_pd(&format!("{what}: fast"), &s.policy);
        assert_step_met(&format!("{what}: fast"), &s, params.min_eta);
    }
}

#[test]
fn hopelessly_indefinite_cost_fails_at_the_last_step() {
    // Cm_uu = −1e20·I: at t = T−1 (the first step of the backward pass) M = −1e20/η·I + P̄ (both
    // forms; at the trajectory level Q_uu^{aug} is the same there), PD only for η ≳ 1e20 /
    // λ_max(P̄) ≥ 2e19, beyond eta_limit = 1e16: NoPositiveDefiniteSolution at t = T−1 with a
    // negative smallest eigenvalue (≈ −1e20/η_last + λ(P̄) ≈ −1e4).
    for (seed, t_len, dx, du) in SHAPES {
        let base = random_problem(seed, t_len, dx, du);
        let p = with_cost(&base, with_action_block(&base, |_| Some(-1e20)));
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let check = |name: &str, e: KlLqrError, limit: f64| {
            let msg = e.to_string();
            println!("{what}: {name}: {msg}");
            match e {
                KlLqrError::NoPositiveDefiniteSolution {
                    t,
                    eta,
                    eta_limit,
                    min_eigenvalue,
                } => {
                    assert_eq!(t, t_len - 1, "{what}: {name}: failing step");
                    assert_eq!(eta_limit, limit, "{what}: {name}: eta_limit");
                    assert!(eta > 0.0 && eta.is_finite(), "{what}: {name}: eta {eta}");
                    assert!(
                        min_eigenvalue < 0.0,
                        "{what}: {name}: min eigenvalue {min_eigenvalue}"
                    );
                    assert!(
                        msg.contains(&format!("time step {}", t_len - 1)),
                        "{what}: {name}: {msg}"
                    );
                }
                other => panic!("{what}: {name}: expected NoPositiveDefiniteSolution, got {other}"),
            }
        };
        check(
            "trajectory",
            expect_err(&what, traj(&p, 1e-2, 1.0, &TrajKlParams::default())),
            1e16,
        );
        check(
            "reference",
            expect_err(&what, step(&p, 1e-2, 0.5, &StepKlParams::reference())),
            1e16,
        );
        // The fast search gives up at max_eta (its bound on the root bracket).
        check(
            "fast",
            expect_err(&what, step(&p, 1e-2, 0.5, &StepKlParams::default())),
            1e16,
        );
        // A single pass names the same step (no retry: the limit is ∞).
        let mut s = p.solver();
        let e = expect_err(
            &what,
            s.backward_pass(Dual::Trajectory {
                eta: 1.0,
                max_ent: 0.0,
            })
            .map(|_| ()),
        );
        check("trajectory pass", e, f64::INFINITY);
        let e = expect_err(
            &what,
            s.backward_pass(Dual::PerStep {
                eta: &vec![1.0; t_len],
            })
            .map(|_| ()),
        );
        check("per-step pass", e, f64::INFINITY);
    }
}

#[test]
fn ill_conditioned_cost_still_solves() {
    // Cm_t = Q diag(λ) Qᵀ, Q random orthogonal, λ log-spaced over 1e-12 … 1e8.
    for (seed, t_len, dx, du) in SHAPES {
        let base = random_problem(seed, t_len, dx, du);
        let n = dx + du;
        let mut r = rng(seed + 500);
        let eig: Vec<f64> = (0..n)
            .map(|i| 10f64.powf(-12.0 + 20.0 * i as f64 / (n - 1) as f64))
            .collect();
        let cm = (0..t_len)
            .map(|_| with_eigenvalues(&rand_orthogonal(&mut r, n), &eig))
            .collect();
        let cv = (0..t_len).map(|t| base.cost.cv(t).to_owned()).collect();
        let p = with_cost(
            &base,
            QuadraticCost::new(base.cost.cc().to_vec(), cv, cm).unwrap(),
        );
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");

        let s = traj(&p, 1.0, 0.5 * t_len as f64, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: trajectory: {e}"));
        assert_traj_met(&format!("{what}: trajectory"), &s);
        let params = StepKlParams::default();
        let s = step(&p, 1.0, 0.5, &params).unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert_step_met(&format!("{what}: fast"), &s, params.min_eta);
        let s = step(&p, 1.0, 0.5, &StepKlParams::reference())
            .unwrap_or_else(|e| panic!("{what}: reference: {e}"));
        if s.converged {
            assert_step_met(&format!("{what}: reference"), &s, 0.0);
        }
    }
}

#[test]
fn noiseless_dynamics_solve() {
    // dyn_covar = 0 and x0sigma = 0 (a deterministic system): the state marginal at t = 0 is a
    // point, later ones carry only the policy noise. (`LinGaussDynamics::new` accepts exact
    // zeros too; `new_psd_unchecked` is the constructor meant for such fits.)
    for (seed, t_len, dx, du) in SHAPES {
        let base = random_problem(seed, t_len, dx, du);
        let d = &base.dynamics;
        let dynamics = LinGaussDynamics::new_psd_unchecked(
            (0..t_len).map(|t| d.fm(t).to_owned()).collect(),
            (0..t_len).map(|t| d.fv(t).to_owned()).collect(),
            vec![Mat::zeros(dx, dx); t_len],
            d.x0mu().to_owned(),
            Mat::zeros(dx, dx),
        )
        .expect("zero covariances are PSD");
        let p = Problem { dynamics, ..base };
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");

        let s = traj(&p, 1.0, 0.5 * t_len as f64, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: trajectory: {e}"));
        assert_traj_met(&format!("{what}: trajectory"), &s);
        let params = StepKlParams::default();
        let s = step(&p, 1.0, 0.5, &params).unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert_step_met(&format!("{what}: fast"), &s, params.min_eta);
        let s = step(&p, 1.0, 0.5, &StepKlParams::reference())
            .unwrap_or_else(|e| panic!("{what}: reference: {e}"));
        if s.converged {
            assert_step_met(&format!("{what}: reference"), &s, 0.0);
        }
    }
}

#[test]
fn huge_kl_step_drives_eta_to_min_eta() {
    let eps = 1e9;
    for (seed, t_len, dx, du) in SHAPES {
        let p = random_problem(seed, t_len, dx, du);
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        // Bracket: only ever lowers η, approaching min_eta without reaching it; exhausted, and
        // the KL is below ε, so no warning.
        let s = traj(&p, 1.0, eps * t_len as f64, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: trajectory: {e}"));
        assert!(!s.converged && !s.kl_too_high, "{what}: trajectory flags");
        assert!(
            (1e-8..1.001e-8).contains(&s.eta_of_returned_policy),
            "{what}: η {:e}",
            s.eta_of_returned_policy
        );
        // Fast: every constraint inactive at min_eta, accepted.
        let params = StepKlParams::default();
        let s = step(&p, 1.0, eps, &params).unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert!(
            s.converged && !s.kl_too_high,
            "{what}: fast flags, η {:?}",
            s.eta
        );
        assert!(
            s.eta.iter().all(|&e| e <= params.min_eta),
            "{what}: fast η {:?}",
            s.eta
        );
        // Reference: Adam clips η[:−1] to min_eta, the last step stays near it; exhausted.
        let s = step(&p, 1.0, eps, &StepKlParams::reference())
            .unwrap_or_else(|e| panic!("{what}: reference: {e}"));
        assert!(!s.converged && !s.kl_too_high, "{what}: reference flags");
        assert!(
            s.eta.iter().all(|&e| (1e-8..1.01e-8).contains(&e)),
            "{what}: reference η {:?}",
            s.eta
        );
    }
}

#[test]
fn tiny_kl_step_keeps_the_previous_policy() {
    // ε = 1e-12 per step: η ~ 1e6–1e8, and the new policy is p̄ up to O(1/η).
    let eps = 1e-12;
    let close_to_prev = |what: &str, policy: &LinGaussPolicy, prev: &LinGaussPolicy| {
        for t in 0..prev.horizon() {
            let eg = rel_err(policy.gain(t), prev.gain(t));
            let eo = rel_err_col(policy.offset(t), prev.offset(t));
            let ec = rel_err(policy.covar(t), prev.covar(t));
            assert!(
                eg < 1e-3 && eo < 1e-3 && ec < 1e-3,
                "{what}: step {t} moved: K {eg:e}, k {eo:e}, Σ {ec:e}"
            );
        }
    };
    for (seed, t_len, dx, du) in SHAPES {
        let p = random_problem(seed, t_len, dx, du);
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let s = traj(&p, 1.0, eps * t_len as f64, &TrajKlParams::default())
            .unwrap_or_else(|e| panic!("{what}: trajectory: {e}"));
        assert_traj_met(&format!("{what}: trajectory"), &s);
        assert!(
            s.eta_of_returned_policy > 1e5,
            "{what}: trajectory η {:e}",
            s.eta_of_returned_policy
        );
        close_to_prev(&format!("{what}: trajectory"), &s.policy, &p.prev);
        for (name, params) in [
            ("fast", StepKlParams::default()),
            ("reference", StepKlParams::reference()),
        ] {
            let s = step(&p, 1.0, eps, &params).unwrap_or_else(|e| panic!("{what}: {name}: {e}"));
            assert_step_met(&format!("{what}: {name}"), &s, params.min_eta);
            assert!(
                s.eta.iter().all(|&e| e > 1e5),
                "{what}: {name} η {:?}",
                s.eta
            );
            close_to_prev(&format!("{what}: {name}"), &s.policy, &p.prev);
        }
    }
}

#[test]
fn one_step_horizon_solves() {
    for seed in 0..4u64 {
        let (dx, du) = (2 + seed as usize, 1 + (seed as usize % 3));
        let p = random_problem(200 + seed, 1, dx, du);
        let what = format!("seed {seed} (T 1, dX {dx}, dU {du})");
        let s =
            traj(&p, 1.0, 0.3, &TrajKlParams::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_traj_met(&format!("{what}: trajectory"), &s);
        for (name, params) in [
            ("fast", StepKlParams::default()),
            ("reference", StepKlParams::reference()),
        ] {
            let s = step(&p, 1.0, 0.3, &params).unwrap_or_else(|e| panic!("{what}: {name}: {e}"));
            assert_step_met(&format!("{what}: {name}"), &s, params.min_eta);
        }
    }
}

#[test]
fn invalid_arguments_are_input_errors() {
    let p = random_problem(5, 5, 4, 2);
    let t_len = p.horizon();
    let d = TrajKlParams::default();
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let what = format!("eta_init {bad}");
        expect_input(&what, p.solver().solve_trajectory(bad, 1.0, &d), "eta_init");
        let what = format!("epsilon {bad}");
        expect_input(&what, p.solver().solve_trajectory(1.0, bad, &d), "epsilon");
        let params = TrajKlParams {
            min_eta: bad,
            ..d.clone()
        };
        expect_input(
            &format!("min_eta {bad}"),
            p.solver().solve_trajectory(1.0, 1.0, &params),
            "min_eta",
        );
        let params = TrajKlParams {
            max_eta: bad,
            ..d.clone()
        };
        expect_input(
            &format!("max_eta {bad}"),
            p.solver().solve_trajectory(1.0, 1.0, &params),
            "max_eta",
        );

        let mut eta = vec![1.0; t_len];
        eta[2] = bad;
        let eps = vec![0.5; t_len];
        let sp = StepKlParams::default();
        for params in [sp.clone(), StepKlParams::reference()] {
            expect_input(
                &what,
                p.solver().solve_per_step(&eta, &eps, &params),
                "eta_init[2]",
            );
            expect_input(
                &what,
                p.solver().solve_per_step(&eps, &eta, &params),
                "epsilon[2]",
            );
            let params = StepKlParams {
                min_eta: bad,
                ..params
            };
            expect_input(
                &what,
                p.solver().solve_per_step(&eps, &eps, &params),
                "min_eta",
            );
        }
        let mut s = p.solver();
        expect_input(
            &what,
            s.backward_pass(Dual::Trajectory {
                eta: bad,
                max_ent: 0.0,
            })
            .map(|_| ()),
            "eta",
        );
        expect_input(
            &what,
            s.backward_pass(Dual::PerStep { eta: &eta }).map(|_| ()),
            "eta[2]",
        );
    }
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let what = format!("max_ent {bad}");
        let params = TrajKlParams {
            max_ent: bad,
            ..d.clone()
        };
        expect_input(
            &what,
            p.solver().solve_trajectory(1.0, 1.0, &params),
            "max_ent",
        );
        let mut s = p.solver();
        expect_input(
            &what,
            s.backward_pass(Dual::Trajectory {
                eta: 1.0,
                max_ent: bad,
            })
            .map(|_| ()),
            "max_ent",
        );
    }
    // Wrong lengths.
    for n in [0, t_len - 1, t_len + 1] {
        let what = format!("length {n} for T {t_len}");
        let (short, ok) = (vec![1.0; n], vec![1.0; t_len]);
        for params in [StepKlParams::default(), StepKlParams::reference()] {
            expect_input(
                &what,
                p.solver().solve_per_step(&short, &ok, &params),
                "eta_init",
            );
            expect_input(
                &what,
                p.solver().solve_per_step(&ok, &short, &params),
                "epsilon",
            );
        }
        expect_input(
            &what,
            p.solver()
                .backward_pass(Dual::PerStep { eta: &short })
                .map(|_| ()),
            "eta",
        );
    }
    // A solver stays usable after rejecting bad input.
    let mut s = p.solver();
    assert!(s.solve_trajectory(-1.0, 1.0, &d).is_err());
    let sol = s
        .solve_trajectory(1.0, 0.5 * t_len as f64, &d)
        .expect("valid call after an invalid one");
    assert_traj_met("after an invalid call", &sol);
}

#[test]
fn mismatched_problem_shapes_are_input_errors() {
    let p = random_problem(5, 5, 4, 2);
    let mut r = rng(99);
    let other_t = random_dynamics(&mut r, 4, 4, 2);
    let other_dx = random_dynamics(&mut r, 5, 3, 2);
    let other_du = random_dynamics(&mut r, 5, 4, 1);
    for (name, d) in [("T", &other_t), ("dX", &other_dx), ("dU", &other_du)] {
        let e = expect_err(name, LqrProblem::new(d, &p.cost, &p.prev).map(|_| ()));
        assert!(
            matches!(e, KlLqrError::Input(_)),
            "dynamics of another {name}: {e}"
        );
        assert!(e.to_string().contains("dynamics"), "{e}");
    }
    let cost_t = random_cost(&mut r, 4, 6);
    let cost_n = random_cost(&mut r, 5, 7);
    for (name, c) in [("T", &cost_t), ("dX+dU", &cost_n)] {
        let e = expect_err(name, LqrProblem::new(&p.dynamics, c, &p.prev).map(|_| ()));
        assert!(
            matches!(e, KlLqrError::Input(_)),
            "cost of another {name}: {e}"
        );
        assert!(e.to_string().contains("cost"), "{e}");
    }
    let (prev_t, _) = random_policy(&mut r, 6, 4, 2);
    let e = expect_err(
        "policy T",
        LqrProblem::new(&p.dynamics, &p.cost, &prev_t).map(|_| ()),
    );
    assert!(matches!(e, KlLqrError::Input(_)), "{e}");
}

#[test]
fn reference_t0_mode_reports_a_t0_failure() {
    // Only t = 0 is indefinite (Cm_uu,0 = −50·I; P̄ ≤ 5, and the cost-to-go adds a few units):
    // at η₀ = 1, M_0 = Q_uu,0 + P̄ is not PD. The reference would take the Cholesky failure as
    // success and leave NaNs; PdT0::Reference reports it. The default (Retry) raises η_0 and
    // succeeds. The fast search does not use the PD retry at all, so it succeeds either way.
    for (seed, t_len, dx, du) in SHAPES {
        let base = random_problem(seed, t_len, dx, du);
        let p = with_cost(
            &base,
            with_action_block(&base, |t| (t == 0).then_some(-50.0)),
        );
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let t0_reference = PdRetryParams {
            t0: PdT0::Reference,
            ..PdRetryParams::default()
        };
        let params = StepKlParams {
            pd: t0_reference,
            ..StepKlParams::reference()
        };
        let e = expect_err(&what, step(&p, 1.0, 0.5, &params));
        assert!(
            matches!(e, KlLqrError::ReferenceT0Failure),
            "{what}: got {} ({e})",
            variant(&e)
        );

        let s = step(&p, 1.0, 0.5, &StepKlParams::reference())
            .unwrap_or_else(|e| panic!("{what}: default t0 mode: {e}"));
        assert!(s.n_pd_retries > 0, "{what}: default t0 mode: no retry");
        assert_precisions_pd(&what, &s.policy);

        let params = StepKlParams {
            pd: t0_reference,
            ..StepKlParams::default()
        };
        let s = step(&p, 1.0, 0.5, &params).unwrap_or_else(|e| panic!("{what}: fast: {e}"));
        assert_step_met(&format!("{what}: fast"), &s, params.min_eta);
    }
}

#[test]
fn reference_t0_mode_retries_other_steps() {
    // Indefinite only at t = T−1 (Cm_uu = −50·I there), with K̄_{T−1} = 0 and Cm_ux = 0 at that
    // step so the new K_{T−1} = M⁻¹P̄K̄ = 0 and V_{T−1} = Q_xx stays PD: the indefiniteness
    // cannot propagate to t = 0 (it would through KᵀQ_uuK otherwise), and PdT0::Reference —
    // a t = 0 rule — must retry at T−1 like the default.
    for (seed, t_len, dx, du) in SHAPES.into_iter().filter(|s| s.1 > 1) {
        let base = random_problem(seed, t_len, dx, du);
        let last = t_len - 1;
        let mut cost = with_action_block(&base, |t| (t == last).then_some(-50.0));
        let mut cm: Vec<Mat<f64>> = (0..t_len).map(|t| cost.cm(t).to_owned()).collect();
        for i in 0..dx {
            for j in 0..du {
                cm[last][(i, dx + j)] = 0.0;
                cm[last][(dx + j, i)] = 0.0;
            }
        }
        cost = QuadraticCost::new(
            cost.cc().to_vec(),
            (0..t_len).map(|t| cost.cv(t).to_owned()).collect(),
            cm,
        )
        .unwrap();
        let prev = &base.prev;
        let gains = (0..t_len)
            .map(|t| {
                if t == last {
                    Mat::zeros(du, dx)
                } else {
                    prev.gain(t).to_owned()
                }
            })
            .collect();
        let prev = LinGaussPolicy::new(
            gains,
            prev.offsets().to_vec(),
            (0..t_len).map(|t| prev.covar(t).to_owned()).collect(),
        )
        .unwrap();
        let p = Problem { cost, prev, ..base };
        let what = format!("seed {seed} (T {t_len}, dX {dx}, dU {du})");
        let params = StepKlParams {
            pd: PdRetryParams {
                t0: PdT0::Reference,
                ..PdRetryParams::default()
            },
            ..StepKlParams::reference()
        };
        let s = step(&p, 1.0, 0.5, &params).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(s.n_pd_retries > 0, "{what}: no retry at T−1");
        assert!(
            s.eta_of_returned_policy[last] > 1.0,
            "{what}: η_T−1 {}",
            s.eta_of_returned_policy[last]
        );
        assert_precisions_pd(&what, &s.policy);
    }
}

/// Dynamics `x' = 1e5·x` (no control authority: `Fm = [1e5·I | 0]`), cost `Cm = diag(1e280·I_x,
/// I_u)`: the state block of the cost-to-go grows ×1e10 per step, while `Q_uu`, `Q_ux` stay
/// finite (the actions do not reach the state).
fn overflow_problem(t_len: usize, dx: usize, du: usize) -> Problem {
    let n = dx + du;
    let dynamics = LinGaussDynamics::new(
        vec![Mat::from_fn(dx, n, |i, j| if i == j { 1e5 } else { 0.0 }); t_len],
        vec![Col::zeros(dx); t_len],
        vec![Mat::from_fn(dx, dx, |i, j| if i == j { 1e-2 } else { 0.0 }); t_len],
        Col::from_fn(dx, |i| 0.1 * i as f64),
        Mat::from_fn(dx, dx, |i, j| if i == j { 1e-2 } else { 0.0 }),
    )
    .unwrap();
    let cm = (0..t_len)
        .map(|_| {
            Mat::from_fn(n, n, |i, j| {
                if i != j {
                    0.0
                } else if i < dx {
                    1e280
                } else {
                    1.0
                }
            })
        })
        .collect();
    let cost = QuadraticCost::new(vec![0.0; t_len], vec![Col::zeros(n); t_len], cm).unwrap();
    let (prev, prev_precision) = random_policy(&mut rng(3), t_len, dx, du);
    Problem {
        dynamics,
        cost,
        prev,
        prev_precision,
    }
}

#[test]
fn overflowing_value_function_is_a_non_finite_error() {
    // At η = 1 (both forms) V_{T−1} ≈ 1e280, V_{T−2} ≈ 1e290, V_{T−3} ≈ 1e300 (all far below
    // f64::MAX ≈ 1.8e308, intermediates ≤ 1e305), and Q_xx at T−4 is ≈ 1e310 = ∞. The policy
    // steps all succeed (Q_uu = I, Q_ux = 0 exactly), so the overflow is NonFinite in V at
    // t = T−4 — not a NaN policy, not a PD failure. The searches start at η = 1, where their
    // first pass fails, and the error passes straight through (no retry).
    let (t_len, dx, du) = (8, 3, 2);
    let p = overflow_problem(t_len, dx, du);
    // (The fast search's root at t = T−1… under p̄'s exploding state marginal sits at max_eta;
    // the overflow does not depend on η there: Q_xx = Cm_xx + Fmᵀ V Fm is raw per step.)
    let check = |name: &str, e: KlLqrError| match e {
        KlLqrError::NonFinite { what, t, eta } => {
            println!("{name}: {}", KlLqrError::NonFinite { what, t, eta });
            assert_eq!(t, t_len - 4, "{name}: overflow step");
            if name == "fast" {
                assert!(eta >= 1.0 && eta.is_finite(), "{name}: eta {eta}");
            } else {
                assert_eq!(eta, 1.0, "{name}: eta");
            }
            assert!(what.contains('V'), "{name}: {what}");
        }
        other => panic!("{name}: expected NonFinite, got {other}"),
    };
    check(
        "trajectory",
        expect_err("trajectory", traj(&p, 1.0, 1.0, &TrajKlParams::default())),
    );
    check(
        "fast",
        expect_err("fast", step(&p, 1.0, 0.5, &StepKlParams::default())),
    );
    check(
        "reference",
        expect_err("reference", step(&p, 1.0, 0.5, &StepKlParams::reference())),
    );
    let mut s = p.solver();
    check(
        "trajectory pass",
        expect_err(
            "pass",
            s.backward_pass(Dual::Trajectory {
                eta: 1.0,
                max_ent: 0.0,
            })
            .map(|_| ()),
        ),
    );
    check(
        "per-step pass",
        expect_err(
            "pass",
            s.backward_pass(Dual::PerStep { eta: &[1.0; 8] })
                .map(|_| ()),
        ),
    );
}

#[test]
/// Regression: the solver once symmetrised the cost as `0.5·(c_ij + c_ji)` including the
/// diagonal, which overflowed for entries above ~9e307, and its overflow check summed `V`.
fn cost_entries_near_the_float_limit_do_not_overflow_by_themselves() {
    // T = 1, Cm = diag(1e308·I_x, I_u) (finite, accepted by QuadraticCost::new): at η = 1 the
    // only large term is Q_xx = 1e308, which enters V_0 = Q_xx + Q_xu K ≈ 1e308 — finite — and
    // not the policy. Nothing should overflow.
    let (dx, du) = (3, 2);
    let mut p = overflow_problem(1, dx, du);
    let n = dx + du;
    let cm = vec![Mat::from_fn(n, n, |i, j| {
        if i != j {
            0.0
        } else if i < dx {
            1e308
        } else {
            1.0
        }
    })];
    p.cost = QuadraticCost::new(vec![0.0], vec![Col::zeros(n)], cm).unwrap();
    let mut s = p.solver();
    for dual in [
        Dual::Trajectory {
            eta: 1.0,
            max_ent: 0.0,
        },
        Dual::PerStep { eta: &[1.0] },
    ] {
        let policy = s
            .backward_pass(dual)
            .unwrap_or_else(|e| panic!("{dual:?}: {e}"));
        assert_policy_finite("near-limit cost", policy);
    }
}

#[test]
fn extreme_inputs_give_typed_results() {
    // Cost scale beyond max_eta (Cm = 1e100·I … 1e300·I): no η within the bounds brings
    // M = Q_uu/η + P̄ near P̄, the KL cannot be met: Ok, finite, not converged. (The reported KL
    // is then dominated by cancellation in the quadratic-form KL, ~1e67 and up: meaningless
    // but finite.)
    let base = random_problem(5, 5, 4, 2);
    for scale in [1e100, 1e300] {
        let n = 6;
        let cm = (0..5)
            .map(|_| Mat::from_fn(n, n, |i, j| if i == j { scale } else { 0.0 }))
            .collect();
        let cv = (0..5).map(|t| base.cost.cv(t).to_owned()).collect();
        let p = with_cost(&base, QuadraticCost::new(vec![0.0; 5], cv, cm).unwrap());
        let what = format!("cost scale {scale:e}");
        let s =
            traj(&p, 1.0, 2.5, &TrajKlParams::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(!s.converged, "{what}: trajectory converged");
        for params in [StepKlParams::default(), StepKlParams::reference()] {
            let s = step(&p, 1.0, 0.5, &params).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert!(!s.converged, "{what}: per-step converged");
        }
    }
    // Dynamics ×1e60: the cost-to-go explodes over a few steps; whatever the searches make of
    // it, it is a typed error naming a step, never a panic or a NaN policy.
    let (t_len, dx, du) = (8, 3, 2);
    let mut r = rng(3);
    let d = random_dynamics(&mut r, t_len, dx, du);
    let dynamics = LinGaussDynamics::new(
        (0..t_len)
            .map(|t| d.fm(t).to_owned() * faer::Scale(1e60))
            .collect(),
        (0..t_len).map(|t| d.fv(t).to_owned()).collect(),
        (0..t_len).map(|t| d.dyn_covar(t).to_owned()).collect(),
        d.x0mu().to_owned(),
        d.x0sigma().to_owned(),
    )
    .unwrap();
    let p = Problem {
        dynamics,
        ..random_problem(3, t_len, dx, du)
    };
    let typed = |name: &str, e: KlLqrError| {
        assert!(
            matches!(e, KlLqrError::NoPositiveDefiniteSolution { t, .. } | KlLqrError::NonFinite { t, .. } if t < t_len),
            "{name}: {e}"
        );
    };
    typed(
        "trajectory",
        expect_err("trajectory", traj(&p, 1.0, 1.0, &TrajKlParams::default())),
    );
    typed(
        "fast",
        expect_err("fast", step(&p, 1.0, 0.5, &StepKlParams::default())),
    );
    typed(
        "reference",
        expect_err("reference", step(&p, 1.0, 0.5, &StepKlParams::reference())),
    );
}

#[test]
/// Regression: the fast search once set `η_t = exp(ln min_eta)`, an ulp above `min_eta` for
/// some bounds, so its inactive-constraint test `η_t ≤ min_eta` failed and it never converged.
fn fast_search_accepts_inactive_constraints_for_any_min_eta() {
    // With every constraint inactive (ε = 1e9) the fast search sets η_t = exp(ln min_eta). For
    // min_eta = 1e-8 that is 9.999999999999982e-9 ≤ min_eta and the search converges in one
    // sweep; for 1e-12 it is 1.000000000000001e-12 > min_eta, the KKT test fails, and the search
    // runs all 30 sweeps and reports converged = false. The same round trip puts the returned
    // η_t an ulp or so outside [min_eta, max_eta] (9.999999999999982e-9 for min_eta = 1e-8,
    // 1.0000000000000034e16 for max_eta = 1e16); clamping exp(u) to the bounds fixes both.
    let p = random_problem(5, 5, 4, 2);
    for min_eta in [1e-12, 1e-8, 1e-6] {
        let params = StepKlParams {
            min_eta,
            ..StepKlParams::default()
        };
        let s = step(&p, 1.0, 1e9, &params).unwrap();
        assert!(
            s.converged,
            "min_eta {min_eta:e}: not converged, η {:?}, {} sweeps",
            s.eta, s.n_sweeps
        );
        assert!(
            s.eta.iter().all(|&e| e >= min_eta && e <= params.max_eta),
            "η {:?} outside the bounds",
            s.eta
        );
    }
}

#[test]
/// Regression: `PdRetryParams` was not validated; `del0 = 0` made the retry loop forever and a
/// negative `del0` lowered η.
fn invalid_pd_retry_params_are_input_errors() {
    // Run on a thread so that the hang shows as a failure instead of a stuck test; the 60 s
    // guard is a hang detector, not a timing requirement (the call takes ~1 ms when it returns).
    for del0 in [0.0, -1e-4, f64::NAN] {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let base = random_problem(5, 5, 4, 2);
            let p = with_cost(&base, with_action_block(&base, |_| Some(-1.0)));
            let pd = PdRetryParams {
                del0,
                ..PdRetryParams::default()
            };
            let r = traj(
                &p,
                1e-2,
                2.5,
                &TrajKlParams {
                    pd,
                    ..TrajKlParams::default()
                },
            );
            let _ = tx.send(
                r.map(|_| ())
                    .map_err(|e| (matches!(e, KlLqrError::Input(_)), e.to_string())),
            );
        });
        match rx.recv_timeout(std::time::Duration::from_secs(60)) {
            Ok(Err((true, _))) => {}
            Ok(other) => panic!("del0 {del0}: expected an Input error, got {other:?}"),
            Err(_) => panic!("del0 {del0}: solve_trajectory did not return (endless PD retry)"),
        }
    }
}

/// Regression (found by the `solve_kl_lqr` fuzz target, fixed): a model whose expected cost
/// overflows (here the initial state mean 1e160 under a unit state cost) once returned `Ok` with
/// a NaN or infinite predicted cost; it is now `NonFiniteDiagnostic`.
#[test]
fn overflowing_diagnostics_are_typed_errors() {
    let (t_len, dx, du) = (1, 1, 1);
    let dynamics = LinGaussDynamics::new(
        vec![Mat::from_fn(
            dx,
            dx + du,
            |_, j| if j == 0 { 1.0 } else { 0.1 },
        )],
        vec![Col::zeros(dx)],
        vec![Mat::zeros(dx, dx)],
        Col::from_fn(dx, |_| 1e160),
        Mat::zeros(dx, dx),
    )
    .unwrap();
    let cost = QuadraticCost::new(
        vec![0.0],
        vec![Col::zeros(dx + du)],
        vec![Mat::<f64>::identity(dx + du, dx + du)],
    )
    .unwrap();
    let prev = LinGaussPolicy::new(
        vec![Mat::zeros(du, dx); t_len],
        vec![Col::zeros(du); t_len],
        vec![Mat::<f64>::identity(du, du); t_len],
    )
    .unwrap();
    let problem = LqrProblem::new(&dynamics, &cost, &prev).unwrap();
    let mut s = kl_lqr::KlLqrSolver::new(problem);
    let r = s.solve_trajectory(1.0, 0.5, &TrajKlParams::default());
    assert!(
        matches!(r, Err(KlLqrError::NonFiniteDiagnostic { t: 0, .. })),
        "{:?}",
        r.map(|s| s.predicted_cost)
    );
    let r = s.solve_per_step(&[1.0], &[0.5], &StepKlParams::default());
    assert!(
        matches!(r, Err(KlLqrError::NonFiniteDiagnostic { t: 0, .. })),
        "{:?}",
        r.map(|s| s.predicted_cost)
    );
}
