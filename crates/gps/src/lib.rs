//! # gps — MDGPS: the neural-network global policy, its linearisation, the C-step and the step rule
//!
//! The parts of mirror descent guided policy search (MDGPS; the PILQR paper's §5, the
//! reference's semantics in docs/reference.md §8): the global policy, a neural network trained
//! by supervised learning on the local policies' controls (the S-step's update) with its
//! variance after each update; its linearisation around the samples under a constant or a GMM
//! prior; the C-step, trajectory-level LQR-FLM of each local policy against that linearisation;
//! and the step-size rule. One MDGPS iteration per condition `m` is, in the reference's order:
//!
//! ```text
//! 1. fit the dynamics F_m and the cost model c_m on the samples          (dynfit, lingauss)
//! 2. iteration 0: train the network on the initial local policies        (train, policy_variance)
//! 3. p̄_m = linearize(network on the samples, prior)                      (linearize, PolicyPriorGmm)
//! 4. iteration ≥ 1: step_mult ← step_adjust(...)                         (step_adjust)
//! 5. p_m = argmin E_p[c_m]  s.t.  Σ_t E[KL(p ‖ p̄_m)] ≤ kl_step·step_mult·T   (c_step)
//! 6. train the network on u = K_m x + k_m with precisions Σ_m⁻¹   (SStepTargets, train, policy_variance)
//! ```
//!
//! [`Mdgps`] runs that loop over all conditions (MDGPS-LQR-FLM; MDGPS-PILQR with
//! [`LocalUpdate::Pilqr`]: PILQR's `res_percent` rule and its update with the LQR-FLM step
//! against the linearisation, [`pilqr::pilqr_update_against`]; or MDGPS-PI² with
//! [`LocalUpdate::Pi2`], the reference's PIGPS: steps 4–5 replaced by PI² on the sampled costs,
//! Eq. 2–4, from the local policy, no step rule): one [`Mdgps::iterate`] on
//! the samples of every condition from any source, the targets of all conditions stacked into
//! one S-step, the state carried across iterations and serialisable ([`MdgpsState`]) so that a
//! run resumes bit for bit. Sampling is the caller's: off-policy from the local policies, or
//! on-policy from the network ([`NetworkPolicy::state_feedback`], the control of a
//! `tasks::run` rollout, with `tasks::sample_some_with`).
//!
//! `pilqr train --algo mdgps-lqr-flm | mdgps-pilqr | mdgps-pi2` drives it on the tasks (the CLI crate,
//! which also logs the network on the reacher's test set after every iteration), and
//! `pilqr eval` runs the trained network. On the reacher in the paper's Fig. 4 budget (16 conditions × 3
//! samples × 10 iterations, the 16-32-32-2 network, the GMM policy prior, `kl_step` 1 with the
//! `const` step rule), the network's mean action ends 0.057 m from the target on average over
//! the 300 seeded test episodes on ODE with seed 0 (16 % within 0.02 m; 0.054 m, 26 %, on
//! Bullet), but 0.125 m and 0.105 m with seeds 1 and 2; the whole run takes 12–19 s on 2 cores.
//! The spread comes from the local controllers: their feedforward commands grow far beyond the
//! actuators' clamp (`|k| ≈ 10` against 1), the linear dynamics fitted on the unclamped commands
//! stop describing the arm, and a C-step can end its bracket search at `η_max` with a KL far
//! above `ε` (seed 1, iteration 6, one condition). The reference's `laplace` step rule shrank
//! the step multiplier there and stalled the run near 0.15 m. MDGPS-PILQR (the `[pilqr]`
//! settings of the reacher, per-step bounds `linspace(0.4, 0.2)`) does worse so far: 0.117,
//! 0.201 and 0.187 m with seeds 0, 1, 2, its local controllers stalling near 0.15 m.
//!
//! Still to come (issue 18): reaching the paper's ≤ 0.03 m with
//! MDGPS-PILQR on both engines; the reacher rows of `docs/RESULTS.md` from `make reproduce`;
//! the door; and the S-step and linearisation benchmarks. A C-step that finds no positive-definite solution
//! (seen on the reacher with `kl_step` 3, or with the `laplace` rule in `[0.5, 3]`) ends the
//! iteration with [`GpsError::Condition`], as the reference would.
//!
//! * [`Mlp`] — ReLU hidden layers, a linear output, `f64`; weights `~ N(0, 0.01²)` and biases 0
//!   from a seed (the reference's initialisation); batches with one sample per row.
//! * [`Mlp::loss`] / [`Mlp::loss_and_gradient`] — the reference's precision-weighted loss on a
//!   batch of `B` samples and its gradient by backpropagation:
//!
//!   ```text
//!   L(θ) = Σ_b (u_b − û_b)ᵀ P_b (u_b − û_b) / (2B)  +  λ Σ_θ ½ θ²
//!   ∂L/∂Û_b = (P_b + P_bᵀ)(û_b − u_b) / (2B)
//!   ∂L/∂W_l = G_{l+1}ᵀ A_l + λ W_l,   ∂L/∂b_l = G_{l+1}ᵀ 1 + λ b_l,
//!   G_l = (G_{l+1} W_l) ⊙ [A_l > 0]
//!   ```
//!
//!   with `A_l` the batch's activations at layer `l` (`A_0 = X`) and `λ` the weight decay on
//!   every parameter, biases included (as the reference).
//! * [`Adam`] — bias-corrected Adam (`β1 = 0.9`, `β2 = 0.999`, `ε = 1e-8`) holding its moments.
//! * [`Whitening`] — `S = diag(1 / max(std, 1e-3))`, `c = −mean(o·S)` from the first batch, then
//!   frozen.
//! * [`train()`] — one update: [`normalize_weights`] (`w ← w·NT/Σw`, `m = median(w[w > 1e-2])`,
//!   `w ← min(w, 2m)/m`, `P ← w·P`), the whitening, one shuffle of the `NT` indices and the
//!   reference's batches ([`Batches`]: batch `i` is `idx[(i·B) mod (⌊NT/B⌋·B)..][..B]`, so the
//!   `NT mod B` last shuffled samples are never used), then the Adam iterations.
//! * [`linearize()`] — the network's linearisation around the samples as a TVLG policy
//!   (docs/reference.md §8, `PolicyPrior.fit`): per step a joint Gaussian on `[x_t; û_t]` under
//!   the NIW posterior of docs/reference.md §2.2 with the [`ConstantPolicyPrior`]
//!   (`Φ = strength·blockdiag(I, 1e-5 I)`, `m = 0`, `n0 = strength`), [`SIG_REG`] on every entry
//!   of the state block at `t = 0`, then `K_t = (Σ_xx⁻¹ Σ_xu)ᵀ`, `k_t = μ_u − K_t μ_x`,
//!   `S_t = Σ_uu − K_t Σ_xx K_tᵀ + mean_n Σ̂[n][t]` (equations in [`linearize`](mod@linearize)).
//!   [`PolicyPrior`] is what a prior gives the fit: one NIW prior per step.
//! * [`PolicyPriorGmm`] — the GMM policy prior (docs/reference.md §8, `PolicyPriorGMM`): a window
//!   of trajectories ([`SampleMode::Add`] keeps exactly the last `max_samples`,
//!   [`SampleMode::Replace`] the new ones), the network's mean actions recomputed on all of them
//!   at each update, `dynfit`'s [`dynfit::Gmm`] on the `[x; û]` points of every step with
//!   `K = max(2, min(max_clusters, ⌊N_w·T/min_samples_per_cluster⌋))` (warm-started unless `K`
//!   changes), and per step `dynfit::Gmm::inference` on the current points scaled by the
//!   strength (`n0 ← n0·s`, `m ← m·s`, `Φ ← Φ·m`); a JSON form of its state for resuming.
//! * [`policy_variance`] — after an update, `A = (Σ_i P_i + 2·NT·ent_reg·11ᵀ)/Σ_i w_i` over the
//!   unweighted target precisions and the normalised weights, `var = 1/diag(A)`.
//! * [`c_step`] — the C-step: `kl_lqr`'s trajectory-level search against `p̄`, on the augmented
//!   cost `fCm = (Cm + η PKLm)/(η + ν)`, `fcv = (cv + η PKLv)/(η + ν)`
//!   ([`kl_lqr::LqrProblem::augmented_cost`]), with `ε = kl_step·step_mult·T`.
//! * [`step_adjust`] — the step rule (`'laplace'`, or `'mc'`), with [`laplace_cost`] `= Σ_t` of
//!   the Laplace estimate: `predicted = L(p̄_prev) − L(p_prev)` under the previous model,
//!   `actual = L(p̄_prev) − L(p̄_cur)` (the last under the current model),
//!   `step_mult ← clip(clip(predicted/(2·max(1e-4, predicted − actual)), 0.1, 5)·step_mult,
//!   min_step_mult, max_step_mult)`, the costs averaged over the conditions.
//! * [`SStepTargets`] — the S-step's targets from a local policy: `û = K_t x + k_t`, precision
//!   `Σ_t⁻¹`, weight `pol_wt[t]` ([`INIT_POL_WT`]) per sample and step, as [`TrainData`].
//! * [`NetworkPolicy`] — the network behind its whitening with its diagonal variance
//!   ([`INIT_VAR`] until the first update), sampled as `u = û(o) + diag(√var)·ε`, with a JSON
//!   (and serde) form that round-trips bit for bit.
//! * [`Mdgps`] — the iteration driver ([`driver`](mod@driver)): dynamics fit per condition
//!   (`pilqr`'s [`pilqr::DynamicsModel`], GMM prior kept), the catch-up update at iteration 0,
//!   the linearisation under the constant or a per-condition GMM prior
//!   ([`PolicyPriorConfig`]), the step rule from iteration 1, the C-step per condition, one
//!   S-step on every condition's targets and the variance; settings in [`MdgpsConfig`]
//!   (the reference's defaults, the paper's 32-32 network).
//!
//! Every entry point checks its input and returns a typed [`GpsError`] (shapes, non-finite
//! values, precisions that are not symmetric positive definite, bad settings) rather than
//! panicking.
//!
//! ## Why no ML framework
//! The network is small (two hidden layers of 32 or 100 units) and its update is a few thousand
//! Adam steps on batches of 25, so a framework would buy little and cost much: the workspace
//! computes in `f64` and bit-reproducibly (a `--resume`d run repeats every number), which the
//! Rust frameworks (burn, candle, tch) do not promise on CPU without care; the loss is the
//! reference's custom precision-weighted one, which would need a custom op or autodiff graph
//! anyway; and any of them would add minutes and hundreds of crates to a build that is faer's
//! today. Here the products go through `dense::matmul` (sequential; at training batch sizes its
//! own register-blocked kernel, which gives the same bits at every SIMD level, and faer's
//! beyond) and the rest are plain loops, checked against finite differences by the tests.
//!
//! Observations are whitened in every dimension (the reference whitens its state dimensions,
//! `x_idx`, which are all of them for the low-dimensional tasks).
//!
//! ## Example
//! A seeded 2-8-8-1 network fitted to `u = o₀ − o₁` for a few hundred steps:
//!
//! ```
//! # fn main() -> Result<(), gps::GpsError> {
//! use faer::Mat;
//! use gps::{train, Adam, Mlp, NetworkPolicy, TrainConfig, TrainData};
//!
//! let nt = 64;
//! let obs = Mat::from_fn(nt, 2, |i, j| ((i * (j + 3)) % 11) as f64 / 5.0 - 1.0);
//! let target = Mat::from_fn(nt, 1, |i, _| obs[(i, 0)] - obs[(i, 1)]);
//! let prc = vec![Mat::<f64>::identity(1, 1); nt];
//! let weights = vec![1.0; nt];
//! let data = TrainData { obs: obs.as_ref(), target_mu: target.as_ref(), target_prc: &prc, weights: &weights };
//!
//! let mut policy = NetworkPolicy::new(Mlp::new(&[2, 8, 8, 1], 7)?);
//! let mut adam = Adam::new(policy.net().params().len(), 1e-2)?;
//! let cfg = TrainConfig { iterations: 300, batch_size: 16, weight_decay: 0.0, seed: 1 };
//! let report = train(&mut policy, &mut adam, &data, &cfg)?;
//! assert!(report.fitted_whitening);
//!
//! let first = report.losses[0];
//! let last = report.losses[report.losses.len() - 1];
//! assert!(last < 0.1 * first, "loss {first} → {last}");
//! let u = policy.act(obs.as_ref())?;
//! assert_eq!((u.nrows(), u.ncols()), (nt, 1));
//!
//! // The JSON form restores every bit.
//! let back = NetworkPolicy::from_json(&policy.to_json()?)?;
//! assert_eq!(back, policy);
//! # Ok(())
//! # }
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod adam;
pub mod driver;
pub mod error;
pub mod linearize;
pub mod mdgps;
pub mod mlp;
pub mod policy;
pub mod prior_gmm;
pub mod train;
pub mod variance;
pub mod whitening;

