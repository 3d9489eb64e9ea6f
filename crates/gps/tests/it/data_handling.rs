//! The whitening, the reference's batches and its weight normalisation.

use std::collections::BTreeSet;

use faer::Mat;
use gps::{
    normalize_weights, train, Adam, Batches, GpsError, Mlp, NetworkPolicy, TrainConfig, TrainData,
    Whitening,
};

use crate::common::{bits, random_mat};
use crate::training::Problem;

#[test]
fn whitening_is_fitted_from_the_first_batch_and_then_frozen() {
    // Columns: varying, constant (std 0 → the 1e-3 floor), varying.
    let first = Mat::from_fn(4, 3, |i, j| match j {
        0 => [1.0, 2.0, 3.0, 6.0][i],
        1 => 5.0,
        _ => [-1.0, 1.0, -1.0, 1.0][i],
    });
    let mut w = Whitening::new();
    assert!(!w.is_fitted());
    // Before the fit the whitening is the identity.
    assert_eq!(w.apply(first.as_ref()).expect("apply"), first);
    assert!(w.fit_once(first.as_ref()).expect("fit"));
    // By hand: mean 3, population variance (4 + 1 + 0 + 9)/4 = 3.5.
    let s0 = 1.0 / 3.5f64.sqrt();
    let want_scale = [s0, 1e3, 1.0];
    let want_bias = [-(3.0 * s0), -(5.0 * 1e3), 0.0];
    for j in 0..3 {
        let (s, b) = (w.scale().expect("scale")[j], w.bias().expect("bias")[j]);
        assert!(
            (s - want_scale[j]).abs() < 1e-12 * want_scale[j],
            "scale {j}: {s}"
        );
        assert!((b - want_bias[j]).abs() < 1e-9, "bias {j}: {b}");
    }
    let white = w.apply(first.as_ref()).expect("apply");
    for j in [0, 2] {
        let mean: f64 = white.col(j).iter().sum::<f64>() / 4.0;
        let var: f64 = white
            .col(j)
            .iter()
            .map(|v| (v - mean) * (v - mean))
            .sum::<f64>()
            / 4.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-12);
    }
    // A second batch, very different: nothing changes.
    let frozen = w.clone();
    let second = random_mat(10, 3, 4) * faer::Scale(100.0);
    assert!(!w.fit_once(second.as_ref()).expect("fit"));
    assert_eq!(w, frozen);

    // Its serde form round-trips and is checked on the way in.
    let text = serde_json::to_string(&w).expect("json");
    let back: Whitening = serde_json::from_str(&text).expect("load");
    assert_eq!(
        bits(back.scale().expect("scale")),
        bits(w.scale().expect("scale"))
    );
    let bad = r#"{"fitted": {"scale": [1.0, 2.0], "bias": [0.0]}}"#;
    assert!(serde_json::from_str::<Whitening>(bad).is_err());
    assert!(matches!(
        Whitening::from_parts(vec![1.0, -1.0], vec![0.0, 0.0]),
        Err(GpsError::Invalid(_))
    ));
}

#[test]
fn training_fits_the_whitening_once_and_keeps_it_in_later_updates() {
    let p = Problem::new();
    let mut policy = NetworkPolicy::new(Mlp::new(&[2, 8, 2], 1).expect("net"));
    let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
    let cfg = TrainConfig {
        iterations: 5,
        ..TrainConfig::default()
    };
    let first = train(&mut policy, &mut adam, &p.data(), &cfg).expect("train");
    assert!(first.fitted_whitening);
    let mut expected = Whitening::new();
    expected.fit_once(p.obs.as_ref()).expect("fit");
    assert_eq!(policy.whitening(), &expected);

    // A second update on shifted, rescaled observations leaves the whitening as it was.
    let moved = Mat::from_fn(p.obs.nrows(), 2, |i, j| 10.0 * p.obs[(i, j)] + 7.0);
    let data = TrainData {
        obs: moved.as_ref(),
        ..p.data()
    };
    let second = train(&mut policy, &mut adam, &data, &cfg).expect("train");
    assert!(!second.fitted_whitening);
    assert_eq!(policy.whitening(), &expected);
}

#[test]
fn batches_take_the_reference_indices_and_never_the_leftovers() {
    // NT = 7, B = 3: ⌊7/3⌋ = 2 batches per epoch, starts 0, 3, 0, 3, …; order[6] is never used.
    let b = Batches::shuffled(7, 3, 5).expect("batches");
    let order = b.order().to_vec();
    let mut sorted = order.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..7).collect::<Vec<_>>());
    assert_ne!(order, (0..7).collect::<Vec<_>>(), "the order is shuffled");
    assert_eq!(b.per_epoch(), 2);
    let mut touched = BTreeSet::new();
    for i in 0..20 {
        let start = (i * 3) % (2 * 3);
        assert_eq!(b.start(i), start);
        assert_eq!(b.batch(i), &order[start..start + 3]);
        touched.extend(b.batch(i).iter().copied());
    }
    assert_eq!(touched, order[..6].iter().copied().collect());
    assert!(!touched.contains(&order[6]));
    // The same seed, the same order.
    assert_eq!(Batches::shuffled(7, 3, 5).expect("batches"), b);
    assert!(matches!(
        Batches::shuffled(2, 3, 0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        Batches::shuffled(2, 0, 0),
        Err(GpsError::Invalid(_))
    ));
}

