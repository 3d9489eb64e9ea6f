//! Arbitrary bytes → `LinGaussPolicy` JSON; on success, accessors, `act` and a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lingauss::LinGaussPolicy;
use pilqr_fuzz::{filled, json_round_trip};

fn exercise(p: &LinGaussPolicy) {
    let (t_len, dx, du) = (p.horizon(), p.dx(), p.du());
    assert!(t_len >= 1);
    assert_eq!(p.gains().len(), t_len);
    assert_eq!(p.offsets().len(), t_len);
    let (x, noise) = (filled(dx, 0.5), filled(du, -1.0));
    for t in 0..t_len {
        assert_eq!((p.gain(t).nrows(), p.gain(t).ncols()), (du, dx));
        assert_eq!(p.offset(t).nrows(), du);
        for m in [p.covar(t), p.chol(t), p.precision(t)] {
            assert_eq!((m.nrows(), m.ncols()), (du, du));
        }
        // The documented convention: `chol` is the upper factor.
        let c = p.chol(t);
        for j in 0..du {
            for i in j + 1..du {
                assert!(
                    c[(i, j)] == 0.0,
                    "chol[{t}] not upper triangular at [{i}, {j}]"
                );
            }
        }
        let u = p
            .act(t, x.as_ref(), noise.as_ref())
            .expect("act with valid shapes failed");
        assert_eq!(u.nrows(), du);
    }
    assert!(p.act(t_len, x.as_ref(), noise.as_ref()).is_err());
    assert!(p
        .act(0, filled(dx + 1, 0.0).as_ref(), noise.as_ref())
        .is_err());
}

fuzz_target!(|data: &[u8]| json_round_trip::<LinGaussPolicy, _>(data, exercise));
