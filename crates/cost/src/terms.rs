//! Cost terms evaluated along one trajectory (`X`: `T × dX`, `U`: `T × dU`), producing
//! per-step derivatives `l[T]`, `lx[T][dX]`, `lu[T][dU]`, `lxx[T][dX×dX]`, `luu[T][dU×dU]`,
//! `lux[T][dU×dX]` (docs/reference.md §1, the reference's `algorithm/cost/`).
//!
//! Every term is at the same time its configuration (serde, unknown fields rejected) and a
//! [`CostFunction`]. [`CostConfig`] is the tagged union (`"type" = "action" | "state" |
//! "waypoint" | "bilinear" | "time_weighted" | "sum"`) a task or a TOML/JSON file uses.

use faer::{Col, ColMut, Mat, MatMut, MatRef};
use lingauss::{CostDerivatives, TrajectorySamples};
use serde::{Deserialize, Serialize};

use crate::error::{
    check_finite_mat, check_finite_slice, check_finite_slice_lazy, check_indices, check_len,
    check_len_lazy, check_nonneg_scalar, check_nonneg_slice, check_shape, CostError, Result,
};
use crate::loss::Loss;
use crate::ramp::Ramp;

// ---------------------------------------------------------------------------------------------
// Accumulator and trait
// ---------------------------------------------------------------------------------------------

/// Preallocated per-step derivative buffers that cost terms add into: `l[T]`, `lx[T]` (`dX`),
/// `lu[T]` (`dU`), `lxx[T]` (`dX × dX`), `luu[T]` (`dU × dU`), `lux[T]` (`dU × dX`), all zero
/// after [`CostAccumulator::new`] / [`CostAccumulator::reset`].
#[derive(Clone, Debug)]
pub struct CostAccumulator {
    dx: usize,
    du: usize,
    l: Vec<f64>,
    lx: Vec<Col<f64>>,
    lu: Vec<Col<f64>>,
    lxx: Vec<Mat<f64>>,
    luu: Vec<Mat<f64>>,
    lux: Vec<Mat<f64>>,
}

/// Mutable views of one time step of a [`CostAccumulator`].
#[derive(Debug)]
pub struct StepMut<'a> {
    /// `l_t`.
    pub l: &'a mut f64,
    /// `lx_t` (`dX`).
    pub lx: ColMut<'a, f64>,
    /// `lu_t` (`dU`).
    pub lu: ColMut<'a, f64>,
    /// `lxx_t` (`dX × dX`).
    pub lxx: MatMut<'a, f64>,
    /// `luu_t` (`dU × dU`).
    pub luu: MatMut<'a, f64>,
    /// `lux_t` (`dU × dX`).
    pub lux: MatMut<'a, f64>,
}

impl CostAccumulator {
    /// Zero buffers for horizon `T`, state dimension `dX`, action dimension `dU`.
    pub fn new(T: usize, dx: usize, du: usize) -> Self {
        Self {
            dx,
            du,
            l: vec![0.0; T],
            lx: (0..T).map(|_| Col::zeros(dx)).collect(),
            lu: (0..T).map(|_| Col::zeros(du)).collect(),
            lxx: (0..T).map(|_| Mat::zeros(dx, dx)).collect(),
            luu: (0..T).map(|_| Mat::zeros(du, du)).collect(),
            lux: (0..T).map(|_| Mat::zeros(du, dx)).collect(),
        }
    }

    /// Horizon `T`.
    pub fn horizon(&self) -> usize {
        self.l.len()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.dx
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.du
    }

    /// Sets every buffer back to zero (no allocation).
    pub fn reset(&mut self) {
        self.l.iter_mut().for_each(|v| *v = 0.0);
        self.lx.iter_mut().for_each(|c| c.fill(0.0));
        self.lu.iter_mut().for_each(|c| c.fill(0.0));
        self.lxx.iter_mut().for_each(|m| m.fill(0.0));
        self.luu.iter_mut().for_each(|m| m.fill(0.0));
        self.lux.iter_mut().for_each(|m| m.fill(0.0));
    }

    /// Views of step `t`, or `None` when `t ≥ T`.
    pub fn step_mut(&mut self, t: usize) -> Option<StepMut<'_>> {
        Some(StepMut {
            l: self.l.get_mut(t)?,
            lx: self.lx.get_mut(t)?.as_mut(),
            lu: self.lu.get_mut(t)?.as_mut(),
            lxx: self.lxx.get_mut(t)?.as_mut(),
            luu: self.luu.get_mut(t)?.as_mut(),
            lux: self.lux.get_mut(t)?.as_mut(),
        })
    }

    /// The accumulated values `l[T]`.
    pub fn l(&self) -> &[f64] {
        &self.l
    }

    /// Packs the buffers into validated [`CostDerivatives`] (finite, `lxx`/`luu` symmetric).
    pub fn into_derivatives(self) -> Result<CostDerivatives> {
        Ok(CostDerivatives::new(
            self.l, self.lx, self.lu, self.lxx, self.luu, self.lux,
        )?)
    }
}

