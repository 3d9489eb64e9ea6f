//! Arbitrary bytes → `TrajectorySamples` JSON; on success, accessors, `with_costs` and a round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lingauss::TrajectorySamples;
use pilqr_fuzz::json_round_trip;

fn exercise(s: &TrajectorySamples) {
    let (n, t_len, dx, du) = (s.len(), s.horizon(), s.dx(), s.du());
    assert!(n >= 1 && t_len >= 1 && !s.is_empty());
    for i in 0..n {
        assert_eq!((s.x(i).nrows(), s.x(i).ncols()), (t_len, dx));
        assert_eq!((s.u(i).nrows(), s.u(i).ncols()), (t_len, du));
        assert_eq!(s.noise(i).is_some(), s.has_noise());
        if let Some(e) = s.noise(i) {
            assert_eq!((e.nrows(), e.ncols()), (t_len, du));
        }
        for t in 0..t_len {
            assert_eq!(s.state(i, t).ncols(), dx);
            assert_eq!(s.action(i, t).ncols(), du);
        }
    }
    if let Some(c) = s.costs() {
        assert_eq!((c.nrows(), c.ncols()), (n, t_len));
    }
    let zeros = faer::Mat::<f64>::zeros(n, t_len);
    let with = s
        .clone()
        .with_costs(zeros)
        .expect("with_costs of the right shape failed");
    assert_eq!(
        with.costs().map(|c| (c.nrows(), c.ncols())),
        Some((n, t_len))
    );
    assert!(s
        .clone()
        .with_costs(faer::Mat::zeros(n + 1, t_len))
        .is_err());
    assert!(s
        .clone()
        .with_costs(faer::Mat::from_fn(n, t_len, |_, _| f64::NAN))
        .is_err());
}

fuzz_target!(|data: &[u8]| json_round_trip::<TrajectorySamples, _>(data, exercise));
