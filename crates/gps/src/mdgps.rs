//! MDGPS's C-step and step-size rule (docs/reference.md §8; the reference's `AlgorithmMDGPS`
//! with `TrajOptLQRPython`).
//!
//! **C-step** ([`c_step`]): the local policy of each condition is updated by trajectory-level
//! LQR-FLM (docs/reference.md §4, [`kl_lqr::traj`]) against the linearised global policy
//! `p̄ = N(K̄_t x + k̄_t, S_t)` ([`crate::linearize()`]), under the total bound
//!
//! ```text
//! Σ_t E[KL(p(u_t|x_t) ‖ p̄(u_t|x_t))] ≤ ε = kl_step · step_mult · T,
//! ```
//!
//! whose Lagrangian the backward pass minimises on the augmented cost
//! `fCm = (Cm + η PKLm)/(η + ν)`, `fcv = (cv + η PKLv)/(η + ν)`
//! ([`kl_lqr::LqrProblem::augmented_cost`]), the dual `η` by the reference's bracket search,
//! warm-started at the previous iteration's `η`.
//!
//! **Step adjust** ([`step_adjust`], iterations ≥ 1, `_stepadjust` + `_set_new_mult`): with
//! `L(p, F, c) = Σ_t estimate_cost` the Laplace cost of policy `p` under fitted dynamics `F`
//! and cost model `c` ([`laplace_cost`]), each averaged over the conditions,
//!
//! ```text
//! prev_laplace   = L(p̄_prev, F_prev, c_prev)       (the previous NN linearisation)
//! prev_predicted = L(p_prev,  F_prev, c_prev)       (the previous C-step's new local policy)
//! cur_laplace    = L(p̄_cur,  F_cur,  c_cur)         (the current NN linearisation)
//! prev_mc, cur_mc = mean over samples of Σ_t cs     (the sampled costs)
//! 'laplace': predicted = prev_laplace − prev_predicted,  actual = prev_laplace − cur_laplace
//! 'mc':      predicted = prev_mc − prev_predicted,       actual = prev_mc − cur_mc
//! new_mult  = clip(predicted / (2·max(1e-4, predicted − actual)), 0.1, 5)
//! step_mult ← clip(new_mult · step_mult, min_step_mult, max_step_mult)
//! ```
//!
//! one multiplier for all conditions (`'const'`: `new_mult = 1`, the multiplier only clipped). The clip `[0.1, 5]` ([`NEW_MULT_CLIP`]) is hard-coded in
//! the reference (docs/reference.md §13 row 23).
//!
//! **S-step targets** ([`SStepTargets`]): the regression targets the network is trained on
//! after the C-step (and, in iteration 0, on the initial local policies before the first
//! linearisation), the new local policy's mean action, precision and weight per sample and step.

use faer::{Mat, MatRef};
use kl_lqr::{KlLqrSolver, LqrProblem, TrajKlParams, TrajKlSolution};
use lingauss::{estimate_cost, forward, LinGaussDynamics, LinGaussPolicy, QuadraticCost};

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};
use crate::TrainData;

/// The reference's clip of the step multiplier's factor, `[0.1, 5]` (hard-coded in
/// `_set_new_mult`).
pub const NEW_MULT_CLIP: (f64, f64) = (0.1, 5.0);

/// The floor of the denominator `predicted − actual` of the step rule (`1e-4`).
pub const MIN_IMPROVEMENT_GAP: f64 = 1e-4;

/// Settings of the C-step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CStepParams {
    /// The base KL step `kl_step` (per time step; default 0.2, `ALG_MDGPS`'s; the MDGPS
    /// examples use 1.0).
    pub kl_step: f64,
    /// The trajectory-level search (max-entropy weight `ν`, bracket, PD retries; the reference's
    /// defaults).
    pub search: TrajKlParams,
}

impl Default for CStepParams {
    fn default() -> Self {
        Self {
            kl_step: 0.2,
            search: TrajKlParams::default(),
        }
    }
}

