//! The per-step KL-bound adjustment of PILQR (paper §4.4, Algorithm 1 line 5; docs/reference.md §7.2,
//! the reference's `res_percent` rule).
//!
//! With the sampled costs `cs[N×T]` of the current controller and its cost model `ĉ[N×T]`
//! (noise replay under the current fitted dynamics), the residual is `r = ĉ − cs` and, per step,
//!
//! ```text
//! ratio_t = mean_i Σ_{t'≥t} |r_it'|  /  mean_i Σ_{t'≥t} |cs_it'|
//! mult_t  = 0.5 if ratio_t > dec (0.2),   2 if ratio_t < inc (0.05),   1 otherwise
//! step_mult_t ← clip(mult_t · step_mult_t, min_t, max_t)
//! ```
//!
//! (the scalar form applies the rule once, to `ratio_0`, the ratio of the totals). The bounds
//! are per-step arrays; the reference's for `T = 100` are `linspace(0.01, 0.5)` and
//! `linspace(10, 5)`, which [`StepAdjustParams::for_horizon`] generates for any `T`.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::error::Result;

/// Settings of the rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepAdjustParams {
    /// Lower bounds of the step multipliers, per step.
    pub min_step_mult: Vec<f64>,
    /// Upper bounds of the step multipliers, per step.
    pub max_step_mult: Vec<f64>,
    /// Ratio above which the bound is halved (0.2).
    pub ratio_dec: f64,
    /// Ratio below which the bound is doubled (0.05).
    pub ratio_inc: f64,
    /// One multiplier per step (true, PILQR) or one for all from the totals.
    pub per_step: bool,
}

/// `n` points from `a` to `b` inclusive (numpy's `linspace`).
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![a],
        _ => (0..n)
            .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

impl StepAdjustParams {
    /// The reference's settings (`ALG_PILQR`) generated for horizon `t_len`: bounds
    /// `linspace(0.01, 0.5, T)` and `linspace(10, 5, T)` (identical to the reference's arrays
    /// for `T = 100`), thresholds 0.2 / 0.05, per step.
    pub fn for_horizon(t_len: usize) -> Self {
        Self {
            min_step_mult: linspace(0.01, 0.5, t_len),
            max_step_mult: linspace(10.0, 5.0, t_len),
            ratio_dec: 0.2,
            ratio_inc: 0.05,
            per_step: true,
        }
    }
}

/// What the rule saw and decided.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepAdjustment {
    /// `ratio_t` (module docs), per step.
    pub ratio_per_t: Vec<f64>,
    /// `ratio_0`: the ratio of the totals.
    pub total_ratio: f64,
    /// The new step multipliers, per step.
    pub step_mult: Vec<f64>,
}

/// The rule (module docs) for costs `cs[N×T]`, model `c_hat[N×T]` and the multipliers before,
/// `step_mult[T]` (a scalar multiplier is a constant slice).
pub fn adjust_step_mult(
    cs: MatRef<'_, f64>,
    c_hat: MatRef<'_, f64>,
    step_mult: &[f64],
    params: &StepAdjustParams,
) -> Result<StepAdjustment> {
    let (n, t_len) = (cs.nrows(), cs.ncols());
    lingauss::linalg::check_shape("c_hat", c_hat, n, t_len)?;
    lingauss::linalg::check_finite("cs", cs)?;
    lingauss::linalg::check_finite("c_hat", c_hat)?;
    lingauss::linalg::check_len("step_mult", step_mult.len(), t_len)?;
    lingauss::linalg::check_len("min_step_mult", params.min_step_mult.len(), t_len)?;
    lingauss::linalg::check_len("max_step_mult", params.max_step_mult.len(), t_len)?;
    // Suffix sums over t' ≥ t of the sample means of |r| and |cs|.
    let mut res_to_go = vec![0.0; t_len + 1];
    let mut cs_to_go = vec![0.0; t_len + 1];
    for t in (0..t_len).rev() {
        let (mut r, mut c) = (0.0, 0.0);
        for i in 0..n {
            r += (c_hat[(i, t)] - cs[(i, t)]).abs();
            c += cs[(i, t)].abs();
        }
        res_to_go[t] = res_to_go[t + 1] + r / n as f64;
        cs_to_go[t] = cs_to_go[t + 1] + c / n as f64;
    }
    // All-zero costs to go: a perfect model (ratio 0) unless the residual is not zero.
    let ratio = |r: f64, c: f64| {
        if c > 0.0 {
            r / c
        } else if r > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    };
    let ratio_per_t: Vec<f64> = (0..t_len)
        .map(|t| ratio(res_to_go[t], cs_to_go[t]))
        .collect();
    let total_ratio = ratio_per_t.first().copied().unwrap_or(0.0);
    let mult_of = |ratio: f64| {
        if ratio > params.ratio_dec {
            0.5
        } else if ratio < params.ratio_inc {
            2.0
        } else {
            1.0
        }
    };
    let step_mult = (0..t_len)
        .map(|t| {
            let ratio = if params.per_step {
                ratio_per_t[t]
            } else {
                total_ratio
            };
            (mult_of(ratio) * step_mult[t])
                .min(params.max_step_mult[t])
                .max(params.min_step_mult[t])
        })
        .collect();
    Ok(StepAdjustment {
        ratio_per_t,
        total_ratio,
        step_mult,
    })
}
