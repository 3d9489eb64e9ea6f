//! The GMM policy prior (docs/reference.md §8 "Priors", §2.2; the reference's `PolicyPriorGMM`):
//! a Gaussian mixture on the points `[x; û]` of every step of the stored trajectories, `û` the
//! global policy's mean action on the trajectory's observation, which gives each step of the
//! linearisation ([`crate::linearize()`]) its own NIW prior.
//!
//! * **Window** ([`SampleMode`]): `Add` appends the new trajectories and keeps the last
//!   `max_samples` (exactly: the dynamics prior's off-by-one, §13 row 8, is not in this one);
//!   `Replace` keeps only the new ones.
//! * **Data**: `û` is recomputed for the whole window with the *current* policy at every update
//!   (the caller's `mean_action`); the points `[x_t; û_t]`, `D = dX + dU`, of all `N_w·T`
//!   steps, sample-major (row `n·T + t`).
//! * **Clusters**: `K = max(2, min(max_clusters, ⌊N_w·T / min_samples_per_cluster⌋))`; the GMM
//!   is re-initialised only when there is none or `K` changed, then EM runs from it (warm start),
//!   both [`dynfit::Gmm`]'s.
//! * **Evaluation** at step `t` on the `N` current points `[x_t; û_t]`: [`dynfit::Gmm::inference`]
//!   (`μ0`, `Φ`, `m = 1`, `n0 = (N_gmm − 2 − D)/N_gmm`), then `n0 ← n0·strength`,
//!   `m ← m·strength`, `Φ ← Φ·m` ([`dynfit::NiwPrior::scale_strength`]).
//!
//! Defaults (`POLICY_PRIOR_GMM`): `min_samples_per_cluster` 20, `max_clusters` 50,
//! `max_samples` 20, `strength` 1.0; EM at most 100 iterations.
//!
//! The prior is carried across iterations; its JSON form ([`PolicyPriorGmm::to_json`]) holds
//! the settings, the window and the GMM, so that a resumed run continues with the same numbers.
//!
//! Conformance (`mdgps_gmm_*`): the window, the GMM after EM and the linearisation of iteration 0
//! match; from iteration 1 on the files record the GMM after the iteration's update (matched)
//! but the linearisation under the GMM from *before* it, which the reference code (update, then
//! fit, as here) does not do: the conformance test explains why this is taken for an artefact of
//! the generator and checks those linearisations against the pre-update prior.

use dynfit::{ClusterInit, EmInfo, EmParams, Gmm, NiwPrior};
use faer::{Mat, MatRef};
use lingauss::linalg::{mat_from_rows, mat_to_rows};
use lingauss::Fidelity;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite_mat, check_len, GpsError, Result};
use crate::linearize::{PolicyFitData, PolicyPrior};

/// Which trajectories the prior's window keeps at an update (the reference's
/// `policy_sample_mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleMode {
    /// Append the new trajectories and keep the last `max_samples` (the default of `ALG_MDGPS`).
    #[default]
    Add,
    /// Keep only the new trajectories (the reference's examples).
    Replace,
}

/// Settings of the [`PolicyPriorGmm`]; the defaults are the reference's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyPriorGmmParams {
    /// Points per cluster when choosing `K` (default 20).
    pub min_samples_per_cluster: usize,
    /// Largest `K` (default 50).
    pub max_clusters: usize,
    /// Trajectories the window keeps in [`SampleMode::Add`] (default 20).
    pub max_samples: usize,
    /// Multiplies `m` and `n0` (and so `Φ`) of every evaluated prior (default 1.0).
    pub strength: f64,
    /// The window rule (default [`SampleMode::Add`]).
    pub mode: SampleMode,
    /// EM settings (default: at most 100 iterations, the fixed stop rule, docs/reference.md
    /// §13 row 9; [`with_fidelity`](Self::with_fidelity) selects the reference's).
    pub em: EmParams,
}

impl Default for PolicyPriorGmmParams {
    fn default() -> Self {
        Self {
            min_samples_per_cluster: 20,
            max_clusters: 50,
            max_samples: 20,
            strength: 1.0,
            mode: SampleMode::Add,
            em: EmParams::default(),
        }
    }
}