/// A cost `Σ_t ℓ_t(x_t, u_t)` with analytic first and second derivatives per step.
///
/// Implementors provide [`CostFunction::accumulate`]; [`CostFunction::eval`] allocates the
/// output and calls it with unit scale.
pub trait CostFunction {
    /// Adds `scale[t] · (ℓ_t, ∂ℓ_t/∂x, ∂ℓ_t/∂u, ∂²ℓ_t/∂x², ∂²ℓ_t/∂u², ∂²ℓ_t/∂u∂x)` into `out`
    /// for every `t < T`. Shapes: `x`: `T × dX`, `u`: `T × dU`, `scale`: `T`, `out` sized
    /// `(T, dX, dU)` (see [`check_trajectory`]). Must not allocate per time step.
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()>;

    /// Derivatives along one trajectory: `x` is `T × dX` (row t = `x_t`), `u` is `T × dU`.
    /// Fails on `T = 0`, mismatched shapes, non-finite input, an invalid configuration, or
    /// a non-finite result.
    fn eval(&self, x: MatRef<'_, f64>, u: MatRef<'_, f64>) -> Result<CostDerivatives> {
        let t_len = x.nrows();
        if t_len == 0 {
            return Err(CostError::Invalid {
                what: "x".to_owned(),
                reason: "need at least one time step".to_owned(),
            });
        }
        check_shape("u", (u.nrows(), u.ncols()), (t_len, u.ncols()))?;
        check_finite_mat("x", x)?;
        check_finite_mat("u", u)?;
        let mut out = CostAccumulator::new(t_len, x.ncols(), u.ncols());
        let scale = vec![1.0; t_len];
        self.accumulate(x, u, &scale, &mut out)?;
        out.into_derivatives()
    }
}

/// Checks that `x` (`T × dX`), `u` (`T × dU`), `scale` (`T`, finite) and `out` agree in
/// `T`, `dX`, `dU`. Every [`CostFunction::accumulate`] starts with it.
pub fn check_trajectory(
    x: MatRef<'_, f64>,
    u: MatRef<'_, f64>,
    scale: &[f64],
    out: &CostAccumulator,
) -> Result<()> {
    let t_len = out.horizon();
    check_shape("x", (x.nrows(), x.ncols()), (t_len, out.dx()))?;
    check_shape("u", (u.nrows(), u.ncols()), (t_len, out.du()))?;
    check_len("scale", scale.len(), t_len)?;
    check_finite_slice("scale", 0, scale)
}

/// Evaluates `cost` on every sample: one [`CostDerivatives`] per sample (`N` of them, each
/// over `T` steps). Errors are wrapped in [`CostError::Sample`] with the sample index.
pub fn eval_samples<C: CostFunction + ?Sized>(
    cost: &C,
    samples: &TrajectorySamples,
) -> Result<Vec<CostDerivatives>> {
    (0..samples.len())
        .map(|n| {
            cost.eval(samples.x(n), samples.u(n))
                .map_err(|e| CostError::Sample {
                    n,
                    source: Box::new(e),
                })
        })
        .collect()
}

/// The sampled costs `cs[N × T]` (row n = `l` of sample n) of a batch from [`eval_samples`].
/// Fails on an empty batch or differing horizons.
pub fn sampled_costs(derivs: &[CostDerivatives]) -> Result<Mat<f64>> {
    let t_len = derivs
        .first()
        .map(|d| d.horizon())
        .ok_or_else(|| CostError::Invalid {
            what: "derivs".to_owned(),
            reason: "need at least one sample".to_owned(),
        })?;
    for (n, d) in derivs.iter().enumerate() {
        check_len(&format!("derivs[{n}].l"), d.horizon(), t_len)?;
    }
    Ok(Mat::from_fn(derivs.len(), t_len, |n, t| derivs[n].l()[t]))
}

// ---------------------------------------------------------------------------------------------
// Action term
// ---------------------------------------------------------------------------------------------

/// `ℓ_t = ½ Σ_j wu_j u_{t,j}²` (the reference's `CostAction`): `lu = wu ⊙ u`, `luu = diag(wu)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostAction {
    /// Per-dimension action weights `wu` (`dU`, ≥ 0).
    pub wu: Vec<f64>,
}

