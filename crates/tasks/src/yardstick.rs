//! MuJoCo as the yardstick of the backends (docs/engines.md §3.7): the reference trajectories
//! `make mujoco-reference` stores (`crates/tasks/tests/data/mujoco/*.json`), their replay on any
//! engine, and the figures both the tests and `pilqr compare-backends` report.
//!
//! A reference holds, per control sequence, the initial joint state, the controls (held over
//! the substeps, one per control step) and MuJoCo's joint positions after every control step
//! (`T + 1` of them, the first the initial state); for the pusher also the block's world
//! position. The contact-free figure of a joint over the first `n` steps is its largest error
//! against MuJoCo over the largest excursion of MuJoCo's from the start,
//! `max_t |q_t − q̂_t| / (rel · max_t |q̂_t − q̂_0| + abs)`; a contact outcome compares the
//! block's final planar displacement (length and direction) and the first control step that
//! moves it (pusher), or the minimum hinge angle over the sequence ([`joint_minimum`], door).

use std::path::Path;

use nalgebra::{Point3, Vector3};
use physics::{JointState, World};
use serde::Deserialize;

use crate::error::{invalid, Result};

/// A block displaced by more than this (m) has been touched.
pub const BLOCK_MOVED: f64 = 1e-9;
/// Contact-free tolerance over the first second: `(share of the excursion, absolute)`.
pub const FREE_AT_1S: (f64, f64) = (0.02, 0.002);
/// Contact-free tolerance over the whole sequence.
pub const FREE_AT_END: (f64, f64) = (0.05, 0.005);
/// Contact outcomes: the block's displacement within this share of MuJoCo's…
pub const DISPLACEMENT: f64 = 0.30;
/// …its direction within this many degrees…
pub const DIRECTION_DEG: f64 = 20.0;
/// …and the first control step that moves it within this time, s.
pub const FIRST_CONTACT_S: f64 = 0.1;
/// The door's hook: the minimum hinge angle over the sequence within this share of MuJoCo's…
pub const HINGE_MINIMUM: f64 = 0.30;
/// …and both below this angle (rad), so that the door has been opened and the comparison
/// means something.
pub const OPENED_BEYOND: f64 = -0.2;

/// One reference file: MuJoCo's trajectories of fixed control sequences on one task condition.
#[derive(Clone, Debug, Deserialize)]
pub struct MujocoReference {
    /// MuJoCo's version, e.g. `4.1.0`.
    pub mujoco_version: String,
    /// `RK4` or `Euler`.
    pub integrator: String,
    /// The physics step MuJoCo ran, s.
    pub timestep: f64,
    /// Physics steps per control step.
    pub substeps: usize,
    /// SHA-256 (hex) of the MJCF text MuJoCo loaded.
    pub mjcf_sha256: String,
    /// `reacher`, `pusher` or `door`.
    pub task: String,
    /// The task condition.
    pub condition: usize,
    /// Joint names in model order.
    pub joints: Vec<String>,
    /// MuJoCo's mass matrix against ours, largest relative difference.
    pub mass_matrix_max_rel_error: f64,
    /// The replayed sequences.
    pub sequences: Vec<ReferenceSequence>,
}

/// One control sequence and MuJoCo's states along it.
#[derive(Clone, Debug, Deserialize)]
pub struct ReferenceSequence {
    /// A name, e.g. `torques-seed0`, `free`, `push`.
    pub name: String,
    /// `free` (contact-free) or `contact`.
    pub kind: String,
    /// Initial joint positions.
    pub q0: Vec<f64>,
    /// Initial joint velocities.
    pub qd0: Vec<f64>,
    /// The controls, one per control step.
    pub ctrl: Vec<Vec<f64>>,
    /// Joint positions after every control step (`ctrl.len() + 1`).
    pub q: Vec<Vec<f64>>,
    /// Joint velocities after every control step.
    pub qd: Vec<Vec<f64>>,
    /// MuJoCo's first control step with a contact (within the margin), if any.
    pub first_contact_step: Option<usize>,
    /// The block's world position after every control step (pusher only).
    #[serde(default)]
    pub block_pos: Option<Vec<[f64; 3]>>,
    /// The first control step that moves the block (pusher only).
    #[serde(default)]
    pub first_block_motion_step: Option<usize>,
}

impl MujocoReference {
    /// Reads and checks a reference file (every sequence's lengths consistent).
    pub fn read(path: &Path) -> Result<Self> {
        let what = || path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| invalid(what(), e.to_string()))?;
        let r: Self = serde_json::from_str(&text).map_err(|e| invalid(what(), e.to_string()))?;
        let nq = r.joints.len();
        for s in &r.sequences {
            let ok = s.q0.len() == nq
                && s.qd0.len() == nq
                && s.q.len() == s.ctrl.len() + 1
                && s.q.iter().all(|q| q.len() == nq)
                && s.block_pos.as_ref().is_none_or(|b| b.len() == s.q.len());
            if !ok {
                return Err(invalid(
                    format!("{}: sequence {}", what(), s.name),
                    format!(
                        "inconsistent lengths ({nq} joints, {} controls)",
                        s.ctrl.len()
                    ),
                ));
            }
        }
        Ok(r)
    }
}

