//! Linear-Gaussian dynamics `x_{t+1} ~ N(Fm_t [x_t; u_t] + fv_t, Σ_dyn,t)` with an initial-state
//! distribution `x_0 ~ N(x0mu, x0sigma)`.

use faer::{Col, ColRef, Mat, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{LinGaussError, Result};
use crate::linalg::{
    check_finite, check_finite_col, check_len, check_psd, check_shape, check_symmetric,
    col_from_slice, col_to_vec, cols_from_nested, mat_from_rows, mat_to_rows, mats_from_nested,
    mirror_lower,
};

/// Fitted (or true) linear-Gaussian dynamics over `T` steps, time-major:
/// `Fm[T][dX × (dX+dU)]`, `fv[T][dX]`, `dyn_covar[T][dX × dX]`, plus `x0mu[dX]`, `x0sigma[dX × dX]`.
/// By the reference's convention the slice `t = T−1` is unused (left at zero by the fitters).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "DynamicsJson", into = "DynamicsJson")]
pub struct LinGaussDynamics {
    Fm: Vec<Mat<f64>>,
    fv: Vec<Col<f64>>,
    dyn_covar: Vec<Mat<f64>>,
    x0mu: Col<f64>,
    x0sigma: Mat<f64>,
}

impl LinGaussDynamics {
    /// Builds dynamics, checking shapes, finiteness and that every covariance is symmetric
    /// positive semi-definite (round-off tolerated).
    pub fn new(
        Fm: Vec<Mat<f64>>,
        fv: Vec<Col<f64>>,
        dyn_covar: Vec<Mat<f64>>,
        x0mu: Col<f64>,
        x0sigma: Mat<f64>,
    ) -> Result<Self> {
        let d = Self::new_psd_unchecked(Fm, fv, dyn_covar, x0mu, x0sigma)?;
        for t in 0..d.horizon() {
            check_psd(&format!("dynamics.dyn_covar[{t}]"), d.dyn_covar(t))?;
        }
        check_psd("dynamics.x0sigma", d.x0sigma())?;
        Ok(d)
    }

    /// As [`new`](Self::new), but the covariances are only checked to be finite and symmetric,
    /// not positive semi-definite (no eigenvalue test).
    ///
    /// For fitters whose covariances are PSD by construction up to round-off (e.g. a Schur
    /// complement `Σ_x'x' − Vᵀ V`) and which check definiteness against the scale of their own
    /// data: a fitted `dyn_covar` of a (nearly) deterministic system is zero up to round-off, and
    /// the relative eigenvalue test of [`new`](Self::new) would reject it. What breaks if the
    /// caller is wrong: a forward pass may produce an indefinite state covariance.
    pub fn new_psd_unchecked(
        Fm: Vec<Mat<f64>>,
        fv: Vec<Col<f64>>,
        dyn_covar: Vec<Mat<f64>>,
        x0mu: Col<f64>,
        x0sigma: Mat<f64>,
    ) -> Result<Self> {
        let Some(first) = Fm.first() else {
            return Err(no_steps());
        };
        let t_len = Fm.len();
        let (dx, dxu) = (first.nrows(), first.ncols());
        if dxu < dx {
            return Err(LinGaussError::Shape {
                what: "dynamics.Fm[0]".to_owned(),
                expected: format!("[{dx}, {dx} + dU]"),
                found: format!("[{dx}, {dxu}]"),
            });
        }
        check_len("dynamics.fv", fv.len(), t_len)?;
        check_len("dynamics.dyn_covar", dyn_covar.len(), t_len)?;
        let mut steps = DynamicsBuilder::new(dx, dxu - dx, t_len);
        for ((Fm, fv), dyn_covar) in Fm.into_iter().zip(fv).zip(dyn_covar) {
            steps.push(Fm, fv, dyn_covar)?;
        }
        steps.finish_psd_unchecked(x0mu, x0sigma)
    }

    /// Number of time steps `T`.
    pub fn horizon(&self) -> usize {
        self.Fm.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.Fm[0].nrows()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.Fm[0].ncols() - self.dx()
    }
    /// `Fm_t` (`dX × (dX+dU)`), acting on `y = [x; u]`.
    pub fn fm(&self, t: usize) -> MatRef<'_, f64> {
        self.Fm[t].as_ref()
    }
    /// `fv_t` (`dX`).
    pub fn fv(&self, t: usize) -> ColRef<'_, f64> {
        self.fv[t].as_ref()
    }
    /// `Σ_dyn,t` (`dX × dX`).
    pub fn dyn_covar(&self, t: usize) -> MatRef<'_, f64> {
        self.dyn_covar[t].as_ref()
    }
    /// Initial-state mean (`dX`).
    pub fn x0mu(&self) -> ColRef<'_, f64> {
        self.x0mu.as_ref()
    }
    /// Initial-state covariance (`dX × dX`).
    pub fn x0sigma(&self) -> MatRef<'_, f64> {
        self.x0sigma.as_ref()
    }
}