impl CostAction {
    /// Checks `wu` against `dU`.
    pub fn validate(&self, _dx: usize, du: usize) -> Result<()> {
        check_len("action.wu", self.wu.len(), du)?;
        check_nonneg_slice("action.wu", 0, &self.wu)
    }
}

impl CostFunction for CostAction {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        self.validate(out.dx(), out.du())?;
        for t in 0..out.horizon() {
            let s = scale[t];
            let mut l = 0.0;
            for (j, &w) in self.wu.iter().enumerate() {
                let uj = u[(t, j)];
                l += w * uj * uj;
                out.lu[t][j] += s * w * uj;
                out.luu[t][(j, j)] += s * w;
            }
            out.l[t] += s * 0.5 * l;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Binary region term
// ---------------------------------------------------------------------------------------------

/// `ℓ_t = inside_cost` if `Σ_i |x_t[idx_i] − target_i| ≤ max_distance`, else `outside_cost`
/// (the reference's `CostBinaryRegion`, the goal region of the PILQR paper's tasks): a step that a
/// quadratic model cannot see, so every derivative is zero. (The reference also computes ramped
/// weights `wp` for it but never uses them; they are not parameters here.)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostBinaryRegion {
    /// State indices of the region's coordinates (each `< dX`). Default: all of `x`.
    #[serde(default)]
    pub indices: Option<Vec<usize>>,
    /// Region centre (one entry per index).
    pub target: Vec<f64>,
    /// L1 radius of the region (≥ 0).
    pub max_distance: f64,
    /// Cost inside the region.
    pub inside_cost: f64,
    /// Cost outside the region.
    pub outside_cost: f64,
}

impl CostBinaryRegion {
    /// Checks indices against `dX`, the target's length and finiteness, and the costs.
    pub fn validate(&self, dx: usize, _du: usize) -> Result<()> {
        let dd = match self.indices.as_deref() {
            Some(idx) => {
                check_indices("binary_region.indices", idx, dx)?;
                idx.len()
            }
            None => dx,
        };
        check_len("binary_region.target", self.target.len(), dd)?;
        check_finite_slice("binary_region.target", 0, &self.target)?;
        check_nonneg_scalar("binary_region.max_distance", self.max_distance)?;
        check_finite_slice(
            "binary_region.inside_cost, outside_cost",
            0,
            &[self.inside_cost, self.outside_cost],
        )
    }
}

impl CostFunction for CostBinaryRegion {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        self.validate(out.dx(), out.du())?;
        for t in 0..out.horizon() {
            let dist: f64 = match self.indices.as_deref() {
                Some(idx) => idx
                    .iter()
                    .zip(&self.target)
                    .map(|(&i, g)| (x[(t, i)] - g).abs())
                    .sum(),
                None => self
                    .target
                    .iter()
                    .enumerate()
                    .map(|(i, g)| (x[(t, i)] - g).abs())
                    .sum(),
            };
            let c = if dist > self.max_distance {
                self.outside_cost
            } else {
                self.inside_cost
            };
            out.l[t] += scale[t] * c;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// State and waypoint terms
// ---------------------------------------------------------------------------------------------

/// `ℓ_t = loss(wp ⊙ r_t, x_t[idx] − target)` (the reference's `CostState`): a [`Loss`] on the
/// residual `d = x_sub − target` over the chosen state indices, with the per-dimension
/// weights multiplied by the ramp `r_t` ([`Ramp::value`]). The Jacobian of `d` is a row
/// selection, so `lx_t[idx_i] = ∂ℓ/∂d_i`, `lxx_t[idx_i, idx_j] = ∂²ℓ/∂d_i∂d_j`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostState {
    /// State indices forming `x_sub` (`Dd`, each `< dX`; repeats allowed). Default: all of `x`.
    #[serde(default)]
    pub indices: Option<Vec<usize>>,
    /// Target `x_sub*` (`Dd`).
    pub target: Vec<f64>,
    /// Per-dimension weights `wp` (`Dd`, ≥ 0).
    pub wp: Vec<f64>,
    /// Ramp over time (default constant).
    #[serde(default)]
    pub ramp: Ramp,
    /// Multiplier of the last step's weights (default 1, ≥ 0).
    #[serde(default = "one")]
    pub wp_final_multiplier: f64,
    /// Loss shape and parameters (default: sqrt, l1 = 0, l2 = 1, alpha = 1e-2).
    #[serde(default)]
    pub loss: Loss,
}

fn one() -> f64 {
    1.0
}

/// A knot of a [`CostWaypoint`] target: the residual target at time step `t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time step of the knot.
    pub t: usize,
    /// Target of `x_sub` at that step (`Dd`).
    pub target: Vec<f64>,
}

/// As [`CostState`], but the target moves: piecewise linear in `t` between the
/// [`Waypoint`] knots (strictly increasing `t`), held constant before the first and after
/// the last knot. `target_t = (1−θ) a + θ b` for knots `(t_a, a)`, `(t_b, b)` with
/// `t_a ≤ t < t_b`, `θ = (t − t_a)/(t_b − t_a)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostWaypoint {
    /// State indices forming `x_sub` (`Dd`, each `< dX`). Default: all of `x`.
    #[serde(default)]
    pub indices: Option<Vec<usize>>,
    /// Knots (at least one, strictly increasing `t`).
    pub waypoints: Vec<Waypoint>,
    /// Per-dimension weights `wp` (`Dd`, ≥ 0).
    pub wp: Vec<f64>,
    /// Ramp over time (default constant).
    #[serde(default)]
    pub ramp: Ramp,
    /// Multiplier of the last step's weights (default 1, ≥ 0).
    #[serde(default = "one")]
    pub wp_final_multiplier: f64,
    /// Loss shape and parameters (default: sqrt, l1 = 0, l2 = 1, alpha = 1e-2).
    #[serde(default)]
    pub loss: Loss,
}

