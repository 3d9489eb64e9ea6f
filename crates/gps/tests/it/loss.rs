//! The loss and the forward pass against plain loops.

use faer::Mat;
use gps::Mlp;

use crate::common::{random_mat, random_net, random_spd};

/// The network's output for one observation, by loops over the flat parameters.
fn forward_by_loops(net: &Mlp, obs: &[f64]) -> Vec<f64> {
    let mut a = obs.to_vec();
    let mut off = 0;
    let p = net.params();
    for l in 0..net.num_layers() {
        let (n_in, n_out) = (net.sizes()[l], net.sizes()[l + 1]);
        let mut z = vec![0.0; n_out];
        for i in 0..n_out {
            let mut s = p[off + n_in * n_out + i]; // the bias
            for j in 0..n_in {
                s += p[off + j * n_out + i] * a[j]; // W is column-major
            }
            z[i] = if l + 1 < net.num_layers() {
                s.max(0.0)
            } else {
                s
            };
        }
        off += n_in * n_out + n_out;
        a = z;
    }
    a
}

#[test]
fn forward_pass_equals_plain_loops() {
    let net = random_net(&[3, 5, 4, 2], 4);
    let x = random_mat(9, 3, 5);
    let out = net.forward(x.as_ref()).expect("forward");
    let mut some_relu_off = false;
    for b in 0..9 {
        let row: Vec<f64> = (0..3).map(|j| x[(b, j)]).collect();
        let want = forward_by_loops(&net, &row);
        for i in 0..2 {
            assert!((out[(b, i)] - want[i]).abs() < 1e-12 * (1.0 + want[i].abs()));
        }
        // Some hidden unit is cut by its ReLU (the test exercises the nonlinearity).
        let w0 = net.weight(0).expect("layer 0");
        let b0 = net.bias(0).expect("layer 0");
        some_relu_off |=
            (0..5).any(|i| b0[i] + (0..3).map(|j| w0[(i, j)] * row[j]).sum::<f64>() < 0.0);
    }
    assert!(some_relu_off);
}

#[test]
fn loss_equals_the_reference_formula_by_loops() {
    let net = random_net(&[3, 5, 4, 2], 6);
    let (b, wd) = (8, 0.005);
    let x = random_mat(b, 3, 7);
    let u = random_mat(b, 2, 8);
    let prc = random_spd(b, 2, 9);
    // Σ_b (u − û)ᵀ P (u − û) / (2B) + wd Σ ½ θ².
    let mut data = 0.0;
    for s in 0..b {
        let row: Vec<f64> = (0..3).map(|j| x[(s, j)]).collect();
        let uh = forward_by_loops(&net, &row);
        for i in 0..2 {
            for k in 0..2 {
                data += (u[(s, i)] - uh[i]) * prc[s][(i, k)] * (u[(s, k)] - uh[k]);
            }
        }
    }
    let decay: f64 = net.params().iter().map(|t| 0.5 * t * t).sum();
    let want = data / (2.0 * b as f64) + wd * decay;
    let got = net.loss(x.as_ref(), u.as_ref(), &prc, wd).expect("loss");
    assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
    let (with_grad, _) = net
        .loss_and_gradient(x.as_ref(), u.as_ref(), &prc, wd)
        .expect("gradient");
    assert_eq!(with_grad.to_bits(), got.to_bits());
}

#[test]
fn seeded_initialisation_has_the_reference_statistics() {
    let net = Mlp::new(&[40, 100, 100, 7], 3).expect("net");
    let mut weights = Vec::new();
    for l in 0..net.num_layers() {
        let w = net.weight(l).expect("layer");
        for j in 0..w.ncols() {
            weights.extend(w.col(j).iter().copied());
        }
        assert!(net.bias(l).expect("layer").iter().all(|&b| b == 0.0));
    }
    let n = weights.len() as f64;
    let mean = weights.iter().sum::<f64>() / n;
    let std = (weights.iter().map(|w| (w - mean) * (w - mean)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 2e-4, "mean {mean}");
    assert!((std - 0.01).abs() < 2e-4, "std {std}");
    assert!(net.weight(3).is_none() && net.bias(3).is_none());
    assert_eq!(net, Mlp::new(&[40, 100, 100, 7], 3).expect("net"));
    assert_ne!(net, Mlp::new(&[40, 100, 100, 7], 4).expect("net"));
    let _: Mat<f64> = net.forward(Mat::zeros(1, 40).as_ref()).expect("forward");
}
