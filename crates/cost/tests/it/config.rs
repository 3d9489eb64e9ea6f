//! Configuration forms: defaults, aliases, JSON round trips, unknown fields rejected.

use cost::{CostConfig, CostFunction, LogHessian, Loss, LossShape, Ramp};
use faer::Mat;

#[test]
fn state_defaults_are_the_reference_cost_state_defaults() {
    let c: CostConfig =
        serde_json::from_str(r#"{"type": "state", "target": [0, 0], "wp": [1, 1]}"#).unwrap();
    let CostConfig::State(s) = &c else {
        panic!("not a state term")
    };
    assert_eq!(s.indices, None);
    assert_eq!(s.ramp, Ramp::Constant);
    assert_eq!(s.wp_final_multiplier, 1.0);
    assert_eq!(s.loss, Loss::default());
    assert_eq!(
        Loss::default(),
        Loss {
            shape: LossShape::L1L2,
            l1: 0.0,
            l2: 1.0,
            alpha: 1e-2,
            log_hessian: LogHessian::Exact
        }
    );
    // l1 = 0, l2 = 1: ½ Σ wp d²
    let x = Mat::from_fn(1, 2, |_, j| [3.0, -1.0][j]);
    let u = Mat::<f64>::zeros(1, 0);
    let d = c.eval(x.as_ref(), u.as_ref()).unwrap();
    assert!((d.l()[0] - 5.0).abs() < 1e-14);
}

#[test]
fn every_term_round_trips_through_json() {
    let text = r#"{"type": "sum", "terms": [
        {"weight": 2.0, "cost": {"type": "action", "wu": [0.1, 0.2]}},
        {"cost": {"type": "state", "indices": [0, 2], "target": [1, 0], "wp": [1, 0.5],
                  "ramp": "quadratic", "wp_final_multiplier": 10,
                  "loss": {"shape": "log_l2", "l1": 1, "l2": 0, "alpha": 1e-5, "log_hessian": "reference"}}},
        {"cost": {"type": "waypoint", "indices": [1], "wp": [1],
                  "waypoints": [{"t": 0, "target": [0]}, {"t": 4, "target": [2]}]}},
        {"cost": {"type": "bilinear", "S": [[[0, 0, 1], [0, 1, 0]], [[1, 0, 0], [0, 0, 2]]], "target": [0, 0, 0]}},
        {"cost": {"type": "time_weighted", "ramp": "final_only",
                  "cost": {"type": "action", "wu": [1, 1]}}}]}"#;
    let c: CostConfig = serde_json::from_str(text).unwrap();
    c.validate(3, 2).unwrap();
    let back: CostConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
}

#[test]
fn unknown_fields_and_types_are_rejected() {
    for bad in [
        r#"{"type": "action", "wu": [1], "wx": [1]}"#,
        r#"{"type": "state", "target": [0], "wp": [1], "loss": {"l3": 1}}"#,
        r#"{"type": "teleport", "wu": [1]}"#,
        r#"{"type": "sum", "terms": [{"weight": 1, "cost": {"type": "action", "wu": [1]}, "extra": 0}]}"#,
        r#"{"type": "state", "target": [0], "wp": [1], "ramp": "cubic"}"#,
    ] {
        assert!(
            serde_json::from_str::<CostConfig>(bad).is_err(),
            "accepted: {bad}"
        );
    }
}
