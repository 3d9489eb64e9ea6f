//! Arbitrary small problems → the GMM dynamics prior: EM from a seeded or byte-given initial
//! assignment, a warm-started second update, prior evaluation, the posterior fit, and the prior
//! state's JSON round trip. Typed errors are fine; a panic or a non-finite fit is a bug.
#![no_main]

use dynfit::{
    fit_with_prior, ClusterInit, DynamicsPriorGmm, EmParams, EmStop, FitParams, GmmPriorParams,
    Regularization, Window,
};
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::{check_dynamics, ByteReader};

fuzz_target!(|data: &[u8]| {
    let mut r = ByteReader::new(data);
    let flags = r.byte();
    let params = GmmPriorParams {
        min_samples_per_cluster: r.size(6),
        max_clusters: 1 + r.size(4),
        max_samples: r.size(6),
        strength: 1.0,
        window: if flags & 1 == 0 {
            Window::Reference
        } else {
            Window::Exact
        },
        em: EmParams {
            max_iterations: r.size(8),
            stop: match flags / 2 % 3 {
                0 => EmStop::Fixed,
                1 => EmStop::Reference,
                _ => EmStop::Never,
            },
            tolerance: 1e-5,
        },
    };
    let fit = FitParams {
        regularization_kind: Regularization::Diagonal,
        ..FitParams::default()
    };
    let Ok(mut prior) = DynamicsPriorGmm::new(params) else {
        return;
    };
    for round in 0..2 {
        let Some(samples) = r.samples(6) else { return };
        let init = if flags & 8 == 0 {
            ClusterInit::Seeded(u64::from(r.byte()))
        } else {
            let points = prior.num_trajectories() + samples.len();
            let len = points * samples.horizon().saturating_sub(1) + usize::from(r.byte() % 2);
            ClusterInit::Assignment((0..len).map(|_| usize::from(r.byte() % 5)).collect())
        };
        if prior.update(&samples, &init).is_err() {
            continue;
        }
        let _ = prior.eval_samples(&samples);
        let _ = prior.initial_state();
        if let Ok(d) = fit_with_prior(&samples, &prior, &fit) {
            check_dynamics(&d, &samples);
        }
        // The prior state is what a program carries across calls: it must round-trip.
        let text = serde_json::to_string(&prior).expect("serialising the prior state failed");
        let back: DynamicsPriorGmm = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("prior state (round {round}) does not parse back: {e}"));
        assert_eq!(
            serde_json::to_string(&back).ok().as_deref(),
            Some(text.as_str())
        );
    }
});
