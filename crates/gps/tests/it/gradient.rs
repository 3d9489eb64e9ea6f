//! The analytic gradient against central finite differences, block by block.

use gps::Mlp;

use crate::common::{random_mat, random_net, random_spd};

/// The largest relative error `‖g − g_fd‖∞ / ‖g_fd‖∞` over the parameter blocks (each layer's
/// weight and bias), with the per-block errors.
fn gradient_errors(net: &Mlp, weight_decay: f64) -> Vec<(String, f64)> {
    let (b, d_in, d_out) = (7, net.input_dim(), net.output_dim());
    let x = random_mat(b, d_in, 11);
    let u = random_mat(b, d_out, 12);
    let prc = random_spd(b, d_out, 13);
    let (_, grad) = net
        .loss_and_gradient(x.as_ref(), u.as_ref(), &prc, weight_decay)
        .expect("gradient");
    let h = 1e-6;
    let mut fd = vec![0.0; grad.len()];
    for k in 0..grad.len() {
        let mut plus = net.clone();
        plus.params_mut()[k] += h;
        let mut minus = net.clone();
        minus.params_mut()[k] -= h;
        let lp = plus
            .loss(x.as_ref(), u.as_ref(), &prc, weight_decay)
            .expect("loss");
        let lm = minus
            .loss(x.as_ref(), u.as_ref(), &prc, weight_decay)
            .expect("loss");
        fd[k] = (lp - lm) / (2.0 * h);
    }
    let mut out = Vec::new();
    let mut start = 0;
    for l in 0..net.num_layers() {
        let (n_in, n_out) = (net.sizes()[l], net.sizes()[l + 1]);
        for (name, len) in [("weight", n_in * n_out), ("bias", n_out)] {
            let range = start..start + len;
            let diff = range
                .clone()
                .map(|k| (grad[k] - fd[k]).abs())
                .fold(0.0, f64::max);
            let scale = range.clone().map(|k| fd[k].abs()).fold(0.0, f64::max);
            assert!(
                scale > 1e-3,
                "layer {l} {name}: finite differences vanish ({scale:e})"
            );
            out.push((format!("layer {l} {name}"), diff / scale));
            start += len;
        }
    }
    assert_eq!(start, grad.len());
    out
}

#[test]
fn gradient_matches_central_differences_for_every_parameter_block() {
    let net = random_net(&[3, 6, 5, 2], 1);
    let errors = gradient_errors(&net, 0.1);
    assert_eq!(errors.len(), 6);
    for (block, err) in &errors {
        eprintln!("{block}: relative error {err:.2e}");
        assert!(*err < 1e-6, "{block}: relative error {err:e}");
    }
}

#[test]
fn gradient_matches_with_a_single_hidden_layer_and_three_outputs() {
    let net = random_net(&[4, 9, 3], 2);
    for (block, err) in gradient_errors(&net, 0.01) {
        assert!(err < 1e-6, "{block}: relative error {err:e}");
    }
}

#[test]
fn weight_decay_adds_lambda_theta_to_every_parameter_including_biases() {
    let net = random_net(&[2, 3, 2], 3);
    let x = random_mat(4, 2, 1);
    let u = random_mat(4, 2, 2);
    let prc = random_spd(4, 2, 3);
    let (l0, g0) = net
        .loss_and_gradient(x.as_ref(), u.as_ref(), &prc, 0.0)
        .expect("grad");
    let (l1, g1) = net
        .loss_and_gradient(x.as_ref(), u.as_ref(), &prc, 0.25)
        .expect("grad");
    let half_sq: f64 = net.params().iter().map(|t| 0.5 * t * t).sum();
    assert!((l1 - l0 - 0.25 * half_sq).abs() < 1e-12);
    for ((a, b), t) in g0.iter().zip(&g1).zip(net.params()) {
        assert!((b - a - 0.25 * t).abs() < 1e-14);
    }
}
