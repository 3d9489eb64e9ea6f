//! A scripted hook-and-pull that opens the door without learning (docs/tasks.md §3): the
//! contact sequence of the door's engine tests and of the MuJoCo yardstick (docs/engines.md
//! §3.7).
//!
//! At every control step a damped least-squares IK puts the joint target where the phase's
//! hook points are, in the door's current frame: the hook bottom and top are carried above the
//! handle gap by [`REACHED`], lowered into it until [`PULL`] (done at 75 % of that phase), then
//! pulled towards the robot (ramped over 0.5 s). A joint-space PD through the model's mass
//! matrix, `u = M(q)(ω²(q* − q) − 2ω q̇)` with ω = [`OMEGA`], tracks the target.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Isometry3, Point3};
use physics::{JointState, Model};

use super::{HINGE, HOOK_BOTTOM, HOOK_TOP};
use crate::error::{invalid, Result};

/// Centre of the handle gap in the door frame (x, y; docs/tasks.md §3.1: x 0.25…0.40, y
/// −0.105…−0.02, the bar and stand-offs spanning z −0.07…−0.03).
pub const GAP: [f64; 2] = [0.325, -0.0625];
/// Hook-point targets (bottom, top) in the door frame: above the gap…
pub const ABOVE: ([f64; 3], [f64; 3]) =
    ([GAP[0], GAP[1], 0.02], [GAP[0] - 0.02, GAP[1] - 0.02, 0.17]);
/// …lowered into it…
pub const LOWERED: ([f64; 3], [f64; 3]) = ([GAP[0], GAP[1], -0.13], [GAP[0], GAP[1], 0.02]);
/// …and pulled towards the robot (4.5 cm behind the bar's inner face).
pub const PULLED: ([f64; 3], [f64; 3]) = ([GAP[0], -0.15, -0.13], [GAP[0], -0.10, 0.02]);
/// The hook is above the gap at this time, s.
pub const REACHED: f64 = 0.8;
/// The pull starts at this time, s.
pub const PULL: f64 = 1.5;
/// Natural frequency of the joint-space PD, rad/s (ω·dt = 0.6 at the 0.05 s control period).
pub const OMEGA: f64 = 12.0;

/// How far inside its range the IK keeps every joint target by default, rad.
pub const JOINT_MARGIN: f64 = 0.01;

/// Arm joints the script drives (the door's six; the hinge is [`HINGE`]).
const ARM: usize = 6;

/// The door body's frame at configuration `q` (`nq` = 7).
pub fn door_frame(model: &Model, q: &[f64]) -> Result<Isometry3<f64>> {
    let door = model
        .scene()
        .body_index("door")
        .ok_or_else(|| invalid("the scripted opening", "the scene has no body \"door\""))?;
    let mut poses = Vec::new();
    model.body_poses(q, &mut poses)?;
    Ok(poses[door])
}

fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    let s = s.clamp(0.0, 1.0);
    [0, 1, 2].map(|k| a[k] + s * (b[k] - a[k]))
}

/// The scripted opening's controller for one door condition (its model and initial state).
#[derive(Clone, Debug)]
pub struct ScriptedOpening {
    model: Arc<Model>,
    /// The hook points (bottom, top) at the start, door frame.
    from: ([f64; 3], [f64; 3]),
    /// The joint target, warm-starting the IK.
    q_target: Vec<f64>,
    /// The arm joints' ranges.
    ranges: Vec<(f64, f64)>,
    /// How far inside its range the IK keeps every joint target, rad.
    margin: f64,
    dt: f64,
}

