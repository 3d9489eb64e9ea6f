//! The multilayer perceptron: seeded initialisation, the batched forward pass, the reference's
//! precision-weighted loss and its gradient by backpropagation.
//!
//! Batches are faer matrices (column-major storage) with **one sample per row**: observations
//! `X` are `B × d_in`, outputs `Û` are `B × d_out`, like the reference's `(N·T, dO)` arrays.

use faer::{Accum, Mat, MatMut, MatRef};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{check_finite, check_finite_mat, check_len, GpsError, Result};

/// The standard deviation of the initial weights (the reference's `init_weights`, std 0.01;
/// biases start at 0).
pub const INIT_STD: f64 = 0.01;

/// The largest number of parameters a network may have (2²⁸, 2 GiB of `f64`): larger sizes
/// are an input error, not an allocation failure.
pub const MAX_PARAMS: usize = 1 << 28;

/// An MLP with ReLU hidden layers and a linear output layer, in `f64`.
///
/// Layer `l` maps `n_l` inputs to `n_{l+1}` outputs by `z = W_l a + b_l` with `W_l` of shape
/// `n_{l+1} × n_l`. All parameters live in one flat vector ([`Mlp::params`]), layer after layer,
/// each layer as `W_l` in column-major order followed by `b_l`; gradients ([`Mlp::loss_and_gradient`])
/// and the Adam moments ([`crate::Adam`]) use the same layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    params: Vec<f64>,
}

/// The number of parameters of an MLP with layer sizes `sizes` (`[d_in, hidden…, d_out]`).
fn count_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[1] * w[0] + w[1]).sum()
}

fn check_sizes(sizes: &[usize]) -> Result<()> {
    if sizes.len() < 2 {
        return Err(GpsError::Invalid(format!(
            "an MLP needs at least an input and an output size, got {} sizes",
            sizes.len()
        )));
    }
    if let Some(l) = sizes.iter().position(|&n| n == 0) {
        return Err(GpsError::Invalid(format!("layer size {l} is zero")));
    }
    let total = sizes.windows(2).try_fold(0usize, |acc, w| {
        w[1].checked_mul(w[0])
            .and_then(|n| n.checked_add(w[1]))
            .and_then(|n| n.checked_add(acc))
    });
    if total.is_none_or(|n| n > MAX_PARAMS) {
        return Err(GpsError::Invalid(format!(
            "an MLP of sizes {sizes:?} has more than {MAX_PARAMS} parameters"
        )));
    }
    Ok(())
}