#[test]
fn training_never_reads_the_leftover_samples() {
    // 7 samples in batches of 3: changing the target of the leftover sample changes nothing;
    // changing a used one does.
    let (nt, bsz, seed) = (7, 3, 11);
    let obs = random_mat(nt, 2, 1);
    let target = random_mat(nt, 1, 2);
    let prc = vec![Mat::<f64>::identity(1, 1); nt];
    let weights = vec![1.0; nt];
    let order = Batches::shuffled(nt, bsz, seed)
        .expect("batches")
        .order()
        .to_vec();
    let run = |target: &Mat<f64>, prc: &[Mat<f64>]| {
        let mut policy = NetworkPolicy::new(Mlp::new(&[2, 4, 1], 0).expect("net"));
        let mut adam = Adam::new(policy.net().params().len(), 1e-2).expect("adam");
        let data = TrainData {
            obs: obs.as_ref(),
            target_mu: target.as_ref(),
            target_prc: prc,
            weights: &weights,
        };
        let cfg = TrainConfig {
            iterations: 10,
            batch_size: bsz,
            weight_decay: 0.005,
            seed,
        };
        train(&mut policy, &mut adam, &data, &cfg).expect("train");
        bits(policy.net().params())
    };
    let base = run(&target, &prc);
    let mut t2 = target.clone();
    t2[(order[6], 0)] += 100.0;
    let mut p2 = prc.clone();
    p2[order[6]] = Mat::<f64>::identity(1, 1) * faer::Scale(50.0);
    assert_eq!(run(&t2, &p2), base, "the leftover sample must not be used");
    let mut t3 = target.clone();
    t3[(order[5], 0)] += 1.0;
    assert_ne!(run(&t3, &prc), base, "a used sample must matter");
}

fn assert_close(got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-14, "{got:?} vs {want:?}");
    }
}

#[test]
fn weight_normalisation_matches_hand_computed_examples() {
    // Sum 30, NT 6: w·0.2 = [0, .2, .4, .6, .8, 4]; the median of those > 1e-2 is .6;
    // capped at 1.2 then divided by .6.
    let w = normalize_weights(&[0.0, 1.0, 2.0, 3.0, 4.0, 20.0]).expect("weights");
    assert_close(&w, &[0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0, 4.0 / 3.0, 2.0]);
    // An even count: [1, 1, 2, 4]·4/8 = [.5, .5, 1, 2]; median (.5 + 1)/2 = .75; cap 1.5.
    let w = normalize_weights(&[1.0, 1.0, 2.0, 4.0]).expect("weights");
    assert_close(&w, &[2.0 / 3.0, 2.0 / 3.0, 4.0 / 3.0, 2.0]);
    // A weight of 1e-3 after rescaling stays out of the median but is kept (scaled).
    let w = normalize_weights(&[0.003, 1.0, 1.0, 0.997]).expect("weights");
    // Σ = 3, ·4/3: [0.004, 4/3, 4/3, 0.997·4/3]; median of the last three is 4/3.
    assert_close(&w, &[0.003, 1.0, 1.0, 0.997]);
    assert!(matches!(
        normalize_weights(&[0.0, 0.0]),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        normalize_weights(&[1.0, -1.0, 2.0]),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        normalize_weights(&[1.0, f64::NAN]),
        Err(GpsError::NonFinite { .. })
    ));
    assert!(matches!(normalize_weights(&[]), Err(GpsError::Invalid(_))));
}

#[test]
fn training_folds_the_normalised_weights_into_the_precisions() {
    // Scaling every weight by a constant changes nothing (the normalisation removes it).
    let p = Problem::new();
    let run = |scale: f64| {
        let weights: Vec<f64> = p.weights.iter().map(|w| w * scale).collect();
        let data = TrainData {
            weights: &weights,
            ..p.data()
        };
        let mut policy = NetworkPolicy::new(Mlp::new(&[2, 8, 2], 4).expect("net"));
        let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
        let cfg = TrainConfig {
            iterations: 20,
            ..TrainConfig::default()
        };
        let report = train(&mut policy, &mut adam, &data, &cfg).expect("train");
        (report.weights, report.losses)
    };
    let (w1, l1) = run(1.0);
    let (w8, l8) = run(8.0);
    assert_close(&w1, &w8);
    for (a, b) in l1.iter().zip(&l8) {
        assert!((a - b).abs() < 1e-12 * a.abs());
    }
    assert_close(&w1, &normalize_weights(&p.weights).expect("weights"));
}