impl PolicyPriorGmmParams {
    /// These settings with the EM stop rule of `fidelity` ([`EmParams::with_fidelity`]).
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.em = self.em.with_fidelity(fidelity);
        self
    }

    /// Checks positive counts, a finite positive strength and the EM settings.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("min_samples_per_cluster", self.min_samples_per_cluster),
            ("max_clusters", self.max_clusters),
            ("max_samples", self.max_samples),
        ] {
            if v == 0 {
                return Err(GpsError::Invalid(format!(
                    "policy prior GMM: {name} must be at least 1"
                )));
            }
        }
        if !(self.strength.is_finite() && self.strength > 0.0) {
            return Err(GpsError::Invalid(format!(
                "policy prior GMM: strength must be finite and positive, got {}",
                self.strength
            )));
        }
        self.em.validate()?;
        Ok(())
    }
}

/// The new trajectories of one update: `N` samples of `horizon` steps, one row per sample and
/// step (row `n·T + t`, the layout of [`PolicyFitData`]).
#[derive(Clone, Copy, Debug)]
pub struct PriorSamples<'a> {
    /// `T ≥ 1`.
    pub horizon: usize,
    /// States, `N·T × dX`.
    pub states: MatRef<'a, f64>,
    /// The observations the policy acts on, `N·T × dO` (the states for state-based tasks).
    pub obs: MatRef<'a, f64>,
}

/// The GMM policy prior (module doc): the window of trajectories (states and observations),
/// the GMM fitted on their `[x; û]` points, and the settings.
///
/// Method groups: [`update`](Self::update) (window, data, EM); evaluation
/// ([`eval`](Self::eval), [`PolicyPrior::step_priors`] for [`crate::linearize()`]); inspection
/// ([`params`](Self::params), [`gmm`](Self::gmm), [`num_trajectories`](Self::num_trajectories),
/// [`window_states`](Self::window_states)); the state carried across iterations and program
/// calls ([`to_json`](Self::to_json), [`from_json`](Self::from_json)).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyPriorGmm {
    params: PolicyPriorGmmParams,
    horizon: usize,
    /// Window states, one `T × dX` matrix per trajectory.
    states: Vec<Mat<f64>>,
    /// Window observations, one `T × dO` matrix per trajectory.
    obs: Vec<Mat<f64>>,
    gmm: Option<Gmm>,
}