impl Mlp {
    /// A network with layer sizes `sizes = [d_in, h_1, …, h_k, d_out]` (e.g. `[dO, 32, 32, dU]`
    /// for the reacher), weights drawn i.i.d. from `N(0, INIT_STD²)` by a ChaCha8 generator seeded
    /// with `seed` (layer after layer, in the storage order of [`Mlp::params`]) and biases 0.
    pub fn new(sizes: &[usize], seed: u64) -> Result<Self> {
        check_sizes(sizes)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, INIT_STD)
            .map_err(|e| GpsError::Invalid(format!("initial distribution: {e}")))?;
        let mut params = Vec::with_capacity(count_params(sizes));
        for w in sizes.windows(2) {
            params.extend((0..w[1] * w[0]).map(|_| normal.sample(&mut rng)));
            params.extend(std::iter::repeat_n(0.0, w[1]));
        }
        Ok(Self {
            sizes: sizes.to_vec(),
            params,
        })
    }

    /// A network with the given sizes and parameters (in the layout of [`Mlp::params`]).
    pub fn from_params(sizes: &[usize], params: Vec<f64>) -> Result<Self> {
        check_sizes(sizes)?;
        check_len("MLP parameter vector", count_params(sizes), params.len())?;
        check_finite("MLP parameters", &params)?;
        Ok(Self {
            sizes: sizes.to_vec(),
            params,
        })
    }

    /// The layer sizes `[d_in, hidden…, d_out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The input dimension `d_in`.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// The output dimension `d_out`.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// The number of affine layers (hidden layers + 1).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// All parameters, flat: for each layer `W_l` (column-major) then `b_l`.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// The parameters, mutable (an optimiser's step).
    pub fn params_mut(&mut self) -> &mut [f64] {
        &mut self.params
    }

    /// The offsets of layer `l`'s weight, bias, and end in the flat vector.
    fn offsets(&self, l: usize) -> (usize, usize, usize) {
        let start = count_params(&self.sizes[..=l]);
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        let b = start + n_out * n_in;
        (start, b, b + n_out)
    }

    /// The weight matrix `W_l` (`n_{l+1} × n_l`), or `None` if `l ≥ num_layers()`.
    pub fn weight(&self, l: usize) -> Option<MatRef<'_, f64>> {
        (l < self.num_layers()).then(|| self.w(l))
    }

    /// The bias `b_l` (`n_{l+1}`), or `None` if `l ≥ num_layers()`.
    pub fn bias(&self, l: usize) -> Option<&[f64]> {
        (l < self.num_layers()).then(|| self.b(l))
    }

    /// `W_l` for `l < num_layers()`.
    pub(crate) fn w(&self, l: usize) -> MatRef<'_, f64> {
        let (w, b, _) = self.offsets(l);
        MatRef::from_column_major_slice(&self.params[w..b], self.sizes[l + 1], self.sizes[l])
    }

    /// `b_l` for `l < num_layers()`.
    pub(crate) fn b(&self, l: usize) -> &[f64] {
        let (_, b, e) = self.offsets(l);
        &self.params[b..e]
    }

    fn check_input(&self, x: MatRef<'_, f64>) -> Result<()> {
        check_len("observation batch width", self.input_dim(), x.ncols())?;
        if x.nrows() == 0 {
            return Err(GpsError::Invalid("empty batch".into()));
        }
        check_finite_mat("observations", x)
    }

    /// The activations of every layer: `[X, A_1, …, A_{L−1}, Û]`.
    fn activations(&self, x: MatRef<'_, f64>) -> Vec<Mat<f64>> {
        let mut acts = Vec::with_capacity(self.sizes.len());
        acts.push(x.to_owned());
        for l in 0..self.num_layers() {
            let prev = &acts[l];
            let mut z = Mat::<f64>::zeros(prev.nrows(), self.sizes[l + 1]);
            dense::matmul(
                z.as_mut(),
                Accum::Replace,
                prev.as_ref(),
                self.w(l).transpose(),
                1.0,
            );
            let hidden = l + 1 < self.num_layers();
            for (j, &bj) in self.b(l).iter().enumerate() {
                for v in z.col_mut(j).iter_mut() {
                    *v += bj;
                    if hidden && *v <= 0.0 {
                        *v = 0.0;
                    }
                }
            }
            acts.push(z);
        }
        acts
    }

    /// The outputs `Û` (`B × d_out`) for the observations `X` (`B × d_in`, one sample per row).
    pub fn forward(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        self.check_input(x)?;
        let mut acts = self.activations(x);
        Ok(acts.pop().unwrap_or_else(|| Mat::zeros(0, 0)))
    }

    fn check_targets(&self, x: MatRef<'_, f64>, u: MatRef<'_, f64>, n_prec: usize) -> Result<()> {
        self.check_input(x)?;
        check_len("target batch rows", x.nrows(), u.nrows())?;
        check_len("target batch width", self.output_dim(), u.ncols())?;
        check_len("number of precisions", x.nrows(), n_prec)?;
        check_finite_mat("target actions", u)
    }

    /// The reference's loss on a batch of `B` samples:
    ///
    /// `L = Σ_b (u_b − û_b)ᵀ P_b (u_b − û_b) / (2B) + weight_decay · Σ_θ ½ θ²`
    ///
    /// with `û_b` the network's output for row `b` of `x`, `u_b` row `b` of `u` and `P_b =
    /// precisions[b]` (`d_out × d_out`); the weight decay runs over every parameter, biases
    /// included (the reference adds `tf.nn.l2_loss` of every variable).
    pub fn loss(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        precisions: &[Mat<f64>],
        weight_decay: f64,
    ) -> Result<f64> {
        let refs: Vec<MatRef<'_, f64>> = precisions.iter().map(|p| p.as_ref()).collect();
        self.check_targets(x, u, refs.len())?;
        check_precisions(&refs, self.output_dim())?;
        check_weight_decay(weight_decay)?;
        let acts = self.activations(x);
        Ok(self.data_loss(&acts, u, &refs).0 + self.decay_loss(weight_decay))
    }

    /// [`Mlp::loss`] and its gradient with respect to every parameter (the layout of
    /// [`Mlp::params`]), by backpropagation through the batch.
    pub fn loss_and_gradient(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        precisions: &[Mat<f64>],
        weight_decay: f64,
    ) -> Result<(f64, Vec<f64>)> {
        let refs: Vec<MatRef<'_, f64>> = precisions.iter().map(|p| p.as_ref()).collect();
        self.check_targets(x, u, refs.len())?;
        check_precisions(&refs, self.output_dim())?;
        check_weight_decay(weight_decay)?;
        Ok(self.loss_and_gradient_unchecked(x, u, &refs, weight_decay))
    }

    fn decay_loss(&self, weight_decay: f64) -> f64 {
        weight_decay * 0.5 * self.params.iter().map(|t| t * t).sum::<f64>()
    }

    /// The data term and `∂/∂Û` of it.
    fn data_loss(
        &self,
        acts: &[Mat<f64>],
        u: MatRef<'_, f64>,
        precisions: &[MatRef<'_, f64>],
    ) -> (f64, Mat<f64>) {
        let out = &acts[acts.len() - 1];
        let (b_len, d) = (out.nrows(), out.ncols());
        let scale = 1.0 / (2.0 * b_len as f64);
        let mut g = Mat::<f64>::zeros(b_len, d);
        let mut total = 0.0;
        let mut r = vec![0.0; d];
        for b in 0..b_len {
            for (i, ri) in r.iter_mut().enumerate() {
                *ri = out[(b, i)] - u[(b, i)];
            }
            let p = precisions[b];
            for i in 0..d {
                let mut row = 0.0; // (P r)_i
                let mut sym = 0.0; // ((P + Pᵀ) r)_i
                for k in 0..d {
                    row += p[(i, k)] * r[k];
                    sym += (p[(i, k)] + p[(k, i)]) * r[k];
                }
                total += r[i] * row;
                g[(b, i)] = sym * scale;
            }
        }
        (total * scale, g)
    }

    pub(crate) fn loss_and_gradient_unchecked(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        precisions: &[MatRef<'_, f64>],
        weight_decay: f64,
    ) -> (f64, Vec<f64>) {
        let acts = self.activations(x);
        let (data, mut g) = self.data_loss(&acts, u, precisions);
        let loss = data + self.decay_loss(weight_decay);
        let mut grad: Vec<f64> = self.params.iter().map(|t| weight_decay * t).collect();
        for l in (0..self.num_layers()).rev() {
            let (w_off, b_off, end) = self.offsets(l);
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            // ∂L/∂W_l = Gᵀ A_l (+ the decay already in `grad`). Gᵀ is copied to column-major
            // storage so that the product stays on dense's own kernel (the same bits at every
            // SIMD level) at batch sizes up to its `KERNEL_MAX_LHS`.
            let gt = g.transpose().to_owned();
            let dw = MatMut::from_column_major_slice_mut(&mut grad[w_off..b_off], n_out, n_in);
            dense::matmul(dw, Accum::Add, gt.as_ref(), acts[l].as_ref(), 1.0);
            for (j, db) in grad[b_off..end].iter_mut().enumerate() {
                *db += g.col(j).iter().sum::<f64>();
            }
            if l > 0 {
                // ∂L/∂A_l = G W_l, then through the ReLU (A_l > 0 exactly where Z_l > 0).
                let mut next = Mat::<f64>::zeros(g.nrows(), n_in);
                dense::matmul(next.as_mut(), Accum::Replace, g.as_ref(), self.w(l), 1.0);
                let a = &acts[l];
                for j in 0..n_in {
                    for b in 0..next.nrows() {
                        if a[(b, j)] <= 0.0 {
                            next[(b, j)] = 0.0;
                        }
                    }
                }
                g = next;
            }
        }
        (loss, grad)
    }
}

fn check_weight_decay(weight_decay: f64) -> Result<()> {
    if weight_decay.is_finite() && weight_decay >= 0.0 {
        Ok(())
    } else {
        Err(GpsError::Invalid(format!(
            "weight decay must be finite and non-negative, got {weight_decay}"
        )))
    }
}

/// Shapes and finiteness of the precisions (their definiteness is checked by the training
/// entry point, [`crate::train()`]).
fn check_precisions(precisions: &[MatRef<'_, f64>], d: usize) -> Result<()> {
    for p in precisions {
        check_len("precision rows", d, p.nrows())?;
        check_len("precision columns", d, p.ncols())?;
        check_finite_mat("precisions", *p)?;
    }
    Ok(())
}

/// Whether `p` is symmetric (to `1e-10` relative to its largest entry) and positive definite
/// (a Cholesky factorisation succeeds with positive pivots).
pub(crate) fn is_symmetric_positive_definite(p: MatRef<'_, f64>) -> bool {
    let d = p.nrows();
    if p.ncols() != d {
        return false;
    }
    let max = (0..d)
        .flat_map(|j| p.col(j).iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    for i in 0..d {
        for j in 0..i {
            if (p[(i, j)] - p[(j, i)]).abs() > 1e-10 * max {
                return false;
            }
        }
    }
    let mut l = vec![0.0; d * d];
    for j in 0..d {
        let mut s = p[(j, j)];
        for k in 0..j {
            s -= l[j * d + k] * l[j * d + k];
        }
        if !(s.is_finite() && s > 0.0) {
            return false;
        }
        let ljj = s.sqrt();
        l[j * d + j] = ljj;
        for i in j + 1..d {
            let mut s = p[(i, j)];
            for k in 0..j {
                s -= l[i * d + k] * l[j * d + k];
            }
            l[i * d + j] = s / ljj;
        }
    }
    true
}
