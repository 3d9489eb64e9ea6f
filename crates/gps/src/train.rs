//! One policy update (the S-step's supervised part): weight normalisation, whitening, the
//! reference's batching and Adam iterations.

use faer::{Mat, MatRef};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};
use crate::mlp::is_symmetric_positive_definite;
use crate::{Adam, NetworkPolicy};

/// The weights below which a sample does not count for the robust median.
pub const MEDIAN_FLOOR: f64 = 1e-2;

/// The reference's normalisation of the per-sample weights `w` (length `N·T`):
///
/// ```text
/// w ← w · NT / Σw;   m = median(w[w > 1e-2]);   w ← min(w, 2m);   w ← w / m
/// ```
///
/// so that the robust median is 1 and no sample weighs more than 2. The median of an even
/// count is the mean of the two middle values (numpy's). Weights must be finite and
/// non-negative with a positive sum, and at least one must exceed `1e-2` after the first
/// rescaling (the reference would take the median of nothing and train on NaN).
pub fn normalize_weights(w: &[f64]) -> Result<Vec<f64>> {
    if w.is_empty() {
        return Err(GpsError::Invalid("no sample weights".into()));
    }
    check_finite("sample weights", w)?;
    if w.iter().any(|&v| v < 0.0) {
        return Err(GpsError::Invalid(
            "sample weights must be non-negative".into(),
        ));
    }
    let sum: f64 = w.iter().sum();
    if sum <= 0.0 {
        return Err(GpsError::Invalid("sample weights sum to zero".into()));
    }
    let nt = w.len() as f64;
    let mut w: Vec<f64> = w.iter().map(|v| v * (nt / sum)).collect();
    let mut big: Vec<f64> = w.iter().copied().filter(|&v| v > MEDIAN_FLOOR).collect();
    if big.is_empty() {
        return Err(GpsError::Invalid(format!(
            "no normalised sample weight exceeds {MEDIAN_FLOOR}"
        )));
    }
    big.sort_by(f64::total_cmp);
    let k = big.len();
    let m = if k % 2 == 1 {
        big[k / 2]
    } else {
        0.5 * (big[k / 2 - 1] + big[k / 2])
    };
    for v in &mut w {
        *v = v.min(2.0 * m) / m;
    }
    Ok(w)
}

/// The reference's minibatches of one update: the `N·T` sample indices shuffled once (by a
/// ChaCha8 generator seeded with the update's seed), and batch `i` the `B` indices
/// `idx[s_i .. s_i + B]` with `s_i = (i·B) mod (⌊NT/B⌋·B)`. The `NT mod B` indices at the end of
/// the shuffled order are never used.
#[derive(Clone, Debug, PartialEq)]
pub struct Batches {
    idx: Vec<usize>,
    batch_size: usize,
    per_epoch: usize,
}

impl Batches {
    /// The batches of `nt` samples in batches of `batch_size` (`1 ≤ batch_size ≤ nt`).
    pub fn shuffled(nt: usize, batch_size: usize, seed: u64) -> Result<Self> {
        if batch_size == 0 || batch_size > nt {
            return Err(GpsError::Invalid(format!(
                "the batch size must be in 1..={nt} (the number of samples), got {batch_size}"
            )));
        }
        let mut idx: Vec<usize> = (0..nt).collect();
        idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        Ok(Self {
            idx,
            batch_size,
            per_epoch: nt / batch_size,
        })
    }

    /// The shuffled order of all `N·T` indices.
    pub fn order(&self) -> &[usize] {
        &self.idx
    }

    /// The number of batches before the order repeats (`⌊NT/B⌋`).
    pub fn per_epoch(&self) -> usize {
        self.per_epoch
    }

    /// The start `s_i` of batch `i` in [`Batches::order`].
    pub fn start(&self, i: usize) -> usize {
        (i % self.per_epoch) * self.batch_size
    }

    /// The sample indices of batch `i`.
    pub fn batch(&self, i: usize) -> &[usize] {
        let s = self.start(i);
        &self.idx[s..s + self.batch_size]
    }
}

/// The training targets of one update, `NT = N·T` samples flattened sample-major (row
/// `n·T + t` is sample `n` at step `t`).
#[derive(Clone, Copy, Debug)]
pub struct TrainData<'a> {
    /// Raw (unwhitened) observations, `NT × dO`.
    pub obs: MatRef<'a, f64>,
    /// Target mean actions (the local policies' controls), `NT × dU`.
    pub target_mu: MatRef<'a, f64>,
    /// Target precisions, `NT` symmetric positive definite `dU × dU` matrices.
    pub target_prc: &'a [Mat<f64>],
    /// Per-sample weights, `NT` (normalised by [`normalize_weights`] first).
    pub weights: &'a [f64],
}

