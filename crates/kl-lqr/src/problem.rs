//! The data of one solve: fitted dynamics, cost expansion and the reference policy p̄.

use faer::{Col, Mat};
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

    /// The augmented cost the trajectory-level pass minimises at dual `eta` and max-entropy
    /// weight `max_ent` (`ν`), written out (the reference's `compute_costs`, docs/reference.md
    /// §4): per step
    ///
    /// ```text
    /// fCm = (Cm + η PKLm)/(η + ν),   fcv = (cv + η PKLv)/(η + ν),   fcc = cc/(η + ν),
    /// PKLm = [[K̄ᵀP̄K̄, −K̄ᵀP̄], [−P̄K̄, P̄]],   PKLv = [K̄ᵀP̄k̄; −P̄k̄],
    /// ```
    ///
    /// `P̄` the stored precision of p̄ (`fCm` symmetrised; the constant of `−log p̄` is left out
    /// of `fcc`). The backward pass ([`crate::Dual::Trajectory`]) builds the same terms fused
    /// into its products and does not call this; it is for inspecting and testing a C-step.
    /// Errors: [`KlLqrError::Input`](crate::KlLqrError::Input) unless `eta > 0` and `max_ent ≥ 0`
    /// are finite.
    pub fn augmented_cost(&self, eta: f64, max_ent: f64) -> Result<QuadraticCost> {
        crate::search::check_positive("eta", eta)?;
        if !(max_ent.is_finite() && max_ent >= 0.0) {
            return Err(LinGaussError::Invalid {
                what: "max_ent".to_owned(),
                reason: format!("must be finite and non-negative, got {max_ent}"),
            }
            .into());
        }
        let (t_len, dx, du) = (self.horizon(), self.dx(), self.du());
        let n = dx + du;
        let scale = 1.0 / (eta + max_ent);
        let (mut cc, mut cv, mut cm) = (Vec::new(), Vec::new(), Vec::new());
        for t in 0..t_len {
            let (P, Kb, kb) = (
                self.prev.precision(t),
                self.prev.gain(t),
                self.prev.offset(t),
            );
            let PK = P * Kb;
            let Pk = P * kb;
            let KtPK = Kb.transpose() * &PK;
            let KtPk = PK.transpose() * kb;
            let (c, v) = (self.cost.cm(t), self.cost.cv(t));
            let mut m = Mat::from_fn(n, n, |i, j| {
                let pkl = match (i < dx, j < dx) {
                    (true, true) => KtPK[(i, j)],
                    (true, false) => -PK[(j - dx, i)],
                    (false, true) => -PK[(i - dx, j)],
                    (false, false) => P[(i - dx, j - dx)],
                };
                (c[(i, j)] + eta * pkl) * scale
            });
            lingauss::linalg::symmetrize_in_place(m.as_mut());
            cm.push(m);
            cv.push(Col::from_fn(n, |i| {
                let pkl = if i < dx { KtPk[i] } else { -Pk[i - dx] };
                (v[i] + eta * pkl) * scale
            }));
            cc.push(self.cost.cc()[t] * scale);
        }
        Ok(QuadraticCost::new(cc, cv, cm)?)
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
