//! Trajectory samples: states, actions, the stored noise that produced the actions, and
//! the per-step sampled costs.

use faer::{Mat, MatRef, RowRef};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{check_finite, check_len, check_shape, mat_from_rows, mat_to_rows};

/// `N` trajectories of `T` steps: `X[N][T×dX]`, `U[N][T×dU]`, optional stored noise
/// `ε[N][T×dU]` (so that `u = K x + k + cholᵀ ε` can be replayed under another policy) and
/// optional per-step costs `cs[N×T]`. A sample has `T` states and `T` actions; the last
/// action is costed but never executed.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "SamplesJson", into = "SamplesJson")]
pub struct TrajectorySamples {
    X: Vec<Mat<f64>>,
    U: Vec<Mat<f64>>,
    noise: Option<Vec<Mat<f64>>>,
    cs: Option<Mat<f64>>,
}

impl TrajectorySamples {
    /// Builds a sample set, checking that every sample has the same `T`, `dX`, `dU`, that
    /// every entry is finite and that there is at least one sample of at least one step.
    pub fn new(
        X: Vec<Mat<f64>>,
        U: Vec<Mat<f64>>,
        noise: Option<Vec<Mat<f64>>>,
        cs: Option<Mat<f64>>,
    ) -> Result<Self> {
        if X.is_empty() || X[0].nrows() == 0 {
            return Err(LinGaussError::Invalid {
                what: "samples.X".to_owned(),
                reason: "need at least one sample of at least one time step".to_owned(),
            });
        }
        let (n, t_len, dx) = (X.len(), X[0].nrows(), X[0].ncols());
        check_len("samples.U", U.len(), n)?;
        let du = U[0].ncols();
        for i in 0..n {
            let w = format!("samples.X[{i}]");
            check_shape(&w, X[i].as_ref(), t_len, dx)?;
            check_finite(&w, X[i].as_ref())?;
            let w = format!("samples.U[{i}]");
            check_shape(&w, U[i].as_ref(), t_len, du)?;
            check_finite(&w, U[i].as_ref())?;
        }
        if let Some(e) = &noise {
            check_len("samples.noise", e.len(), n)?;
            for (i, m) in e.iter().enumerate() {
                let w = format!("samples.noise[{i}]");
                check_shape(&w, m.as_ref(), t_len, du)?;
                check_finite(&w, m.as_ref())?;
            }
        }
        if let Some(c) = &cs {
            check_shape("samples.cs", c.as_ref(), n, t_len)?;
            check_finite("samples.cs", c.as_ref())?;
        }
        Ok(Self { X, U, noise, cs })
    }

    /// Number of samples `N`.
    pub fn len(&self) -> usize {
        self.X.len()
    }
    /// Always false: a sample set holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.X[0].nrows()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.X[0].ncols()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.U[0].ncols()
    }
    /// States of sample `n` (`T × dX`, row t = x_t).
    pub fn x(&self, n: usize) -> MatRef<'_, f64> {
        self.X[n].as_ref()
    }
    /// Actions of sample `n` (`T × dU`).
    pub fn u(&self, n: usize) -> MatRef<'_, f64> {
        self.U[n].as_ref()
    }
    /// State `x_t` of sample `n`.
    pub fn state(&self, n: usize, t: usize) -> RowRef<'_, f64> {
        self.X[n].row(t)
    }
    /// Action `u_t` of sample `n`.
    pub fn action(&self, n: usize, t: usize) -> RowRef<'_, f64> {
        self.U[n].row(t)
    }
    /// Stored noise of sample `n` (`T × dU`), if recorded.
    pub fn noise(&self, n: usize) -> Option<MatRef<'_, f64>> {
        self.noise.as_ref().map(|e| e[n].as_ref())
    }
    /// Whether stored noise is present.
    pub fn has_noise(&self) -> bool {
        self.noise.is_some()
    }
    /// Per-step sampled costs (`N × T`), if recorded.
    pub fn costs(&self) -> Option<MatRef<'_, f64>> {
        self.cs.as_ref().map(|c| c.as_ref())
    }
    /// The same samples with the per-step costs replaced (`N × T`).
    pub fn with_costs(mut self, cs: Mat<f64>) -> Result<Self> {
        check_shape("samples.cs", cs.as_ref(), self.len(), self.horizon())?;
        check_finite("samples.cs", cs.as_ref())?;
        self.cs = Some(cs);
        Ok(self)
    }
}

/// JSON form of [`TrajectorySamples`]: `X[N][T][dX]`, `U[N][T][dU]`, optional `noise[N][T][dU]`
/// and optional `cs[N][T]` (sample-major, as the reference and the golden files store them).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SamplesJson {
    pub X: Vec<Vec<Vec<f64>>>,
    pub U: Vec<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<Vec<Vec<Vec<f64>>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cs: Option<Vec<Vec<f64>>>,
}

impl TryFrom<SamplesJson> for TrajectorySamples {
    type Error = LinGaussError;
    fn try_from(j: SamplesJson) -> Result<Self> {
        let n = j.X.len();
        let t_len = j.X.first().map_or(0, |m| m.len());
        let dx = j.X.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let du = j.U.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let per_sample = |what: &str, d: &[Vec<Vec<f64>>], cols: usize| -> Result<Vec<Mat<f64>>> {
            check_len(what, d.len(), n)?;
            d.iter()
                .enumerate()
                .map(|(i, m)| mat_from_rows(&format!("{what}[{i}]"), m, t_len, cols))
                .collect()
        };
        let X = per_sample("samples.X", &j.X, dx)?;
        let U = per_sample("samples.U", &j.U, du)?;
        let noise = j
            .noise
            .as_deref()
            .map(|e| per_sample("samples.noise", e, du))
            .transpose()?;
        let cs =
            j.cs.as_deref()
                .map(|c| mat_from_rows("samples.cs", c, n, t_len))
                .transpose()?;
        Self::new(X, U, noise, cs)
    }
}

impl From<TrajectorySamples> for SamplesJson {
    fn from(s: TrajectorySamples) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        SamplesJson {
            X: nest(&s.X),
            U: nest(&s.U),
            noise: s.noise.as_deref().map(nest),
            cs: s.cs.as_ref().map(|c| mat_to_rows(c.as_ref())),
        }
    }
}
