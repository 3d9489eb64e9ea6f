//! Arbitrary bytes → the dynamics-prior state JSON (`dynfit::DynamicsPriorGmm`, carried across
//! program calls in a state file); on success, evaluation and an identical round trip.
#![no_main]

use dynfit::DynamicsPriorGmm;
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::json_round_trip;

fn exercise(p: &DynamicsPriorGmm) {
    let _ = p.initial_state();
    if let (Some((_, dx, du)), Some(g)) = (p.dims(), p.gmm()) {
        let pts = faer::Mat::<f64>::zeros(2, g.dim());
        let _ = p.eval(pts.as_ref());
        assert_eq!(g.dim(), 2 * dx + du);
    }
}

fuzz_target!(|data: &[u8]| json_round_trip::<DynamicsPriorGmm, _>(data, exercise));
