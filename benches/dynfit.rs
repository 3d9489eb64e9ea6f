//! Benchmarks of dynfit at the reference task sizes: gripper pusher (T = 100, dX = 36, dU = 4)
//! and door (T = 100, dX = 38, dU = 6), N = 20 samples per iteration.
//!
//! * `dynfit/lr_diag/…` — plain per-step regression. With N = 20 ≤ dX+dU the reference's rank-one
//!   regulariser leaves Σ_xu,xu singular, so this uses `Regularization::Diagonal` (same cost).
//! * `dynfit/posterior/…` — GMM prior evaluation for all steps + NIW posterior fit (no EM).
//! * `dynfit/em_iter/…` — one EM iteration (E-step + M-step) on the full prior window
//!   (19 trajectories → 1881 points of D = 2dX+dU, K = 20 clusters).
//! * `dynfit/gmm_update_fit/…_it37` — the whole prior update (window, warm-started EM with exactly
//!   37 iterations via `EmStop::Never`) plus the posterior fit, as one dynamics update of the
//!   reference costs (its EM ran 37 iterations at this size).
//!
//! FLOPs per EM iteration ≈ 2·K·Npts·D² dense (whitening by triangular products + weighted Gram,
//! triangles only; the Gram skips points of negligible weight, see `dynfit`'s `gmm` module).

#![allow(non_snake_case)]

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use dynfit::{
    fit_lr, fit_with_prior, ClusterInit, DynamicsPriorGmm, EmParams, EmStop, FitParams, Gmm,
    GmmPriorParams, Regularization,
};
use faer::Mat;
use lingauss::TrajectorySamples;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const T: usize = 100;
const N: usize = 20;
const EM_ITERS: usize = 37;

struct Sys {
    A: Vec<Mat<f64>>,
    B: Vec<Mat<f64>>,
    K: Vec<Mat<f64>>,
}

fn system(rng: &mut ChaCha8Rng, dx: usize, du: usize) -> Sys {
    let mut g = |r, c, s: f64| Mat::from_fn(r, c, |_, _| s * rng.sample::<f64, _>(StandardNormal));
    let A = (0..T)
        .map(|_| {
            let mut a = g(dx, dx, 0.01);
            for i in 0..dx {
                a[(i, i)] += 0.97;
            }
            a
        })
        .collect();
    let B = (0..T).map(|_| g(dx, du, 0.1)).collect();
    let K = (0..T).map(|_| g(du, dx, 0.05)).collect();
    Sys { A, B, K }
}

fn rollout(sys: &Sys, rng: &mut ChaCha8Rng, n: usize) -> TrajectorySamples {
    let (dx, du) = (sys.A[0].nrows(), sys.B[0].ncols());
    let mut X = Vec::new();
    let mut U = Vec::new();
    for _ in 0..n {
        let mut x = Mat::<f64>::zeros(T, dx);
        let mut u = Mat::<f64>::zeros(T, du);
        for j in 0..dx {
            x[(0, j)] = 0.1 * rng.sample::<f64, _>(StandardNormal);
        }
        for t in 0..T {
            for i in 0..du {
                let fb: f64 = (0..dx).map(|j| sys.K[t][(i, j)] * x[(t, j)]).sum();
                u[(t, i)] = fb + 0.5 * rng.sample::<f64, _>(StandardNormal);
            }
            if t + 1 < T {
                for i in 0..dx {
                    let mut v = 0.01 * rng.sample::<f64, _>(StandardNormal);
                    v += (0..dx).map(|j| sys.A[t][(i, j)] * x[(t, j)]).sum::<f64>();
                    v += (0..du).map(|j| sys.B[t][(i, j)] * u[(t, j)]).sum::<f64>();
                    x[(t + 1, i)] = v;
                }
            }
        }
        X.push(x);
        U.push(u);
    }
    TrajectorySamples::new(X, U, None, None).expect("bench samples")
}

fn gmm_params(stop: EmStop, iters: usize) -> GmmPriorParams {
    // The experiments' setting: 20 clusters, 40 samples per cluster, 20 trajectories.
    GmmPriorParams {
        min_samples_per_cluster: 40,
        max_clusters: 20,
        max_samples: 20,
        em: EmParams {
            max_iterations: iters,
            stop,
            ..EmParams::default()
        },
        ..GmmPriorParams::default()
    }
}