impl PolicyPriorGmm {
    /// An empty prior (no trajectories, no GMM) with validated settings.
    pub fn new(params: PolicyPriorGmmParams) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            horizon: 0,
            states: Vec::new(),
            obs: Vec::new(),
            gmm: None,
        })
    }

    /// The settings.
    pub fn params(&self) -> &PolicyPriorGmmParams {
        &self.params
    }

    /// The fitted GMM over `[x; û]`, if any.
    pub fn gmm(&self) -> Option<&Gmm> {
        self.gmm.as_ref()
    }

    /// Number of trajectories in the window.
    pub fn num_trajectories(&self) -> usize {
        self.states.len()
    }

    /// States of window trajectory `i` (`T × dX`), oldest first; `None` past the end.
    pub fn window_states(&self, i: usize) -> Option<MatRef<'_, f64>> {
        self.states.get(i).map(Mat::as_ref)
    }

    /// Adds `samples` to the window ([`SampleMode`]), evaluates `mean_action` on the window's
    /// observations (all `N_w·T` rows, `N_w·T × dO` → `N_w·T × dU`: the current policy's mean
    /// actions), and fits the GMM on the `[x; û]` points (module doc). `init` is used only when
    /// the GMM is (re-)initialised; [`EmInfo::initialized`] says whether it was. On error the
    /// prior is left unchanged.
    ///
    /// Errors: [`GpsError::Shape`] / [`GpsError::Invalid`] on sizes that disagree with each
    /// other or with the stored trajectories, or no sample; [`GpsError::NonFinite`] on a NaN or
    /// infinity in the samples or in `mean_action`'s output; `mean_action`'s own errors;
    /// [`GpsError::DynFit`] from the GMM (a bad assignment, a covariance that is not positive
    /// definite, too few points for `K`).
    pub fn update(
        &mut self,
        samples: &PriorSamples<'_>,
        init: &ClusterInit,
        mut mean_action: impl FnMut(MatRef<'_, f64>) -> Result<Mat<f64>>,
    ) -> Result<EmInfo> {
        self.params.validate()?;
        let t_len = samples.horizon;
        let rows = samples.states.nrows();
        if t_len == 0 || rows == 0 || rows % t_len != 0 {
            return Err(GpsError::Invalid(format!(
                "policy prior GMM: {rows} state rows are not a positive whole number of samples \
                 of {t_len} steps"
            )));
        }
        if samples.states.ncols() == 0 || samples.obs.ncols() == 0 {
            return Err(GpsError::Invalid(
                "policy prior GMM: empty state or observation dimension".into(),
            ));
        }
        check_len(
            "policy prior GMM: observation rows",
            rows,
            samples.obs.nrows(),
        )?;
        check_finite_mat("policy prior GMM: states", samples.states)?;
        check_finite_mat("policy prior GMM: observations", samples.obs)?;
        if let (Some(x0), Some(o0)) = (self.states.first(), self.obs.first()) {
            check_len("policy prior GMM: horizon", self.horizon, t_len)?;
            check_len(
                "policy prior GMM: state width",
                x0.ncols(),
                samples.states.ncols(),
            )?;
            check_len(
                "policy prior GMM: observation width",
                o0.ncols(),
                samples.obs.ncols(),
            )?;
        }
        let n_new = rows / t_len;
        let split = |m: MatRef<'_, f64>| -> Vec<Mat<f64>> {
            (0..n_new)
                .map(|n| m.subrows(n * t_len, t_len).to_owned())
                .collect()
        };
        let (mut states, mut obs) = match self.params.mode {
            SampleMode::Add => (self.states.clone(), self.obs.clone()),
            SampleMode::Replace => (Vec::new(), Vec::new()),
        };
        states.extend(split(samples.states));
        obs.extend(split(samples.obs));
        if self.params.mode == SampleMode::Add && states.len() > self.params.max_samples {
            let start = states.len() - self.params.max_samples;
            states.drain(..start);
            obs.drain(..start);
        }

        let n_w = states.len();
        let (dx, d_obs) = (samples.states.ncols(), samples.obs.ncols());
        let all_obs = Mat::from_fn(n_w * t_len, d_obs, |r, j| obs[r / t_len][(r % t_len, j)]);
        let u = mean_action(all_obs.as_ref())?;
        check_len("policy prior GMM: mean action rows", n_w * t_len, u.nrows())?;
        check_finite_mat("policy prior GMM: mean actions", u.as_ref())?;
        let du = u.ncols();
        if du == 0 {
            return Err(GpsError::Invalid(
                "policy prior GMM: the mean actions have no column".into(),
            ));
        }
        let data = Mat::from_fn(n_w * t_len, dx + du, |r, j| {
            if j < dx {
                states[r / t_len][(r % t_len, j)]
            } else {
                u[(r, j - dx)]
            }
        });

        let by_size = (n_w * t_len) / self.params.min_samples_per_cluster;
        let k = by_size.min(self.params.max_clusters).max(2);
        let warm = self
            .gmm
            .as_ref()
            .filter(|g| g.num_clusters() == k && g.dim() == dx + du);
        let initialized = warm.is_none();
        let mut gmm = match warm {
            Some(g) => g.clone(),
            None => Gmm::initialize(data.as_ref(), k, init)?,
        };
        let mut info = gmm.em(data.as_ref(), &self.params.em)?;
        info.initialized = initialized;
        self.horizon = t_len;
        self.states = states;
        self.obs = obs;
        self.gmm = Some(gmm);
        Ok(info)
    }

    /// The NIW prior for query points `pts` (`N × D`, rows `[x; û]`): [`Gmm::inference`] then
    /// the strength scaling (`PolicyPriorGMM.eval`). [`GpsError::Invalid`] before the first
    /// [`update`](Self::update); [`GpsError::DynFit`] on points of the wrong width or
    /// non-finite points.
    pub fn eval(&self, pts: MatRef<'_, f64>) -> Result<NiwPrior> {
        let gmm = self.gmm.as_ref().ok_or_else(|| {
            GpsError::Invalid("policy prior GMM: evaluated before its first update".into())
        })?;
        let mut p = gmm.inference(pts)?;
        p.scale_strength(self.params.strength);
        Ok(p)
    }
}

