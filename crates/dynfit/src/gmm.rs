//! Gaussian mixture model over `D`-vectors fitted by EM (docs/reference.md §2.2 "EM" and "Inference";
//! `utility/gmm.py`), with the reference's initialisation, warm start, frozen `N_gmm`, reboot of
//! tiny clusters, and a switchable stop rule (§13 rows 7 and 9).
//!
//! Data are `Npts × D` (one point per row). The E-step and M-step run on `dense::gemm`'s kernel
//! and faer:
//!
//! * E-step, per cluster `k`: `Σ_k = L_k L_kᵀ` and the explicit inverse `L_k⁻¹` (`D³/3` flops
//!   each, once per iteration; faer); then, per block of `min(256, 8192 / D)` points (the kernel's
//!   largest left factor, which stays in cache across the clusters), `Z = (Y − 1μ_kᵀ) L_k⁻ᵀ` as
//!   one product with an upper-triangular right factor (`dense::gemm::matmul_upper_rhs`; the
//!   equivalent triangular solve with `Npts` right-hand sides was slower);
//!   `log p_nk = −½D log 2π − Σ_j log L_k,jj − ½‖z_n‖² + log π_k`;
//!   `ll = Σ_n logsumexp_k log p_nk`.
//! * M-step: `r_nk = exp(log p_nk − lse_n)`; `w_nk = r_nk / Σ_n r_nk` (in log space);
//!   `log π_k = log Σ_n r_nk` normalised; clusters with `π_k < 1e-4/K` get `w_nk = 1/Npts`;
//!   `μ = Wᵀ Y` (one faer product for all clusters); `Σ_k = Σ_n w_nk (y_n−μ_k)(y_n−μ_k)ᵀ + 1e-6 I`
//!   as a weighted Gram product (lower triangle, mirrored; summed over chunks of `8192 / D`
//!   points) over the points with `w_nk > 1e-30` (`WEIGHT_CUTOFF`: the rest change `Σ_k` far
//!   below round-off). Centring first is the same as the reference's `Σ w y yᵀ − μμᵀ` in exact
//!   arithmetic and loses fewer digits.
//!
//! FLOPs per EM iteration ≈ `2·K·Npts·D²` dense (triangular product `K·Npts·D²` + Gram
//! `K·Npts·D²`), i.e. 0.44 GFLOP at `K = 20`, `Npts = 1881`, `D = 76`; the Gram part shrinks with
//! the fraction of non-negligible responsibilities (≈ 10 % of the `(n, k)` pairs there).
//!
//! **Threads.** The factorisations and the M-step split the clusters, the E-step the blocks of
//! points, into one contiguous group per thread of the current rayon pool (the one a caller
//! entered with `ThreadPool::install`, else the global pool). Each cluster's and each point's
//! numbers are computed by the same operations whatever the split, and the sums across them
//! (`ll`, the total mass) run sequentially, so the results are bit for bit the same for any
//! number of threads.
//!
//! Element-wise passes (centring, squared norms, weighting) run under pulp's run-time dispatch
//! (AVX2 instead of baseline SSE2). faer's kernels are called through `dense::faer_kernels`,
//! which clears the upper SIMD state after each (without that the scalar code after faer's
//! AVX-512 kernels, `exp` included, ran ≈ 20× slower).

use dense::faer_kernels::{invert_lower_triangular, matmul, triangular_matmul};
use faer::dyn_stack::MemBuffer;
use faer::linalg::matmul::triangular::BlockStructure;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::traits::pulp::{Arch, Simd, WithSimd};
use faer::{Accum, Mat, MatMut, MatRef, Par, RowRef};
use lingauss::linalg::{mat_from_rows, mat_to_rows};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{DynFitError, Result};
use crate::niw::NiwPrior;
use crate::params::{EmParams, EmStop};
use dense::gemm::{matmul_upper_rhs, Part, KERNEL_MAX_LHS};
use lingauss::linalg::mirror_lower;

use crate::util::{
    check_finite, check_shape, chol_buffer, chol_in_place, col_slice, col_slice_mut, even_ranges,
    exp_or_zero, logsumexp, workers,
};
use rayon::prelude::*;

