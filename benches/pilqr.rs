//! Benchmarks of PILQR at the gripper-pusher size (N = 20 samples, T = 100, dX = 36, dU = 4) and
//! the door size (dX = 38, dU = 6), fixed-seed inputs:
//!
//! * `pilqr_update` — one update: the per-step LQR-FLM step (fast search, ε_t from
//!   `linspace(0.4, 0.2, T)`), ĉ by noise replay, the full-cost temperatures and PI² on the
//!   residual; the LQR workspace is kept across calls, as an iteration loop does;
//! * `iteration/gmm` — a whole first iteration of the driver on 20 rollouts of a synthetic TVLG
//!   system: GMM prior (the pusher experiment's 20 clusters, 40 points per cluster, window 20;
//!   the default, corrected EM stop) and the NIW posterior fit, the cost expansion of a quadratic
//!   state + action cost, and the update.
#![allow(non_snake_case)]

use cost::{eval_samples, CostAction, CostConfig, CostState, CostSum, Loss, Ramp, WeightedCost};
use criterion::{criterion_group, criterion_main, Criterion};
use dynfit::{ClusterInit, DynamicsPriorGmm, GmmPriorParams};
use faer::Mat;
use lingauss::TrajectorySamples;
use pilqr::synthetic::SyntheticSystem;
use pilqr::{
    linspace, pilqr_update, DynamicsModel, Pilqr, PilqrConfig, PilqrInput, PilqrParams,
    SampleBatch, TrajectoryOptimizer,
};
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
        let mut draw =
            |rows: usize, cols: usize| Mat::from_fn(rows, cols, |_, _| r.random_range(-1.0..1.0));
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
        group.bench_function(tag.clone(), |b| {
            b.iter(|| {
                pilqr_update(&input, &params, &mut ws)
                    .map(|u| u.lqr.n_backward)
                    .expect("bench input")
            })
        });
        group.finish();

        // A whole first iteration with the GMM prior.
        let sys = SyntheticSystem {
            A: (0..t_len - 1)
                .map(|t| dyn_.fm(t).subcols(0, dx).to_owned())
                .collect(),
            B: (0..t_len - 1)
                .map(|t| dyn_.fm(t).subcols(dx, du).to_owned())
                .collect(),
            c: (0..t_len - 1).map(|t| dyn_.fv(t).to_owned()).collect(),
            W_chol: (0..t_len - 1)
                .map(|t| lingauss::linalg::chol_upper("W", dyn_.dyn_covar(t)).expect("bench input"))
                .collect(),
            x0_mean: dyn_.x0mu().to_owned(),
            x0_std: faer::Col::from_fn(dx, |_| 0.01),
        };
        let rollouts = sys.rollout(&prev, N, 7).expect("bench input");
        let cost = CostConfig::Sum(CostSum {
            terms: vec![
                WeightedCost {
                    weight: 1.0,
                    cost: CostConfig::State(CostState {
                        indices: None,
                        target: vec![0.5; dx],
                        wp: vec![1.0; dx],
                        ramp: Ramp::Constant,
                        wp_final_multiplier: 1.0,
                        loss: Loss::l1l2(0.1, 1.0, 1e-5),
                    }),
                },
                WeightedCost {
                    weight: 1.0,
                    cost: CostConfig::Action(CostAction { wu: vec![1e-2; du] }),
                },
            ],
        });
        let derivs = eval_samples(&cost, &rollouts).expect("bench input");
        let prior_params = GmmPriorParams {
            max_clusters: 20,
            min_samples_per_cluster: 40,
            max_samples: 20,
            ..GmmPriorParams::default()
        };
        let mut group = c.benchmark_group("iteration");
        group.sample_size(10);
        group.bench_function(format!("gmm/N{N}_{}", size_tag(t_len, dx, du)), |b| {
            b.iter(|| {
                let prior = DynamicsPriorGmm::new(prior_params.clone()).expect("bench input");
                let mut driver = Pilqr::new(
                    prev.clone(),
                    DynamicsModel::GmmPrior(Box::new(prior)),
                    PilqrConfig::for_horizon(t_len),
                );
                let batch = SampleBatch {
                    samples: &rollouts,
                    derivs: &derivs,
                };
                driver
                    .iterate(&batch, &ClusterInit::Seeded(3))
                    .map(|r| r.sampled_cost_mean)
                    .expect("bench input")
            })
        });
        // The GMM prior's share: its update (initialisation + EM) alone.
        group.bench_function(
            format!("gmm_prior_update/N{N}_{}", size_tag(t_len, dx, du)),
            |b| {
                b.iter(|| {
                    let mut prior =
                        DynamicsPriorGmm::new(prior_params.clone()).expect("bench input");
                    prior
                        .update(&rollouts, &ClusterInit::Seeded(3))
                        .map(|info| info.iterations)
                        .expect("bench input")
                })
            },
        );
        let mut prior = DynamicsPriorGmm::new(prior_params.clone()).expect("bench input");
        let info = prior
            .update(&rollouts, &ClusterInit::Seeded(3))
            .expect("bench input");
        eprintln!(
            "gmm prior update/{tag}: K {}, {} points, {} EM iterations, stop {:?}",
            info.num_clusters, info.num_points, info.iterations, info.stop
        );
        group.finish();
    }
}

criterion_group!(benches, bench_pilqr);
criterion_main!(benches);