/// The JSON form of a [`PolicyPriorGmm`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PriorJson {
    params: PolicyPriorGmmParams,
    /// `[N_w][T][dX]`.
    states: Vec<Vec<Vec<f64>>>,
    /// `[N_w][T][dO]`.
    obs: Vec<Vec<Vec<f64>>>,
    gmm: Option<Gmm>,
}

impl PolicyPriorGmm {
    /// The JSON form, the state a resumed run needs: `{"params": {...}, "states": [N_w][T][dX],
    /// "obs": [N_w][T][dO], "gmm": null | {"mu", "sigma", "logmass", "N"}}` (the GMM in
    /// [`dynfit::Gmm`]'s form). Numbers read back bit for bit ([`PolicyPriorGmm::from_json`]).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string(&self.to_raw())?)
    }

    fn to_raw(&self) -> PriorJson {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        PriorJson {
            params: self.params.clone(),
            states: nest(&self.states),
            obs: nest(&self.obs),
            gmm: self.gmm.clone(),
        }
    }

    /// Reads [`PolicyPriorGmm::to_json`]'s form back, checking the settings, that every
    /// trajectory has the same `T ≥ 1` and widths, finiteness, and that a GMM is there exactly
    /// when trajectories are, of dimension greater than `dX`.
    pub fn from_json(text: &str) -> Result<Self> {
        Self::from_raw(serde_json::from_str(text)?)
    }

    fn from_raw(json: PriorJson) -> Result<Self> {
        json.params.validate()?;
        let n_w = json.states.len();
        check_len(
            "policy prior GMM state: obs (trajectories)",
            n_w,
            json.obs.len(),
        )?;
        let t_len = json.states.first().map_or(0, Vec::len);
        let width = |v: &[Vec<Vec<f64>>]| v.first().and_then(|m| m.first()).map_or(0, Vec::len);
        let (dx, d_obs) = (width(&json.states), width(&json.obs));
        let read = |what: &str, v: &[Vec<Vec<f64>>], cols: usize| -> Result<Vec<Mat<f64>>> {
            v.iter()
                .enumerate()
                .map(|(i, m)| {
                    let w = format!("policy prior GMM state: {what}[{i}]");
                    let m = mat_from_rows(&w, m, t_len, cols)?;
                    check_finite_mat(&w, m.as_ref())?;
                    Ok(m)
                })
                .collect()
        };
        let states = read("states", &json.states, dx)?;
        let obs = read("obs", &json.obs, d_obs)?;
        match (&json.gmm, n_w) {
            (None, 0) => {}
            (Some(g), n) if n > 0 && t_len > 0 && dx > 0 && d_obs > 0 && g.dim() > dx => {}
            _ => {
                return Err(GpsError::Invalid(
                    "policy prior GMM state: a GMM of dimension dX + dU > dX must come with a \
                     window of non-empty trajectories, and only with one"
                        .into(),
                ))
            }
        }
        Ok(Self {
            params: json.params,
            horizon: t_len,
            states,
            obs,
            gmm: json.gmm,
        })
    }
}

/// The serde form is [`PolicyPriorGmm::to_json`]'s (for embedding in a checkpoint).
impl Serialize for PolicyPriorGmm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> core::result::Result<S::Ok, S::Error> {
        self.to_raw().serialize(s)
    }
}

/// Reads [`PolicyPriorGmm::to_json`]'s form with [`PolicyPriorGmm::from_json`]'s checks.
impl<'de> Deserialize<'de> for PolicyPriorGmm {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> core::result::Result<Self, D::Error> {
        Self::from_raw(PriorJson::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

impl PolicyPrior for PolicyPriorGmm {
    /// [`PolicyPriorGmm::eval`] on each step's `N` points `[x_t; û_t]` of `data`.
    fn step_priors(&self, data: &PolicyFitData<'_>) -> Result<Vec<NiwPrior>> {
        let (n, dx, du) = data.check()?;
        let t_len = data.horizon;
        (0..t_len)
            .map(|t| {
                let pts = Mat::from_fn(n, dx + du, |s, j| {
                    let r = s * t_len + t;
                    if j < dx {
                        data.states[(r, j)]
                    } else {
                        data.pol_mu[(r, j - dx)]
                    }
                });
                self.eval(pts.as_ref())
            })
            .collect()
    }
}
