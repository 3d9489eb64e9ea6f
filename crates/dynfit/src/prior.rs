//! The GMM dynamics prior over `[x_t; u_t; x_{t+1}]` (docs/reference.md §2.2; `DynamicsPriorGMM`,
//! `DynamicsLRPrior`), carried across iterations (serde-serialisable state).

use faer::{Col, Mat, MatRef};
use lingauss::linalg::{mat_from_rows, mat_to_rows};
use lingauss::{DynamicsBuilder, LinGaussDynamics, TrajectorySamples};
use serde::{Deserialize, Serialize};

use crate::error::{DynFitError, Result};
use crate::gmm::{ClusterInit, EmInfo, Factors, Gmm, MomentScratch, Whitening};
use crate::niw::NiwPrior;
use crate::params::{FitParams, GmmPriorParams};
use crate::regress::{check_samples, finish, initial_state, StepWorkspace};

/// The GMM prior: a window of past trajectories, the GMM fitted on their transitions, and the
/// hyperparameters.
///
/// * [`update`](Self::update) appends trajectories, keeps the window (`max_samples − 1` by
///   default, [`crate::Window`]), chooses `K = max(2, min(max_clusters,
///   ⌊N_traj (T−1)/min_samples_per_cluster⌋))`, re-initialises the GMM only if there is none or
///   `K` changed, then runs EM (warm start).
/// * [`eval`](Self::eval) gives the per-step NIW prior for query points: [`Gmm::inference`] with
///   `m ← m·strength`, `n0 ← n0·strength`, `Φ ← Φ·m`.
/// * [`initial_state`](Self::initial_state) gives the prior for `x0`.
///
/// Shapes: trajectories `X[N][T×dX]`, `U[N][T×dU]`; points `D = 2dX + dU`, ordered sample-major
/// (`n·(T−1) + t`).
///
/// JSON form: `{"params": …, "X": [N][T][dX], "U": [N][T][dU], "gmm": GMM or null}`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "PriorStateJson", into = "PriorStateJson")]
pub struct DynamicsPriorGmm {
    params: GmmPriorParams,
    X: Vec<Mat<f64>>,
    U: Vec<Mat<f64>>,
    gmm: Option<Gmm>,
}

