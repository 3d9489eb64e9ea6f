//! Time-varying weight multipliers (the reference's `get_ramp_multiplier`, docs/reference.md §1).
//!
//! For a horizon `T` and `t = 0, …, T−1` the base multiplier `r_t` is
//!
//! | ramp | `r_t` |
//! |---|---|
//! | [`Ramp::Constant`] | 1 |
//! | [`Ramp::Linear`] | (t+1)/T |
//! | [`Ramp::Quadratic`] | ((t+1)/T)² |
//! | [`Ramp::FinalOnly`] | 1 if t = T−1, else 0 |
//!
//! and the last entry is then multiplied by `wp_final_multiplier`. Computed in f64; the
//! reference computes the linear and quadratic ramps in float32, which differs by ≤ 2e-7
//! relative (docs/reference.md §13 row 5).

use serde::{Deserialize, Serialize};

use crate::error::{check_finite_scalar, CostError, Result};

/// How a weight ramps over the horizon. Serialised in snake case (`"linear"`); the
/// reference's names (`"RAMP_LINEAR"`, …) are accepted as aliases.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ramp {
    /// `r_t = 1` (the reference default).
    #[default]
    #[serde(alias = "RAMP_CONSTANT")]
    Constant,
    /// `r_t = (t+1)/T`.
    #[serde(alias = "RAMP_LINEAR")]
    Linear,
    /// `r_t = ((t+1)/T)²`.
    #[serde(alias = "RAMP_QUADRATIC")]
    Quadratic,
    /// `r_t = 1` at `t = T−1` only.
    #[serde(alias = "RAMP_FINAL_ONLY")]
    FinalOnly,
}

impl Ramp {
    /// The multiplier at step `t` of a horizon `T`, including `wp_final_multiplier` at
    /// `t = T−1`. Meaningful for `t < T`; never panics (for `T = 0` it returns the
    /// formula's value, which may be non-finite).
    pub fn value(self, t: usize, T: usize, wp_final_multiplier: f64) -> f64 {
        let next = t.saturating_add(1);
        let last = next == T;
        let frac = next as f64 / T as f64;
        let base = match self {
            Ramp::Constant => 1.0,
            Ramp::Linear => frac,
            Ramp::Quadratic => frac * frac,
            Ramp::FinalOnly => {
                if last {
                    1.0
                } else {
                    0.0
                }
            }
        };
        if last {
            base * wp_final_multiplier
        } else {
            base
        }
    }
}

/// The ramp multipliers `[T]` (the reference's `get_ramp_multiplier(ramp, T, wp_final_multiplier)`).
///
/// Fails when `T = 0` or `wp_final_multiplier` is not finite.
pub fn ramp_multiplier(ramp: Ramp, T: usize, wp_final_multiplier: f64) -> Result<Vec<f64>> {
    if T == 0 {
        return Err(CostError::Invalid {
            what: "ramp.T".to_owned(),
            reason: "horizon must be at least 1".to_owned(),
        });
    }
    check_finite_scalar("wp_final_multiplier", wp_final_multiplier)?;
    Ok((0..T)
        .map(|t| ramp.value(t, T, wp_final_multiplier))
        .collect())
}