/// Diagonal added to every initial cluster covariance (the reference's `2e-6 I`).
pub const INIT_SIGMA_REG: f64 = 2e-6;
/// Diagonal added to every M-step cluster covariance (the reference's `1e-6 I`).
pub const MSTEP_SIGMA_REG: f64 = 1e-6;
/// Clusters with mass below `REBOOT_MASS / K` are rebooted (uniform weights).
pub const REBOOT_MASS: f64 = 1e-4;
/// Floor of a cluster's log mass, binding only where the log mass would be `−∞` (every
/// log-responsibility of the cluster `−∞`), so the GMM state stays finite and serialisable. A
/// cluster that loses (almost) all responsibility keeps its log mass in log space, however far
/// below `ln f64::MIN_POSITIVE` it falls, as the reference's does: its log-densities next
/// E-step, and so the responsibilities and the log-likelihood, depend on it.
pub const LOGMASS_FLOOR: f64 = f64::MIN;
/// M-step points with a normalised weight `w_nk ≤ WEIGHT_CUTOFF` are left out of `Σ_k`. With
/// `Σ_n w_nk = 1`, such a point changes `Σ_k` (in the metric of `Σ_k`) by `w_nk m²`, `m` its
/// Mahalanobis distance, so all `Npts` of them together by less than `Npts · 1e-30 · max m²`:
/// below the `O(D·ε)` round-off of the sum itself unless a point lies `~10⁷` standard deviations
/// out (whose weight then underflows to exactly 0 anyway). Responsibilities are mostly negligible
/// (≈ 90 % of the `(n, k)` pairs at the pusher size), which makes the M-step Gram products that
/// much cheaper.
const WEIGHT_CUTOFF: f64 = 1e-30;
/// Most rows per block of the E-step. A block's centred copy is the left factor of
/// `dense::gemm`'s kernel, so it holds at most `KERNEL_MAX_LHS / D` rows (107 at `D = 76`), and it
/// stays in cache across the `K` clusters.
const LOG_OBS_BLOCK: usize = 256;
/// Random initial assignments are redrawn (from the same seeded stream) at most this many times
/// when a cluster comes out empty.
pub const MAX_INIT_DRAWS: usize = 1000;

/// How a GMM is initialised when there is no previous GMM or `K` changed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ClusterInit {
    /// Uniform random cluster per point from `ChaCha8Rng::seed_from_u64(seed)` (the reference
    /// draws `np.random.randint(0, K, N)`). A draw leaving a cluster empty is redrawn from the
    /// same stream (the reference would produce NaN).
    Seeded(u64),
    /// An explicit assignment, one cluster index `< K` per point, points in data order
    /// (sample-major for the dynamics prior). Used to replay the reference's recorded
    /// `gmm_init_cluster_idx`.
    Assignment(Vec<usize>),
}

/// Why EM stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EmStopReason {
    /// The convergence test of the stop rule fired.
    Converged,
    /// The log-likelihood decreased.
    Decreased,
    /// `max_iterations` reached (the last M-step was applied).
    MaxIterations,
}

/// What an EM run did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmInfo {
    /// Whether the GMM was (re-)initialised before EM (false: warm start).
    pub initialized: bool,
    /// Number of clusters `K`.
    pub num_clusters: usize,
    /// Number of data points.
    pub num_points: usize,
    /// Number of E-steps (= `log_likelihoods.len()`; the reference's stopping `itr` + 1 when it
    /// stops early).
    pub iterations: usize,
    /// Number of M-steps applied (`iterations − 1` on an early stop, `iterations` at the cap).
    pub m_steps: usize,
    /// Log-likelihood `Σ_n logsumexp_k log p_nk` of every E-step.
    pub log_likelihoods: Vec<f64>,
    /// Why EM stopped.
    pub stop: EmStopReason,
}

/// A Gaussian mixture: means `μ_k` (`K × D`), covariances `Σ_k` (`D × D`), log masses
/// `log π_k` (`K`), and `N_gmm`, the number of points at initialisation, kept across warm starts
/// (it normalises `n0` in [`Gmm::inference`]).
///
/// JSON form: `{"mu": [K][D], "sigma": [K][D][D], "logmass": [K], "N": N_gmm}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GmmJson", into = "GmmJson")]
pub struct Gmm {
    mu: Mat<f64>,
    /// `D² × K`: column `k` is `Σ_k` in column-major order.
    sigma: Mat<f64>,
    logmass: Vec<f64>,
    n_init: usize,
}

/// Inverse Cholesky factors `L_k⁻¹` of every cluster (lower triangles; stacked like
/// [`Gmm::sigma`]), with `½ log det Σ_k`.
pub(crate) struct Factors {
    /// `D² × K`: column `k` is `L_k⁻¹` in column-major order (lower triangle only).
    Linv: Mat<f64>,
    half_logdet: Vec<f64>,
    /// One factorisation scratch per worker (at most one per cluster).
    scratch: Vec<CholScratch>,
}

/// Scratch of one Cholesky factorisation of a `D × D` covariance.
struct CholScratch {
    L: Mat<f64>,
    buf: MemBuffer,
}

impl Factors {
    pub(crate) fn new(k: usize, d: usize) -> Self {
        Self {
            Linv: Mat::zeros(d * d, k),
            half_logdet: vec![0.0; k],
            scratch: (0..workers().min(k).max(1))
                .map(|_| CholScratch {
                    L: Mat::zeros(d, d),
                    buf: chol_buffer(d),
                })
                .collect(),
        }
    }
}

/// Scratch of [`Gmm::log_obs`] for one worker: one block of `B` points, centred (`zc`) and
/// whitened (`z`), and their squared norms.
pub(crate) struct Whitening {
    zc: Mat<f64>,
    z: Mat<f64>,
    sq: Vec<f64>,
}

