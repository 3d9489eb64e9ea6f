//! Bad input gives a typed error naming the field and the place.

use cost::{
    eval_samples, evall1l2term, ramp_multiplier, CostAction, CostBilinear, CostConfig, CostError,
    CostFunction, CostState, CostSum, CostWaypoint, Loss, LossWorkspace, Ramp, Waypoint,
    WeightedCost,
};
use faer::{Col, Mat};
use lingauss::TrajectorySamples;

fn state(indices: Option<Vec<usize>>, dd: usize) -> CostState {
    CostState {
        indices,
        target: vec![0.0; dd],
        wp: vec![1.0; dd],
        ramp: Ramp::Linear,
        wp_final_multiplier: 1.0,
        loss: Loss::l1l2(0.1, 1.0, 1e-2),
    }
}

fn traj(t: usize, dx: usize, du: usize) -> (Mat<f64>, Mat<f64>) {
    (
        Mat::from_fn(t, dx, |i, j| 0.1 * (i + j) as f64),
        Mat::from_fn(t, du, |i, j| 0.2 * (i as f64 - j as f64)),
    )
}

#[test]
fn trajectory_shape_and_finiteness() {
    let c = state(None, 4);
    let (x, _) = traj(5, 4, 2);
    let (_, u_short) = traj(4, 4, 2);
    match c.eval(x.as_ref(), u_short.as_ref()) {
        Err(CostError::Shape { what, .. }) => assert_eq!(what, "u"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    let (mut x, u) = traj(5, 4, 2);
    x[(3, 1)] = f64::NAN;
    match c.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::NonFinite { what, row, col, .. }) => {
            assert_eq!((what.as_str(), row, col), ("x", 3, 1))
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
    let (x, u) = traj(0, 4, 2);
    assert!(matches!(
        c.eval(x.as_ref(), u.as_ref()),
        Err(CostError::Invalid { .. })
    ));
    // a state term whose dimension does not match x
    let (x, u) = traj(5, 3, 2);
    assert!(matches!(
        c.eval(x.as_ref(), u.as_ref()),
        Err(CostError::Shape { .. })
    ));
}

#[test]
fn index_out_of_range_and_bad_parameters() {
    let (x, u) = traj(5, 4, 2);
    let c = state(Some(vec![0, 7, 1]), 3);
    match c.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::IndexOutOfRange {
            what,
            position,
            index,
            bound,
        }) => {
            assert_eq!(
                (what.as_str(), position, index, bound),
                ("state.indices", 1, 7, 4)
            )
        }
        other => panic!("expected an index error, got {other:?}"),
    }
    let mut c = state(None, 4);
    c.wp[2] = -1.0;
    assert!(matches!(
        c.eval(x.as_ref(), u.as_ref()),
        Err(CostError::Invalid { .. })
    ));
    let mut c = state(None, 4);
    c.loss.alpha = 0.0;
    match c.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::Invalid { what, .. }) => assert_eq!(what, "state.loss.alpha"),
        other => panic!("expected an invalid alpha, got {other:?}"),
    }
    let mut c = state(None, 4);
    c.target[0] = f64::INFINITY;
    assert!(matches!(
        c.eval(x.as_ref(), u.as_ref()),
        Err(CostError::NonFinite { .. })
    ));
    let a = CostAction { wu: vec![1.0; 3] };
    assert!(matches!(
        a.eval(x.as_ref(), u.as_ref()),
        Err(CostError::Shape { .. })
    ));
    let b = CostBilinear {
        S: vec![vec![vec![0.0; 4]; 2]; 4],
        target: vec![0.0; 4],
    };
    match b.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::Shape { what, .. }) => assert_eq!(what, "bilinear.S"),
        other => panic!("expected a horizon mismatch, got {other:?}"),
    }
    let w = CostWaypoint {
        indices: Some(vec![0]),
        waypoints: vec![
            Waypoint {
                t: 3,
                target: vec![0.0],
            },
            Waypoint {
                t: 3,
                target: vec![1.0],
            },
        ],
        wp: vec![1.0],
        ramp: Ramp::Constant,
        wp_final_multiplier: 1.0,
        loss: Loss::default(),
    };
    match w.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::Invalid { what, .. }) => assert_eq!(what, "waypoint.waypoints[1].t"),
        other => panic!("expected non-increasing knots, got {other:?}"),
    }
    assert!(ramp_multiplier(Ramp::Linear, 0, 1.0).is_err());
    assert!(ramp_multiplier(Ramp::Linear, 3, f64::NAN).is_err());
}