/// One condition's C-step (module doc): trajectory-level LQR-FLM on `dynamics` and `cost`
/// (`T`, `dX`, `dU` of `nn_lin`) against the network's linearisation `nn_lin`, with the bound
/// `ε = kl_step · step_mult · T`, warm-started at `eta_init`.
///
/// The solution holds the new local policy, `η` for the next iteration (and the `η` of the
/// returned policy), the KL per step against `nn_lin` under the new policy's state marginal,
/// and the search's trace if `params.search.record_trace`.
///
/// Errors: [`GpsError::Invalid`] unless `kl_step` and `step_mult` are finite and positive;
/// [`GpsError::KlLqr`] on sizes that disagree and from the search (a bad `eta_init`, no
/// positive-definite solution).
pub fn c_step(
    dynamics: &LinGaussDynamics,
    cost: &QuadraticCost,
    nn_lin: &LinGaussPolicy,
    eta_init: f64,
    step_mult: f64,
    params: &CStepParams,
) -> Result<TrajKlSolution> {
    for (name, v) in [("kl_step", params.kl_step), ("step_mult", step_mult)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(GpsError::Invalid(format!(
                "C-step: {name} must be finite and positive, got {v}"
            )));
        }
    }
    let epsilon = params.kl_step * step_mult * nn_lin.horizon() as f64;
    let problem = LqrProblem::new(dynamics, cost, nn_lin)?;
    Ok(KlLqrSolver::new(problem).solve_trajectory(eta_init, epsilon, &params.search)?)
}

/// `Σ_t estimate_cost`: the Laplace estimate of the expected cost of `policy` under `dynamics`
/// and the cost model `cost` (docs/reference.md §3, [`lingauss::estimate_cost`] on
/// [`lingauss::forward()`]). Errors: [`GpsError::LinGauss`] on sizes that disagree.
pub fn laplace_cost(
    policy: &LinGaussPolicy,
    dynamics: &LinGaussDynamics,
    cost: &QuadraticCost,
) -> Result<f64> {
    Ok(estimate_cost(&forward(policy, dynamics)?, cost)?
        .iter()
        .sum())
}

/// Which costs the step rule compares (the reference's `step_rule`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepRule {
    /// The Laplace estimates of the network's linearisations (the reference's default).
    #[default]
    Laplace,
    /// The sampled costs for the previous and actual costs.
    Mc,
    /// Keep the step multiplier (the reference's `'const'`, which its door experiment uses);
    /// the costs are still computed and reported.
    Const,
}

/// Settings of the step rule; the defaults are `ALG_MDGPS`'s (the MDGPS examples use
/// `[0.5, 3]`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StepAdjustParams {
    /// The rule (default [`StepRule::Laplace`]).
    pub rule: StepRule,
    /// Lower bound of the step multiplier (default 0.01).
    pub min_step_mult: f64,
    /// Upper bound of the step multiplier (default 10).
    pub max_step_mult: f64,
}

impl Default for StepAdjustParams {
    fn default() -> Self {
        Self {
            rule: StepRule::Laplace,
            min_step_mult: 0.01,
            max_step_mult: 10.0,
        }
    }
}

/// One condition's inputs to the step rule: the previous iteration's fitted dynamics and cost
/// model with its network linearisation, its C-step output and its sampled costs, and the
/// current iteration's.
#[derive(Clone, Copy, Debug)]
pub struct StepAdjustCondition<'a> {
    /// The previous iteration's network linearisation `p̄_prev`.
    pub prev_nn: &'a LinGaussPolicy,
    /// The previous C-step's new local policy `p_prev`.
    pub prev_lg: &'a LinGaussPolicy,
    /// The previous iteration's fitted dynamics.
    pub prev_dynamics: &'a LinGaussDynamics,
    /// The previous iteration's cost model.
    pub prev_cost: &'a QuadraticCost,
    /// The previous iteration's sampled costs `cs`, `N × T`.
    pub prev_cs: MatRef<'a, f64>,
    /// The current network linearisation `p̄_cur`.
    pub cur_nn: &'a LinGaussPolicy,
    /// The current fitted dynamics.
    pub cur_dynamics: &'a LinGaussDynamics,
    /// The current cost model.
    pub cur_cost: &'a QuadraticCost,
    /// The current sampled costs `cs`, `N × T`.
    pub cur_cs: MatRef<'a, f64>,
}

