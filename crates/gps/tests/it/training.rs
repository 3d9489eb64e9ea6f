//! Training drives the loss down on a fixed regression problem; determinism.

use faer::{mat, Mat};
use gps::{train, Adam, Mlp, NetworkPolicy, TrainConfig, TrainData};

use crate::common::bits;

/// A fixed problem: 2-D observations on a grid, targets a linear map plus a ReLU.
pub struct Problem {
    pub obs: Mat<f64>,
    pub target: Mat<f64>,
    pub prc: Vec<Mat<f64>>,
    pub weights: Vec<f64>,
}

impl Problem {
    pub fn new() -> Self {
        let side = 15;
        let nt = side * side;
        // Observations off-centre and unequally scaled, so that the whitening matters.
        let obs = Mat::from_fn(nt, 2, |i, j| {
            let g = if j == 0 { i % side } else { i / side } as f64 / (side - 1) as f64;
            if j == 0 {
                3.0 + 4.0 * g
            } else {
                -0.5 + 0.2 * g
            }
        });
        let target = Mat::from_fn(nt, 2, |i, k| {
            let a = (obs[(i, 0)] - 5.0) / 2.0; // in [-1, 1]
            let b = (obs[(i, 1)] + 0.4) / 0.1; // in [-1, 1]
            if k == 0 {
                0.8 * a - 0.5 * b
            } else {
                0.3 * a + 0.6 * b + 1.5 * (a + b).max(0.0)
            }
        });
        let prc = (0..nt).map(|_| mat![[1.0, 0.2], [0.2, 2.0]]).collect();
        let weights = (0..nt).map(|i| 1.0 + (i % 3) as f64 * 0.25).collect();
        Self {
            obs,
            target,
            prc,
            weights,
        }
    }

    pub fn data(&self) -> TrainData<'_> {
        TrainData {
            obs: self.obs.as_ref(),
            target_mu: self.target.as_ref(),
            target_prc: &self.prc,
            weights: &self.weights,
        }
    }
}

fn config() -> TrainConfig {
    TrainConfig {
        iterations: 1500,
        batch_size: 25,
        weight_decay: 1e-4,
        seed: 3,
    }
}

/// The loss on every sample (whitened as the policy whitens, unit weights).
fn full_loss(p: &Problem, net: &Mlp, policy: &NetworkPolicy, wd: f64) -> f64 {
    let x = policy.whitening().apply(p.obs.as_ref()).expect("whiten");
    net.loss(x.as_ref(), p.target.as_ref(), &p.prc, wd)
        .expect("loss")
}

#[test]
fn training_drives_the_loss_below_a_tenth_of_the_initial_loss() {
    let p = Problem::new();
    let net = Mlp::new(&[2, 32, 32, 2], 0).expect("net");
    let mut policy = NetworkPolicy::new(net.clone());
    let mut adam = Adam::new(net.params().len(), 3e-3).expect("adam");
    let cfg = config();
    let report = train(&mut policy, &mut adam, &p.data(), &cfg).expect("train");
    assert_eq!(report.losses.len(), cfg.iterations);
    assert_eq!(adam.steps(), cfg.iterations as u64);
    let before = full_loss(&p, &net, &policy, cfg.weight_decay);
    let after = full_loss(&p, policy.net(), &policy, cfg.weight_decay);
    eprintln!(
        "full-data loss {before:.4e} -> {after:.4e} (ratio {:.3e})",
        after / before
    );
    assert!(after < 0.1 * before, "loss {before} -> {after}");
}

#[test]
fn the_same_seed_gives_bit_identical_weights_and_another_seed_does_not() {
    let p = Problem::new();
    let run = |shuffle_seed: u64| {
        let mut policy = NetworkPolicy::new(Mlp::new(&[2, 16, 16, 2], 9).expect("net"));
        let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
        let cfg = TrainConfig {
            iterations: 200,
            seed: shuffle_seed,
            ..config()
        };
        let report = train(&mut policy, &mut adam, &p.data(), &cfg).expect("train");
        (policy, adam, report)
    };
    let (a, adam_a, ra) = run(1);
    let (b, adam_b, rb) = run(1);
    assert_eq!(bits(a.net().params()), bits(b.net().params()));
    assert_eq!(bits(&ra.losses), bits(&rb.losses));
    assert_eq!(adam_a, adam_b);
    let (c, _, _) = run(2);
    assert_ne!(bits(a.net().params()), bits(c.net().params()));
}

#[test]
fn training_gives_the_same_bits_at_every_simd_level() {
    let p = Problem::new();
    let run = || {
        let mut policy = NetworkPolicy::new(Mlp::new(&[2, 32, 32, 2], 2).expect("net"));
        let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
        let cfg = TrainConfig {
            iterations: 100,
            ..config()
        };
        train(&mut policy, &mut adam, &p.data(), &cfg).expect("train");
        bits(policy.net().params())
    };
    let native = run();
    let scalar = dense::with_level(dense::Level::Scalar, run);
    assert_eq!(native, scalar);
}