impl DynamicsPriorGmm {
    /// An empty prior (no data, no GMM) with validated parameters.
    pub fn new(params: GmmPriorParams) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            X: Vec::new(),
            U: Vec::new(),
            gmm: None,
        })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &GmmPriorParams {
        &self.params
    }
    /// The fitted GMM, if any.
    pub fn gmm(&self) -> Option<&Gmm> {
        self.gmm.as_ref()
    }
    /// Number of trajectories in the data window.
    pub fn num_trajectories(&self) -> usize {
        self.X.len()
    }
    /// States of window trajectory `i` (`T × dX`).
    pub fn window_x(&self, i: usize) -> MatRef<'_, f64> {
        self.X[i].as_ref()
    }
    /// Actions of window trajectory `i` (`T × dU`).
    pub fn window_u(&self, i: usize) -> MatRef<'_, f64> {
        self.U[i].as_ref()
    }

    /// `(T, dX, dU)` of the stored trajectories, if any.
    pub fn dims(&self) -> Option<(usize, usize, usize)> {
        self.X
            .first()
            .map(|x| (x.nrows(), x.ncols(), self.U[0].ncols()))
    }

    /// Adds `samples` to the window and refits the GMM (see the type docs). `init` is used only
    /// when the GMM is (re-)initialised; [`EmInfo::initialized`] says whether it was.
    /// On error the prior is left unchanged.
    pub fn update(&mut self, samples: &TrajectorySamples, init: &ClusterInit) -> Result<EmInfo> {
        self.params.validate()?;
        let (t_len, dx, du) = (samples.horizon(), samples.dx(), samples.du());
        if let Some((t0, dx0, du0)) = self.dims() {
            if (t0, dx0, du0) != (t_len, dx, du) {
                return Err(DynFitError::Shape {
                    what: "DynamicsPriorGmm::update samples (T, dX, dU)".to_owned(),
                    expected: format!("[{t0}, {dx0}, {du0}]"),
                    found: format!("[{t_len}, {dx}, {du}]"),
                });
            }
        }
        if t_len < 2 {
            return Err(DynFitError::TooFewSamples {
                what: "horizon T of prior data".to_owned(),
                found: t_len,
                min: 2,
            });
        }
        let mut X = self.X.clone();
        let mut U = self.U.clone();
        for i in 0..samples.len() {
            X.push(samples.x(i).to_owned());
            U.push(samples.u(i).to_owned());
        }
        let keep = self.params.window_len();
        if X.len() > keep {
            let start = X.len() - keep;
            X.drain(..start);
            U.drain(..start);
        }
        let data = transitions(&X, &U);
        let npts = data.nrows();
        let by_size = npts / self.params.min_samples_per_cluster;
        let k = by_size.min(self.params.max_clusters).max(2);
        let mut gmm = match &self.gmm {
            Some(g) if g.num_clusters() == k && g.dim() == data.ncols() => Some(g.clone()),
            _ => None,
        };
        let initialized = gmm.is_none();
        let mut g = match gmm.take() {
            Some(g) => g,
            None => Gmm::initialize(data.as_ref(), k, init)?,
        };
        let info = g.em_owned(&data, &self.params.em, initialized)?;
        self.X = X;
        self.U = U;
        self.gmm = Some(g);
        Ok(info)
    }

    fn fitted(&self, what: &str) -> Result<&Gmm> {
        self.gmm.as_ref().ok_or_else(|| DynFitError::NoPriorData {
            what: what.to_owned(),
        })
    }

    fn scale(&self, p: &mut NiwPrior) {
        p.scale_strength(self.params.strength);
    }

    /// The NIW prior for query points `pts` (`N × D`, rows `[x_t; u_t; x_{t+1}]`):
    /// [`Gmm::inference`] then the strength scaling (`DynamicsPriorGMM.eval`).
    pub fn eval(&self, pts: MatRef<'_, f64>) -> Result<NiwPrior> {
        let mut p = self.fitted("DynamicsPriorGmm::eval")?.inference(pts)?;
        self.scale(&mut p);
        Ok(p)
    }

    /// The per-step priors for `samples` (`T−1` priors of dimension `D`), all points evaluated in
    /// one batch. Equivalent to [`eval`](Self::eval) on each step's `N` points.
    pub fn eval_samples(&self, samples: &TrajectorySamples) -> Result<Vec<NiwPrior>> {
        let mut out = Vec::new();
        self.for_each_step_prior(samples, |_, p| {
            out.push(p.clone());
            Ok(())
        })?;
        Ok(out)
    }

    /// Evaluates the prior for every step `t < T−1` of `samples` and hands it to `f(t, prior)`.
    /// One E-step over all `N·(T−1)` points, then the per-step moments; no per-step allocation.
    fn for_each_step_prior(
        &self,
        samples: &TrajectorySamples,
        mut f: impl FnMut(usize, &NiwPrior) -> Result<()>,
    ) -> Result<()> {
        let g = self.fitted("DynamicsPriorGmm::eval_samples")?;
        let (n, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
        let d = 2 * dx + du;
        if g.dim() != d {
            return Err(DynFitError::Shape {
                what: "DynamicsPriorGmm: samples' point dimension 2dX+dU".to_owned(),
                expected: format!("[{}]", g.dim()),
                found: format!("[{d}]"),
            });
        }
        let steps = t_len.saturating_sub(1);
        // Points time-major, so that step t is the row block t·N .. (t+1)·N.
        let mut pts = Mat::<f64>::zeros(n * steps, d);
        for t in 0..steps {
            for i in 0..n {
                let r = t * n + i;
                let (x, u) = (samples.x(i), samples.u(i));
                for j in 0..dx {
                    pts[(r, j)] = x[(t, j)];
                    pts[(r, dx + du + j)] = x[(t + 1, j)];
                }
                for j in 0..du {
                    pts[(r, dx + j)] = u[(t, j)];
                }
            }
        }
        let k = g.num_clusters();
        let mut fac = Factors::new(k, d);
        g.factor(&mut fac, None)?;
        let mut logobs = Mat::zeros(n * steps, k);
        let mut whitening = Whitening::per_worker(n * steps, d);
        g.log_obs(&fac, &pts, &mut whitening, logobs.as_mut());
        let mut scratch = MomentScratch::new(n, k, d);
        let mut p = NiwPrior::vanishing(d);
        for t in 0..steps {
            g.moments_into(logobs.as_ref(), t * n, n, &mut scratch, &mut p);
            self.scale(&mut p);
            f(t, &p)?;
        }
        Ok(())
    }

    /// The initial-state prior (`DynamicsPriorGMM.initial_state`): over the window's `x0`,
    /// `μ0 = mean`, `Φ0 = diag(var)·m0` (ddof 0), `m0 = n0 = dX·strength`. Dimension `dX`.
    pub fn initial_state(&self) -> Result<NiwPrior> {
        let Some((_, dx, _)) = self.dims() else {
            return Err(DynFitError::NoPriorData {
                what: "DynamicsPriorGmm::initial_state".to_owned(),
            });
        };
        let nf = self.X.len() as f64;
        let m = dx as f64 * self.params.strength;
        let mut mu0 = Col::<f64>::zeros(dx);
        let mut Phi = Mat::<f64>::zeros(dx, dx);
        for j in 0..dx {
            let mean = self.X.iter().map(|x| x[(0, j)]).sum::<f64>() / nf;
            let var = self
                .X
                .iter()
                .map(|x| (x[(0, j)] - mean).powi(2))
                .sum::<f64>()
                / nf;
            mu0[j] = mean;
            Phi[(j, j)] = var * m;
        }
        Ok(NiwPrior { mu0, Phi, m, n0: m })
    }
}

