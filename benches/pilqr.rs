//! Benchmark of one PILQR update at the gripper-pusher size (N = 20 samples, T = 100, dX = 36,
//! dU = 4) and the door size (dX = 38, dU = 6): the per-step LQR-FLM step (fast search, ε_t from
//! `linspace(0.4, 0.2, T)`), ĉ by noise replay, the full-cost temperatures and PI² on the
//! residual. Fixed-seed inputs; the LQR workspace is kept across calls, as an iteration loop does.
#![allow(non_snake_case)]

use criterion::{criterion_group, criterion_main, Criterion};
use faer::Mat;
use lingauss::TrajectorySamples;
use pilqr::{linspace, pilqr_update, PilqrInput, PilqrParams};
use pilqr_benches::{cost, dynamics, policy, rng, size_tag, TASK_SIZES};
use rand::Rng;

const N: usize = 20;

fn bench_pilqr(c: &mut Criterion) {
    for (t_len, dx, du) in TASK_SIZES {
        let tag = format!("N{N}_{}", size_tag(t_len, dx, du));
        let mut r = rng(41);
        let prev = policy(&mut r, t_len, dx, du);
        let dyn_ = dynamics(&mut r, t_len, dx, du);
        let cst = cost(&mut r, t_len, dx, du);
        let mut draw = |rows: usize, cols: usize| {
            Mat::from_fn(rows, cols, |_, _| r.random_range(-1.0..1.0))
        };
        let X: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, dx)).collect();
        let U: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, du)).collect();
        let noise: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, du)).collect();
        let cs = draw(N, t_len);
        let samples = TrajectorySamples::new(X, U, Some(noise), None).expect("bench input");
        let eta = vec![1.0; t_len];
        let eps = linspace(0.4, 0.2, t_len);
        let input = PilqrInput {
            samples: &samples,
            costs: cs.as_ref(),
            prev: &prev,
            dynamics: &dyn_,
            cost_model: &cst,
            eta: &eta,
            epsilon: &eps,
        };
        let params = PilqrParams::default();
        let mut ws = None;
        let report = pilqr_update(&input, &params, &mut ws).expect("bench input");
        eprintln!(
            "pilqr_update/{tag}: LQR {} sweeps, converged {}",
            report.lqr.n_sweeps, report.lqr.converged
        );
        let mut group = c.benchmark_group("pilqr_update");
        group.sample_size(20);
        group.bench_function(tag, |b| {
            b.iter(|| {
                pilqr_update(&input, &params, &mut ws)
                    .map(|u| u.lqr.n_backward)
                    .expect("bench input")
            })
        });
        group.finish();
    }
}

criterion_group!(benches, bench_pilqr);
criterion_main!(benches);