impl Whitening {
    /// One scratch per worker (at most one per block) for `npts` points of dimension `d`, in
    /// blocks of `min(npts, KERNEL_MAX_LHS / d, LOG_OBS_BLOCK)` rows (at least one).
    pub(crate) fn per_worker(npts: usize, d: usize) -> Vec<Self> {
        let rows = (KERNEL_MAX_LHS / d.max(1))
            .min(LOG_OBS_BLOCK)
            .min(npts)
            .max(1);
        (0..workers().min(npts.div_ceil(rows)).max(1))
            .map(|_| Self {
                zc: Mat::zeros(rows, d),
                z: Mat::zeros(rows, d),
                sq: vec![0.0; rows],
            })
            .collect()
    }
}

/// Scratch of one worker of the M-step's covariances.
struct GramScratch {
    /// Indices of the points a cluster's covariance is accumulated over (capacity `Npts`).
    active: Vec<usize>,
    /// Gathered weighted points (`D × Npts`, the first columns used).
    zt: Mat<f64>,
    /// One cluster's mean, contiguous (`D`).
    mu_c: Vec<f64>,
}

/// Scratch of the EM loop for `Npts` points, `K` clusters, dimension `D`; made once per run.
struct EmWorkspace {
    /// E-step blocks, one per worker.
    whitening: Vec<Whitening>,
    /// The data transposed (`D × Npts`: one point per column, contiguous).
    data_t: Mat<f64>,
    /// M-step covariance scratch, one per worker (at most one per cluster).
    gram: Vec<GramScratch>,
    logobs: Mat<f64>,
    W: Mat<f64>,
    lse: Vec<f64>,
    lmass: Vec<f64>,
    Mu: Mat<f64>,
    factors: Factors,
}

impl Gmm {
    /// Builds a GMM from its parts, checking shapes, finiteness and `N_gmm ≥ 1`:
    /// `mu` `K × D`, `sigma[k]` `D × D`, `logmass` `K`.
    pub fn from_parts(
        mu: Mat<f64>,
        sigma: Vec<Mat<f64>>,
        logmass: Vec<f64>,
        n_init: usize,
    ) -> Result<Self> {
        let (k, d) = (mu.nrows(), mu.ncols());
        if k == 0 || d == 0 {
            return Err(DynFitError::Shape {
                what: "gmm.mu".to_owned(),
                expected: "[K ≥ 1, D ≥ 1]".to_owned(),
                found: format!("[{k}, {d}]"),
            });
        }
        check_finite(|| "gmm.mu".to_owned(), mu.as_ref())?;
        if sigma.len() != k || logmass.len() != k {
            return Err(DynFitError::Shape {
                what: "gmm.sigma / gmm.logmass".to_owned(),
                expected: format!("[{k}]"),
                found: format!("[{}] / [{}]", sigma.len(), logmass.len()),
            });
        }
        let mut stacked = Mat::zeros(d * d, k);
        for (c, s) in sigma.iter().enumerate() {
            check_shape(|| format!("gmm.sigma[{c}]"), s.as_ref(), d, d)?;
            check_finite(|| format!("gmm.sigma[{c}]"), s.as_ref())?;
            sigma_view_mut(&mut stacked, c, d).copy_from(s);
        }
        for (c, &l) in logmass.iter().enumerate() {
            if !l.is_finite() {
                return Err(DynFitError::NonFinite {
                    what: "gmm.logmass".to_owned(),
                    row: c,
                    col: 0,
                    value: l,
                });
            }
        }
        if n_init == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "gmm.N",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(Self {
            mu,
            sigma: stacked,
            logmass,
            n_init,
        })
    }

