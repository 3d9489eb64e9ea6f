//! Properties of the KL-constrained LQR searches on random problems (`lingauss::strategies`,
//! T 1–8, dX 2–5, dU 1–3, fixed proptest seed): the constraint is met when the search says so,
//! the reported KL and cost are what an independent recomputation gives, a larger KL budget
//! never costs more where that is a theorem, and the two constraint forms agree where they
//! coincide (T = 1).

use crate::common::{self, rel_diff};
use kl_lqr::{Dual, KlLqrSolver, LqrProblem, StepKlParams, StepKlSolution, TrajKlParams};
use lingauss::strategies::{dynamics, policy, quadratic_cost};
use lingauss::{
    estimate_cost, forward, traj_distr_kl, LinGaussDynamics, LinGaussPolicy, QuadraticCost,
};
use proptest::prelude::*;

type Parts = (LinGaussDynamics, QuadraticCost, LinGaussPolicy);

fn cfg(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_214),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn parts_of(t_len: usize, dx: usize, du: usize) -> impl Strategy<Value = Parts> {
    (
        dynamics(t_len, dx, du),
        quadratic_cost(t_len, dx + du),
        policy(t_len, dx, du),
    )
}

/// A random problem, T in `t_range`, dX 2–5, dU 1–3.
fn problem(t_range: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = Parts> {
    (t_range, 2..=5usize, 1..=3usize).prop_flat_map(|(t, dx, du)| parts_of(t, dx, du))
}

/// A random problem with per-step KL targets in `[0.05, 1]`.
fn problem_and_eps(
    t_range: std::ops::RangeInclusive<usize>,
) -> impl Strategy<Value = (Parts, Vec<f64>)> {
    problem(t_range).prop_flat_map(|parts| {
        let t = parts.2.horizon();
        (Just(parts), proptest::collection::vec(0.05..1.0f64, t))
    })
}

fn solver<'a>(p: &'a Parts) -> KlLqrSolver<'a> {
    KlLqrSolver::new(LqrProblem::new(&p.0, &p.1, &p.2).expect("shapes agree"))
}

/// Expected cost of `policy` under the model, independently of the solver.
fn cost_of(policy: &LinGaussPolicy, p: &Parts) -> f64 {
    estimate_cost(&forward(policy, &p.0).unwrap(), &p.1)
        .unwrap()
        .iter()
        .sum()
}

/// KL (per step, total) of `policy` against p̄ under its own marginal, independently.
fn kl_of(policy: &LinGaussPolicy, p: &Parts) -> lingauss::KlDivergence {
    traj_distr_kl(&forward(policy, &p.0).unwrap(), policy, &p.2).unwrap()
}

fn policy_rel_diff(a: &LinGaussPolicy, b: &LinGaussPolicy) -> f64 {
    let mut worst = 0.0_f64;
    for t in 0..a.horizon() {
        worst = worst
            .max(common::rel_err(a.gain(t), b.gain(t)))
            .max(common::rel_err_col(a.offset(t), b.offset(t)))
            .max(common::rel_err(a.covar(t), b.covar(t)));
    }
    worst
}

