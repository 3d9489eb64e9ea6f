//! The state vector of every task (docs/tasks.md §0.2):
//! `x = [q (nq) | q̇ (nq) | site positions (3·ns) | site velocities (3·ns)]`, sites in model
//! order, site velocities the finite differences `(p_{t+1} − p_t) / dt` (zero at `t = 0`).

use std::ops::Range;

use kl_lqr::ActuatedIndices;
use nalgebra::Point3;
use physics::{JointState, Model};

/// Which state entries `init_lqr` treats as the actuated positions and their velocities
/// (docs/tasks.md §0.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum InitLayout {
    /// The actuated joints' own angles and velocities (the task says where they are).
    #[default]
    Explicit,
    /// The reference's assumption: the first `dU` state entries and the next `dU` (misaligned
    /// when unactuated joints sit among them, as the pusher's block slides and the door's hinge).
    Contiguous,
}

impl InitLayout {
    /// The indices for `nu` actuated joints whose angles are `x[0..nu]` and whose velocities
    /// start at `x[velocities]`.
    pub fn actuated(self, nu: usize, velocities: usize) -> ActuatedIndices {
        match self {
            Self::Explicit => ActuatedIndices {
                positions: (0..nu).collect(),
                velocities: (velocities..velocities + nu).collect(),
            },
            Self::Contiguous => ActuatedIndices::contiguous(nu),
        }
    }
}

/// Index arithmetic of the state vector for a model with `nq` joints and `ns` sites:
/// `dX = 2 nq + 6 ns`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateLayout {
    /// Joints (positions and velocities each).
    pub nq: usize,
    /// Sites.
    pub nsites: usize,
}

impl StateLayout {
    /// The layout of `model`'s state.
    pub fn of(model: &Model) -> Self {
        Self {
            nq: model.nq(),
            nsites: model.scene().sites.len(),
        }
    }

    /// `dX = 2 nq + 6 ns`.
    pub fn dx(&self) -> usize {
        2 * self.nq + 6 * self.nsites
    }

    /// Joint positions.
    pub fn q(&self) -> Range<usize> {
        0..self.nq
    }

    /// Joint velocities.
    pub fn qd(&self) -> Range<usize> {
        self.nq..2 * self.nq
    }

    /// Position of site `s` (3 entries).
    pub fn site(&self, s: usize) -> Range<usize> {
        let start = 2 * self.nq + 3 * s;
        start..start + 3
    }

    /// Finite-difference velocity of site `s` (3 entries).
    pub fn site_velocity(&self, s: usize) -> Range<usize> {
        let start = 2 * self.nq + 3 * (self.nsites + s);
        start..start + 3
    }

    /// Writes the state into `out` (`dX`): joint state, `sites` (`ns`) and, when `prev` holds the
    /// previous step's sites, `(sites − prev)/dt`, else zero velocities.
    pub fn write(
        &self,
        joints: &JointState,
        sites: &[Point3<f64>],
        prev: Option<&[Point3<f64>]>,
        dt: f64,
        out: &mut [f64],
    ) {
        out[self.q()].copy_from_slice(&joints.q);
        out[self.qd()].copy_from_slice(&joints.qd);
        for (s, p) in sites.iter().enumerate() {
            out[self.site(s)].copy_from_slice(p.coords.as_slice());
            let v = self.site_velocity(s);
            match prev {
                Some(prev) => {
                    let d = (p - prev[s]) / dt;
                    out[v].copy_from_slice(d.as_slice());
                }
                None => out[v].fill(0.0),
            }
        }
    }
}