pub use adam::Adam;
pub use driver::{
    state_rows, update_seed, ConditionBatch, ConditionReport, LocalUpdate, Mdgps, MdgpsConfig,
    MdgpsReport, MdgpsState, PerStepState, PilqrCStep, PolicyPriorConfig, PreviousCondition,
};
pub use error::{GpsError, Result};
pub use linearize::{
    linearize, linearize_with_priors, ConstantPolicyPrior, PolicyFitData, PolicyPrior,
    DEFAULT_STRENGTH, PRIOR_COND, SIG_REG,
};
pub use mdgps::{
    c_step, laplace_cost, step_adjust, CStepParams, SStepTargets, StepAdjustCondition,
    StepAdjustInfo, StepAdjustParams, StepRule, INIT_POL_WT, MIN_IMPROVEMENT_GAP, NEW_MULT_CLIP,
};
pub use mlp::{Mlp, INIT_STD, MAX_PARAMS};
pub use policy::{NetworkPolicy, INIT_VAR};
pub use prior_gmm::{PolicyPriorGmm, PolicyPriorGmmParams, PriorSamples, SampleMode};
pub use train::{
    normalize_weights, train, Batches, TrainConfig, TrainData, TrainReport, MEDIAN_FLOOR,
};
pub use variance::policy_variance;
pub use whitening::{Whitening, MIN_STD};