    /// Initialises a `K`-cluster GMM on `data` (`Npts × D`) from a cluster assignment
    /// (docs/reference.md §2.2 "Initialisation"): `μ_k` = mean of its points,
    /// `Σ_k = (1/K) Σ (y−μ_k)(y−μ_k)ᵀ + 2e-6 I` (note `1/K`, not `1/n_k`), `π_k = 1/K`,
    /// `N_gmm = Npts`.
    pub fn initialize(data: MatRef<'_, f64>, k: usize, init: &ClusterInit) -> Result<Self> {
        let (npts, d) = (data.nrows(), data.ncols());
        check_finite(|| "gmm data".to_owned(), data)?;
        if k == 0 {
            return Err(DynFitError::InvalidParameter {
                name: "K",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if npts < k {
            return Err(DynFitError::TooFewSamples {
                what: format!("GMM data points for K = {k}"),
                found: npts,
                min: k,
            });
        }
        let assign = match init {
            ClusterInit::Assignment(a) => {
                if a.len() != npts {
                    return Err(DynFitError::Shape {
                        what: "ClusterInit::Assignment".to_owned(),
                        expected: format!("[{npts}]"),
                        found: format!("[{}]", a.len()),
                    });
                }
                if let Some((index, &cluster)) = a.iter().enumerate().find(|(_, &c)| c >= k) {
                    return Err(DynFitError::AssignmentOutOfRange {
                        what: "ClusterInit::Assignment".to_owned(),
                        index,
                        cluster,
                        k,
                    });
                }
                if let Some(cluster) = first_empty(a, k) {
                    return Err(DynFitError::EmptyCluster {
                        what: "ClusterInit::Assignment".to_owned(),
                        cluster,
                        k,
                    });
                }
                a.clone()
            }
            ClusterInit::Seeded(seed) => {
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                let mut a = vec![0usize; npts];
                let mut empty = Some(0);
                for _ in 0..MAX_INIT_DRAWS {
                    for v in a.iter_mut() {
                        *v = rng.random_range(0..k);
                    }
                    empty = first_empty(&a, k);
                    if empty.is_none() {
                        break;
                    }
                }
                if let Some(cluster) = empty {
                    return Err(DynFitError::EmptyCluster {
                        what: "ClusterInit::Seeded".to_owned(),
                        cluster,
                        k,
                    });
                }
                a
            }
        };
        let mut mu = Mat::<f64>::zeros(k, d);
        let mut sigma = Mat::<f64>::zeros(d * d, k);
        let kf = k as f64;
        for c in 0..k {
            let idx: Vec<usize> = (0..npts).filter(|&n| assign[n] == c).collect();
            let nc = idx.len() as f64;
            let mut diff = Mat::<f64>::zeros(idx.len(), d);
            for j in 0..d {
                let m = idx.iter().map(|&n| data[(n, j)]).sum::<f64>() / nc;
                mu[(c, j)] = m;
                for (r, &n) in idx.iter().enumerate() {
                    diff[(r, j)] = data[(n, j)] - m;
                }
            }
            let mut s = sigma_view_mut(&mut sigma, c, d);
            triangular_matmul(
                s.rb_mut(),
                BlockStructure::TriangularLower,
                Accum::Replace,
                diff.transpose(),
                BlockStructure::Rectangular,
                diff.as_ref(),
                BlockStructure::Rectangular,
                1.0 / kf,
                Par::Seq,
            );
            mirror_lower(s.rb_mut());
            for j in 0..d {
                s[(j, j)] += INIT_SIGMA_REG;
            }
        }
        Ok(Self {
            mu,
            sigma,
            logmass: vec![(1.0 / kf).ln(); k],
            n_init: npts,
        })
    }

    /// Number of clusters `K`.
    pub fn num_clusters(&self) -> usize {
        self.mu.nrows()
    }
    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.mu.ncols()
    }
    /// Means, `K × D` (row `k` = `μ_k`).
    pub fn means(&self) -> MatRef<'_, f64> {
        self.mu.as_ref()
    }
    /// Covariance `Σ_k` (`D × D`).
    pub fn sigma(&self, k: usize) -> MatRef<'_, f64> {
        let d = self.dim();
        MatRef::from_column_major_slice(self.sigma.col_as_slice(k), d, d)
    }
    /// Log masses `log π_k` (`K`).
    pub fn logmass(&self) -> &[f64] {
        &self.logmass
    }
    /// `N_gmm`: the number of points at initialisation (frozen across warm starts).
    pub fn n_init(&self) -> usize {
        self.n_init
    }

    /// Runs EM on `data` (`Npts × D`) from the current parameters (warm start), see the module
    /// docs. Stops by `params.stop` after an E-step, or after `params.max_iterations`
    /// E-/M-steps. On error the GMM may be left partly updated (the dynamics prior only commits a
    /// successful run).
    pub fn em(&mut self, data: MatRef<'_, f64>, params: &EmParams) -> Result<EmInfo> {
        params.validate()?;
        check_shape(|| "gmm data".to_owned(), data, data.nrows(), self.dim())?;
        check_finite(|| "gmm data".to_owned(), data)?;
        if data.nrows() == 0 {
            return Err(DynFitError::TooFewSamples {
                what: "GMM data points".to_owned(),
                found: 0,
                min: 1,
            });
        }
        let owned = data.to_owned();
        self.em_owned(&owned, params, false)
    }

