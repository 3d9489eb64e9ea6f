//! Why the GMM prior matters when samples are few.
//!
//! A synthetic time-varying linear-Gaussian system (dX = 6, dU = 2, T = 20) is sampled with a
//! noisy linear controller: 20 trajectories at iteration 0 train the prior, then only 5 new
//! trajectories per iteration are fitted. For every step we compare, against the true `[A_t B_t]`,
//!
//! * plain regression on the 5 samples (with `Regularization::Diagonal`, since the reference's
//!   rank-one regulariser makes N ≤ dX+dU singular), and
//! * the NIW posterior with the GMM prior (the reference's setting),
//!
//! by `‖Fm − [A B]‖_F` and by the one-step prediction error on held-out transitions; the true
//! model's prediction error is the noise floor. Run with
//! `cargo run --release -p dynfit --example prior_demo`.

#![allow(non_snake_case)]

use dynfit::{
    fit_lr, fit_with_prior, ClusterInit, DynamicsPriorGmm, FitParams, GmmPriorParams,
    Regularization,
};
use faer::{Col, Mat};
use lingauss::{LinGaussDynamics, TrajectorySamples};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const DX: usize = 6;
const DU: usize = 2;
const T: usize = 20;

struct World {
    A: Vec<Mat<f64>>,
    B: Vec<Mat<f64>>,
    c: Vec<Col<f64>>,
    noise: f64,
}

fn randn(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

impl World {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let A = (0..T)
            .map(|_| {
                Mat::from_fn(DX, DX, |i, j| {
                    f64::from(u8::from(i == j)) + 0.05 * randn(rng)
                })
            })
            .collect();
        let B = (0..T)
            .map(|_| Mat::from_fn(DX, DU, |_, _| 0.2 * randn(rng)))
            .collect();
        let c = (0..T)
            .map(|_| Col::from_fn(DX, |_| 0.02 * randn(rng)))
            .collect();
        Self {
            A,
            B,
            c,
            noise: 0.03,
        }
    }

    /// `n` rollouts of `u = K x + k + 0.3 ε` from `x0 ~ N(x0_mean, 0.05² I)`.
    fn rollout(
        &self,
        rng: &mut ChaCha8Rng,
        K: &[Mat<f64>],
        k: &[Col<f64>],
        n: usize,
    ) -> TrajectorySamples {
        let (mut X, mut U) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let mut x = Mat::<f64>::zeros(T, DX);
            let mut u = Mat::<f64>::zeros(T, DU);
            for j in 0..DX {
                x[(0, j)] = 0.5 + 0.05 * randn(rng);
            }
            for t in 0..T {
                for i in 0..DU {
                    let fb: f64 = (0..DX).map(|j| K[t][(i, j)] * x[(t, j)]).sum();
                    u[(t, i)] = fb + k[t][i] + 0.3 * randn(rng);
                }
                if t + 1 < T {
                    for i in 0..DX {
                        let mut v = self.c[t][i] + self.noise * randn(rng);
                        v += (0..DX).map(|j| self.A[t][(i, j)] * x[(t, j)]).sum::<f64>();
                        v += (0..DU).map(|j| self.B[t][(i, j)] * u[(t, j)]).sum::<f64>();
                        x[(t + 1, i)] = v;
                    }
                }
            }
            X.push(x);
            U.push(u);
        }
        TrajectorySamples::new(X, U, None, None).expect("valid samples")
    }
}

/// `‖Fm_t − [A_t B_t]‖_F`.
fn model_error(w: &World, d: &LinGaussDynamics, t: usize) -> f64 {
    let mut e = 0.0;
    for i in 0..DX {
        for j in 0..DX + DU {
            let truth = if j < DX {
                w.A[t][(i, j)]
            } else {
                w.B[t][(i, j - DX)]
            };
            e += (d.fm(t)[(i, j)] - truth).powi(2);
        }
    }
    e.sqrt()
}

