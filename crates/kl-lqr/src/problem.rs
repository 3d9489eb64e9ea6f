//! The data of one solve: fitted dynamics, cost expansion and the reference policy p̄.

use lingauss::{LinGaussDynamics, LinGaussError, LinGaussPolicy, QuadraticCost};

use crate::error::Result;

/// One KL-constrained LQR problem: TVLG `dynamics` (`Fm_t`, `fv_t`, `x0`), a quadratic `cost`
/// expansion over `y = [x; u]` and the reference policy `prev` = p̄ the new policy is kept close
/// to (the previous local policy, or a linearised global policy for MDGPS: the solver does not
/// know which). All three share `T`, `dX`, `dU`; checked once by [`LqrProblem::new`].
#[derive(Clone, Copy, Debug)]
pub struct LqrProblem<'a> {
    /// Fitted dynamics; the slice `t = T−1` of `Fm`, `fv` is never read.
    pub dynamics: &'a LinGaussDynamics,
    /// Cost expansion `cc[T]`, `cv[T][dX+dU]`, `Cm[T][(dX+dU)²]`.
    pub cost: &'a QuadraticCost,
    /// Reference policy p̄ (its gains, offsets and stored precisions are read).
    pub prev: &'a LinGaussPolicy,
}

impl<'a> LqrProblem<'a> {
    /// Checks that the three parts share `T`, `dX`, `dU`.
    pub fn new(
        dynamics: &'a LinGaussDynamics,
        cost: &'a QuadraticCost,
        prev: &'a LinGaussPolicy,
    ) -> Result<Self> {
        let p = (prev.horizon(), prev.dx(), prev.du());
        let d = (dynamics.horizon(), dynamics.dx(), dynamics.du());
        if d != p {
            return Err(LinGaussError::Shape {
                what: "dynamics (T, dX, dU) against the reference policy".to_owned(),
                expected: format!("{p:?}"),
                found: format!("{d:?}"),
            }
            .into());
        }
        let c = (cost.horizon(), cost.dxu());
        if c != (p.0, p.1 + p.2) {
            return Err(LinGaussError::Shape {
                what: "cost (T, dX+dU) against the reference policy".to_owned(),
                expected: format!("{:?}", (p.0, p.1 + p.2)),
                found: format!("{c:?}"),
            }
            .into());
        }
        Ok(Self {
            dynamics,
            cost,
            prev,
        })
    }

    /// Horizon `T`.
    pub fn horizon(&self) -> usize {
        self.prev.horizon()
    }
    /// State dimension `dX`.
    pub fn dx(&self) -> usize {
        self.prev.dx()
    }
    /// Action dimension `dU`.
    pub fn du(&self) -> usize {
        self.prev.du()
    }
}
