//! The JSON round trip and the typed errors of bad input.

use faer::{mat, Mat};
use gps::{train, Adam, GpsError, Mlp, NetworkPolicy, TrainConfig, TrainData};

use crate::common::{bits, random_mat};
use crate::training::Problem;

fn trained() -> NetworkPolicy {
    let p = Problem::new();
    let mut policy = NetworkPolicy::new(Mlp::new(&[2, 12, 7, 2], 5).expect("net"));
    let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
    let cfg = TrainConfig {
        iterations: 50,
        ..TrainConfig::default()
    };
    train(&mut policy, &mut adam, &p.data(), &cfg).expect("train");
    policy
}

#[test]
fn json_round_trip_is_bit_exact() {
    let policy = trained();
    let text = policy.to_json().expect("json");
    let back = NetworkPolicy::from_json(&text).expect("load");
    assert_eq!(bits(back.net().params()), bits(policy.net().params()));
    assert_eq!(back.net().sizes(), policy.net().sizes());
    let (w0, w1) = (policy.whitening(), back.whitening());
    assert_eq!(
        bits(w0.scale().expect("fitted")),
        bits(w1.scale().expect("fitted"))
    );
    assert_eq!(
        bits(w0.bias().expect("fitted")),
        bits(w1.bias().expect("fitted"))
    );
    assert_eq!(back.to_json().expect("json"), text);
    let obs = random_mat(5, 2, 3);
    let (a, b) = (
        policy.act(obs.as_ref()).expect("act"),
        back.act(obs.as_ref()).expect("act"),
    );
    for j in 0..2 {
        for i in 0..5 {
            assert_eq!(a[(i, j)].to_bits(), b[(i, j)].to_bits());
        }
    }
    // An unfitted whitening round-trips too.
    let fresh = NetworkPolicy::new(Mlp::new(&[3, 4, 1], 2).expect("net"));
    let back = NetworkPolicy::from_json(&fresh.to_json().expect("json")).expect("load");
    assert_eq!(back, fresh);
    assert!(!back.whitening().is_fitted());
}

#[test]
fn malformed_json_gives_typed_errors() {
    let text = trained().to_json().expect("json");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("value");
    // A weight row too short.
    let mut short = v.clone();
    short["layers"][1]["weight"][0]
        .as_array_mut()
        .expect("row")
        .pop();
    assert!(matches!(
        NetworkPolicy::from_json(&short.to_string()),
        Err(GpsError::Shape { .. })
    ));
    // A whitening of the wrong width.
    let mut wide = v.clone();
    wide["whitening"]["fitted"]["scale"]
        .as_array_mut()
        .expect("scale")
        .push(1.0.into());
    wide["whitening"]["fitted"]["bias"]
        .as_array_mut()
        .expect("bias")
        .push(0.0.into());
    assert!(matches!(
        NetworkPolicy::from_json(&wide.to_string()),
        Err(GpsError::Shape { .. })
    ));
    // A zero whitening scale.
    v["whitening"]["fitted"]["scale"][0] = 0.0.into();
    assert!(matches!(
        NetworkPolicy::from_json(&v.to_string()),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        NetworkPolicy::from_json("{\"sizes\": [2]"),
        Err(GpsError::Json(_))
    ));
    assert!(matches!(
        NetworkPolicy::from_json("[]"),
        Err(GpsError::Json(_))
    ));
}