/// Checks the parts [`CostState`] and [`CostWaypoint`] share; returns `Dd`.
fn validate_selection(
    kind: &str,
    indices: Option<&[usize]>,
    wp: &[f64],
    wp_final_multiplier: f64,
    loss: &Loss,
    dx: usize,
) -> Result<usize> {
    let dd = match indices {
        Some(idx) => {
            check_indices(&format!("{kind}.indices"), idx, dx)?;
            idx.len()
        }
        None => dx,
    };
    check_len(&format!("{kind}.wp"), wp.len(), dd)?;
    check_nonneg_slice(&format!("{kind}.wp"), 0, wp)?;
    check_nonneg_scalar(&format!("{kind}.wp_final_multiplier"), wp_final_multiplier)?;
    loss.validate()
        .map_err(|e| prefix_what(e, &format!("{kind}.")))?;
    Ok(dd)
}

/// Prepends `prefix` to the `what` of a leaf error.
fn prefix_what(e: CostError, prefix: &str) -> CostError {
    match e {
        CostError::Shape {
            what,
            expected,
            found,
        } => CostError::Shape {
            what: format!("{prefix}{what}"),
            expected,
            found,
        },
        CostError::NonFinite {
            what,
            row,
            col,
            value,
        } => CostError::NonFinite {
            what: format!("{prefix}{what}"),
            row,
            col,
            value,
        },
        CostError::Invalid { what, reason } => CostError::Invalid {
            what: format!("{prefix}{what}"),
            reason,
        },
        other => other,
    }
}

/// The shared state-residual kernel: for each t, `target_at(t, buf)` writes the target,
/// then the loss is evaluated on `d = x_t[idx] − target` with weights `wp·r_t` and
/// scattered into `out`. Buffers are allocated once, before the time loop.
fn accumulate_selection(
    indices: Option<&[usize]>,
    wp: &[f64],
    ramp: Ramp,
    wp_final_multiplier: f64,
    loss: &Loss,
    x: MatRef<'_, f64>,
    scale: &[f64],
    out: &mut CostAccumulator,
    mut target_at: impl FnMut(usize, &mut [f64]),
) {
    let t_len = out.horizon();
    let dd = wp.len();
    let sel = |i: usize| indices.map_or(i, |v| v[i]);
    let mut wp_t = vec![0.0; dd];
    let mut tgt = vec![0.0; dd];
    let mut d = vec![0.0; dd];
    let mut d1 = Col::<f64>::zeros(dd);
    let mut d2 = Mat::<f64>::zeros(dd, dd);
    for t in 0..t_len {
        let r = ramp.value(t, t_len, wp_final_multiplier);
        target_at(t, &mut tgt);
        for i in 0..dd {
            wp_t[i] = wp[i] * r;
            d[i] = x[(t, sel(i))] - tgt[i];
        }
        let l = loss.residual_kernel(&wp_t, &d, d1.as_mut(), d2.as_mut());
        let s = scale[t];
        out.l[t] += s * l;
        let (lx, lxx) = (&mut out.lx[t], &mut out.lxx[t]);
        for i in 0..dd {
            let a = sel(i);
            lx[a] += s * d1[i];
            for j in 0..dd {
                lxx[(a, sel(j))] += s * d2[(i, j)];
            }
        }
    }
}