/// All transitions `[x_t, u_t, x_{t+1}]`, `t = 0..T−2`, of the window, sample-major
/// (`Npts = N_traj (T−1)` rows of `D = 2dX + dU`).
fn transitions(X: &[Mat<f64>], U: &[Mat<f64>]) -> Mat<f64> {
    let (t_len, dx, du) = (X[0].nrows(), X[0].ncols(), U[0].ncols());
    let steps = t_len - 1;
    let d = 2 * dx + du;
    let mut data = Mat::<f64>::zeros(X.len() * steps, d);
    for (i, (x, u)) in X.iter().zip(U).enumerate() {
        for t in 0..steps {
            let r = i * steps + t;
            for j in 0..dx {
                data[(r, j)] = x[(t, j)];
                data[(r, dx + du + j)] = x[(t + 1, j)];
            }
            for j in 0..du {
                data[(r, dx + j)] = u[(t, j)];
            }
        }
    }
    data
}

/// NIW posterior fit with the GMM prior (`DynamicsLRPrior.fit` + `_update_dynamics`): for every
/// `t < T−1` the prior from [`DynamicsPriorGmm::eval`] on the current samples' points, then the
/// posterior of [`crate::fit_posterior`]; `x0sigma` gets the [`DynamicsPriorGmm::initial_state`]
/// correction as [`FitParams::x0_prior`] says.
///
/// Input: `N ≥ 2` samples (`X[N][T×dX]`, `U[N][T×dU]`) and a prior that has been
/// [`update`](DynamicsPriorGmm::update)d (usually with these samples). Output shapes as in
/// [`crate::fit_lr`].
pub fn fit_with_prior(
    samples: &TrajectorySamples,
    prior: &DynamicsPriorGmm,
    params: &FitParams,
) -> Result<LinGaussDynamics> {
    params.validate()?;
    check_samples(samples)?;
    let (n, t_len, dx, du) = (samples.len(), samples.horizon(), samples.dx(), samples.du());
    let mut out = DynamicsBuilder::new(dx, du, t_len);
    let mut ws = StepWorkspace::new(n, dx, du, false);
    prior.for_each_step_prior(samples, |t, p| {
        p.check_count(n)?;
        ws.fit_into(samples, Some(p), params, t, &mut out)
    })?;
    let x0p = prior.initial_state()?;
    finish(out, dx, du, initial_state(samples, Some(&x0p), params)?)
}

/// JSON form of [`DynamicsPriorGmm`] (the state carried across program calls).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PriorStateJson {
    pub params: GmmPriorParams,
    pub X: Vec<Vec<Vec<f64>>>,
    pub U: Vec<Vec<Vec<f64>>>,
    pub gmm: Option<Gmm>,
}

impl TryFrom<PriorStateJson> for DynamicsPriorGmm {
    type Error = DynFitError;
    fn try_from(j: PriorStateJson) -> Result<Self> {
        j.params.validate()?;
        if j.X.len() != j.U.len() {
            return Err(DynFitError::Shape {
                what: "prior state U".to_owned(),
                expected: format!("[{}]", j.X.len()),
                found: format!("[{}]", j.U.len()),
            });
        }
        let t_len = j.X.first().map_or(0, |m| m.len());
        let dx = j.X.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let du = j.U.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let mut X = Vec::with_capacity(j.X.len());
        let mut U = Vec::with_capacity(j.U.len());
        for (i, (x, u)) in j.X.iter().zip(&j.U).enumerate() {
            let xm = mat_from_rows(&format!("prior state X[{i}]"), x, t_len, dx)?;
            let um = mat_from_rows(&format!("prior state U[{i}]"), u, t_len, du)?;
            crate::util::check_finite(|| format!("prior state X[{i}]"), xm.as_ref())?;
            crate::util::check_finite(|| format!("prior state U[{i}]"), um.as_ref())?;
            X.push(xm);
            U.push(um);
        }
        if let Some(g) = &j.gmm {
            if !X.is_empty() && g.dim() != 2 * dx + du {
                return Err(DynFitError::Shape {
                    what: "prior state gmm dimension".to_owned(),
                    expected: format!("[{}]", 2 * dx + du),
                    found: format!("[{}]", g.dim()),
                });
            }
        }
        Ok(Self {
            params: j.params,
            X,
            U,
            gmm: j.gmm,
        })
    }
}

impl From<DynamicsPriorGmm> for PriorStateJson {
    fn from(p: DynamicsPriorGmm) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        Self {
            X: nest(&p.X),
            U: nest(&p.U),
            params: p.params,
            gmm: p.gmm,
        }
    }
}
