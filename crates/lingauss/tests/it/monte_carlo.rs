#![allow(non_snake_case)]
//! The forward pass against Monte-Carlo rollouts of the same policy and dynamics (fixed seed,
//! 20 000 rollouts, T = 4, dX = 3, dU = 2). Every mean entry must lie within 5 standard errors
//! `√(Σ_ii/N)` of the rollout average, every covariance entry within 5 standard errors
//! `√((Σ_ii Σ_jj + Σ_ij²)/N)` of the empirical covariance (Gaussian fourth moments).

use faer::{Col, Mat};
use lingauss::linalg::chol_upper;
use lingauss::{forward, LinGaussDynamics, LinGaussPolicy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn spd(rng: &mut ChaCha8Rng, n: usize, scale: f64, eps: f64) -> Mat<f64> {
    let a = Mat::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let mut s = &a * a.transpose();
    lingauss::linalg::symmetrize_in_place(s.as_mut());
    Mat::from_fn(n, n, |i, j| {
        scale * s[(i, j)] + if i == j { eps } else { 0.0 }
    })
}

fn problem(seed: u64, t_len: usize, dx: usize, du: usize) -> (LinGaussPolicy, LinGaussDynamics) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let K = (0..t_len)
        .map(|_| Mat::from_fn(du, dx, |_, _| rng.random_range(-0.5..0.5)))
        .collect();
    let k = (0..t_len)
        .map(|_| Col::from_fn(du, |_| rng.random_range(-1.0..1.0)))
        .collect();
    let S = (0..t_len).map(|_| spd(&mut rng, du, 0.3, 0.1)).collect();
    let Fm = (0..t_len)
        .map(|_| {
            Mat::from_fn(
                dx,
                dx + du,
                |i, j| if i == j { 0.9 } else { 0.0 } + rng.random_range(-0.3..0.3),
            )
        })
        .collect();
    let fv = (0..t_len)
        .map(|_| Col::from_fn(dx, |_| rng.random_range(-0.5..0.5)))
        .collect();
    let W = (0..t_len).map(|_| spd(&mut rng, dx, 0.05, 0.01)).collect();
    let x0mu = Col::from_fn(dx, |_| rng.random_range(-1.0..1.0));
    let x0sigma = spd(&mut rng, dx, 0.1, 0.01);
    (
        LinGaussPolicy::new(K, k, S).unwrap(),
        LinGaussDynamics::new(Fm, fv, W, x0mu, x0sigma).unwrap(),
    )
}

#[test]
#[allow(non_snake_case)]
fn forward_pass_matches_monte_carlo_rollouts() {
    let (t_len, dx, du, n_roll) = (4, 3, 2, 20_000);
    let (pol, dynamics) = problem(7, t_len, dx, du);
    let m = forward(&pol, &dynamics).unwrap();
    let nxu = dx + du;
    let chol0 = chol_upper("x0sigma", dynamics.x0sigma()).unwrap();
    let cholW: Vec<Mat<f64>> = (0..t_len)
        .map(|t| chol_upper("W", dynamics.dyn_covar(t)).unwrap())
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut sum = vec![Col::<f64>::zeros(nxu); t_len];
    let mut sum2 = vec![Mat::<f64>::zeros(nxu, nxu); t_len];
    let gauss =
        |n: usize, rng: &mut ChaCha8Rng| Col::from_fn(n, |_| rng.sample::<f64, _>(StandardNormal));
    for _ in 0..n_roll {
        let z = gauss(dx, &mut rng);
        let mut x = dynamics.x0mu() + chol0.transpose() * &z;
        for t in 0..t_len {
            let e = gauss(du, &mut rng);
            let u = pol.act(t, x.as_ref(), e.as_ref()).unwrap();
            let y = Col::from_fn(nxu, |i| if i < dx { x[i] } else { u[i - dx] });
            sum[t] += &y;
            sum2[t] += &y * y.transpose();
            let w = gauss(dx, &mut rng);
            x = dynamics.fm(t) * &y + dynamics.fv(t) + cholW[t].transpose() * &w;
        }
    }
    let nf = n_roll as f64;
    let mut worst: f64 = 0.0;
    for t in 0..t_len {
        let mean = Col::from_fn(nxu, |i| sum[t][i] / nf);
        let (mu, sig) = (m.mu(t), m.sigma(t));
        for i in 0..nxu {
            let se = (sig[(i, i)] / nf).sqrt();
            let z = (mean[i] - mu[i]).abs() / se;
            worst = worst.max(z);
            assert!(
                z < 5.0,
                "mean[{t}][{i}]: MC {} vs forward {} ({z:.2} standard errors)",
                mean[i],
                mu[i]
            );
            for j in 0..nxu {
                let cov = sum2[t][(i, j)] / nf - mean[i] * mean[j];
                let se = ((sig[(i, i)] * sig[(j, j)] + sig[(i, j)].powi(2)) / nf).sqrt();
                let z = (cov - sig[(i, j)]).abs() / se;
                worst = worst.max(z);
                assert!(
                    z < 5.0,
                    "sigma[{t}][{i},{j}]: MC {cov} vs forward {} ({z:.2} standard errors)",
                    sig[(i, j)]
                );
            }
        }
    }
    eprintln!("forward vs Monte Carlo: worst deviation {worst:.2} standard errors");
}
