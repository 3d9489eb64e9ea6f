//! Conformance: plain regression against the reference (`dyn_lr_*.json`, docs/reference.md §2.1),
//! at the deterministic-linear-algebra tolerance of crates/golden/README.md (rel 1e-6, abs 1e-9).

use crate::common::*;
use dynfit::{fit_lr, FitParams, Regularization};
use golden::{get, HyperParams};

#[test]
fn dyn_lr_matches_reference() {
    let files = golden::cases("dyn_lr");
    for (path, v) in &files {
        let s = samples_from(get(v, "inputs/samples"));
        let (name, dims) = (path.display().to_string(), get(v, "inputs/dims"));
        golden::assert_dims(&name, dims, [s.dx(), s.du(), s.horizon(), s.len()]);
        let h = HyperParams::new(format!("{name}: hyperparams"), get(v, "inputs/hyperparams"));
        let params = FitParams {
            regularization: h.f64("regularization"),
            initial_state_var: h.f64("initial_state_var"),
            ..FitParams::default()
        };
        let d = fit_lr(&s, &params).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_dynamics(&name, &d, get(v, "outputs"), 1e-6, 1e-9);
        // The slice t = T−1 is left at zero.
        let last = d.horizon() - 1;
        assert!(flat_mat(d.fm(last)).iter().all(|&x| x == 0.0));
        assert!(flat_mat(d.dyn_covar(last)).iter().all(|&x| x == 0.0));
    }
}

/// The regulariser switch is live: with a deliberately large `reg` the rank-one and diagonal
/// conventions give different fits (and the rank-one one is what the golden file used).
#[test]
fn regularization_kind_changes_the_fit() {
    for (_, v) in &golden::cases("dyn_lr") {
        let s = samples_from(get(v, "inputs/samples"));
        let big = FitParams {
            regularization: 1e-2,
            ..FitParams::default()
        };
        let a = fit_lr(&s, &big).unwrap();
        let b = fit_lr(
            &s,
            &FitParams {
                regularization_kind: Regularization::Diagonal,
                ..big
            },
        )
        .unwrap();
        assert!(
            max_rel_diff(&a, &b) > 1e-4,
            "rank-one and diagonal regularisers should differ"
        );
    }
}