/// The settings of one update (the reference's defaults: 5,000 iterations, batch 25, weight
/// decay 0.005; its learning rate 0.001 is [`Adam`]'s).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Adam iterations (one batch each).
    pub iterations: usize,
    /// The batch size `B`.
    pub batch_size: usize,
    /// The weight decay on every parameter.
    pub weight_decay: f64,
    /// The seed of the update's shuffle.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            iterations: 5000,
            batch_size: 25,
            weight_decay: 0.005,
            seed: 0,
        }
    }
}

/// What one update did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// The batch loss (weight decay included) before each Adam step, one per iteration.
    pub losses: Vec<f64>,
    /// Whether this update fitted the whitening (the first update of a policy).
    pub fitted_whitening: bool,
    /// The normalised sample weights folded into the precisions.
    pub weights: Vec<f64>,
}

fn validate(
    policy: &NetworkPolicy,
    adam: &Adam,
    data: &TrainData<'_>,
    cfg: &TrainConfig,
) -> Result<()> {
    let net = policy.net();
    let nt = data.obs.nrows();
    check_len("observation width", net.input_dim(), data.obs.ncols())?;
    check_len("target rows", nt, data.target_mu.nrows())?;
    check_len("target width", net.output_dim(), data.target_mu.ncols())?;
    check_len("number of precisions", nt, data.target_prc.len())?;
    check_len("number of weights", nt, data.weights.len())?;
    adam.check_state(net.params().len())?;
    check_finite_mat("observations", data.obs)?;
    check_finite_mat("target actions", data.target_mu)?;
    let d = net.output_dim();
    for (index, p) in data.target_prc.iter().enumerate() {
        check_len("precision rows", d, p.nrows())?;
        check_len("precision columns", d, p.ncols())?;
        check_finite_mat("precisions", p.as_ref())?;
        if !is_symmetric_positive_definite(p.as_ref()) {
            return Err(GpsError::NotPositiveDefinite { index });
        }
    }
    if !(cfg.weight_decay.is_finite() && cfg.weight_decay >= 0.0) {
        return Err(GpsError::Invalid(
            "weight decay must be finite and non-negative".into(),
        ));
    }
    Ok(())
}

/// One update of `policy` towards the targets: the reference's `PolicyOptTf.update` without
/// the variance step. In order:
///
/// 1. the weights are normalised ([`normalize_weights`]) and folded in, `P_i ← w_i P_i`;
/// 2. the whitening is fitted on all `NT` observations if this is the policy's first update,
///    and the observations whitened;
/// 3. the indices are shuffled once ([`Batches`]) and `cfg.iterations` Adam steps taken, step
///    `i` on batch `i` with the loss of [`crate::Mlp::loss`] and `cfg.weight_decay`.
///
/// Everything is checked first (shapes, finiteness, symmetric positive definite precisions,
/// `1 ≤ B ≤ NT`); on an error, or if the loss turns non-finite, `policy` and `adam` are left
/// as they were.
pub fn train(
    policy: &mut NetworkPolicy,
    adam: &mut Adam,
    data: &TrainData<'_>,
    cfg: &TrainConfig,
) -> Result<TrainReport> {
    validate(policy, adam, data, cfg)?;
    let nt = data.obs.nrows();
    let batches = Batches::shuffled(nt, cfg.batch_size, cfg.seed)?;
    let weights = normalize_weights(data.weights)?;
    let prc: Vec<Mat<f64>> = data
        .target_prc
        .iter()
        .zip(&weights)
        .map(|(p, &w)| p * faer::Scale(w))
        .collect();

    let mut new_policy = policy.clone();
    let mut new_adam = adam.clone();
    let (net, whitening) = new_policy.parts_mut();
    let fitted_whitening = whitening.fit_once(data.obs)?;
    let obs = whitening.apply(data.obs)?;

    let b = cfg.batch_size;
    let (d_in, d_out) = (net.input_dim(), net.output_dim());
    let mut x = Mat::<f64>::zeros(b, d_in);
    let mut u = Mat::<f64>::zeros(b, d_out);
    let mut losses = Vec::with_capacity(cfg.iterations);
    for i in 0..cfg.iterations {
        let batch = batches.batch(i);
        for (r, &s) in batch.iter().enumerate() {
            for j in 0..d_in {
                x[(r, j)] = obs[(s, j)];
            }
            for j in 0..d_out {
                u[(r, j)] = data.target_mu[(s, j)];
            }
        }
        let p: Vec<MatRef<'_, f64>> = batch.iter().map(|&s| prc[s].as_ref()).collect();
        let (loss, grad) =
            net.loss_and_gradient_unchecked(x.as_ref(), u.as_ref(), &p, cfg.weight_decay);
        if !loss.is_finite() || grad.iter().any(|g| !g.is_finite()) {
            return Err(GpsError::NonFinite {
                what: format!("loss or gradient at training iteration {i}"),
            });
        }
        losses.push(loss);
        new_adam.step_unchecked(net.params_mut(), &grad);
    }
    *policy = new_policy;
    *adam = new_adam;
    Ok(TrainReport {
        losses,
        fitted_whitening,
        weights,
    })
}
