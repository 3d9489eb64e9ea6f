//! Benchmarks of the PI² update at the gripper-pusher size (N = 20 samples, T = 100, dX = 36,
//! dU = 4) and the door size (dX = 38, dU = 6): the reference's defaults (dual temperature
//! ε = 1, damped covariance, feedforward refit of the sampled controls), the PILQR form
//! (replayed controls) and the paper's weighted maximum-likelihood refit. Fixed-seed inputs.

#![allow(non_snake_case)]

use criterion::{criterion_group, criterion_main, Criterion};
use faer::Mat;
use lingauss::TrajectorySamples;
use pi2::{pi2_update, ControlSource, Pi2Params, Refit};
use pilqr_benches::{policy, rng, size_tag, TASK_SIZES};
use rand::Rng;

const N: usize = 20;

fn bench_pi2(c: &mut Criterion) {
    for (t_len, dx, du) in TASK_SIZES {
        let tag = format!("N{N}_{}", size_tag(t_len, dx, du));
        let mut r = rng(31);
        let pol = policy(&mut r, t_len, dx, du);
        let mut draw =
            |rows: usize, cols: usize| Mat::from_fn(rows, cols, |_, _| r.random_range(-1.0..1.0));
        let X: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, dx)).collect();
        let U: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, du)).collect();
        let noise: Vec<Mat<f64>> = (0..N).map(|_| draw(t_len, du)).collect();
        let costs = draw(N, t_len);
        let samples = TrajectorySamples::new(X, U, Some(noise), None).expect("bench input");
        for (name, params) in [
            ("reference", Pi2Params::default()),
            (
                "replayed",
                Pi2Params {
                    controls: ControlSource::Replayed,
                    ..Pi2Params::default()
                },
            ),
            (
                "weighted_ml",
                Pi2Params {
                    refit: Refit::WeightedMl {
                        regularization: 1e-6,
                    },
                    ..Pi2Params::default()
                },
            ),
        ] {
            c.bench_function(&format!("pi2_update/{name}/{tag}"), |b| {
                b.iter(|| {
                    pi2_update(&pol, &samples, costs.as_ref(), &params)
                        .map(|u| u.n_retries)
                        .expect("bench input")
                })
            });
        }
    }
}

criterion_group!(benches, bench_pi2);
criterion_main!(benches);
