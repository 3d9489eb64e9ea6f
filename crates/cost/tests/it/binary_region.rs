//! The binary region term: its value steps between `inside_cost` and `outside_cost` at the L1
//! radius, every derivative is zero, and its config form and validation behave like the others.

use cost::{CostBinaryRegion, CostConfig, CostFunction};
use faer::Mat;

fn region() -> CostBinaryRegion {
    CostBinaryRegion {
        indices: Some(vec![0, 2]),
        target: vec![1.0, -1.0],
        max_distance: 0.5,
        inside_cost: -1.0,
        outside_cost: 2.0,
    }
}

#[test]
fn value_steps_at_the_l1_radius_and_derivatives_vanish() {
    // Rows: inside (distance 0), on the boundary (0.5), just outside (0.25 + 0.3 = 0.55).
    let x = Mat::from_fn(3, 3, |t, j| match (t, j) {
        (0, 0) => 1.0,
        (0, 2) => -1.0,
        (1, 0) => 1.25,
        (1, 2) => -1.25,
        (2, 0) => 1.25,
        (2, 2) => -0.7,
        _ => 9.0, // an unselected coordinate: ignored
    });
    let u = Mat::<f64>::zeros(3, 2);
    let d = region().eval(x.as_ref(), u.as_ref()).unwrap();
    assert_eq!(d.l(), &[-1.0, -1.0, 2.0]);
    for t in 0..3 {
        assert!(d.lx(t).iter().all(|v| *v == 0.0));
        assert!(d.lu(t).iter().all(|v| *v == 0.0));
        assert!(d.lxx(t).col_iter().all(|c| c.iter().all(|v| *v == 0.0)));
    }
}

#[test]
fn config_round_trip_and_validation() {
    let c = CostConfig::from(region());
    let s = serde_json::to_string(&c).unwrap();
    assert!(s.contains("\"type\":\"binary_region\""), "{s}");
    let back: CostConfig = serde_json::from_str(&s).unwrap();
    assert_eq!(back, c);
    assert!(c.validate(3, 2).is_ok());
    assert!(
        c.validate(2, 2).is_err(),
        "index 2 is out of range for dX = 2"
    );
    let bad = CostBinaryRegion {
        max_distance: -1.0,
        ..region()
    };
    assert!(bad.validate(3, 2).is_err());
    let nan = CostBinaryRegion {
        inside_cost: f64::NAN,
        ..region()
    };
    assert!(nan.validate(3, 2).is_err());
}
