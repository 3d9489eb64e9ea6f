//! Adam against a two-step trajectory computed by hand.

use faer::{mat, Mat};
use gps::{Adam, Mlp};

#[test]
fn two_adam_steps_follow_the_closed_form_trajectory() {
    // A linear 1 → 1 network û = w x + b, parameters [w, b].
    let mut net = Mlp::from_params(&[1, 1], vec![0.3, -0.2]).expect("net");
    let xs = [1.0, 2.0];
    let us = [1.0, -1.0];
    let ps = [2.0, 1.0];
    let wd = 0.1;
    let x = mat![[xs[0]], [xs[1]]];
    let u = mat![[us[0]], [us[1]]];
    let prc: Vec<Mat<f64>> = ps.iter().map(|&p| mat![[p]]).collect();

    // The gradient by hand: L = Σ p r² / (2B) + wd (w² + b²)/2, r = w x + b − u.
    let grad = |th: [f64; 2]| {
        let mut g = [wd * th[0], wd * th[1]];
        for k in 0..2 {
            let r = th[0] * xs[k] + th[1] - us[k];
            g[0] += ps[k] * r * xs[k] / 2.0;
            g[1] += ps[k] * r / 2.0;
        }
        g
    };
    // Adam written out (Kingma & Ba, Algorithm 1).
    let (lr, b1, b2, eps) = (0.05, 0.9, 0.999, 1e-8);
    let mut th = [0.3, -0.2];
    let mut m = [0.0; 2];
    let mut v = [0.0; 2];
    let mut expected = Vec::new();
    for t in 1..=2 {
        let g = grad(th);
        for i in 0..2 {
            m[i] = b1 * m[i] + (1.0 - b1) * g[i];
            v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
            let m_hat = m[i] / (1.0 - f64::powi(b1, t));
            let v_hat = v[i] / (1.0 - f64::powi(b2, t));
            th[i] -= lr * m_hat / (v_hat.sqrt() + eps);
        }
        expected.push(th);
    }
    // The first step of Adam moves every parameter by almost exactly lr.
    assert!((expected[0][0] - 0.3).abs() > 0.049);

    let mut adam = Adam::new(2, lr).expect("adam");
    for (t, want) in expected.iter().enumerate() {
        let (_, g) = net
            .loss_and_gradient(x.as_ref(), u.as_ref(), &prc, wd)
            .expect("gradient");
        let by_hand = grad([net.params()[0], net.params()[1]]);
        assert!((g[0] - by_hand[0]).abs() < 1e-14 && (g[1] - by_hand[1]).abs() < 1e-14);
        adam.step(net.params_mut(), &g).expect("step");
        assert_eq!(adam.steps(), t as u64 + 1);
        for i in 0..2 {
            let err = (net.params()[i] - want[i]).abs();
            assert!(
                err < 1e-12,
                "step {} parameter {i}: {} vs {}",
                t + 1,
                net.params()[i],
                want[i]
            );
        }
    }
    for i in 0..2 {
        assert!((adam.first_moment()[i] - m[i]).abs() < 1e-15);
        assert!((adam.second_moment()[i] - v[i]).abs() < 1e-15);
    }
}

#[test]
fn adam_rejects_mismatched_lengths_and_bad_settings() {
    let mut adam = Adam::new(3, 1e-3).expect("adam");
    let mut p = vec![0.0; 2];
    assert!(matches!(
        adam.step(&mut p, &[0.0, 0.0]),
        Err(gps::GpsError::Shape { .. })
    ));
    let mut p = vec![0.0; 3];
    assert!(matches!(
        adam.step(&mut p, &[0.0, f64::NAN, 0.0]),
        Err(gps::GpsError::NonFinite { .. })
    ));
    assert_eq!(adam.steps(), 0);
    assert!(matches!(Adam::new(3, 0.0), Err(gps::GpsError::Invalid(_))));
    assert!(matches!(
        Adam::new(3, f64::NAN),
        Err(gps::GpsError::Invalid(_))
    ));
}
