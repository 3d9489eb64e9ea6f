//! Adam (Kingma & Ba 2015, Algorithm 1) on a flat parameter vector.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_len, GpsError, Result};

/// Adam's state: the settings, the first and second moment estimates and the step count.
///
/// One [`Adam::step`] with gradient `g` at step `t` (counted from 1):
///
/// ```text
/// m ← β1 m + (1 − β1) g          v ← β2 v + (1 − β2) g²
/// m̂ = m / (1 − β1ᵗ)              v̂ = v / (1 − β2ᵗ)
/// θ ← θ − lr · m̂ / (√v̂ + ε)
/// ```
///
/// elementwise. TensorFlow's `AdamOptimizer`, which the reference uses, folds the bias
/// corrections into the learning rate and so adds `ε √(1 − β2ᵗ)` instead of `ε`; the two differ
/// only where `√v̂` is of the order of `ε = 1e-8`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// The learning rate.
    pub lr: f64,
    /// The first-moment decay `β1` (0.9).
    pub beta1: f64,
    /// The second-moment decay `β2` (0.999).
    pub beta2: f64,
    /// The denominator's `ε` (1e-8).
    pub eps: f64,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
}

impl Adam {
    /// Adam for `n_params` parameters with learning rate `lr` and the defaults `β1 = 0.9`,
    /// `β2 = 0.999`, `ε = 1e-8`; moments start at zero.
    pub fn new(n_params: usize, lr: f64) -> Result<Self> {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(GpsError::Invalid(format!(
                "the learning rate must be finite and positive, got {lr}"
            )));
        }
        Ok(Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n_params],
            v: vec![0.0; n_params],
            t: 0,
        })
    }

    /// The number of steps taken.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The first-moment estimate `m`.
    pub fn first_moment(&self) -> &[f64] {
        &self.m
    }

    /// The second-moment estimate `v`.
    pub fn second_moment(&self) -> &[f64] {
        &self.v
    }

    /// The number of parameters the state is for.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// Whether the state is for zero parameters.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    fn check(&self, params: &[f64], grad: &[f64]) -> Result<()> {
        self.check_state(params.len())?;
        check_len("Adam gradient", self.m.len(), grad.len())?;
        check_finite("gradient", grad)
    }

    /// Checks that the state fits `n_params` parameters and that its settings are valid (a
    /// deserialised state may not).
    pub(crate) fn check_state(&self, n_params: usize) -> Result<()> {
        check_len("Adam parameters", self.m.len(), n_params)?;
        check_len("Adam second moment", self.m.len(), self.v.len())?;
        let ok = |b: f64| b.is_finite() && (0.0..1.0).contains(&b);
        if !(ok(self.beta1) && ok(self.beta2) && self.eps.is_finite() && self.eps > 0.0) {
            return Err(GpsError::Invalid(
                "Adam needs β1, β2 in [0, 1) and ε > 0".into(),
            ));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(GpsError::Invalid(
                "Adam's learning rate must be positive".into(),
            ));
        }
        Ok(())
    }

    /// One step on `params` with the gradient `grad` (same length as the state).
    pub fn step(&mut self, params: &mut [f64], grad: &[f64]) -> Result<()> {
        self.check(params, grad)?;
        self.step_unchecked(params, grad);
        Ok(())
    }

    pub(crate) fn step_unchecked(&mut self, params: &mut [f64], grad: &[f64]) {
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let c1 = 1.0 - self.beta1.powi(t);
        let c2 = 1.0 - self.beta2.powi(t);
        for ((theta, &g), (m, v)) in params
            .iter_mut()
            .zip(grad)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            *m = self.beta1 * *m + (1.0 - self.beta1) * g;
            *v = self.beta2 * *v + (1.0 - self.beta2) * g * g;
            let m_hat = *m / c1;
            let v_hat = *v / c2;
            *theta -= self.lr * m_hat / (v_hat.sqrt() + self.eps);
        }
    }
}