/// Builds [`LinGaussDynamics`] one time step at a time. Each step is validated when it is pushed
/// (shapes, finiteness, a symmetric `dyn_covar`), so a fitter checks its output while the step's
/// matrices are still in cache instead of in a second pass over all `T` steps.
#[derive(Clone, Debug)]
pub struct DynamicsBuilder {
    dx: usize,
    du: usize,
    Fm: Vec<Mat<f64>>,
    fv: Vec<Col<f64>>,
    dyn_covar: Vec<Mat<f64>>,
}

impl DynamicsBuilder {
    /// An empty builder for state dimension `dx` and action dimension `du`, with room for
    /// `capacity` steps.
    pub fn new(dx: usize, du: usize, capacity: usize) -> Self {
        Self {
            dx,
            du,
            Fm: Vec::with_capacity(capacity),
            fv: Vec::with_capacity(capacity),
            dyn_covar: Vec::with_capacity(capacity),
        }
    }

    /// Number of steps pushed so far.
    pub fn len(&self) -> usize {
        self.Fm.len()
    }

    /// Whether no step has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.Fm.is_empty()
    }

    /// Appends step `t = len()`: `Fm` (`dX × (dX+dU)`), `fv` (`dX`) and `dyn_covar` (`dX × dX`,
    /// finite and symmetric; definiteness is not checked, see
    /// [`LinGaussDynamics::new_psd_unchecked`]). A rejected step is not appended.
    pub fn push(&mut self, Fm: Mat<f64>, fv: Col<f64>, dyn_covar: Mat<f64>) -> Result<()> {
        self.push_checked(Fm, fv, dyn_covar, true)
    }

    /// As [`push`](Self::push), with `dyn_covar` given by its lower triangle: its strict upper
    /// triangle is overwritten by the mirror image, so the stored covariance is exactly
    /// symmetric by construction and needs no symmetry test (for fitters that compute
    /// covariances on their lower triangle). A rejected step is not appended.
    pub fn push_lower(
        &mut self,
        Fm: Mat<f64>,
        fv: Col<f64>,
        mut dyn_covar: Mat<f64>,
    ) -> Result<()> {
        let dx = self.dx;
        if (dyn_covar.nrows(), dyn_covar.ncols()) != (dx, dx) {
            let what = format!("dynamics.dyn_covar[{}]", self.len());
            return check_shape(&what, dyn_covar.as_ref(), dx, dx);
        }
        mirror_lower(dyn_covar.as_mut());
        self.push_checked(Fm, fv, dyn_covar, false)
    }

    /// Validates the step (the symmetry test only with `test_symmetry`) and appends it.
    fn push_checked(
        &mut self,
        Fm: Mat<f64>,
        fv: Col<f64>,
        dyn_covar: Mat<f64>,
        test_symmetry: bool,
    ) -> Result<()> {
        // The names are formatted only when a check fails.
        if self
            .check_step(None, &Fm, &fv, &dyn_covar, test_symmetry)
            .is_err()
        {
            self.check_step(Some(self.len()), &Fm, &fv, &dyn_covar, test_symmetry)?;
        }
        self.Fm.push(Fm);
        self.fv.push(fv);
        self.dyn_covar.push(dyn_covar);
        Ok(())
    }

    fn check_step(
        &self,
        t: Option<usize>,
        Fm: &Mat<f64>,
        fv: &Col<f64>,
        dyn_covar: &Mat<f64>,
        test_symmetry: bool,
    ) -> Result<()> {
        let name = |field: &str| t.map_or_else(String::new, |t| format!("dynamics.{field}[{t}]"));
        let dx = self.dx;
        let w = name("Fm");
        check_shape(&w, Fm.as_ref(), dx, dx + self.du)?;
        check_finite(&w, Fm.as_ref())?;
        let w = name("fv");
        check_len(&w, fv.nrows(), dx)?;
        check_finite_col(&w, fv.as_ref())?;
        let w = name("dyn_covar");
        check_shape(&w, dyn_covar.as_ref(), dx, dx)?;
        check_finite(&w, dyn_covar.as_ref())?;
        if test_symmetry {
            check_symmetric(&w, dyn_covar.as_ref())?;
        }
        Ok(())
    }

    /// The dynamics of the pushed steps (at least one) with the initial state `x0mu` (`dX`) and
    /// `x0sigma` (`dX × dX`, finite and symmetric), covariances not checked for definiteness as
    /// in [`LinGaussDynamics::new_psd_unchecked`].
    pub fn finish_psd_unchecked(
        self,
        x0mu: Col<f64>,
        x0sigma: Mat<f64>,
    ) -> Result<LinGaussDynamics> {
        if self.is_empty() {
            return Err(no_steps());
        }
        let dx = self.dx;
        check_len("dynamics.x0mu", x0mu.nrows(), dx)?;
        check_finite_col("dynamics.x0mu", x0mu.as_ref())?;
        check_shape("dynamics.x0sigma", x0sigma.as_ref(), dx, dx)?;
        check_finite("dynamics.x0sigma", x0sigma.as_ref())?;
        check_symmetric("dynamics.x0sigma", x0sigma.as_ref())?;
        Ok(LinGaussDynamics {
            Fm: self.Fm,
            fv: self.fv,
            dyn_covar: self.dyn_covar,
            x0mu,
            x0sigma,
        })
    }
}