/// What the step rule computed (module doc), every cost averaged over the conditions.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepAdjustInfo {
    /// The previous linearisation's Laplace cost under the previous model.
    pub prev_laplace: f64,
    /// The previous sampled cost (mean over samples of the summed `cs`).
    pub prev_mc: f64,
    /// The previous C-step's policy's Laplace cost under the previous model.
    pub prev_predicted: f64,
    /// The current linearisation's Laplace cost under the current model.
    pub cur_laplace: f64,
    /// The current sampled cost.
    pub cur_mc: f64,
    /// The predicted improvement.
    pub predicted_impr: f64,
    /// The actual improvement.
    pub actual_impr: f64,
    /// The multiplier's factor, clipped to [`NEW_MULT_CLIP`].
    pub new_mult: f64,
    /// The new step multiplier, `clip(new_mult · step_mult, min, max)`.
    pub step_mult: f64,
}

/// The mean over samples (rows) of each sample's summed cost.
fn mean_sampled_cost(what: &str, cs: MatRef<'_, f64>) -> Result<f64> {
    if cs.nrows() == 0 {
        return Err(GpsError::Invalid(format!(
            "step adjust: {what} has no sample"
        )));
    }
    check_finite_mat(&format!("step adjust: {what}"), cs)?;
    let total: f64 = (0..cs.nrows())
        .map(|i| (0..cs.ncols()).map(|t| cs[(i, t)]).sum::<f64>())
        .sum();
    Ok(total / cs.nrows() as f64)
}

/// The step rule (module doc) over `conditions`, from the multiplier `step_mult` used so far.
///
/// Errors: [`GpsError::Invalid`] on no condition, bounds with `min_step_mult > max_step_mult`
/// or not finite and positive, a `step_mult` that is not finite and positive, sampled costs
/// without a sample, or an improvement that is not finite; [`GpsError::NonFinite`] in the
/// sampled costs; [`GpsError::LinGauss`] on sizes that disagree.
pub fn step_adjust(
    conditions: &[StepAdjustCondition<'_>],
    step_mult: f64,
    params: &StepAdjustParams,
) -> Result<StepAdjustInfo> {
    let (lo, hi) = (params.min_step_mult, params.max_step_mult);
    for (name, v) in [
        ("min_step_mult", lo),
        ("max_step_mult", hi),
        ("step_mult", step_mult),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(GpsError::Invalid(format!(
                "step adjust: {name} must be finite and positive, got {v}"
            )));
        }
    }
    if lo > hi {
        return Err(GpsError::Invalid(format!(
            "step adjust: min_step_mult {lo} exceeds max_step_mult {hi}"
        )));
    }
    if conditions.is_empty() {
        return Err(GpsError::Invalid("step adjust: no condition".into()));
    }
    let m = conditions.len() as f64;
    let mut sums = [0.0; 5];
    for c in conditions {
        let terms = [
            laplace_cost(c.prev_nn, c.prev_dynamics, c.prev_cost)?,
            mean_sampled_cost("prev_cs", c.prev_cs)?,
            laplace_cost(c.prev_lg, c.prev_dynamics, c.prev_cost)?,
            laplace_cost(c.cur_nn, c.cur_dynamics, c.cur_cost)?,
            mean_sampled_cost("cur_cs", c.cur_cs)?,
        ];
        for (s, v) in sums.iter_mut().zip(terms) {
            *s += v;
        }
    }
    let [prev_laplace, prev_mc, prev_predicted, cur_laplace, cur_mc] = sums.map(|s| s / m);
    let (predicted_impr, actual_impr) = match params.rule {
        StepRule::Laplace | StepRule::Const => {
            (prev_laplace - prev_predicted, prev_laplace - cur_laplace)
        }
        StepRule::Mc => (prev_mc - prev_predicted, prev_mc - cur_mc),
    };
    if !(predicted_impr.is_finite() && actual_impr.is_finite()) {
        return Err(GpsError::Invalid(format!(
            "step adjust: improvements predicted {predicted_impr}, actual {actual_impr} are not \
             finite"
        )));
    }
    let raw = predicted_impr / (2.0 * (predicted_impr - actual_impr).max(MIN_IMPROVEMENT_GAP));
    let new_mult = match params.rule {
        StepRule::Const => 1.0,
        _ => raw.clamp(NEW_MULT_CLIP.0, NEW_MULT_CLIP.1),
    };
    Ok(StepAdjustInfo {
        prev_laplace,
        prev_mc,
        prev_predicted,
        cur_laplace,
        cur_mc,
        predicted_impr,
        actual_impr,
        new_mult,
        step_mult: (new_mult * step_mult).clamp(lo, hi),
    })
}

