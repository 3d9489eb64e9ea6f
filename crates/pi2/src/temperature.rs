//! The per-step temperature of PI² (paper Eq. 2–4; docs/reference.md §6).
//!
//! With the cost-to-go `S_i` of `N` samples, the weights are the softmax
//!
//! ```text
//! p_i(η) = exp(−(S_i − min S)/η) / Σ_j exp(−(S_j − min S)/η)
//! ```
//!
//! (shifting by `min S` changes nothing but keeps every exponent ≤ 0: no overflow for costs of
//! 1e6 or η of 1e-3). The temperature minimises the REPS-style dual (Eq. 4)
//!
//! ```text
//! g(η) = η ε + η log (1/N) Σ_i exp(−S_i/η),     η ≥ η_min,
//! ```
//!
//! which is convex with `g'(η) = ε − KL(p(η) ‖ uniform)`, and `KL(p(η) ‖ u) = Σ p_i log(N p_i)`
//! decreases from `log(N / #argmin S)` at `η → 0` to 0 at `η → ∞`. So the minimiser is the root
//! of `KL(p(η) ‖ u) = ε` when `KL(η_min) > ε`, and `η_min` otherwise. [`solve_temperature`]
//! finds that root exactly (bracketing by factors of 10 on `log η`, then Illinois regula falsi to
//! `|KL − ε| ≤ 1e-12 ε`) where the reference runs scipy's L-BFGS-B on `g` with numerical
//! gradients; the golden files agree to ~1e-5 in η.

use serde::{Deserialize, Serialize};

/// A solved temperature.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Temperature {
    /// The temperature `η`.
    pub eta: f64,
    /// `KL(p(η) ‖ uniform)` of the weights at `η` (nats).
    pub kl: f64,
    /// Whether `η` sits at the lower bound (the KL bound is inactive there).
    pub at_bound: bool,
}

/// Cost-to-go `S_i = Σ_{t' ≥ t} c_{i t'}` of every sample at step `t`, from per-step costs
/// `costs[n][t]` given as a closure, into `out[N]`.
pub fn cost_to_go_into(
    n_samples: usize,
    t_len: usize,
    t: usize,
    cost: impl Fn(usize, usize) -> f64,
    out: &mut [f64],
) {
    for (n, s) in out.iter_mut().enumerate().take(n_samples) {
        *s = (t..t_len).map(|u| cost(n, u)).sum();
    }
}

/// Writes the softmax weights `p(η)` of the cost-to-go `s` into `out` (same length) and
/// returns `KL(p ‖ uniform)` in nats. `eta > 0`; `s` finite.
pub fn softmax_weights(s: &[f64], eta: f64, out: &mut [f64]) -> f64 {
    debug_assert_eq!(s.len(), out.len());
    let n = s.len();
    let min = s.iter().copied().fold(f64::INFINITY, f64::min);
    let mut sum = 0.0;
    for (w, &si) in out.iter_mut().zip(s) {
        *w = -(si - min) / eta; // ≤ 0, the minimum at exactly 0
        sum += w.exp();
    }
    let lse = sum.ln(); // ≥ 0: the minimum contributes exp(0) = 1
    let mut kl = 0.0;
    let mut spread = 0.0_f64;
    for w in out.iter_mut() {
        spread = spread.max(-*w);
        let logp = *w - lse;
        *w = logp.exp();
        kl += *w * logp;
    }
    let kl = kl + (n as f64).ln();
    if spread < 1e-2 {
        // Near-uniform weights: Σ p ln p + ln N cancels to ~1e-16·ln N absolute. With the
        // exponents centred on their mean, a_i = z_i − z̄ (all small here),
        // ln(N p_i) = a_i − ln_1p(mean(expm1(a))) is accurate, and so is the sum.
        let zbar = s.iter().map(|&si| -(si - min) / eta).sum::<f64>() / n as f64;
        let l = (s
            .iter()
            .map(|&si| (-(si - min) / eta - zbar).exp_m1())
            .sum::<f64>()
            / n as f64)
            .ln_1p();
        let centred: f64 = s
            .iter()
            .zip(out.iter())
            .map(|(&si, &p)| p * (-(si - min) / eta - zbar - l))
            .sum();
        return centred.max(0.0);
    }
    kl.max(0.0)
}

