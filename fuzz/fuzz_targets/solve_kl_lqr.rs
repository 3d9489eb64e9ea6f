//! Arbitrary small problems → KL-constrained LQR (one pass, both searches, both constraint
//! forms): typed errors are fine (indefinite costs, non-finite inputs rejected by the
//! constructors, no PD solution), a panic or a non-finite policy in an `Ok` is a bug.
#![no_main]

use kl_lqr::{Dual, KlLqrSolver, LqrProblem, StepKlParams, TrajKlParams};
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::{check_policy, ByteReader};

fuzz_target!(|data: &[u8]| {
    let mut r = ByteReader::new(data);
    let Some((policy, dynamics, cost)) = r.lqr_problem() else {
        return;
    };
    let Ok(problem) = LqrProblem::new(&dynamics, &cost, &policy) else {
        return;
    };
    let t_len = policy.horizon();
    let eta: Vec<f64> = (0..t_len).map(|_| r.number().abs()).collect();
    let eps: Vec<f64> = (0..t_len).map(|_| r.number().abs()).collect();
    let mut solver = KlLqrSolver::new(problem);
    if let Ok(p) = solver.backward_pass(Dual::PerStep { eta: &eta }) {
        check_policy(p);
    }
    if let Ok(p) = solver.backward_pass(Dual::Trajectory {
        eta: eta[0],
        max_ent: 0.0,
    }) {
        check_policy(p);
    }
    let traj = TrajKlParams {
        max_iterations: 12,
        ..TrajKlParams::default()
    };
    if let Ok(s) = solver.solve_trajectory(eta[0], eps[0] * t_len as f64, &traj) {
        check_policy(&s.policy);
        assert!(
            s.kl_total.is_finite() && s.predicted_cost.is_finite(),
            "kl {} cost {} per_t {:?} eta {} conv {}",
            s.kl_total,
            s.predicted_cost,
            s.predicted_cost_per_t,
            s.eta,
            s.converged
        );
    }
    let fast = StepKlParams {
        max_sweeps: 6,
        ..StepKlParams::default()
    };
    if let Ok(s) = solver.solve_per_step(&eta, &eps, &fast) {
        check_policy(&s.policy);
    }
    let reference = StepKlParams {
        max_bracket_iterations: 5,
        max_adam_iterations: 5,
        ..StepKlParams::reference()
    };
    if let Ok(s) = solver.solve_per_step(&eta, &eps, &reference) {
        check_policy(&s.policy);
    }
});