impl ScriptedOpening {
    /// The controller of a door scene's `model` from `initial`. Fails unless the model is a
    /// door scene (7 joints, every arm joint with a range, 6 actuators, the door body and its
    /// hook sites) and `initial` fits it.
    pub fn new(model: Arc<Model>, initial: &JointState) -> Result<Self> {
        let what = "the scripted opening";
        if model.nq() != HINGE + 1 || model.nu() != ARM || model.scene().sites.len() <= HOOK_BOTTOM
        {
            return Err(invalid(what, "the model is not a door scene"));
        }
        model.check_state(initial)?;
        let ranges = model
            .joints()
            .take(ARM)
            .map(|(_, j)| j.range)
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| invalid(what, "an arm joint without a range"))?;
        let start = door_frame(&model, &initial.q)?.inverse();
        let sites = model.site_positions(&initial.q)?;
        let from = (
            (start * sites[HOOK_BOTTOM]).coords.into(),
            (start * sites[HOOK_TOP]).coords.into(),
        );
        Ok(Self {
            dt: model.scene().control_period(),
            q_target: initial.q.clone(),
            model,
            from,
            ranges,
            margin: JOINT_MARGIN,
        })
    }

    /// The same with the IK keeping every joint target `margin` (rad, at least
    /// [`JOINT_MARGIN`]) inside its range, for a sequence that stays clear of the limits
    /// (MuJoCo's soft limits against our engines' hard ones, docs/engines.md §3.7). A narrow
    /// range (the wrist roll's ±0.04 rad) keeps a quarter of its width if that is less.
    pub fn with_joint_margin(mut self, margin: f64) -> Result<Self> {
        if !(margin >= JOINT_MARGIN && margin.is_finite()) {
            return Err(invalid(
                "the scripted opening's joint margin",
                format!("{margin} is not a finite margin of at least {JOINT_MARGIN}"),
            ));
        }
        self.margin = margin;
        Ok(self)
    }

    /// The torques `u` (6, unclamped) at control step `t` for joint positions `q` and velocities
    /// `qd` (7 each, the hinge last).
    pub fn control(&mut self, t: usize, q: &[f64], qd: &[f64], u: &mut [f64]) -> Result<()> {
        let n = HINGE + 1;
        if q.len() != n || qd.len() != n || u.len() != ARM {
            return Err(invalid(
                "the scripted opening's control",
                format!(
                    "q, q̇ must have {n} entries and u {ARM} (got {}, {}, {})",
                    q.len(),
                    qd.len(),
                    u.len()
                ),
            ));
        }
        let time = t as f64 * self.dt;
        let (a, b, s) = if time < REACHED {
            (self.from, ABOVE, time / REACHED)
        } else if time < PULL {
            (ABOVE, LOWERED, (time - REACHED) / (0.75 * (PULL - REACHED)))
        } else {
            (LOWERED, PULLED, (time - PULL) / 0.5)
        };
        let (bottom, top) = (lerp(a.0, b.0, s), lerp(a.1, b.1, s));
        self.q_target[HINGE] = q[HINGE];
        self.ik(&[
            (HOOK_BOTTOM, bottom, [1.0, 1.0, 3.0]),
            (HOOK_TOP, top, [0.1, 0.5, 1.0]),
        ])?;
        let m = self.model.mass_matrix(q)?;
        let acc = DVector::from_fn(n, |j, _| {
            if j < ARM {
                OMEGA * OMEGA * (self.q_target[j] - q[j]) - 2.0 * OMEGA * qd[j]
            } else {
                0.0
            }
        });
        let tau = m * acc;
        u.copy_from_slice(&tau.as_slice()[..ARM]);
        Ok(())
    }

    /// Damped least-squares IK of the arm for door-frame targets `(site, point, per-axis
    /// weight)` with the hinge at the target's, warm-started at the last target, joints kept
    /// inside their ranges.
    fn ik(&mut self, targets: &[(usize, [f64; 3], [f64; 3])]) -> Result<()> {
        let q = &mut self.q_target;
        let door = door_frame(&self.model, q)?;
        let to_door = door.rotation.inverse().to_rotation_matrix();
        for _ in 0..20 {
            let k = self.model.site_jacobians(q)?;
            let mut e = DVector::zeros(3 * targets.len());
            let mut jac = DMatrix::zeros(3 * targets.len(), ARM);
            for (r, (s, p, w)) in targets.iter().enumerate() {
                let d = Point3::from(*p) - door.inverse() * k.positions[*s];
                let j_door = to_door.matrix() * &k.jacobians[*s];
                for a in 0..3 {
                    e[3 * r + a] = w[a] * d[a];
                    for j in 0..ARM {
                        jac[(3 * r + a, j)] = w[a] * j_door[(a, j)];
                    }
                }
            }
            let lhs = jac.transpose() * &jac + DMatrix::identity(ARM, ARM) * 1e-2;
            let dq = lhs
                .lu()
                .solve(&(jac.transpose() * e))
                .ok_or_else(|| invalid("the scripted opening's IK", "a singular damped system"))?;
            if !dq.iter().all(|v| v.is_finite()) {
                return Err(invalid("the scripted opening's IK", "a non-finite step"));
            }
            let shrink = (dq.amax() / 0.1).max(1.0);
            for j in 0..ARM {
                let (lo, hi) = self.ranges[j];
                let margin = self.margin.min(0.25 * (hi - lo)).max(JOINT_MARGIN);
                q[j] = (q[j] + dq[j] / shrink).clamp(lo + margin, hi - margin);
            }
        }
        Ok(())
    }
}