/// The error for dynamics without a time step.
fn no_steps() -> LinGaussError {
    LinGaussError::Invalid {
        what: "dynamics.Fm".to_owned(),
        reason: "dynamics need at least one time step".to_owned(),
    }
}

/// JSON form of [`LinGaussDynamics`]: the reference's `traj_info` field names.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DynamicsJson {
    pub Fm: Vec<Vec<Vec<f64>>>,
    pub fv: Vec<Vec<f64>>,
    pub dyn_covar: Vec<Vec<Vec<f64>>>,
    pub x0mu: Vec<f64>,
    pub x0sigma: Vec<Vec<f64>>,
}

impl TryFrom<DynamicsJson> for LinGaussDynamics {
    type Error = LinGaussError;
    fn try_from(j: DynamicsJson) -> Result<Self> {
        let t_len = j.Fm.len();
        let dx = j.Fm.first().map_or(0, |m| m.len());
        let dxu = j.Fm.first().and_then(|m| m.first()).map_or(0, |r| r.len());
        let Fm = mats_from_nested("dynamics.Fm", &j.Fm, t_len, dx, dxu)?;
        let fv = cols_from_nested("dynamics.fv", &j.fv, t_len, dx)?;
        let S = mats_from_nested("dynamics.dyn_covar", &j.dyn_covar, t_len, dx, dx)?;
        let x0mu = col_from_slice("dynamics.x0mu", &j.x0mu, dx)?;
        let x0sigma = mat_from_rows("dynamics.x0sigma", &j.x0sigma, dx, dx)?;
        Self::new(Fm, fv, S, x0mu, x0sigma)
    }
}

impl From<LinGaussDynamics> for DynamicsJson {
    fn from(d: LinGaussDynamics) -> Self {
        let nest = |v: &[Mat<f64>]| v.iter().map(|m| mat_to_rows(m.as_ref())).collect();
        DynamicsJson {
            Fm: nest(&d.Fm),
            fv: d.fv.iter().map(|c| col_to_vec(c.as_ref())).collect(),
            dyn_covar: nest(&d.dyn_covar),
            x0mu: col_to_vec(d.x0mu.as_ref()),
            x0sigma: mat_to_rows(d.x0sigma.as_ref()),
        }
    }
}
