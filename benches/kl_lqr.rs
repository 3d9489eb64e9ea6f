//! Benchmarks of kl-lqr at the reference task sizes (gripper pusher T = 100, dX = 36, dU = 4;
//! door T = 100, dX = 38, dU = 6), fixed-seed inputs:
//!
//! * `backward_pass/{traj,per_step}` — one backward pass at a fixed η (the solver and all its
//!   buffers made once outside the timed loop);
//! * `solve_trajectory` — the trajectory-level update (bracket search, ε = 0.2·T, η₀ = 1);
//! * `solve_per_step/{fast,reference}` — the per-step update (ε_t = 0.2, η₀ = 1), with the
//!   default fast search and with the reference's bracket + Adam search.
//!
//! The solves bind the problem to a workspace kept across calls, as an iteration loop does
//! (`KlLqrWorkspace::bind`, no allocation); `workspace_new` times making a fresh workspace,
//! the extra cost of a solve that does not keep one.

use criterion::{criterion_group, criterion_main, Criterion};
use kl_lqr::{Dual, KlLqrSolver, KlLqrWorkspace, LqrProblem, StepKlParams, TrajKlParams};
use pilqr_benches::{cost, dynamics, policy, rng, size_tag, TASK_SIZES};

fn bench_kl_lqr(c: &mut Criterion) {
    for (t_len, dx, du) in TASK_SIZES {
        let tag = size_tag(t_len, dx, du);
        let mut r = rng(23);
        let prev = policy(&mut r, t_len, dx, du);
        let dyn_ = dynamics(&mut r, t_len, dx, du);
        let cst = cost(&mut r, t_len, dx, du);
        let problem = LqrProblem::new(&dyn_, &cst, &prev).expect("bench input");
        let eta = vec![1.0; t_len];
        let eps = vec![0.2; t_len];

        let mut solver = KlLqrSolver::new(problem);
        c.bench_function(&format!("backward_pass/traj/{tag}"), |b| {
            b.iter(|| {
                solver
                    .backward_pass(Dual::Trajectory {
                        eta: 1.0,
                        max_ent: 0.0,
                    })
                    .is_ok()
            })
        });
        c.bench_function(&format!("backward_pass/per_step/{tag}"), |b| {
            b.iter(|| solver.backward_pass(Dual::PerStep { eta: &eta }).is_ok())
        });

        c.bench_function(&format!("workspace_new/{tag}"), |b| {
            b.iter(|| KlLqrWorkspace::new(t_len, dx, du))
        });
        let mut ws = Some(solver.into_workspace());
        // Bind, solve, release: what an iteration does with the workspace it keeps.
        let mut warm = |f: &mut dyn FnMut(&mut KlLqrSolver<'_>) -> usize| {
            let mut s = ws.take().expect("workspace").bind(problem).expect("sizes");
            let r = f(&mut s);
            ws = Some(s.into_workspace());
            r
        };
        let mut group = c.benchmark_group("solve");
        group.sample_size(10);
        let traj = TrajKlParams::default();
        let eps_total = 0.2 * t_len as f64;
        let report = KlLqrSolver::new(problem)
            .solve_trajectory(1.0, eps_total, &traj)
            .expect("bench input");
        eprintln!(
            "solve_trajectory/{tag}: {} passes, converged {}",
            report.n_backward, report.converged
        );
        group.bench_function(format!("trajectory/{tag}"), |b| {
            b.iter(|| {
                warm(&mut |s| {
                    s.solve_trajectory(1.0, eps_total, &traj)
                        .map_or(0, |s| s.n_backward)
                })
            })
        });
        for (name, params) in [
            ("per_step_fast", StepKlParams::default()),
            ("per_step_reference", StepKlParams::reference()),
        ] {
            let report = KlLqrSolver::new(problem)
                .solve_per_step(&eta, &eps, &params)
                .expect("bench input");
            eprintln!(
                "{name}/{tag}: {} passes ({} sweeps, {} step evaluations), converged {}",
                report.n_backward, report.n_sweeps, report.n_step_evaluations, report.converged
            );
            group.bench_function(format!("{name}/{tag}"), |b| {
                b.iter(|| {
                    warm(&mut |s| {
                        s.solve_per_step(&eta, &eps, &params)
                            .map_or(0, |s| s.n_backward)
                    })
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_kl_lqr);
criterion_main!(benches);
