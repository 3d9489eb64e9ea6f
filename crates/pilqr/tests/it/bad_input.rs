//! Bad input to the PILQR update and the drivers: typed errors, never a panic or a NaN policy.

use faer::{Col, Mat};
use lingauss::{LinGaussDynamics, LinGaussPolicy, QuadraticCost, TrajectorySamples};
use pilqr::{pilqr_update, PilqrError, PilqrInput, PilqrParams};

const T: usize = 4;
const DX: usize = 2;
const DU: usize = 1;

fn policy() -> LinGaussPolicy {
    LinGaussPolicy::new(
        vec![Mat::zeros(DU, DX); T],
        vec![Col::zeros(DU); T],
        vec![Mat::identity(DU, DU); T],
    )
    .unwrap()
}

fn dynamics() -> LinGaussDynamics {
    LinGaussDynamics::new(
        vec![
            Mat::from_fn(DX, DX + DU, |i, j| if i == j {
                1.0
            } else if j == DX {
                0.1
            } else {
                0.0
            });
            T
        ],
        vec![Col::zeros(DX); T],
        vec![Mat::<f64>::identity(DX, DX) * faer::Scale(1e-3); T],
        Col::zeros(DX),
        Mat::<f64>::identity(DX, DX) * faer::Scale(1e-3),
    )
    .unwrap()
}

fn cost() -> QuadraticCost {
    let n = DX + DU;
    QuadraticCost::new(
        vec![0.0; T],
        vec![Col::from_fn(n, |i| 0.1 * i as f64); T],
        vec![Mat::identity(n, n); T],
    )
    .unwrap()
}

fn samples(n: usize, t_len: usize) -> TrajectorySamples {
    let m = |r, c, s: f64| Mat::from_fn(r, c, |i, j| s * ((i * 7 + j * 3) as f64).sin());
    TrajectorySamples::new(
        (0..n)
            .map(|k| m(t_len, DX, 0.3 + k as f64 * 0.01))
            .collect(),
        (0..n)
            .map(|k| m(t_len, DU, 0.2 + k as f64 * 0.02))
            .collect(),
        Some(
            (0..n)
                .map(|k| m(t_len, DU, 1.0 + k as f64 * 0.03))
                .collect(),
        ),
        None,
    )
    .unwrap()
}

fn run(s: &TrajectorySamples, cs: &Mat<f64>) -> Result<LinGaussPolicy, PilqrError> {
    let (p, d, c) = (policy(), dynamics(), cost());
    let eta = vec![1.0; T];
    let eps = vec![0.2; T];
    let input = PilqrInput {
        samples: s,
        costs: cs.as_ref(),
        prev: &p,
        dynamics: &d,
        cost_model: &c,
        eta: &eta,
        epsilon: &eps,
    };
    pilqr_update(&input, &PilqrParams::default(), &mut None).map(|u| u.policy)
}

fn finite(p: &LinGaussPolicy) -> bool {
    (0..p.horizon()).all(|t| {
        [p.gain(t), p.covar(t), p.chol(t), p.precision(t)]
            .iter()
            .all(|m| m.col_iter().all(|c| c.iter().all(|v| v.is_finite())))
            && p.offset(t).iter().all(|v| v.is_finite())
    })
}

#[test]
fn samples_of_the_wrong_shape_are_input_errors() {
    let s = samples(6, T + 1);
    let cs = Mat::from_fn(6, T + 1, |i, t| (i + t) as f64);
    assert!(matches!(run(&s, &cs), Err(PilqrError::Input(_))));
    let s = samples(6, T);
    let cs = Mat::from_fn(5, T, |i, t| (i + t) as f64);
    assert!(matches!(run(&s, &cs), Err(PilqrError::Input(_))));
}

#[test]
fn nan_costs_are_input_errors() {
    let s = samples(6, T);
    let mut cs = Mat::from_fn(6, T, |i, t| (i + t) as f64);
    cs[(2, 1)] = f64::NAN;
    assert!(matches!(run(&s, &cs), Err(PilqrError::Input(_))));
}

#[test]
fn a_single_sample_is_a_typed_error() {
    let s = samples(1, T);
    let cs = Mat::from_fn(1, T, |_, t| t as f64);
    let e = run(&s, &cs).unwrap_err();
    assert!(
        matches!(e, PilqrError::Pi2(pi2::Pi2Error::TooFewSamples { n: 1 })),
        "{e}"
    );
}

#[test]
fn all_equal_costs_give_a_finite_policy() {
    // No sample is better than another: uniform PI² weights, the LQR step still applies.
    let s = samples(6, T);
    let cs = Mat::from_fn(6, T, |_, _| 3.0);
    let p = run(&s, &cs).unwrap();
    assert!(finite(&p));
}