#[test]
fn errors_inside_sums_and_batches_keep_their_place() {
    let (x, u) = traj(5, 4, 2);
    let sum = CostSum {
        terms: vec![
            WeightedCost {
                weight: 1.0,
                cost: CostConfig::Action(CostAction { wu: vec![1.0; 2] }),
            },
            WeightedCost {
                weight: 1.0,
                cost: CostConfig::State(state(Some(vec![9]), 1)),
            },
        ],
    };
    match sum.eval(x.as_ref(), u.as_ref()) {
        Err(CostError::Term { index: 1, source }) => {
            assert!(matches!(
                *source,
                CostError::IndexOutOfRange { index: 9, .. }
            ))
        }
        other => panic!("expected a term error, got {other:?}"),
    }
    assert!(sum.validate(4, 2).is_err());
    assert!(matches!(
        CostSum { terms: vec![] }.eval(x.as_ref(), u.as_ref()),
        Err(CostError::Invalid { .. })
    ));
    let s = TrajectorySamples::new(vec![x.clone(), x], vec![u.clone(), u], None, None).unwrap();
    let bad = CostAction { wu: vec![1.0] };
    match eval_samples(&bad, &s) {
        Err(CostError::Sample { n: 0, source }) => {
            assert!(matches!(*source, CostError::Shape { .. }))
        }
        other => panic!("expected a sample error, got {other:?}"),
    }
}

#[test]
fn loss_kernel_inputs_are_checked() {
    let wp = Mat::from_fn(3, 2, |_, _| 1.0);
    let d = Mat::from_fn(3, 2, |i, j| (i + j) as f64);
    let mut jd: Vec<Mat<f64>> = (0..3).map(|_| Mat::zeros(2, 4)).collect();
    jd[2] = Mat::zeros(2, 3);
    match evall1l2term(wp.as_ref(), d.as_ref(), &jd, None, 0.1, 1.0, 1e-2) {
        Err(CostError::Shape { what, .. }) => assert_eq!(what, "Jd[2]"),
        other => panic!("expected a Jd shape error, got {other:?}"),
    }
    let jd: Vec<Mat<f64>> = (0..3).map(|_| Mat::zeros(2, 4)).collect();
    let mut dn = d.clone();
    dn[(1, 1)] = f64::NAN;
    match evall1l2term(wp.as_ref(), dn.as_ref(), &jd, None, 0.1, 1.0, 1e-2) {
        Err(CostError::NonFinite { what, row, col, .. }) => {
            assert_eq!((what.as_str(), row, col), ("d", 1, 1))
        }
        other => panic!("expected a non-finite d, got {other:?}"),
    }
    let jdd: Vec<Vec<Mat<f64>>> = (0..3).map(|_| vec![Mat::zeros(4, 4)]).collect();
    match evall1l2term(wp.as_ref(), d.as_ref(), &jd, Some(&jdd), 0.1, 1.0, 1e-2) {
        Err(CostError::Shape { what, .. }) => assert_eq!(what, "Jdd[0]"),
        other => panic!("expected a Jdd length error, got {other:?}"),
    }
    assert!(evall1l2term(wp.as_ref(), d.as_ref(), &jd[..2], None, 0.1, 1.0, 1e-2).is_err());
    assert!(evall1l2term(wp.as_ref(), d.as_ref(), &jd, None, -0.1, 1.0, 1e-2).is_err());
    // the per-step kernel
    let mut lx = Col::zeros(4);
    let mut lxx = Mat::zeros(3, 3);
    let mut ws = LossWorkspace::new(2, 4);
    let r = Loss::default().eval_step(
        &[1.0, 1.0],
        &[0.0, 1.0],
        jd[0].as_ref(),
        None,
        lx.as_mut(),
        lxx.as_mut(),
        &mut ws,
    );
    assert!(matches!(r, Err(CostError::Shape { .. })));
    let mut lxx = Mat::zeros(4, 4);
    let r = Loss::default().eval_step(
        &[1.0],
        &[0.0, 1.0],
        jd[0].as_ref(),
        None,
        lx.as_mut(),
        lxx.as_mut(),
        &mut ws,
    );
    assert!(matches!(r, Err(CostError::Shape { .. })));
    let r = Loss::default().eval_step(
        &[1.0, 1.0],
        &[0.0, 1.0],
        jd[0].as_ref(),
        None,
        lx.as_mut(),
        lxx.as_mut(),
        &mut ws,
    );
    assert!(r.is_ok());
}