    /// EM on validated, owned data.
    pub(crate) fn em_owned(
        &mut self,
        data: &Mat<f64>,
        params: &EmParams,
        initialized: bool,
    ) -> Result<EmInfo> {
        let (npts, d, k) = (data.nrows(), self.dim(), self.num_clusters());
        let mut ws = EmWorkspace {
            whitening: Whitening::per_worker(npts, d),
            data_t: data.transpose().to_owned(),
            gram: (0..workers().min(k).max(1))
                .map(|_| GramScratch {
                    active: Vec::with_capacity(npts),
                    zt: Mat::zeros(d, npts),
                    mu_c: vec![0.0; d],
                })
                .collect(),
            logobs: Mat::zeros(npts, k),
            W: Mat::zeros(npts, k),
            lse: vec![0.0; npts],
            lmass: vec![0.0; k],
            Mu: Mat::zeros(k, d),
            factors: Factors::new(k, d),
        };
        let mut lls = Vec::with_capacity(params.max_iterations);
        let mut prev = f64::NEG_INFINITY;
        let mut stop = EmStopReason::MaxIterations;
        let mut m_steps = 0;
        for itr in 0..params.max_iterations {
            // E-step.
            self.factor(&mut ws.factors, Some(itr))?;
            self.log_obs(&ws.factors, data, &mut ws.whitening, ws.logobs.as_mut());
            let mut ll = 0.0;
            for n in 0..npts {
                let l = row_logsumexp(ws.logobs.as_ref(), n);
                ws.lse[n] = l;
                ll += l;
            }
            if !ll.is_finite() {
                return Err(DynFitError::NonFiniteLogLikelihood {
                    iteration: itr,
                    value: ll,
                });
            }
            lls.push(ll);
            let tol = params.tolerance;
            let fire = match params.stop {
                EmStop::Never => None,
                EmStop::Reference | EmStop::Fixed if ll < prev => Some(EmStopReason::Decreased),
                EmStop::Reference if (ll - prev).abs() < tol * prev => {
                    Some(EmStopReason::Converged)
                }
                EmStop::Fixed if (ll - prev).abs() < tol * prev.abs() => {
                    Some(EmStopReason::Converged)
                }
                _ => None,
            };
            if let Some(reason) = fire {
                stop = reason;
                break;
            }
            prev = ll;
            // M-step.
            self.m_step(data, &mut ws);
            m_steps += 1;
        }
        Ok(EmInfo {
            initialized,
            num_clusters: k,
            num_points: npts,
            iterations: lls.len(),
            m_steps,
            log_likelihoods: lls,
            stop,
        })
    }

    /// Inverse Cholesky factors and half log-determinants of every cluster, the clusters split
    /// into one contiguous group per scratch of `f` (run in parallel on the current rayon pool;
    /// the first failing cluster in index order is reported).
    pub(crate) fn factor(&self, f: &mut Factors, iteration: Option<usize>) -> Result<()> {
        let (d, k) = (self.dim(), self.num_clusters());
        let groups = even_ranges(k, f.scratch.len());
        let mut jobs = Vec::with_capacity(groups.len());
        let (mut linv, mut half_logdet) = (f.Linv.as_mut(), &mut f.half_logdet[..]);
        for (range, scratch) in groups.into_iter().zip(&mut f.scratch) {
            let (here, rest) = linv.split_at_col_mut(range.len());
            let (hl, hl_rest) = half_logdet.split_at_mut(range.len());
            jobs.push((range, here, hl, scratch));
            (linv, half_logdet) = (rest, hl_rest);
        }
        let results: Vec<Result<()>> = jobs
            .into_par_iter()
            .map(|(range, mut linv, half_logdet, s)| {
                for (i, c) in range.enumerate() {
                    let mut L = s.L.as_mut();
                    L.copy_from(self.sigma(c));
                    chol_in_place(
                        || match iteration {
                            Some(i) => format!("gmm.sigma[{c}] (EM iteration {i})"),
                            None => format!("gmm.sigma[{c}]"),
                        },
                        L.rb_mut(),
                        &mut s.buf,
                        None,
                    )?;
                    half_logdet[i] = (0..d).map(|j| L[(j, j)].ln()).sum();
                    let dst =
                        MatMut::from_column_major_slice_mut(col_slice_mut(linv.rb_mut(), i), d, d);
                    invert_lower_triangular(dst, L.rb(), Par::Seq);
                }
                Ok(())
            })
            .collect();
        results.into_iter().collect()
    }

    /// `logobs[n, k] = log N(y_n; μ_k, Σ_k) + log π_k` for every row of `data` (`Npts × D`): the
    /// rows split into one contiguous group of whole blocks per scratch of `w`, run in parallel
    /// on the current rayon pool (each row's result does not depend on the split).
    pub(crate) fn log_obs(
        &self,
        f: &Factors,
        data: &Mat<f64>,
        w: &mut [Whitening],
        logobs: MatMut<'_, f64>,
    ) {
        let npts = data.nrows();
        let block = w[0].zc.nrows();
        let groups = even_ranges(npts.div_ceil(block), w.len());
        let mut jobs = Vec::with_capacity(groups.len());
        let mut rest = logobs;
        for (blocks, w) in groups.into_iter().zip(w.iter_mut()) {
            let r0 = blocks.start * block;
            let rows = (blocks.end * block).min(npts) - r0;
            let (here, tail) = rest.split_at_row_mut(rows);
            jobs.push((r0, here, w));
            rest = tail;
        }
        jobs.into_par_iter()
            .for_each(|(r0, rows, w)| self.log_obs_rows(f, data, r0, w, rows));
    }

