//! The settings the PILQR golden files' hyper-parameter objects name (`pilqr_*.json` and
//! `pilqr_two_iter_*.json` share the reference's `traj_opt` layout: an LQR object and a PI²
//! object), every key fed into our configuration or asserted to be the one behaviour we
//! implement ([`golden::HyperParams`]).

use golden::HyperParams;
use kl_lqr::{PdRetryParams, StepKlParams};
use pi2::{CovarianceUpdate, Pi2Params, TemperatureRule};

/// The LQR step's settings from the LQR object `lqr` (the reference's `TRAJ_OPT_LQR` with
/// `TRAJ_OPT_PILQR` and the user's keys); `pi2` is the PI² object, whose `kl_threshold` and
/// `covariance_damping` the reference also copies into the LQR object, where nothing reads
/// them.
pub fn lqr_params(lqr: &HyperParams<'_>, pi2: &HyperParams<'_>) -> StepKlParams {
    // TrajOptPILQR forces the per-step constraint; our update has only that one.
    golden::expect_lqr_switches(lqr, true);
    lqr.assert_value(
        "use_lqr_actions",
        true,
        "our PILQR update always reweights the stored noise replayed through the LQR policy \
         (TRAJ_OPT_PILQR's default)",
    );
    // The reference's LQR step does not read its copy of these PI² settings.
    for key in ["kl_threshold", "covariance_damping"] {
        if lqr.has(key) {
            let (copy, theirs) = (lqr.value(key), pi2.value(key));
            assert_eq!(
                copy,
                theirs,
                "{}: {key} = {copy}, but the PI² object's is {theirs}",
                lqr.what()
            );
        }
    }
    StepKlParams {
        use_prev_distr: lqr.bool("use_prev_distr"),
        min_eta: lqr.f64("min_eta"),
        max_eta: lqr.f64("max_eta"),
        // The limit is hard-coded as 1e16 in the reference at 82fa6cc, the key's value here.
        pd: PdRetryParams {
            del0: lqr.f64("del0"),
            eta_limit: lqr.f64("eta_error_threshold"),
            ..PdRetryParams::default()
        },
        ..StepKlParams::default()
    }
}

/// The PI² step's settings from the PI² object `pi2` (the reference's `TRAJ_OPT_PI2` with the
/// user's keys): the dual temperature of its `kl_threshold`.
pub fn pi2_params(pi2: &HyperParams<'_>) -> Pi2Params {
    golden::expect_pi2_switches(pi2);
    Pi2Params {
        temperature: TemperatureRule::Dual {
            kl_threshold: pi2.f64("kl_threshold"),
        },
        min_temperature: pi2.f64("min_temperature"),
        covariance: CovarianceUpdate::from_reference_damping(pi2.opt_f64("covariance_damping")),
        del0: pi2.f64("del0"),
        ..Pi2Params::default()
    }
}
