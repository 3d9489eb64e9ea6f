//! Benchmarks of lingauss's per-iteration kernels at the reference task sizes: the forward
//! pass and both KL formulas at the gripper-pusher size (T = 100, dX = 36, dU = 4) and the door
//! size (T = 100, dX = 38, dU = 6). Inputs are fixed-seed; the `_in_place` forms with reusable
//! workspaces are what a dual search calls repeatedly.

#![allow(non_snake_case)]

use criterion::{criterion_group, criterion_main, Criterion};
use faer::{Col, Mat};
use lingauss::forward::forward_in_place;
use lingauss::kl::{traj_distr_kl_alt_in_place, traj_distr_kl_in_place};
use lingauss::{ForwardWorkspace, KlWorkspace, LinGaussDynamics, LinGaussPolicy, TrajDistribution};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn spd(rng: &mut ChaCha8Rng, n: usize, scale: f64, eps: f64) -> Mat<f64> {
    let a = Mat::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let s = &a * a.transpose();
    Mat::from_fn(n, n, |i, j| {
        scale * 0.5 * (s[(i, j)] + s[(j, i)]) + if i == j { eps } else { 0.0 }
    })
}

fn policy(rng: &mut ChaCha8Rng, t_len: usize, dx: usize, du: usize) -> LinGaussPolicy {
    let K = (0..t_len)
        .map(|_| Mat::from_fn(du, dx, |_, _| rng.random_range(-0.1..0.1)))
        .collect();
    let k = (0..t_len)
        .map(|_| Col::from_fn(du, |_| rng.random_range(-1.0..1.0)))
        .collect();
    let S = (0..t_len).map(|_| spd(rng, du, 0.2, 0.1)).collect();
    LinGaussPolicy::new(K, k, S).expect("bench input")
}

fn problem(
    t_len: usize,
    dx: usize,
    du: usize,
) -> (LinGaussPolicy, LinGaussPolicy, LinGaussDynamics) {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let new = policy(&mut rng, t_len, dx, du);
    let prev = policy(&mut rng, t_len, dx, du);
    let Fm = (0..t_len)
        .map(|_| {
            Mat::from_fn(
                dx,
                dx + du,
                |i, j| if i == j { 1.0 } else { 0.0 } + rng.random_range(-0.02..0.02),
            )
        })
        .collect();
    let fv = (0..t_len)
        .map(|_| Col::from_fn(dx, |_| rng.random_range(-0.1..0.1)))
        .collect();
    let W = (0..t_len)
        .map(|_| spd(&mut rng, dx, 1e-3 / dx as f64, 1e-4))
        .collect();
    let x0mu = Col::from_fn(dx, |_| rng.random_range(-1.0..1.0));
    let x0sigma = spd(&mut rng, dx, 1e-3 / dx as f64, 1e-6);
    let d = LinGaussDynamics::new(Fm, fv, W, x0mu, x0sigma).expect("bench input");
    (new, prev, d)
}

fn bench_sizes(c: &mut Criterion) {
    for (t_len, dx, du) in [(100, 36, 4), (100, 38, 6)] {
        let tag = format!("T{t_len}_dX{dx}_dU{du}");
        let (new, prev, d) = problem(t_len, dx, du);
        let mut out = TrajDistribution::zeros(t_len, dx, du);
        let mut fws = ForwardWorkspace::new(dx, du);
        c.bench_function(&format!("forward/{tag}"), |b| {
            b.iter(|| forward_in_place(&new, &d, &mut out, &mut fws).expect("sizes match"))
        });
        forward_in_place(&new, &d, &mut out, &mut fws).expect("sizes match");
        let mut per_t = vec![0.0; t_len];
        let mut kws = KlWorkspace::new(dx, du);
        c.bench_function(&format!("traj_distr_kl/{tag}"), |b| {
            b.iter(|| {
                traj_distr_kl_in_place(&out, &new, &prev, &mut per_t, &mut kws)
                    .expect("sizes match")
            })
        });
        c.bench_function(&format!("traj_distr_kl_alt/{tag}"), |b| {
            b.iter(|| {
                traj_distr_kl_alt_in_place(&out, &new, &prev, &mut per_t, &mut kws)
                    .expect("sizes match")
            })
        });
        c.bench_function(&format!("forward_plus_kl_alloc/{tag}"), |b| {
            b.iter(|| {
                let m = lingauss::forward(&new, &d).expect("sizes match");
                lingauss::traj_distr_kl(&m, &new, &prev)
                    .expect("sizes match")
                    .total
            })
        });
    }
}

criterion_group!(benches, bench_sizes);
criterion_main!(benches);
