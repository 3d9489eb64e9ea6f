//! Re-evaluating recorded samples under a policy with their stored noise (docs/reference.md §0, §13
//! row 1; paper Eq. 7).
//!
//! A sample's actions were drawn as `u_t = K_t x_t + k_t + cholᵀ ε_t` with the upper Cholesky
//! factor `chol` of `Σ_t` and the stored `ε_t`. Keeping `ε` fixed:
//!
//! * [`replay_controls`] gives the controls another policy would have taken *at the sample's
//!   own states*, `u_t = K_t x_t + k_t + cholᵀ ε_t` (for the policy that drew the sample this
//!   reproduces `U`);
//! * [`feedforward_controls`] gives the "feedforward replay" `k_t + cholᵀ ε_t` that PI² and
//!   PILQR treat as their samples (docs/reference.md §6, §7, §13 row 21).
//!
//! Shapes: samples `X[N][T×dX]`, `ε[N][T×dU]`; outputs `N` matrices `T × dU` (row `t` = `u_t`).

use faer::Mat;

use crate::error::{LinGaussError, Result};
use crate::policy::LinGaussPolicy;
use crate::samples::TrajectorySamples;

/// Checks that samples and a policy share `T`, `dX`, `dU`.
pub fn check_samples_policy(samples: &TrajectorySamples, policy: &LinGaussPolicy) -> Result<()> {
    let p = (policy.horizon(), policy.dx(), policy.du());
    let s = (samples.horizon(), samples.dx(), samples.du());
    if p != s {
        return Err(LinGaussError::Shape {
            what: "samples (T, dX, dU) against the policy".to_owned(),
            expected: format!("{p:?}"),
            found: format!("{s:?}"),
        });
    }
    Ok(())
}

/// The stored noise of sample `n`, or an error naming it when the samples carry none.
pub(crate) fn noise_of(samples: &TrajectorySamples, n: usize) -> Result<faer::MatRef<'_, f64>> {
    samples.noise(n).ok_or_else(|| LinGaussError::Invalid {
        what: format!("samples.noise[{n}]"),
        reason: "the samples carry no stored noise; it is needed to replay them".to_owned(),
    })
}

/// `u_t = K_t x_t + k_t + cholᵀ ε_t` at every sample's own states (`N` matrices `T × dU`).
pub fn replay_controls(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
) -> Result<Vec<Mat<f64>>> {
    check_samples_policy(samples, policy)?;
    let (t_len, du) = (policy.horizon(), policy.du());
    (0..samples.len())
        .map(|n| {
            let noise = noise_of(samples, n)?;
            let mut out = Mat::zeros(t_len, du);
            for t in 0..t_len {
                policy.act_into(
                    t,
                    samples.state(n, t).transpose(),
                    noise.row(t).transpose(),
                    out.as_mut().row_mut(t).transpose_mut(),
                );
            }
            Ok(out)
        })
        .collect()
}

/// The feedforward replay `k_t + cholᵀ ε_t` of every sample (`N` matrices `T × dU`).
pub fn feedforward_controls(
    samples: &TrajectorySamples,
    policy: &LinGaussPolicy,
) -> Result<Vec<Mat<f64>>> {
    check_samples_policy(samples, policy)?;
    let (t_len, du) = (policy.horizon(), policy.du());
    (0..samples.len())
        .map(|n| {
            let noise = noise_of(samples, n)?;
            let mut out = Mat::zeros(t_len, du);
            for t in 0..t_len {
                let (k, c) = (policy.offset(t), policy.chol(t));
                for i in 0..du {
                    // (cholᵀ ε)_i = Σ_j chol[j, i] ε_j, chol upper so j ≤ i.
                    let mut s = k[i];
                    for j in 0..=i {
                        s += c[(j, i)] * noise[(t, j)];
                    }
                    out[(t, i)] = s;
                }
            }
            Ok(out)
        })
        .collect()
}
