//! Benchmarks of lingauss's per-iteration kernels at the reference task sizes: the forward
//! pass and both KL formulas at the gripper-pusher size (T = 100, dX = 36, dU = 4) and the door
//! size (T = 100, dX = 38, dU = 6). Inputs are fixed-seed; the `_in_place` forms with reusable
//! workspaces are what a dual search calls repeatedly.

#![allow(non_snake_case)]

use criterion::{criterion_group, criterion_main, Criterion};
use lingauss::forward::forward_in_place;
use lingauss::kl::{traj_distr_kl_alt_in_place, traj_distr_kl_in_place};
use lingauss::{ForwardWorkspace, KlWorkspace, LinGaussDynamics, LinGaussPolicy, TrajDistribution};
use pilqr_benches::{dynamics, policy, rng, size_tag, TASK_SIZES};

fn problem(
    t_len: usize,
    dx: usize,
    du: usize,
) -> (LinGaussPolicy, LinGaussPolicy, LinGaussDynamics) {
    let mut rng = rng(17);
    let new = policy(&mut rng, t_len, dx, du);
    let prev = policy(&mut rng, t_len, dx, du);
    let d = dynamics(&mut rng, t_len, dx, du);
    (new, prev, d)
}

fn bench_sizes(c: &mut Criterion) {
    for (t_len, dx, du) in TASK_SIZES {
        let tag = size_tag(t_len, dx, du);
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
