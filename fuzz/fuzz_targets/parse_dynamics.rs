//! Arbitrary bytes → `LinGaussDynamics` JSON; on success, accessors and a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lingauss::LinGaussDynamics;
use pilqr_fuzz::json_round_trip;

fn exercise(d: &LinGaussDynamics) {
    let (t_len, dx, du) = (d.horizon(), d.dx(), d.du());
    assert!(t_len >= 1);
    for t in 0..t_len {
        assert_eq!((d.fm(t).nrows(), d.fm(t).ncols()), (dx, dx + du));
        assert_eq!(d.fv(t).nrows(), dx);
        assert_eq!((d.dyn_covar(t).nrows(), d.dyn_covar(t).ncols()), (dx, dx));
    }
    assert_eq!(d.x0mu().nrows(), dx);
    assert_eq!((d.x0sigma().nrows(), d.x0sigma().ncols()), (dx, dx));
}

fuzz_target!(|data: &[u8]| json_round_trip::<LinGaussDynamics, _>(data, exercise));
