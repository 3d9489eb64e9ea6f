//! The reference's linear waypoint cost (`CostLinWP`): a loss on a time-segmented linear map
//! of the state, `ℓ_t = loss(A_k x_t)` for the steps of segment `k` (docs/tasks.md §0.3; the
//! door's waypoint term, §3.4).

use faer::{Col, Mat, MatRef};

use crate::error::{CostError, Result};
use crate::loss::Loss;
use crate::terms::{check_trajectory, CostAccumulator, CostFunction};

/// A [`CostError::Invalid`] about `what`.
fn invalid(what: impl Into<String>, reason: impl Into<String>) -> CostError {
    CostError::Invalid {
        what: what.into(),
        reason: reason.into(),
    }
}

/// One time segment of a [`CostLinearWaypoints`]: the rows of its linear map.
#[derive(Clone, Debug, PartialEq)]
pub struct WaypointSegment {
    /// End of the segment as a fraction `τ_k` of `T`: it covers the steps
    /// `ceil(T τ_{k−1}) ≤ t < ceil(T τ_k)` (`τ_{−1} = 0`).
    pub end: f64,
    /// The residual's rows, each a sparse linear combination `Σ (index, coefficient)` of state
    /// entries: `d_r = Σ c · x[index]`.
    pub rows: Vec<Vec<(usize, f64)>>,
}

/// The reference's linear waypoint cost (`CostLinWP`, docs/tasks.md §0.3): per segment `k`, a
/// loss on `d_t = A_k x_t` with unit weights and a constant ramp,
///
/// ```text
/// ℓ_t = loss(d_t),   lx_t = A_kᵀ ∂ℓ/∂d,   lxx_t = A_kᵀ ∂²ℓ/∂d² A_k,
/// ```
///
/// derivatives on the state entries the rows read (for the door: the site coordinates stored in
/// the state, not the joint angles), as the reference computes them. The reference's action
/// block of `A` and offset `b` are zero in its only use and are not represented.
#[derive(Clone, Debug)]
pub struct CostLinearWaypoints {
    segments: Vec<WaypointSegment>,
    loss: Loss,
    dx: usize,
    rows: usize,
}

impl CostLinearWaypoints {
    /// The cost over states of dimension `dx`. Fails on no segment, a segment without rows, a
    /// state index `≥ dx`, a non-finite coefficient, ends not strictly increasing in `(0, 1]`
    /// or not finishing at 1, or an invalid loss.
    pub fn new(segments: Vec<WaypointSegment>, loss: Loss, dx: usize) -> Result<Self> {
        loss.validate()?;
        let what = |k: usize| format!("CostLinearWaypoints.segments[{k}]");
        let mut prev = 0.0;
        for (k, seg) in segments.iter().enumerate() {
            if !(seg.end > prev && seg.end <= 1.0) {
                return Err(invalid(
                    what(k),
                    format!("end {} must lie in ({prev}, 1]", seg.end),
                ));
            }
            prev = seg.end;
            if seg.rows.is_empty() {
                return Err(invalid(what(k), "has no rows"));
            }
            for &(i, c) in seg.rows.iter().flatten() {
                if i >= dx || !c.is_finite() {
                    return Err(invalid(
                        what(k),
                        format!(
                            "entry ({i}, {c}): need a state index < {dx} and a finite coefficient"
                        ),
                    ));
                }
            }
        }
        if prev != 1.0 {
            return Err(invalid(
                "CostLinearWaypoints.segments",
                format!("must end at 1 (the last ends at {prev})"),
            ));
        }
        let rows = segments.iter().map(|s| s.rows.len()).max().unwrap_or(0);
        Ok(Self {
            segments,
            loss,
            dx,
            rows,
        })
    }
}

impl CostFunction for CostLinearWaypoints {
    fn accumulate(
        &self,
        x: MatRef<'_, f64>,
        u: MatRef<'_, f64>,
        scale: &[f64],
        out: &mut CostAccumulator,
    ) -> Result<()> {
        check_trajectory(x, u, scale, out)?;
        if out.dx() != self.dx {
            return Err(invalid(
                "CostLinearWaypoints: x",
                format!("dX = {} but the cost was built for {}", out.dx(), self.dx),
            ));
        }
        let t_len = out.horizon();
        let (mut d, wp) = (vec![0.0; self.rows], vec![1.0; self.rows]);
        let (mut d1, mut d2) = (Col::zeros(self.rows), Mat::zeros(self.rows, self.rows));
        let mut start = 0;
        for seg in &self.segments {
            let end = ((t_len as f64 * seg.end).ceil() as usize).min(t_len);
            let n = seg.rows.len();
            for t in start..end {
                for (dr, row) in d.iter_mut().zip(&seg.rows) {
                    *dr = row.iter().map(|&(i, c)| c * x[(t, i)]).sum();
                }
                let l = self.loss.eval_residual(
                    &wp[..n],
                    &d[..n],
                    d1.as_mut().subrows_mut(0, n),
                    d2.as_mut().submatrix_mut(0, 0, n, n),
                )?;
                let s = scale[t];
                let Some(mut step) = out.step_mut(t) else {
                    break; // unreachable: t < end ≤ T = out.horizon()
                };
                *step.l += s * l;
                for (r, row) in seg.rows.iter().enumerate() {
                    for &(i, c) in row {
                        step.lx[i] += s * c * d1[r];
                        for (r2, row2) in seg.rows.iter().enumerate() {
                            for &(j, c2) in row2 {
                                step.lxx[(i, j)] += s * c * d2[(r, r2)] * c2;
                            }
                        }
                    }
                }
            }
            start = end;
        }
        Ok(())
    }
}
