//! Arbitrary small problems → plain regression in both forms and the NIW posterior
//! (`dynfit::fit_lr`, `fit_posterior`, `initial_state`): typed errors are fine, a panic or a
//! non-finite fit is a bug.
#![no_main]

use dynfit::{
    fit_lr, fit_posterior, initial_state, FitParams, NiwPrior, RegressionForm, Regularization,
    X0Prior,
};
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::{check_dynamics, ByteReader};

fuzz_target!(|data: &[u8]| {
    let mut r = ByteReader::new(data);
    let flags = r.byte();
    let params = FitParams {
        regularization: 10f64.powi(-i32::from(r.byte() % 12)),
        regularization_kind: if flags & 1 == 0 {
            Regularization::RankOne
        } else {
            Regularization::Diagonal
        },
        // The sample form whenever it applies (diagonal regulariser, N ≤ dX+dU), or always the
        // covariance form.
        form: if flags & 4 == 0 {
            RegressionForm::Auto
        } else {
            RegressionForm::Covariance
        },
        initial_state_var: 1e-6,
        x0_prior: if flags & 2 == 0 {
            X0Prior::Reference
        } else {
            X0Prior::Posterior
        },
    };
    let Some(samples) = r.samples(8) else { return };
    if let Ok(d) = fit_lr(&samples, &params) {
        check_dynamics(&d, &samples);
    }
    let _ = initial_state(&samples, None, &params);
    // A prior per step built from the bytes (Φ = A Aᵀ so it is usually valid).
    let dim = 2 * samples.dx() + samples.du();
    let priors: Option<Vec<NiwPrior>> = (0..samples.horizon().saturating_sub(1))
        .map(|_| {
            let a = r.matrix(dim, dim);
            let mu0 = r.matrix(dim, 1).col(0).to_owned();
            let (m, n0) = (r.number().abs(), r.number().abs());
            NiwPrior::new(mu0, &a * a.transpose(), m, n0).ok()
        })
        .collect();
    if let Some(priors) = priors {
        if let Ok(d) = fit_posterior(&samples, &priors, None, &params) {
            check_dynamics(&d, &samples);
        }
    }
});