/// `KL(p(η) ‖ uniform)` of the cost-to-go `s`, using `scratch` (same length).
fn kl_at(s: &[f64], eta: f64, scratch: &mut [f64]) -> f64 {
    softmax_weights(s, eta, scratch)
}

/// The temperature of the dual (module docs) for cost-to-go `s` (`N ≥ 1`, finite), KL bound
/// `epsilon > 0` and lower bound `min_temperature > 0`; `scratch` has length `N`.
pub fn solve_temperature(
    s: &[f64],
    epsilon: f64,
    min_temperature: f64,
    scratch: &mut [f64],
) -> Temperature {
    let kl_min = kl_at(s, min_temperature, scratch);
    if kl_min <= epsilon {
        return Temperature {
            eta: min_temperature,
            kl: kl_min,
            at_bound: true,
        };
    }
    // Bracket in u = ln η: ua has KL > ε, ub has KL < ε.
    let (min, max) = s
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let range = (max - min).max(min_temperature);
    let (mut ua, mut ka) = (min_temperature.ln(), kl_min);
    let mut ub = range.ln().max(ua);
    let mut kb = kl_at(s, ub.exp(), scratch);
    while kb >= epsilon {
        (ua, ka) = (ub, kb);
        ub += std::f64::consts::LN_10;
        kb = kl_at(s, ub.exp(), scratch);
        if !ub.is_finite() {
            break;
        }
    }
    let tol = 1e-12 * epsilon;
    let (mut fa, mut fb) = (ka - epsilon, kb - epsilon);
    let mut side = 0i8;
    let (mut u, mut k) = (ub, kb);
    for _ in 0..200 {
        let mut um = (ua * fb - ub * fa) / (fb - fa);
        if !(um > ua.min(ub) && um < ua.max(ub)) {
            um = 0.5 * (ua + ub);
        }
        let km = kl_at(s, um.exp(), scratch);
        (u, k) = (um, km);
        if (km - epsilon).abs() <= tol || (ub - ua).abs() <= 1e-15 * ua.abs().max(1.0) {
            break;
        }
        if km > epsilon {
            (ua, fa) = (um, km - epsilon);
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        } else {
            (ub, fb) = (um, km - epsilon);
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        }
    }
    Temperature {
        eta: u.exp().max(min_temperature),
        kl: k,
        at_bound: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_a_softmax_without_overflow() {
        let s = [1e6, 1e6 + 1.0, 1e6 + 2.0];
        let mut w = [0.0; 3];
        let kl = softmax_weights(&s, 1e-3, &mut w);
        assert!((w[0] - 1.0).abs() < 1e-12 && w[1] < 1e-300);
        assert!((kl - 3f64.ln()).abs() < 1e-12);
        let kl = softmax_weights(&s, 1e9, &mut w);
        assert!(kl < 1e-15 && (w[2] - 1.0 / 3.0).abs() < 1e-9);
    }

    #[test]
    fn the_solved_temperature_meets_the_bound() {
        let s: Vec<f64> = (0..20)
            .map(|i| ((i * 37 % 11) as f64).powi(2) * 0.3)
            .collect();
        let mut scratch = vec![0.0; 20];
        for eps in [1e-3, 0.1, 1.0, 2.0] {
            let t = solve_temperature(&s, eps, 1e-3, &mut scratch);
            assert!(!t.at_bound);
            assert!((t.kl - eps).abs() <= 1e-10 * eps, "eps {eps}: kl {}", t.kl);
        }
        // ε above log N is never active: the bound.
        let t = solve_temperature(&s, 10.0, 1e-3, &mut scratch);
        assert!(t.at_bound && t.eta == 1e-3);
        // All-equal costs: uniform weights, KL 0, the bound.
        let t = solve_temperature(&[3.0; 5], 1.0, 1e-3, &mut [0.0; 5]);
        assert!(t.at_bound && t.kl == 0.0);
    }
}