impl CostState {
    /// Checks indices against `dX` and the lengths, signs and finiteness of the fields.
    pub fn validate(&self, dx: usize, _du: usize) -> Result<()> {
        let dd = validate_selection(
            "state",
            self.indices.as_deref(),
            &self.wp,
            self.wp_final_multiplier,
            &self.loss,
            dx,
        )?;
        check_len("state.target", self.target.len(), dd)?;
        check_finite_slice("state.target", 0, &self.target)
    }
}

impl CostFunction for CostState {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        self.validate(out.dx(), out.du())?;
        accumulate_selection(
            self.indices.as_deref(),
            &self.wp,
            self.ramp,
            self.wp_final_multiplier,
            &self.loss,
            x,
            scale,
            out,
            |_, buf| buf.copy_from_slice(&self.target),
        );
        Ok(())
    }
}

impl CostWaypoint {
    /// Checks indices against `dX`, the knots (non-empty, strictly increasing `t`, targets of
    /// length `Dd`, finite) and the weights.
    pub fn validate(&self, dx: usize, _du: usize) -> Result<()> {
        let dd = validate_selection(
            "waypoint",
            self.indices.as_deref(),
            &self.wp,
            self.wp_final_multiplier,
            &self.loss,
            dx,
        )?;
        if self.waypoints.is_empty() {
            return Err(CostError::Invalid {
                what: "waypoint.waypoints".to_owned(),
                reason: "need at least one waypoint".to_owned(),
            });
        }
        for (k, w) in self.waypoints.iter().enumerate() {
            let what = || format!("waypoint.waypoints[{k}].target");
            check_len_lazy(what, w.target.len(), dd)?;
            check_finite_slice_lazy(what, 0, &w.target)?;
            if k > 0 && w.t <= self.waypoints[k - 1].t {
                return Err(CostError::Invalid {
                    what: format!("waypoint.waypoints[{k}].t"),
                    reason: format!(
                        "times must increase strictly, found {} after {}",
                        w.t,
                        self.waypoints[k - 1].t
                    ),
                });
            }
        }
        Ok(())
    }

    /// The interpolated target at step `t` written into `out` (`Dd`); `cursor` is the number
    /// of knots with time ≤ the previous query (start at 0; queries must not go back in time
    /// for it to stay valid, use a fresh 0 otherwise).
    fn target_into(&self, t: usize, out: &mut [f64], cursor: &mut usize) {
        let w = &self.waypoints;
        if *cursor > 0 && w[*cursor - 1].t > t {
            *cursor = 0;
        }
        while *cursor < w.len() && w[*cursor].t <= t {
            *cursor += 1;
        }
        match (*cursor, w.len()) {
            (0, _) => out.copy_from_slice(&w[0].target),
            (k, n) if k == n => out.copy_from_slice(&w[n - 1].target),
            (k, _) => {
                let (a, b) = (&w[k - 1], &w[k]);
                let theta = (t - a.t) as f64 / (b.t - a.t) as f64;
                for i in 0..out.len() {
                    out[i] = (1.0 - theta) * a.target[i] + theta * b.target[i];
                }
            }
        }
    }

    /// The interpolated target at step `t` (`Dd`), or an error if the configuration is
    /// invalid for `dX`.
    pub fn target_at(&self, t: usize, dx: usize) -> Result<Vec<f64>> {
        self.validate(dx, 0)?;
        let mut out = vec![0.0; self.wp.len()];
        self.target_into(t, &mut out, &mut 0);
        Ok(out)
    }
}

impl CostFunction for CostWaypoint {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        self.validate(out.dx(), out.du())?;
        let mut cursor = 0;
        accumulate_selection(
            self.indices.as_deref(),
            &self.wp,
            self.ramp,
            self.wp_final_multiplier,
            &self.loss,
            x,
            scale,
            out,
            |t, buf| self.target_into(t, buf, &mut cursor),
        );
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Bilinear term
// ---------------------------------------------------------------------------------------------

/// `ℓ_t = u_tᵀ S_t (x_t − target)`: `lx = S_tᵀ u`, `lu = S_t (x − target)`, `lux = S_t`,
/// `lxx = luu = 0`. It couples state and action (used by the golden synthetic problem so that
/// `lux ≠ 0`). `S` is `[T][dU][dX]`, so its length fixes the horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostBilinear {
    /// Coupling matrices `S[T][dU][dX]` (rows of `S_t`).
    pub S: Vec<Vec<Vec<f64>>>,
    /// State offset `target` (`dX`).
    pub target: Vec<f64>,
}