/// Mean squared one-step prediction error `‖x_{t+1} − (F y + f)‖²` on held-out samples.
fn prediction_error(
    s: &TrajectorySamples,
    t: usize,
    F: impl Fn(usize, usize) -> f64,
    f: impl Fn(usize) -> f64,
) -> f64 {
    let mut e = 0.0;
    for n in 0..s.len() {
        for i in 0..DX {
            let mut p = f(i);
            for j in 0..DX {
                p += F(i, j) * s.x(n)[(t, j)];
            }
            for j in 0..DU {
                p += F(i, DX + j) * s.u(n)[(t, j)];
            }
            e += (s.x(n)[(t + 1, i)] - p).powi(2);
        }
    }
    e / s.len() as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(2017);
    let world = World::new(&mut rng);
    let mut K: Vec<Mat<f64>> = (0..T)
        .map(|_| Mat::from_fn(DU, DX, |_, _| 0.1 * randn(&mut rng)))
        .collect();
    let mut k: Vec<Col<f64>> = (0..T)
        .map(|_| Col::from_fn(DU, |_| 0.1 * randn(&mut rng)))
        .collect();

    let mut prior = DynamicsPriorGmm::new(GmmPriorParams::default())?;
    let ridge = FitParams {
        regularization_kind: Regularization::Diagonal,
        ..FitParams::default()
    };
    let reference = FitParams::default();

    println!(
        "dynfit prior demo: dX = {DX}, dU = {DU}, T = {T}; true dynamics noise std {}",
        world.noise
    );
    println!(
        "iteration 0 trains the GMM prior on 20 trajectories; later iterations fit 5 new ones."
    );
    println!("'ridge' = plain regression with Regularization::Diagonal (the reference's rank-one");
    println!("regulariser is singular for N = 5 ≤ dX+dU = 8); 'prior' = NIW posterior with the GMM prior.\n");

    for iter in 0..5 {
        let n = if iter == 0 { 20 } else { 5 };
        let samples = world.rollout(&mut rng, &K, &k, n);
        let heldout = world.rollout(&mut rng, &K, &k, 200);
        let info = prior.update(&samples, &ClusterInit::Seeded(iter as u64))?;
        let plain = fit_lr(&samples, &ridge)?;
        let post = fit_with_prior(&samples, &prior, &reference)?;

        let last = iter == 4;
        if last {
            println!("iteration {iter}, per time step (N = {n}):");
            println!(
                "{:>3}  {:>12} {:>12}   {:>12} {:>12} {:>12}",
                "t", "‖ΔF‖ ridge", "‖ΔF‖ prior", "pred ridge", "pred prior", "pred true"
            );
        }
        let (mut sf, mut sp, mut pf, mut pp, mut pt) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for t in 0..T - 1 {
            let ef = model_error(&world, &plain, t);
            let ep = model_error(&world, &post, t);
            let qf = prediction_error(&heldout, t, |i, j| plain.fm(t)[(i, j)], |i| plain.fv(t)[i]);
            let qp = prediction_error(&heldout, t, |i, j| post.fm(t)[(i, j)], |i| post.fv(t)[i]);
            let qt = prediction_error(
                &heldout,
                t,
                |i, j| {
                    if j < DX {
                        world.A[t][(i, j)]
                    } else {
                        world.B[t][(i, j - DX)]
                    }
                },
                |i| world.c[t][i],
            );
            if last {
                println!("{t:>3}  {ef:>12.4} {ep:>12.4}   {qf:>12.3e} {qp:>12.3e} {qt:>12.3e}");
            }
            sf += ef;
            sp += ep;
            pf += qf;
            pp += qp;
            pt += qt;
        }
        let m = (T - 1) as f64;
        println!(
            "iteration {iter}: N = {n:>2}, prior window {:>2} trajectories, K = {}, EM {} iterations ({:?}) | mean ‖ΔF‖: ridge {:.4}, prior {:.4} | mean prediction MSE: ridge {:.3e}, prior {:.3e}, true {:.3e}",
            prior.num_trajectories(),
            info.num_clusters,
            info.iterations,
            info.stop,
            sf / m,
            sp / m,
            pf / m,
            pp / m,
            pt / m
        );
        // Perturb the controller a little, as an optimiser would between iterations.
        for t in 0..T {
            for i in 0..DU {
                k[t][i] += 0.05 * randn(&mut rng);
                for j in 0..DX {
                    K[t][(i, j)] += 0.01 * randn(&mut rng);
                }
            }
        }
    }
    println!(
        "\nsummary: with 5 samples per fit the GMM prior keeps the model close to the true system,"
    );
    println!("while per-step regression alone cannot identify the 8 regressors from 5 points.");
    Ok(())
}