    /// [`Gmm::log_obs`] for the rows `r0 .. r0 + logobs.nrows()`, in blocks of `w`'s row count.
    /// Per block of `B` points and per cluster, the whitening `Z = (Y − 1μ_kᵀ) L_k⁻ᵀ` is one
    /// product with an upper-triangular right factor (`dense::gemm::matmul_upper_rhs`: half the
    /// multiply-adds of a square one, and faster than the equivalent triangular solve with `B`
    /// right-hand sides).
    fn log_obs_rows(
        &self,
        f: &Factors,
        data: &Mat<f64>,
        r0: usize,
        w: &mut Whitening,
        mut logobs: MatMut<'_, f64>,
    ) {
        let d = self.dim();
        let c0 = -0.5 * d as f64 * (2.0 * core::f64::consts::PI).ln();
        let arch = Arch::new();
        let Whitening { zc: Zc, z: Z, sq } = w;
        let (block, rows) = (Zc.nrows(), logobs.nrows());
        let mut at = 0;
        while at < rows {
            let m = block.min(rows - at);
            for c in 0..self.num_clusters() {
                arch.dispatch(Centre {
                    data,
                    r0: r0 + at,
                    m,
                    mu: self.mu.row(c),
                    zc: Zc,
                });
                let Linv = MatRef::from_column_major_slice(f.Linv.col_as_slice(c), d, d);
                matmul_upper_rhs(
                    Z.as_mut().subrows_mut(0, m),
                    Accum::Replace,
                    Zc.as_ref().subrows(0, m),
                    Linv.transpose(),
                    1.0,
                    Part::Full,
                );
                arch.dispatch(SquaredNorms { z: Z, m, sq });
                let base = c0 - f.half_logdet[c] + self.logmass[c];
                let mut col = logobs.rb_mut().col_mut(c);
                for (r, &s) in sq[..m].iter().enumerate() {
                    col[at + r] = base - 0.5 * s;
                }
            }
            at += m;
        }
    }

    fn m_step(&mut self, data: &Mat<f64>, ws: &mut EmWorkspace) {
        let (npts, d, k) = (data.nrows(), self.dim(), self.num_clusters());
        // Log responsibilities, per-cluster log mass, normalised weights; clusters in groups.
        let groups = even_ranges(k, ws.gram.len());
        let mut jobs = Vec::with_capacity(groups.len());
        let (mut wrest, mut lrest) = (ws.W.as_mut(), &mut ws.lmass[..]);
        for range in &groups {
            let (w, wtail) = wrest.split_at_col_mut(range.len());
            let (l, ltail) = lrest.split_at_mut(range.len());
            jobs.push((range.clone(), w, l));
            (wrest, lrest) = (wtail, ltail);
        }
        let (logobs, lse) = (ws.logobs.as_ref(), &ws.lse[..]);
        jobs.into_par_iter().for_each(|(range, mut W, lmass)| {
            for (i, c) in range.enumerate() {
                let logobs = col_slice(logobs, c);
                let w = col_slice_mut(W.rb_mut(), i);
                for n in 0..npts {
                    w[n] = logobs[n] - lse[n];
                }
                let l = logsumexp(w);
                lmass[i] = l;
                for v in w.iter_mut() {
                    *v = exp_or_zero(*v - l);
                }
            }
        });
        let total = logsumexp(&ws.lmass);
        let kf = k as f64;
        for c in 0..k {
            // A dead cluster keeps its (finite) log mass, far below the smallest positive mass;
            // only a log mass of −∞ is held at the finite LOGMASS_FLOOR. Either is rebooted.
            self.logmass[c] = (ws.lmass[c] - total).max(LOGMASS_FLOOR);
            if self.logmass[c].exp() < REBOOT_MASS / kf {
                ws.W.col_as_slice_mut(c).fill(1.0 / npts as f64);
            }
        }
        // Means of all clusters at once: Mu = Wᵀ Y.
        matmul(
            ws.Mu.as_mut(),
            Accum::Replace,
            ws.W.transpose(),
            data.as_ref(),
            1.0,
            Par::Seq,
        );
        self.mu.copy_from(&ws.Mu);
        // Covariances: weighted Gram of the centred points, over the points whose weight is not
        // negligible (see `WEIGHT_CUTOFF`), gathered into the first columns of `Zt`, as a sum of
        // products over chunks of `chunk` points (each chunk's `D × chunk` block being the left
        // factor of `dense::gemm`'s kernel); clusters in groups as above.
        let chunk = (KERNEL_MAX_LHS / d.max(1)).max(1);
        let mut jobs = Vec::with_capacity(groups.len());
        let mut srest = self.sigma.as_mut();
        for (range, scratch) in groups.into_iter().zip(&mut ws.gram) {
            let (s, tail) = srest.split_at_col_mut(range.len());
            jobs.push((range, s, scratch));
            srest = tail;
        }
        let (mu, W, data_t) = (self.mu.as_ref(), ws.W.as_ref(), &ws.data_t);
        jobs.into_par_iter().for_each(|(range, mut sigma, g)| {
            let arch = Arch::new();
            for (i, c) in range.enumerate() {
                let w = col_slice(W, c);
                g.active.clear();
                g.active.extend((0..npts).filter(|&n| w[n] > WEIGHT_CUTOFF));
                let na = g.active.len();
                for (m, &v) in g.mu_c.iter_mut().zip(mu.row(c).iter()) {
                    *m = v;
                }
                arch.dispatch(WeightedGather {
                    data_t,
                    w,
                    active: &g.active,
                    mu: &g.mu_c,
                    zt: &mut g.zt,
                });
                let mut S =
                    MatMut::from_column_major_slice_mut(col_slice_mut(sigma.rb_mut(), i), d, d);
                S.fill(0.0);
                for start in (0..na).step_by(chunk) {
                    let Zs = g.zt.as_ref().subcols(start, chunk.min(na - start));
                    dense::gemm::matmul(
                        S.rb_mut(),
                        Accum::Add,
                        Zs,
                        Zs.transpose(),
                        1.0,
                        Part::Lower,
                    );
                }
                mirror_lower(S.rb_mut());
                for j in 0..d {
                    S[(j, j)] += MSTEP_SIGMA_REG;
                }
            }
        });
    }

