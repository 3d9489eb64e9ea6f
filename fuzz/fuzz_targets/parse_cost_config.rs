//! Arbitrary bytes → a cost configuration (`cost::CostConfig`, what a task or a config file
//! describes); on success, validation for a few sizes, evaluation on a small trajectory (finite
//! derivatives of the right shapes whenever evaluation succeeds) and an identical round trip.
#![no_main]

use cost::{CostConfig, CostFunction};
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::json_round_trip;

fn exercise(c: &CostConfig) {
    for (t_len, dx, du) in [(1, 1, 1), (3, 2, 1), (4, 4, 2)] {
        if c.validate(dx, du).is_err() {
            continue;
        }
        let x = faer::Mat::from_fn(t_len, dx, |t, i| 0.3 * t as f64 - 0.2 * i as f64);
        let u = faer::Mat::from_fn(t_len, du, |t, i| 0.1 * (t + i) as f64);
        if let Ok(d) = c.eval(x.as_ref(), u.as_ref()) {
            assert_eq!((d.horizon(), d.dx(), d.du()), (t_len, dx, du));
            assert!(d.l().iter().all(|v| v.is_finite()));
        }
    }
}

fuzz_target!(|data: &[u8]| json_round_trip::<CostConfig, _>(data, exercise));