/// The per-step checks shared by both searches: converged ⇒ each step meets its bound (or is
/// inactive at min_eta, which only the fast search accepts), and the reported KL and cost are
/// the independent recomputation's.
fn check_step_solution(
    sol: &StepKlSolution,
    p: &Parts,
    eps: &[f64],
    min_eta: f64,
    accept_inactive: bool,
) -> Result<(), TestCaseError> {
    common::assert_policy_finite("per-step solution", &sol.policy);
    let kl = kl_of(&sol.policy, p);
    for t in 0..eps.len() {
        prop_assert!(
            rel_diff(sol.kl_per_t[t], kl.per_t[t], 1e-12) < 1e-9,
            "kl_per_t[{}] {} vs recomputed {}",
            t,
            sol.kl_per_t[t],
            kl.per_t[t]
        );
        // Default use_prev_distr = false: what was constrained is the KL under the new marginal.
        prop_assert!(rel_diff(sol.kl_constrained[t], kl.per_t[t], 1e-12) < 1e-9);
    }
    prop_assert!(rel_diff(sol.kl_total, kl.total, 1e-12) < 1e-9);
    let cost = cost_of(&sol.policy, p);
    prop_assert!(rel_diff(sol.predicted_cost, cost, 1.0) < 1e-9);
    if sol.converged {
        for t in 0..eps.len() {
            let (k, e, eta) = (kl.per_t[t], eps[t], sol.eta_of_returned_policy[t]);
            let met = (k - e).abs() < 0.1 * e;
            let inactive = accept_inactive && eta <= min_eta && k < e;
            prop_assert!(
                met || inactive,
                "converged but KL[{}] = {} vs ε = {} at η = {}",
                t,
                k,
                e,
                eta
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(cfg(48))]

    /// (a) converged (always, here) ⇒ |KL − ε| < 0.1 ε; the reported KL (total, per step,
    /// constrained) and cost are an independent recomputation's to 1e-9.
    #[test]
    fn trajectory_search_meets_the_bound_and_reports_its_kl(
        (p, eps) in problem_and_eps(1..=8),
        log_eta0 in -2.0..2.0f64,
    ) {
        let eps_total: f64 = eps.iter().sum();
        let mut s = solver(&p);
        let sol = s.solve_trajectory(10f64.powf(log_eta0), eps_total, &TrajKlParams::default()).unwrap();
        common::assert_policy_finite("trajectory solution", &sol.policy);
        let kl = kl_of(&sol.policy, &p);
        prop_assert!(rel_diff(sol.kl_total, kl.total, 1e-12) < 1e-9,
            "kl_total {} vs recomputed {}", sol.kl_total, kl.total);
        prop_assert!(rel_diff(sol.kl_constrained, kl.total, 1e-12) < 1e-9);
        for t in 0..eps.len() {
            prop_assert!(rel_diff(sol.kl_per_t[t], kl.per_t[t], 1e-12) < 1e-9);
        }
        prop_assert!(rel_diff(sol.predicted_cost, cost_of(&sol.policy, &p), 1.0) < 1e-9);
        // On these well-conditioned problems the bracket always converges (48/48); a search
        // that stopped converging here would be a regression, so this is asserted too.
        prop_assert!(sol.converged, "not converged: KL {} vs ε {}", sol.kl_constrained, eps_total);
        prop_assert!((sol.kl_constrained - eps_total).abs() < 0.1 * eps_total);
        prop_assert!(!sol.kl_too_high);
    }

    /// (b) the same per step, for the fast (default) and the reference search; converged ⇒
    /// every step within 10 % of its ε_t, or (fast only) inactive: η_t ≤ min_eta, KL_t < ε_t.
    #[test]
    fn per_step_searches_meet_the_bounds_and_report_their_kl(
        (p, eps) in problem_and_eps(1..=8),
        log_eta0 in -2.0..2.0f64,
    ) {
        let eta0 = vec![10f64.powf(log_eta0); eps.len()];
        let fast = StepKlParams::default();
        let sol = solver(&p).solve_per_step(&eta0, &eps, &fast).unwrap();
        check_step_solution(&sol, &p, &eps, fast.min_eta, true)?;
        // As for the trajectory level: the fast search converges on every case here (in 1–3
        // sweeps). The reference search is exhausted on ~1 case in 5 (then nothing is claimed).
        prop_assert!(sol.converged, "fast search not converged: KL {:?} vs ε {:?}", sol.kl_constrained, eps);
        let reference = StepKlParams::reference();
        let rsol = solver(&p).solve_per_step(&eta0, &eps, &reference).unwrap();
        check_step_solution(&rsol, &p, &eps, reference.min_eta, false)?;
    }

    /// (c) along the trajectory-level η path the expected cost is non-increasing and the KL
    /// non-decreasing as η decreases. Exact: the pass at η minimises J(p) + η·D(p) over TVLG
    /// policies (J the expected cost, D the summed KL under p's own marginal), and for η₁ < η₂
    /// adding the two optimality inequalities gives (η₁ − η₂)(D₁ − D₂) ≤ 0, so D₁ ≥ D₂, and
    /// then J₁ ≤ J₂ + η₁(D₂ − D₁) ≤ J₂. The Laplace cost estimate is exact here (quadratic cost,
    /// Gaussian marginal).
    #[test]
    fn trajectory_pass_cost_is_monotone_along_the_eta_path((p, _eps) in problem_and_eps(1..=8)) {
        let mut s = solver(&p);
        let mut last: Option<(f64, f64, f64)> = None;
        for i in 0..=16 {
            let eta = 10f64.powf(4.0 - 0.5 * i as f64);
            let policy = s.backward_pass(Dual::Trajectory { eta, max_ent: 0.0 }).unwrap().clone();
            let (j, d) = (cost_of(&policy, &p), kl_of(&policy, &p).total);
            if let Some((eta_prev, j_prev, d_prev)) = last {
                prop_assert!(j <= j_prev + 1e-9 * j_prev.abs().max(1.0),
                    "cost rose from {} (η {}) to {} (η {})", j_prev, eta_prev, j, eta);
                prop_assert!(d >= d_prev - 1e-9 * d_prev.max(1e-3),
                    "KL fell from {} (η {}) to {} (η {})", d_prev, eta_prev, d, eta);
            }
            last = Some((eta, j, d));
        }
    }

    /// (c) the searches: ε and 4ε, both converged ⇒ cost(4ε) ≤ cost(ε). The achieved KLs lie
    /// in the disjoint bands [0.9ε, 1.1ε] and [3.6ε, 4.4ε]; D is non-increasing in η along the
    /// path, so the 4ε policy has the smaller η, hence (above) the lower cost.
    #[test]
    fn trajectory_search_larger_budget_never_costs_more(
        (p, eps) in problem_and_eps(1..=8),
    ) {
        let e: f64 = eps.iter().sum();
        let params = TrajKlParams::default();
        let a = solver(&p).solve_trajectory(1.0, e, &params).unwrap();
        let b = solver(&p).solve_trajectory(1.0, 4.0 * e, &params).unwrap();
        if a.converged && b.converged {
            prop_assert!(b.eta_of_returned_policy <= a.eta_of_returned_policy);
            prop_assert!(b.predicted_cost <= a.predicted_cost + 1e-9 * a.predicted_cost.abs().max(1.0),
                "cost(4ε) = {} > cost(ε) = {}", b.predicted_cost, a.predicted_cost);
        }
    }

    /// (c) per step, KL under p̄'s marginal (`use_prev_distr`), ε scaled by 1, 2, 4: both
    /// converged ⇒ the larger budget costs no more. Exact for T ≤ 2 only:
    /// * at t = T−1, Q_t is the raw cost whatever the budget, the KL under the fixed ρ̄_t is
    ///   non-increasing in η_t, so the larger budget has the smaller η_t (the converged KLs lie
    ///   in disjoint bands), and the pass's policy minimises E_p[Q_t(x, ·)] + η_t KL(x)
    ///   *pointwise in x*, so its expected cost-to-go is lower at every x (the argument of the
    ///   trajectory-level test, per x);
    /// * at t = 0 the state marginal is x₀'s for every policy, so the per-step dual solves the
    ///   one-step problem min E[Q_0] s.t. E[KL_0] ≤ (its achieved KL) exactly, whose feasible
    ///   set contains the smaller budget's policy, and Q_0 is pointwise lower (above).
    /// For T ≥ 3 the induction breaks at the middle steps: the constraint averages the KL over
    /// ρ̄_t while the cost is taken under the new marginal, so the budget can be moved to
    /// states the new policy rarely visits, and the pointwise ordering of the cost-to-go is
    /// lost. (Empirically it still held on all 48 random cases with T up to 8, by wide margins;
    /// without a proof it is not asserted.) A step inactive at min_eta under both budgets
    /// weakens the t = 0 comparison by at most min_eta·KL_0 ≲ 1e-6: hence the absolute slack.
    #[test]
    fn per_step_larger_budget_never_costs_more_for_short_horizons(
        (p, eps) in problem_and_eps(1..=2),
    ) {
        let params = StepKlParams { use_prev_distr: true, ..StepKlParams::default() };
        let eta0 = vec![1.0; eps.len()];
        let mut costs = Vec::new();
        for m in [1.0, 2.0, 4.0] {
            let e: Vec<f64> = eps.iter().map(|x| m * x).collect();
            let sol = solver(&p).solve_per_step(&eta0, &e, &params).unwrap();
            // With use_prev_distr one sweep is the answer (fixed marginal).
            prop_assert!(sol.converged, "ε×{}: not converged", m);
            prop_assert_eq!(sol.n_sweeps, 1);
            prop_assert!(rel_diff(sol.predicted_cost, cost_of(&sol.policy, &p), 1.0) < 1e-9);
            costs.push((m, sol.predicted_cost));
        }
        for w in costs.windows(2) {
            prop_assert!(w[1].1 <= w[0].1 + 1e-9 * w[0].1.abs().max(1.0) + 1e-6, "T {}: {:?}", eps.len(), costs);
        }
    }

    /// (e) sanity, not exactness: where the reference search converges too, both searches'
    /// improvements over p̄ agree within 20 % (observed: within 3 %). Measured on the
    /// improvement rather than the cost itself, which may be near zero.
    #[test]
    fn reference_and_fast_per_step_searches_agree_roughly(
        (p, eps) in problem_and_eps(1..=8),
    ) {
        let eta0 = vec![1.0; eps.len()];
        let fast = solver(&p).solve_per_step(&eta0, &eps, &StepKlParams::default()).unwrap();
        let reference = solver(&p).solve_per_step(&eta0, &eps, &StepKlParams::reference()).unwrap();
        if fast.converged && reference.converged {
            let base = cost_of(&p.2, &p);
            let (gf, gr) = (base - fast.predicted_cost, base - reference.predicted_cost);
            prop_assert!(gf > 0.0 && gr > 0.0, "no improvement: fast {} reference {}", gf, gr);
            prop_assert!((gf - gr).abs() <= 0.2 * gf.max(gr),
                "improvements differ: fast {} reference {} (p̄ cost {})", gf, gr, base);
        }
    }
}

proptest! {
    #![proptest_config(cfg(32))]

    /// (d) T = 1: the two constraint forms are one problem. Same η ⇒ same pass; both searches
    /// meet the bound; solved tightly, they land on the same policy.
    #[test]
    fn one_step_trajectory_and_per_step_problems_coincide(
        (p, eps) in problem_and_eps(1..=1),
        log_eta0 in -2.0..2.0f64,
    ) {
        let eta0 = 10f64.powf(log_eta0);
        let mut s = solver(&p);
        for eta in [1e-3, 0.1, eta0, 10.0, 1e3] {
            let a = s.backward_pass(Dual::Trajectory { eta, max_ent: 0.0 }).unwrap().clone();
            let b = s.backward_pass(Dual::PerStep { eta: &[eta] }).unwrap().clone();
            let d = policy_rel_diff(&a, &b);
            prop_assert!(d < 1e-10, "η {}: passes differ by {:e}", eta, d);
        }
        let e = eps[0];
        let traj = solver(&p).solve_trajectory(eta0, e, &TrajKlParams::default()).unwrap();
        let step_params = StepKlParams { use_prev_distr: false, ..StepKlParams::default() };
        let step = solver(&p).solve_per_step(&[eta0], &[e], &step_params).unwrap();
        prop_assert!(traj.converged && step.converged, "converged: traj {} step {}", traj.converged, step.converged);
        prop_assert!((traj.kl_total - e).abs() < 0.1 * e);
        prop_assert!((step.kl_total - e).abs() < 0.1 * e || (step.eta[0] <= 1e-8 && step.kl_total < e));

        let traj = solver(&p).solve_trajectory(eta0, e, &TrajKlParams {
            tolerance: 1e-6, max_iterations: 200, ..TrajKlParams::default()
        }).unwrap();
        let step = solver(&p).solve_per_step(&[eta0], &[e], &StepKlParams {
            tolerance: 1e-6, root_tolerance: 1e-9, ..step_params
        }).unwrap();
        prop_assert!(traj.converged && step.converged, "tight: traj {} step {}", traj.converged, step.converged);
        let d = policy_rel_diff(&traj.policy, &step.policy);
        prop_assert!(d < 1e-4, "tight solutions differ by {:e} (η {} vs {})", d, traj.eta_of_returned_policy, step.eta_of_returned_policy[0]);
    }
}