impl CostBilinear {
    /// Checks `S_t` shapes (`dU × dX`) and finiteness, and `target` (`dX`).
    pub fn validate(&self, dx: usize, du: usize) -> Result<()> {
        check_len("bilinear.target", self.target.len(), dx)?;
        check_finite_slice("bilinear.target", 0, &self.target)?;
        for (t, s) in self.S.iter().enumerate() {
            check_len_lazy(|| format!("bilinear.S[{t}]"), s.len(), du)?;
            for (j, row) in s.iter().enumerate() {
                let what = || format!("bilinear.S[{t}][{j}]");
                check_len_lazy(what, row.len(), dx)?;
                check_finite_slice_lazy(what, 0, row)?;
            }
        }
        Ok(())
    }
}

impl CostFunction for CostBilinear {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        check_len("bilinear.S", self.S.len(), out.horizon())?;
        self.validate(out.dx(), out.du())?;
        let (dx, du) = (out.dx(), out.du());
        for t in 0..out.horizon() {
            let s = scale[t];
            let St = &self.S[t];
            let mut l = 0.0;
            for j in 0..du {
                let mut sr = 0.0;
                for i in 0..dx {
                    let sji = St[j][i];
                    sr += sji * (x[(t, i)] - self.target[i]);
                    out.lx[t][i] += s * sji * u[(t, j)];
                    out.lux[t][(j, i)] += s * sji;
                }
                l += u[(t, j)] * sr;
                out.lu[t][j] += s * sr;
            }
            out.l[t] += s * l;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Time weighting and sums
// ---------------------------------------------------------------------------------------------

/// `ℓ_t = r_t · ℓ'_t` for an inner cost `ℓ'` and the ramp `r_t` ([`Ramp::value`] with
/// `wp_final_multiplier`): every derivative of step t is scaled by `r_t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostTimeWeighted {
    /// Ramp over time.
    pub ramp: Ramp,
    /// Multiplier of the last step (default 1, ≥ 0).
    #[serde(default = "one")]
    pub wp_final_multiplier: f64,
    /// The inner cost.
    pub cost: Box<CostConfig>,
}

impl CostTimeWeighted {
    /// Checks the multiplier and the inner cost.
    pub fn validate(&self, dx: usize, du: usize) -> Result<()> {
        check_nonneg_scalar(
            "time_weighted.wp_final_multiplier",
            self.wp_final_multiplier,
        )?;
        self.cost.validate(dx, du)
    }
}

impl CostFunction for CostTimeWeighted {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        check_nonneg_scalar(
            "time_weighted.wp_final_multiplier",
            self.wp_final_multiplier,
        )?;
        let t_len = out.horizon();
        let inner: Vec<f64> = (0..t_len)
            .map(|t| scale[t] * self.ramp.value(t, t_len, self.wp_final_multiplier))
            .collect();
        self.cost.accumulate(x, u, &inner, out)
    }
}

/// One term of a [`CostSum`] with its weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightedCost {
    /// Weight (finite; default 1).
    #[serde(default = "one")]
    pub weight: f64,
    /// The term.
    pub cost: CostConfig,
}

/// `ℓ_t = Σ_k w_k ℓ^k_t` (the reference's `CostSum`); at least one term. Errors inside term
/// `k` come back as [`CostError::Term`] with `index = k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostSum {
    /// The weighted terms.
    pub terms: Vec<WeightedCost>,
}

impl CostSum {
    /// Checks that there is at least one term, the weights are finite and every term is valid.
    pub fn validate(&self, dx: usize, du: usize) -> Result<()> {
        if self.terms.is_empty() {
            return Err(CostError::Invalid {
                what: "sum.terms".to_owned(),
                reason: "need at least one term".to_owned(),
            });
        }
        for (index, term) in self.terms.iter().enumerate() {
            let wrap = |e| CostError::Term {
                index,
                source: Box::new(e),
            };
            crate::error::check_finite_scalar("weight", term.weight).map_err(wrap)?;
            term.cost.validate(dx, du).map_err(wrap)?;
        }
        Ok(())
    }
}

impl CostFunction for CostSum {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        accumulate_weighted(
            self.terms.iter().map(|t| (t.weight, &t.cost)),
            x,
            u,
            scale,
            out,
        )
    }
}

