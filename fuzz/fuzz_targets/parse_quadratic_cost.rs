//! Arbitrary bytes → `QuadraticCost` JSON; on success, accessors and a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lingauss::QuadraticCost;
use pilqr_fuzz::json_round_trip;

fn exercise(c: &QuadraticCost) {
    let (t_len, n) = (c.horizon(), c.dxu());
    assert!(t_len >= 1);
    assert_eq!(c.cc().len(), t_len);
    for t in 0..t_len {
        assert!(c.cc()[t].is_finite());
        assert_eq!(c.cv(t).nrows(), n);
        assert_eq!((c.cm(t).nrows(), c.cm(t).ncols()), (n, n));
    }
}

fuzz_target!(|data: &[u8]| json_round_trip::<QuadraticCost, _>(data, exercise));