fn bench_size(c: &mut Criterion, dx: usize, du: usize) {
    let tag = format!("T{T}_dX{dx}_dU{du}");
    let mut rng = ChaCha8Rng::seed_from_u64(2017);
    let sys = system(&mut rng, dx, du);
    let first = rollout(&sys, &mut rng, N);
    let second = rollout(&sys, &mut rng, N);

    let diag = FitParams {
        regularization_kind: Regularization::Diagonal,
        ..FitParams::default()
    };
    c.bench_function(&format!("dynfit/lr_diag/{tag}_N{N}"), |b| {
        b.iter(|| fit_lr(std::hint::black_box(&second), &diag).expect("fit"))
    });

    // A prior whose window is full (19 trajectories) and whose GMM has K = 20.
    let mut prior = DynamicsPriorGmm::new(gmm_params(EmStop::Reference, 100)).expect("params");
    prior
        .update(&first, &ClusterInit::Seeded(1))
        .expect("first update");
    let info = prior
        .update(&second, &ClusterInit::Seeded(2))
        .expect("second update");
    let d = 2 * dx + du;
    eprintln!(
        "{tag}: window {} trajectories, {} points, D = {d}, K = {}; reference-rule EM ran {} iterations ({:?})",
        prior.num_trajectories(),
        info.num_points,
        info.num_clusters,
        info.iterations,
        info.stop
    );
    let flops = 2.0 * info.num_clusters as f64 * info.num_points as f64 * (d * d) as f64;
    eprintln!("{tag}: ≈ {:.3} GFLOP per EM iteration", flops * 1e-9);

    let fp = FitParams::default();
    c.bench_function(
        &format!("dynfit/posterior/{tag}_N{N}_K{}", info.num_clusters),
        |b| b.iter(|| fit_with_prior(std::hint::black_box(&second), &prior, &fp).expect("fit")),
    );

    // One EM iteration on the window's data.
    let data = window_points(&prior);
    let gmm: Gmm = prior.gmm().expect("fitted").clone();
    let one = EmParams {
        max_iterations: 1,
        stop: EmStop::Never,
        ..EmParams::default()
    };
    let mut group = c.benchmark_group("dynfit");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(8));
    group.bench_function(
        format!("em_iter/{tag}_Npts{}_K{}", data.nrows(), gmm.num_clusters()),
        |b| {
            b.iter_batched(
                || gmm.clone(),
                |mut g| g.em(data.as_ref(), &one).expect("em"),
                BatchSize::LargeInput,
            )
        },
    );

    // The full update (37 EM iterations, warm start) + posterior fit.
    let mut p37 = DynamicsPriorGmm::new(gmm_params(EmStop::Never, EM_ITERS)).expect("params");
    p37.update(&first, &ClusterInit::Seeded(1))
        .expect("first update");
    let third = rollout(&sys, &mut rng, N);
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    group.bench_function(format!("gmm_update_fit/{tag}_N{N}_K20_it{EM_ITERS}"), |b| {
        b.iter_batched(
            || p37.clone(),
            |mut p| {
                let info = p.update(&third, &ClusterInit::Seeded(3)).expect("update");
                assert_eq!(info.iterations, EM_ITERS);
                fit_with_prior(&third, &p, &fp).expect("fit")
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

/// The prior window's transitions, sample-major (`Npts × D`).
fn window_points(p: &DynamicsPriorGmm) -> Mat<f64> {
    let (t_len, dx, du) = p.dims().expect("data");
    let steps = t_len - 1;
    let n = p.num_trajectories();
    Mat::from_fn(n * steps, 2 * dx + du, |r, j| {
        let (i, t) = (r / steps, r % steps);
        if j < dx {
            p.window_x(i)[(t, j)]
        } else if j < dx + du {
            p.window_u(i)[(t, j - dx)]
        } else {
            p.window_x(i)[(t + 1, j - dx - du)]
        }
    })
}

fn benches(c: &mut Criterion) {
    bench_size(c, 36, 4);
    bench_size(c, 38, 6);
}

criterion_group!(dynfit_benches, benches);
criterion_main!(dynfit_benches);