/// `ℓ_t = Σ_k w_k ℓ^k_t` over terms of any [`CostFunction`] type — what [`CostSum`] is for
/// [`CostConfig`] terms, for terms that are not configuration data (e.g. a task's
/// forward-kinematics term holding its model). At least one term; errors inside term `k` come
/// back as [`CostError::Term`] with `index = k`.
#[derive(Clone, Debug, Default)]
pub struct WeightedSum<C> {
    /// `(w_k, term_k)`.
    pub terms: Vec<(f64, C)>,
}

impl<C: CostFunction> CostFunction for WeightedSum<C> {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        accumulate_weighted(self.terms.iter().map(|(w, c)| (*w, c)), x, u, scale, out)
    }
}

impl<C: CostFunction + ?Sized> CostFunction for std::sync::Arc<C> {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        (**self).accumulate(x, u, scale, out)
    }
}

/// The shared body of the weighted sums: each term accumulates with `scale · w_k`.
fn accumulate_weighted<'a, C: CostFunction + ?Sized + 'a>(
    terms: impl ExactSizeIterator<Item = (f64, &'a C)>,
    x: MatRef<'_, f64>,
    u: MatRef<'_, f64>,
    scale: &[f64],
    out: &mut CostAccumulator,
) -> Result<()> {
    check_trajectory(x, u, scale, out)?;
    if terms.len() == 0 {
        return Err(CostError::Invalid {
            what: "sum.terms".to_owned(),
            reason: "need at least one term".to_owned(),
        });
    }
    let mut inner = vec![0.0; scale.len()];
    for (index, (weight, cost)) in terms.enumerate() {
        let wrap = |e| CostError::Term {
            index,
            source: Box::new(e),
        };
        crate::error::check_finite_scalar("weight", weight).map_err(wrap)?;
        for (v, &s) in inner.iter_mut().zip(scale) {
            *v = s * weight;
        }
        cost.accumulate(x, u, &inner, out).map_err(wrap)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The configuration union
// ---------------------------------------------------------------------------------------------

/// Any cost term, tagged by `"type"`: `action`, `state`, `waypoint`, `bilinear`,
/// `time_weighted`, `sum`. Unknown fields are rejected. Example (JSON):
///
/// ```json
/// {"type": "sum", "terms": [
///   {"weight": 1.0, "cost": {"type": "state", "target": [1, 0], "wp": [1, 1],
///                            "ramp": "linear", "loss": {"l1": 0.1, "l2": 1, "alpha": 1e-5}}},
///   {"cost": {"type": "action", "wu": [0.1]}}]}
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum CostConfig {
    /// [`CostAction`].
    Action(CostAction),
    /// [`CostState`].
    State(CostState),
    /// [`CostWaypoint`].
    Waypoint(CostWaypoint),
    /// [`CostBilinear`].
    Bilinear(CostBilinear),
    /// [`CostTimeWeighted`].
    TimeWeighted(CostTimeWeighted),
    /// [`CostSum`].
    Sum(CostSum),
    /// [`CostBinaryRegion`].
    BinaryRegion(CostBinaryRegion),
}

impl CostConfig {
    /// Checks the configuration against the state and action dimensions (the horizon-dependent
    /// check of [`CostBilinear::S`] happens at evaluation).
    pub fn validate(&self, dx: usize, du: usize) -> Result<()> {
        match self {
            CostConfig::Action(c) => c.validate(dx, du),
            CostConfig::State(c) => c.validate(dx, du),
            CostConfig::Waypoint(c) => c.validate(dx, du),
            CostConfig::Bilinear(c) => c.validate(dx, du),
            CostConfig::TimeWeighted(c) => c.validate(dx, du),
            CostConfig::Sum(c) => c.validate(dx, du),
            CostConfig::BinaryRegion(c) => c.validate(dx, du),
        }
    }
}

impl CostFunction for CostConfig {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        match self {
            CostConfig::Action(c) => c.accumulate(x, u, scale, out),
            CostConfig::State(c) => c.accumulate(x, u, scale, out),
            CostConfig::Waypoint(c) => c.accumulate(x, u, scale, out),
            CostConfig::Bilinear(c) => c.accumulate(x, u, scale, out),
            CostConfig::TimeWeighted(c) => c.accumulate(x, u, scale, out),
            CostConfig::Sum(c) => c.accumulate(x, u, scale, out),
            CostConfig::BinaryRegion(c) => c.accumulate(x, u, scale, out),
        }
    }
}

impl From<CostAction> for CostConfig {
    fn from(c: CostAction) -> Self {
        CostConfig::Action(c)
    }
}
impl From<CostState> for CostConfig {
    fn from(c: CostState) -> Self {
        CostConfig::State(c)
    }
}
impl From<CostWaypoint> for CostConfig {
    fn from(c: CostWaypoint) -> Self {
        CostConfig::Waypoint(c)
    }
}
impl From<CostBilinear> for CostConfig {
    fn from(c: CostBilinear) -> Self {
        CostConfig::Bilinear(c)
    }
}
impl From<CostTimeWeighted> for CostConfig {
    fn from(c: CostTimeWeighted) -> Self {
        CostConfig::TimeWeighted(c)
    }
}
impl From<CostSum> for CostConfig {
    fn from(c: CostSum) -> Self {
        CostConfig::Sum(c)
    }
}
impl From<CostBinaryRegion> for CostConfig {
    fn from(c: CostBinaryRegion) -> Self {
        CostConfig::BinaryRegion(c)
    }
}

// ---------------------------------------------------------------------------------------------
// The golden synthetic cost
// ---------------------------------------------------------------------------------------------

/// The `cost_params` object of the golden files (`crates/golden/README.md`, "Synthetic problem"):
/// `tgt[dX]`, `wdiag[dX]`, `wu[dU]`, `S[T][dU][dX]`, `l1`, `l2`, `alpha`, `ramp`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticCostParams {
    /// State target (`dX`).
    pub tgt: Vec<f64>,
    /// State weights `wp` (`dX`).
    pub wdiag: Vec<f64>,
    /// Action weights (`dU`).
    pub wu: Vec<f64>,
    /// Bilinear coupling `S[T][dU][dX]`.
    pub S: Vec<Vec<Vec<f64>>>,
    /// Sqrt-part weight.
    pub l1: f64,
    /// Quadratic-part weight.
    pub l2: f64,
    /// Constant inside the sqrt.
    pub alpha: f64,
    /// Ramp of the state weights.
    pub ramp: Ramp,
}

impl SyntheticCostParams {
    /// The cost the golden files use: `CostState` (sqrt shape on `x − tgt`, weights
    /// `wdiag · r_t`, final multiplier 1) + `CostAction(wu)` + `CostBilinear(S, tgt)`, all with
    /// weight 1.
    pub fn to_config(&self) -> CostConfig {
        CostConfig::Sum(CostSum {
            terms: vec![
                WeightedCost {
                    weight: 1.0,
                    cost: CostConfig::State(CostState {
                        indices: None,
                        target: self.tgt.clone(),
                        wp: self.wdiag.clone(),
                        ramp: self.ramp,
                        wp_final_multiplier: 1.0,
                        loss: Loss::l1l2(self.l1, self.l2, self.alpha),
                    }),
                },
                WeightedCost {
                    weight: 1.0,
                    cost: CostConfig::Action(CostAction {
                        wu: self.wu.clone(),
                    }),
                },
                WeightedCost {
                    weight: 1.0,
                    cost: CostConfig::Bilinear(CostBilinear {
                        S: self.S.clone(),
                        target: self.tgt.clone(),
                    }),
                },
            ],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp_cost(knots: &[(usize, f64)]) -> CostWaypoint {
        CostWaypoint {
            indices: Some(vec![0]),
            waypoints: knots
                .iter()
                .map(|&(t, v)| Waypoint { t, target: vec![v] })
                .collect(),
            wp: vec![1.0],
            ramp: Ramp::Constant,
            wp_final_multiplier: 1.0,
            loss: Loss::default(),
        }
    }

    #[test]
    fn waypoint_interpolation_is_piecewise_linear_and_clamped() {
        let c = wp_cost(&[(2, 1.0), (6, 3.0), (7, -1.0)]);
        let at = |t| c.target_at(t, 1).unwrap()[0]; // ok: unit test
        assert_eq!(at(0), 1.0);
        assert_eq!(at(2), 1.0);
        assert!((at(3) - 1.5).abs() < 1e-15);
        assert!((at(5) - 2.5).abs() < 1e-15);
        assert_eq!(at(6), 3.0);
        assert_eq!(at(7), -1.0);
        assert_eq!(at(100), -1.0);
        // the cursor resets when queried backwards
        let mut cur = 0;
        let mut buf = [0.0];
        c.target_into(6, &mut buf, &mut cur);
        c.target_into(3, &mut buf, &mut cur);
        assert!((buf[0] - 1.5).abs() < 1e-15);
    }

    #[test]
    fn accumulator_step_mut_is_bounded() {
        let mut a = CostAccumulator::new(3, 2, 1);
        assert!(a.step_mut(2).is_some());
        assert!(a.step_mut(3).is_none());
        *a.step_mut(1).unwrap().l = 2.0; // ok: unit test
        a.reset();
        assert_eq!(a.l(), &[0.0, 0.0, 0.0]);
    }
}