/// The reference's default weight of every sample and step in the S-step (`init_pol_wt`).
pub const INIT_POL_WT: f64 = 0.01;

/// The S-step's regression targets for one condition (`AlgorithmMDGPS._update_policy`): for
/// sample `n` at step `t` (row `n·T + t`), the local policy's mean action, its precision and the
/// step's weight,
///
/// ```text
/// target_mu[n·T + t] = K_t x_nt + k_t,   target_prc[n·T + t] = Σ_t⁻¹,   weights[n·T + t] = pol_wt[t].
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct SStepTargets {
    /// `N·T × dU`.
    pub target_mu: Mat<f64>,
    /// `N·T` precisions `dU × dU` (the local policy's stored `inv_pol_covar`).
    pub target_prc: Vec<Mat<f64>>,
    /// `N·T` weights, before [`crate::normalize_weights`].
    pub weights: Vec<f64>,
}

impl SStepTargets {
    /// The targets of `policy` (the C-step's new local policy, or the initial one for
    /// iteration 0's catch-up update) on the samples' `states` (`N·T × dX`, row `n·T + t`),
    /// with one weight per step `pol_wt` (`T`; the reference's is [`INIT_POL_WT`] at every step).
    ///
    /// Errors: [`GpsError::Shape`] / [`GpsError::Invalid`] on sizes that disagree with the
    /// policy's or no sample; [`GpsError::NonFinite`] on a NaN or infinity.
    pub fn new(policy: &LinGaussPolicy, states: MatRef<'_, f64>, pol_wt: &[f64]) -> Result<Self> {
        let (t_len, dx, du) = (policy.horizon(), policy.dx(), policy.du());
        check_len("S-step targets: state width", dx, states.ncols())?;
        check_len(
            "S-step targets: weights (one per step)",
            t_len,
            pol_wt.len(),
        )?;
        check_finite_mat("S-step targets: states", states)?;
        check_finite("S-step targets: weights", pol_wt)?;
        let rows = states.nrows();
        if rows == 0 || rows % t_len != 0 {
            return Err(GpsError::Invalid(format!(
                "S-step targets: {rows} state rows are not a positive whole number of samples of \
                 {t_len} steps"
            )));
        }
        let target_mu = Mat::from_fn(rows, du, |r, i| {
            let t = r % t_len;
            policy.offset(t)[i]
                + (0..dx)
                    .map(|j| policy.gain(t)[(i, j)] * states[(r, j)])
                    .sum::<f64>()
        });
        Ok(Self {
            target_mu,
            target_prc: (0..rows)
                .map(|r| policy.precision(r % t_len).to_owned())
                .collect(),
            weights: (0..rows).map(|r| pol_wt[r % t_len]).collect(),
        })
    }

    /// The training data of these targets with the samples' raw observations `obs`
    /// (`N·T × dO`, the rows of the states); [`crate::train()`] checks the sizes.
    pub fn train_data<'a>(&'a self, obs: MatRef<'a, f64>) -> TrainData<'a> {
        TrainData {
            obs,
            target_mu: self.target_mu.as_ref(),
            target_prc: &self.target_prc,
            weights: &self.weights,
        }
    }
}
