//! Arbitrary bytes → `CostDerivatives` JSON; on success, accessors and a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lingauss::CostDerivatives;
use pilqr_fuzz::json_round_trip;

fn exercise(c: &CostDerivatives) {
    let (t_len, dx, du) = (c.horizon(), c.dx(), c.du());
    assert!(t_len >= 1);
    assert_eq!(c.l().len(), t_len);
    for t in 0..t_len {
        assert!(c.l()[t].is_finite());
        assert_eq!(c.lx(t).nrows(), dx);
        assert_eq!(c.lu(t).nrows(), du);
        assert_eq!((c.lxx(t).nrows(), c.lxx(t).ncols()), (dx, dx));
        assert_eq!((c.luu(t).nrows(), c.luu(t).ncols()), (du, du));
        assert_eq!((c.lux(t).nrows(), c.lux(t).ncols()), (du, dx));
    }
}

fuzz_target!(|data: &[u8]| json_round_trip::<CostDerivatives, _>(data, exercise));