#[test]
fn bad_input_gives_typed_errors_and_leaves_the_policy_unchanged() {
    let p = Problem::new();
    let mut policy = NetworkPolicy::new(Mlp::new(&[2, 4, 2], 0).expect("net"));
    let mut adam = Adam::new(policy.net().params().len(), 1e-3).expect("adam");
    let before = (policy.clone(), adam.clone());
    let cfg = TrainConfig {
        iterations: 3,
        ..TrainConfig::default()
    };
    let nt = p.obs.nrows();

    let narrow = Mat::<f64>::zeros(nt, 3);
    let data = TrainData {
        obs: narrow.as_ref(),
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::Shape { .. })
    ));

    let mut nan = p.obs.clone();
    nan[(4, 1)] = f64::NAN;
    let data = TrainData {
        obs: nan.as_ref(),
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::NonFinite { .. })
    ));

    let mut inf = p.target.clone();
    inf[(0, 0)] = f64::INFINITY;
    let data = TrainData {
        target_mu: inf.as_ref(),
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::NonFinite { .. })
    ));

    let mut indefinite = p.prc.clone();
    indefinite[17] = mat![[1.0, 2.0], [2.0, 1.0]];
    let data = TrainData {
        target_prc: &indefinite,
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::NotPositiveDefinite { index: 17 })
    ));
    let mut asymmetric = p.prc.clone();
    asymmetric[3] = mat![[2.0, 0.5], [0.0, 2.0]];
    let data = TrainData {
        target_prc: &asymmetric,
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::NotPositiveDefinite { index: 3 })
    ));

    let few = vec![1.0; nt - 1];
    let data = TrainData {
        weights: &few,
        ..p.data()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &data, &cfg),
        Err(GpsError::Shape { .. })
    ));

    let big = TrainConfig {
        batch_size: nt + 1,
        ..cfg.clone()
    };
    assert!(matches!(
        train(&mut policy, &mut adam, &p.data(), &big),
        Err(GpsError::Invalid(_))
    ));

    let mut wrong_adam = Adam::new(3, 1e-3).expect("adam");
    assert!(matches!(
        train(&mut policy, &mut wrong_adam, &p.data(), &cfg),
        Err(GpsError::Shape { .. })
    ));
    let mut bad_lr = adam.clone();
    bad_lr.lr = -1.0;
    assert!(matches!(
        train(&mut policy, &mut bad_lr, &p.data(), &cfg),
        Err(GpsError::Invalid(_))
    ));
    assert_eq!(
        (policy.clone(), adam.clone()),
        before,
        "a failed update changes nothing"
    );
    assert!(!policy.whitening().is_fitted());

    // The network itself.
    assert!(matches!(Mlp::new(&[2], 0), Err(GpsError::Invalid(_))));
    assert!(matches!(Mlp::new(&[2, 0, 1], 0), Err(GpsError::Invalid(_))));
    assert!(matches!(
        Mlp::new(&[usize::MAX, 2], 0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        Mlp::new(&[1 << 20, 1 << 20], 0),
        Err(GpsError::Invalid(_))
    ));
    assert!(matches!(
        Mlp::from_params(&[2, 1], vec![0.0; 2]),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        Mlp::from_params(&[1, 1], vec![0.0, f64::NAN]),
        Err(GpsError::NonFinite { .. })
    ));
    let net = Mlp::new(&[2, 3, 1], 0).expect("net");
    assert!(matches!(
        net.forward(Mat::zeros(4, 3).as_ref()),
        Err(GpsError::Shape { .. })
    ));
    assert!(matches!(
        net.forward(Mat::zeros(0, 2).as_ref()),
        Err(GpsError::Invalid(_))
    ));
    let x = Mat::<f64>::zeros(2, 2);
    let u = Mat::<f64>::zeros(2, 1);
    let one = vec![Mat::<f64>::identity(1, 1)];
    assert!(matches!(
        net.loss(x.as_ref(), u.as_ref(), &one, 0.0),
        Err(GpsError::Shape { .. })
    ));
    let two = vec![Mat::<f64>::identity(1, 1); 2];
    assert!(matches!(
        net.loss(x.as_ref(), u.as_ref(), &two, -1.0),
        Err(GpsError::Invalid(_))
    ));
    let wide = vec![Mat::<f64>::identity(2, 2); 2];
    assert!(matches!(
        net.loss(x.as_ref(), u.as_ref(), &wide, 0.0),
        Err(GpsError::Shape { .. })
    ));

    // A diverged network cannot be saved as JSON (it would write nulls).
    let mut broken = NetworkPolicy::new(net);
    broken.net_mut().params_mut()[0] = f64::NAN;
    assert!(matches!(broken.to_json(), Err(GpsError::NonFinite { .. })));
}
