//! The global policy's action variance after an update (docs/reference.md §8 "Policy variance
//! after training"; the end of the reference's `PolicyOptTf.update`).
//!
//! From the `NT` target precisions as given, before weighting (`P_i`, `dU × dU`), and the
//! normalised weights `w_i` ([`crate::normalize_weights`]):
//!
//! ```text
//! A   = (Σ_i P_i + 2·NT·ent_reg·11ᵀ) / Σ_i w_i
//! var = 1 / diag(A),    chol = diag(√var)
//! ```
//!
//! The covariance is diagonal (the off-diagonal entries of `A` are dropped); the network's
//! `Σ̂[n][t]` in the next linearisation ([`crate::PolicyFitData::pol_sig`]) is `diag(var)` at
//! every sample and step.

use faer::Mat;

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};

/// The variance `var` (`dU`) of the global policy after an update (module doc): `target_prc`
/// the `NT` target precisions before weighting, `normalized_weights` the `NT` normalised
/// weights, `ent_reg` the entropy regulariser (the reference's default 0).
///
/// Errors: [`GpsError::Invalid`] on no sample, a non-square precision, a negative or
/// non-finite `ent_reg`, weights that do not sum to a positive number, or a diagonal entry of
/// `A` that is not positive; [`GpsError::Shape`] on lengths or sizes that disagree;
/// [`GpsError::NonFinite`] on a NaN or infinity.
pub fn policy_variance(
    target_prc: &[Mat<f64>],
    normalized_weights: &[f64],
    ent_reg: f64,
) -> Result<Vec<f64>> {
    let nt = target_prc.len();
    let Some(first) = target_prc.first() else {
        return Err(GpsError::Invalid("policy variance: no sample".into()));
    };
    check_len(
        "policy variance: weights (N·T)",
        nt,
        normalized_weights.len(),
    )?;
    check_finite("policy variance: weights", normalized_weights)?;
    if !(ent_reg.is_finite() && ent_reg >= 0.0) {
        return Err(GpsError::Invalid(format!(
            "policy variance: ent_reg must be finite and non-negative, got {ent_reg}"
        )));
    }
    let du = first.nrows();
    if du == 0 || first.ncols() != du {
        return Err(GpsError::Invalid(format!(
            "policy variance: target precisions must be square and non-empty, got {du} × {}",
            first.ncols()
        )));
    }
    for (i, p) in target_prc.iter().enumerate() {
        check_len(
            &format!("policy variance: target_prc[{i}] rows"),
            du,
            p.nrows(),
        )?;
        check_len(
            &format!("policy variance: target_prc[{i}] columns"),
            du,
            p.ncols(),
        )?;
        check_finite_mat(&format!("policy variance: target_prc[{i}]"), p.as_ref())?;
    }
    let w_sum: f64 = normalized_weights.iter().sum();
    if w_sum.is_nan() || w_sum <= 0.0 {
        return Err(GpsError::Invalid(format!(
            "policy variance: the weights sum to {w_sum}, not a positive number"
        )));
    }
    let ent = 2.0 * nt as f64 * ent_reg;
    (0..du)
        .map(|j| {
            let a = (target_prc.iter().map(|p| p[(j, j)]).sum::<f64>() + ent) / w_sum;
            if a > 0.0 {
                Ok(1.0 / a)
            } else {
                Err(GpsError::Invalid(format!(
                    "policy variance: the summed precision's diagonal entry {j} is {a}, not \
                     positive"
                )))
            }
        })
        .collect()
}