impl ReferenceSequence {
    /// Whether the sequence makes contact.
    pub fn is_contact(&self) -> bool {
        self.kind == "contact"
    }

    /// The initial joint state.
    pub fn initial(&self) -> JointState {
        JointState {
            q: self.q0.clone(),
            qd: self.qd0.clone(),
        }
    }

    /// MuJoCo's block positions, if the sequence has them.
    pub fn block(&self) -> Option<Vec<Point3<f64>>> {
        self.block_pos
            .as_ref()
            .map(|b| b.iter().map(|p| Point3::from(*p)).collect())
    }
}

/// An engine's replay of a sequence: joint positions after every control step (`T + 1`), the
/// block's world position if the scene has a body named `block`, and the contacts after every
/// control step.
#[derive(Clone, Debug, PartialEq)]
pub struct Replay {
    /// Joint positions, the first the initial state.
    pub q: Vec<Vec<f64>>,
    /// The block's world positions.
    pub block: Option<Vec<Point3<f64>>>,
    /// Active contacts after every control step.
    pub contacts: Vec<usize>,
}

/// Resets `world` to `initial` and steps it with `ctrl`, recording every state.
pub fn replay<W: World + ?Sized>(
    world: &mut W,
    initial: &JointState,
    ctrl: &[Vec<f64>],
) -> std::result::Result<Replay, crate::StepFailure> {
    let block = world.model().scene().body_index("block");
    let mut out = Replay {
        q: Vec::with_capacity(ctrl.len() + 1),
        block: block.map(|_| Vec::with_capacity(ctrl.len() + 1)),
        contacts: Vec::with_capacity(ctrl.len() + 1),
    };
    let record = |w: &W, out: &mut Replay| {
        out.q.push(w.joint_state().q.clone());
        out.contacts.push(w.contact_count());
        if let (Some(b), Some(pos)) = (block, out.block.as_mut()) {
            pos.push(Point3::from(w.body_pose(b).translation.vector));
        }
    };
    world
        .reset(initial)
        .map_err(|error| crate::StepFailure { t: 0, error })?;
    record(world, &mut out);
    for (t, u) in ctrl.iter().enumerate() {
        world
            .step(u)
            .map_err(|error| crate::StepFailure { t, error })?;
        record(world, &mut out);
    }
    Ok(out)
}

/// The worst joint of `ours` against `reference` over the first `n + 1` states:
/// `(joint, error, bound)` with the largest `error / bound`, `bound = tol.0 · excursion + tol.1`.
pub fn worst_joint(
    reference: &[Vec<f64>],
    ours: &[Vec<f64>],
    n: usize,
    tol: (f64, f64),
) -> (usize, f64, f64) {
    let nq = reference.first().map_or(0, Vec::len);
    let n = n.min(reference.len().min(ours.len()).saturating_sub(1));
    (0..nq)
        .map(|j| {
            let excursion = (0..=n)
                .map(|t| (reference[t][j] - reference[0][j]).abs())
                .fold(0.0, f64::max);
            let error = (0..=n)
                .map(|t| (ours[t][j] - reference[t][j]).abs())
                .fold(0.0, f64::max);
            (j, error, tol.0 * excursion + tol.1)
        })
        .max_by(|a, b| (a.1 / a.2).total_cmp(&(b.1 / b.2)))
        .unwrap_or((0, 0.0, tol.1))
}

/// The smallest value of joint `joint` over the states `q` and the control step after which it
/// is reached (`None` for the initial state); `None` when `q` is empty or a state lacks the
/// joint.
pub fn joint_minimum(q: &[Vec<f64>], joint: usize) -> Option<(Option<usize>, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (t, row) in q.iter().enumerate() {
        let v = *row.get(joint)?;
        if best.is_none_or(|(_, b)| v < b) {
            best = Some((t, v));
        }
    }
    best.map(|(t, v)| (t.checked_sub(1), v))
}

/// The control step after which the block first moved (by more than [`BLOCK_MOVED`]), and its
/// final planar (x–z) displacement.
pub fn block_outcome(block: &[Point3<f64>]) -> (Option<usize>, Vector3<f64>) {
    let Some(first) = block.first() else {
        return (None, Vector3::zeros());
    };
    let moved = block
        .iter()
        .position(|p| (p - first).amax() > BLOCK_MOVED)
        .map(|t| t - 1);
    let d = block[block.len() - 1] - first;
    (moved, Vector3::new(d.x, 0.0, d.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_minimum_finds_the_smallest_state_and_its_step() {
        let q = vec![
            vec![0.0, 0.0],
            vec![0.1, -0.2],
            vec![0.2, -0.5],
            vec![0.3, -0.4],
        ];
        assert_eq!(joint_minimum(&q, 1), Some((Some(1), -0.5)));
        // The initial state is the minimum: no control step reached it.
        assert_eq!(joint_minimum(&q, 0), Some((None, 0.0)));
        // The first of equal minima.
        let flat = vec![vec![1.0], vec![-1.0], vec![-1.0]];
        assert_eq!(joint_minimum(&flat, 0), Some((Some(0), -1.0)));
        assert_eq!(joint_minimum(&q, 2), None);
        assert_eq!(joint_minimum(&[], 0), None);
    }
}