    /// The prior moments for a set of query points (`N × D`), docs/reference.md §2.2 "Inference":
    /// cluster weights `w_k` = responsibilities averaged over the points (in probability space),
    /// `μ0 = Σ w_k μ_k`, `Φ = Σ w_k (Σ_k + (μ_k−μ0)(μ_k−μ0)ᵀ)`, `m = 1`,
    /// `n0 = (N_gmm − 2 − D)/N_gmm`. No strength scaling (see
    /// [`crate::DynamicsPriorGmm::eval`]).
    pub fn inference(&self, pts: MatRef<'_, f64>) -> Result<NiwPrior> {
        let (n, d, k) = (pts.nrows(), self.dim(), self.num_clusters());
        check_shape(|| "gmm inference points".to_owned(), pts, n, d)?;
        check_finite(|| "gmm inference points".to_owned(), pts)?;
        if n == 0 {
            return Err(DynFitError::TooFewSamples {
                what: "GMM inference points".to_owned(),
                found: 0,
                min: 1,
            });
        }
        let data = pts.to_owned();
        let mut f = Factors::new(k, d);
        self.factor(&mut f, None)?;
        let mut logobs = Mat::zeros(n, k);
        self.log_obs(&f, &data, &mut Whitening::per_worker(n, d), logobs.as_mut());
        let mut out = NiwPrior::vanishing(d);
        let mut scratch = MomentScratch::new(n, k, d);
        self.moments_into(logobs.as_ref(), 0, n, &mut scratch, &mut out);
        Ok(out)
    }

    /// Prior moments from the rows `r0..r0+n` of `logobs`, written into `out`
    /// (`m = 1`, `n0 = (N_gmm − 2 − D)/N_gmm`).
    pub(crate) fn moments_into(
        &self,
        logobs: MatRef<'_, f64>,
        r0: usize,
        n: usize,
        s: &mut MomentScratch,
        out: &mut NiwPrior,
    ) {
        let (d, k) = (self.dim(), self.num_clusters());
        for r in 0..n {
            s.lse[r] = row_logsumexp(logobs, r0 + r);
        }
        for c in 0..k {
            for r in 0..n {
                s.col[r] = logobs[(r0 + r, c)] - s.lse[r];
            }
            s.w[c] = (logsumexp(&s.col[..n]) - (n as f64).ln()).exp();
        }
        for j in 0..d {
            out.mu0[j] = (0..k).map(|c| s.w[c] * self.mu[(c, j)]).sum();
        }
        // Σ_k w_k Σ_k as one matrix-vector product over the stacked covariances.
        let wcol = MatRef::from_column_major_slice(&s.w, k, 1);
        let dst = MatMut::from_column_major_slice_mut(&mut s.phi, d * d, 1);
        matmul(
            dst,
            Accum::Replace,
            self.sigma.as_ref(),
            wcol,
            1.0,
            Par::Seq,
        );
        out.Phi
            .copy_from(MatRef::from_column_major_slice(&s.phi, d, d));
        // + Σ_k w_k d_k d_kᵀ, d_k = μ_k − μ0, as a Gram product of sqrt(w_k)·d_k.
        for c in 0..k {
            let sw = s.w[c].sqrt();
            for j in 0..d {
                s.dk[(c, j)] = sw * (self.mu[(c, j)] - out.mu0[j]);
            }
        }
        triangular_matmul(
            out.Phi.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Add,
            s.dk.transpose(),
            BlockStructure::Rectangular,
            s.dk.as_ref(),
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        mirror_lower(out.Phi.as_mut());
        let ng = self.n_init as f64;
        out.m = 1.0;
        out.n0 = (ng - 2.0 - d as f64) / ng;
    }
}

/// Scratch of [`Gmm::moments_into`] for up to `n` query points.
pub(crate) struct MomentScratch {
    lse: Vec<f64>,
    col: Vec<f64>,
    w: Vec<f64>,
    phi: Vec<f64>,
    dk: Mat<f64>,
}

impl MomentScratch {
    pub(crate) fn new(n: usize, k: usize, d: usize) -> Self {
        Self {
            lse: vec![0.0; n],
            col: vec![0.0; n],
            w: vec![0.0; k],
            phi: vec![0.0; d * d],
            dk: Mat::zeros(k, d),
        }
    }
}

/// `Zc[:, j] = Y[:, j] − μ_j` for every column; run under [`Arch::dispatch`] so that the loop is
/// compiled for the CPU's vector extension (AVX2 here) instead of baseline SSE2.
struct Centre<'a> {
    data: &'a Mat<f64>,
    /// First data row and number of rows of the block (`Zc` rows `0..m`).
    r0: usize,
    m: usize,
    mu: RowRef<'a, f64>,
    zc: &'a mut Mat<f64>,
}

