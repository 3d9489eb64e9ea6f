//! `CostLinearWaypoints`: derivatives against central differences, the segment boundaries at
//! `ceil(T τ)`, and typed errors on bad segments.

use cost::{CostFunction, CostLinearWaypoints, Loss, WaypointSegment};
use faer::Mat;

#[test]
fn derivatives_match_finite_differences_and_segments_end_at_ceil() {
    let dx = 8;
    let term = CostLinearWaypoints::new(
        vec![
            WaypointSegment {
                end: 0.5,
                rows: vec![vec![(1, 1.0), (4, -1.0)]],
            },
            WaypointSegment {
                end: 1.0,
                rows: vec![vec![(3, 2.0), (6, -1.0)], vec![(7, 0.5)]],
            },
        ],
        Loss::l1l2(0.1, 1.0, 1e-5),
        dx,
    )
    .unwrap();
    let xs = Mat::from_fn(4, dx, |t, j| 0.3 - 0.1 * j as f64 + 0.01 * (t + j) as f64);
    let us = Mat::zeros(4, 2);
    let d = term.eval(xs.as_ref(), us.as_ref()).unwrap();
    let eps = 1e-6;
    for t in 0..4 {
        for j in 0..dx {
            let (mut p, mut m) = (xs.clone(), xs.clone());
            p[(t, j)] += eps;
            m[(t, j)] -= eps;
            let dp = term.eval(p.as_ref(), us.as_ref()).unwrap();
            let dm = term.eval(m.as_ref(), us.as_ref()).unwrap();
            let fd = (dp.l()[t] - dm.l()[t]) / (2.0 * eps);
            assert!(
                (fd - d.lx(t)[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                "lx t {t} j {j}: {fd} vs {}",
                d.lx(t)[j]
            );
            for i in 0..dx {
                let fd2 = (dp.lx(t)[i] - dm.lx(t)[i]) / (2.0 * eps);
                assert!(
                    (fd2 - d.lxx(t)[(i, j)]).abs() < 1e-5 * (1.0 + fd2.abs()),
                    "lxx t {t} ({i}, {j}): {fd2} vs {}",
                    d.lxx(t)[(i, j)]
                );
            }
        }
    }
    // With T = 4 and τ = 0.5 the first segment covers steps 0, 1 (entries 1, 4), the second
    // 2, 3 (entries 3, 6, 7); the action derivatives stay zero.
    assert_eq!((d.lx(1)[3], d.lx(2)[1]), (0.0, 0.0));
    assert!(d.lx(1)[1] != 0.0 && d.lx(2)[3] != 0.0 && d.lx(3)[7] != 0.0);
    assert!(d.lxx(2)[(3, 3)] > 0.0);
    assert!((0..4).all(|t| d.lu(t).iter().all(|&v| v == 0.0)));
}

#[test]
fn bad_segments_and_shapes_are_refused() {
    let seg = |end: f64, rows: Vec<Vec<(usize, f64)>>| WaypointSegment { end, rows };
    let loss = Loss::l1l2(0.1, 1.0, 1e-5);
    let ok = || vec![vec![(0, 1.0)]];
    assert!(CostLinearWaypoints::new(vec![seg(1.0, ok())], loss, 1).is_ok());
    assert!(CostLinearWaypoints::new(vec![], loss, 1).is_err());
    assert!(CostLinearWaypoints::new(vec![seg(0.5, ok())], loss, 1).is_err());
    assert!(CostLinearWaypoints::new(vec![seg(0.6, ok()), seg(0.5, ok())], loss, 1).is_err());
    assert!(CostLinearWaypoints::new(vec![seg(1.0, vec![])], loss, 1).is_err());
    assert!(CostLinearWaypoints::new(vec![seg(1.0, vec![vec![(1, 1.0)]])], loss, 1).is_err());
    assert!(CostLinearWaypoints::new(vec![seg(1.0, vec![vec![(0, f64::NAN)]])], loss, 1).is_err());
    let bad_loss = Loss::l1l2(0.1, 1.0, 0.0);
    assert!(CostLinearWaypoints::new(vec![seg(1.0, ok())], bad_loss, 1).is_err());
    let term = CostLinearWaypoints::new(vec![seg(1.0, ok())], loss, 2).unwrap();
    let err = term
        .eval(Mat::zeros(2, 3).as_ref(), Mat::zeros(2, 1).as_ref())
        .unwrap_err();
    assert!(err.to_string().contains("dX = 3"), "{err}");
}
