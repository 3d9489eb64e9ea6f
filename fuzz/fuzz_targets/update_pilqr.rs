//! Arbitrary small problems and samples → PI² (both refits, both covariance rules, dual and
//! fixed temperatures) and the PILQR update: typed errors are fine, a panic or a non-finite
//! policy in an `Ok` is a bug.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pi2::{pi2_update, ControlSource, CovarianceUpdate, Pi2Params, Refit, TemperatureRule};
use pilqr::{pilqr_update, PilqrInput, PilqrParams};
use pilqr_fuzz::{check_policy, ByteReader};

fuzz_target!(|data: &[u8]| {
    let mut r = ByteReader::new(data);
    let flags = r.byte();
    let Some((policy, dynamics, cost)) = r.lqr_problem() else {
        return;
    };
    let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
    let n = 1 + usize::from(r.byte() % 6);
    let x = (0..n).map(|_| r.matrix(t_len, dx)).collect();
    let u = (0..n).map(|_| r.matrix(t_len, du)).collect();
    let e = (0..n).map(|_| r.matrix(t_len, du)).collect();
    let Ok(samples) = lingauss::TrajectorySamples::new(x, u, Some(e), None) else {
        return;
    };
    let costs = r.matrix(n, t_len);
    let temperature = if flags & 1 == 0 {
        TemperatureRule::Dual {
            kl_threshold: r.number().abs(),
        }
    } else {
        TemperatureRule::Fixed((0..t_len).map(|_| r.number().abs()).collect())
    };
    let params = Pi2Params {
        temperature,
        covariance: if flags & 2 == 0 {
            CovarianceUpdate::Damped { damping: 2.0 }
        } else {
            CovarianceUpdate::WeightedMl
        },
        controls: if flags & 4 == 0 {
            ControlSource::Sampled
        } else {
            ControlSource::Replayed
        },
        refit: if flags & 8 == 0 {
            Refit::Feedforward
        } else {
            Refit::WeightedMl {
                regularization: 1e-6,
            }
        },
        max_retries: 8,
        ..Pi2Params::default()
    };
    if let Ok(u) = pi2_update(&policy, &samples, costs.as_ref(), &params) {
        check_policy(&u.policy);
        assert!(u.weights.iter().flatten().all(|w| w.is_finite()));
    }
    let eta: Vec<f64> = (0..t_len).map(|_| r.number().abs()).collect();
    let eps: Vec<f64> = (0..t_len).map(|_| r.number().abs()).collect();
    let input = PilqrInput {
        samples: &samples,
        costs: costs.as_ref(),
        prev: &policy,
        dynamics: &dynamics,
        cost_model: &cost,
        eta: &eta,
        epsilon: &eps,
    };
    let mut p = PilqrParams::default();
    p.lqr.max_sweeps = 6;
    p.pi2.max_retries = 8;
    if let Ok(u) = pilqr_update(&input, &p, &mut None) {
        check_policy(&u.policy);
    }
});