impl WithSimd for Centre<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        for j in 0..self.data.ncols() {
            let m = self.mu[j];
            let y = &self.data.col_as_slice(j)[self.r0..self.r0 + self.m];
            for (z, &y) in self.zc.col_as_slice_mut(j).iter_mut().zip(y) {
                *z = y - m;
            }
        }
    }
}

/// `Zt[j, r] = √w_n (Y[n, j] − μ_j)` for the active points `n = active[r]`, read from the
/// transposed data (`Yᵀ`, one point per contiguous column). Dispatched like [`Centre`].
struct WeightedGather<'a> {
    data_t: &'a Mat<f64>,
    w: &'a [f64],
    active: &'a [usize],
    mu: &'a [f64],
    zt: &'a mut Mat<f64>,
}

impl WithSimd for WeightedGather<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        for (r, &n) in self.active.iter().enumerate() {
            let s = self.w[n].sqrt();
            let y = self.data_t.col_as_slice(n);
            for ((z, &y), &m) in self.zt.col_as_slice_mut(r).iter_mut().zip(y).zip(self.mu) {
                *z = (y - m) * s;
            }
        }
    }
}

/// `sq[n] = Σ_j Z[n, j]²` (row norms of a column-major `Z`), dispatched like [`Centre`].
struct SquaredNorms<'a> {
    z: &'a Mat<f64>,
    /// Rows of `Z` to use (`sq` gets `m` entries).
    m: usize,
    sq: &'a mut [f64],
}

impl WithSimd for SquaredNorms<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let sq = &mut self.sq[..self.m];
        sq.fill(0.0);
        for j in 0..self.z.ncols() {
            for (s, &z) in sq.iter_mut().zip(self.z.col_as_slice(j)) {
                *s += z * z;
            }
        }
    }
}

fn sigma_view_mut(stacked: &mut Mat<f64>, c: usize, d: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(stacked.col_as_slice_mut(c), d, d)
}

fn row_logsumexp(a: MatRef<'_, f64>, r: usize) -> f64 {
    let k = a.ncols();
    let mut m = f64::NEG_INFINITY;
    for c in 0..k {
        m = m.max(a[(r, c)]);
    }
    if m == f64::NEG_INFINITY {
        m = 0.0;
    }
    let mut s = 0.0;
    for c in 0..k {
        s += exp_or_zero(a[(r, c)] - m);
    }
    s.ln() + m
}

fn first_empty(a: &[usize], k: usize) -> Option<usize> {
    let mut count = vec![0usize; k];
    for &c in a {
        if c < k {
            count[c] += 1;
        }
    }
    count.iter().position(|&n| n == 0)
}

/// JSON form of [`Gmm`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct GmmJson {
    pub mu: Vec<Vec<f64>>,
    pub sigma: Vec<Vec<Vec<f64>>>,
    pub logmass: Vec<f64>,
    pub N: usize,
}

impl TryFrom<GmmJson> for Gmm {
    type Error = DynFitError;
    fn try_from(j: GmmJson) -> Result<Self> {
        let k = j.mu.len();
        let d = j.mu.first().map_or(0, |r| r.len());
        let mu = mat_from_rows("gmm.mu", &j.mu, k, d)?;
        let sigma = j
            .sigma
            .iter()
            .enumerate()
            .map(|(c, s)| mat_from_rows(&format!("gmm.sigma[{c}]"), s, d, d))
            .collect::<core::result::Result<Vec<_>, _>>()?;
        Gmm::from_parts(mu, sigma, j.logmass, j.N)
    }
}

impl From<Gmm> for GmmJson {
    fn from(g: Gmm) -> Self {
        let sigma = (0..g.num_clusters())
            .map(|c| mat_to_rows(g.sigma(c)))
            .collect();
        Self {
            mu: mat_to_rows(g.mu.as_ref()),
            sigma,
            logmass: g.logmass.clone(),
            N: g.n_init,
        }
    }
}
