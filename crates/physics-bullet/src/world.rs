//! [`BulletWorld`]: one native Bullet world built from a plan, stepped, reset and read.

use std::ptr::NonNull;

use bullet_sys::*;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use physics::{JointState, Model, PhysicsError, Result, World};

use crate::plan::Plan;
use crate::ENGINE;

/// The shim's error as a [`PhysicsError::Engine`], with its message.
fn engine_error(status: pilqr_bt_status) -> PhysicsError {
    PhysicsError::Engine {
        engine: ENGINE,
        message: format!("status {status}: {}", last_error()),
    }
}

fn check(status: pilqr_bt_status) -> Result<()> {
    if status == PILQR_BT_OK {
        Ok(())
    } else {
        Err(engine_error(status))
    }
}

/// An owned native world; destroyed on drop.
struct Handle(NonNull<pilqr_bt_world>);

impl Handle {
    /// Creates the native world of `plan`, at rest at `q = 0`.
    fn create(plan: &Plan) -> Result<Self> {
        let mut raw = std::ptr::null_mut();
        let desc = pilqr_bt_world_desc {
            material_pairs: plan.material_pairs.as_ptr(),
            ..plan.desc
        };
        // SAFETY: `desc` is a valid description whose `material_pairs` points at
        // `num_materials²` entries alive for the call (the shim copies them), and `raw` a
        // valid out-pointer.
        check(unsafe { pilqr_bt_world_create(&desc, &mut raw) })?;
        let handle = Handle(NonNull::new(raw).ok_or_else(|| engine_error(PILQR_BT_ERR_NULL))?);
        for tree in &plan.trees {
            let links: Vec<pilqr_bt_link> = tree
                .links
                .iter()
                .zip(&tree.shapes)
                .map(|(l, s)| pilqr_bt_link {
                    shapes: s.as_ptr(),
                    ..*l
                })
                .collect();
            let desc = pilqr_bt_multibody_desc {
                links: links.as_ptr(),
                num_links: links.len() as i32,
            };
            let mut index = 0;
            // SAFETY: the world is live and used by this thread only; `desc.links` points at
            // `num_links` links whose `shapes` point at `num_shapes` shapes each, all alive for
            // the call; `index` is writable.
            check(unsafe { pilqr_bt_add_multibody(handle.0.as_ptr(), &desc, &mut index) })?;
        }
        for (shape, contype, conaffinity) in &plan.statics {
            // SAFETY: the world is live; `shape` is valid for the call.
            check(unsafe {
                pilqr_bt_add_static(handle.0.as_ptr(), shape, *contype, *conaffinity)
            })?;
        }
        Ok(handle)
    }
}

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: the handle is live and owned; it is not used after this.
        let _ = unsafe { pilqr_bt_world_destroy(self.0.as_ptr()) };
    }
}

/// A Bullet world built from a [`physics::Scene`] by [`crate::BulletEngine`].
///
/// Joint positions and velocities are Bullet's reduced coordinates (hinge angles never wrap).
/// Body poses and site positions follow from them by the model's forward kinematics
/// ([`Model::body_poses`]), which the multibody's own link transforms match to round-off
/// ([`BulletWorld::simulated_body_pose`] reads those). Readings are updated after every
/// successful control step and reset; a failed step leaves them at the last good state, and
/// after a [`PhysicsError::Diverged`] the world refuses to step until [`World::reset`].
///
/// **History-free resets.** A reset destroys the native world and creates it anew from the
/// scene before setting the joint state, so a rollout's numbers never depend on what the world
/// simulated before (Bullet's broadphase and contact caches keep history): a world reused for
/// many rollouts, on any thread, gives the bits of a fresh one.
pub struct BulletWorld {
    model: Model,
    plan: Plan,
    handle: Handle,
    state: JointState,
    poses: Vec<Isometry3<f64>>,
    contacts: usize,
    steps: u64,
    diverged: bool,
    /// Joint forces of the current control, model order.
    tau: Vec<f64>,
    /// Per multibody: joint forces, joint positions and velocities in link order.
    tree_tau: Vec<Vec<f64>>,
    tree_q: Vec<Vec<f64>>,
    tree_qd: Vec<Vec<f64>>,
}

// SAFETY: a native world has no affinity to the thread that created it (the shim keeps no
// thread-local state per world, and creation and destruction are serialised by its mutex); a
// `BulletWorld` owns its world exclusively and `&mut self` is needed for every call that
// mutates it, so it is used by one thread at a time. It is not `Sync`: the shim's reads are not
// documented as safe concurrently with each other.
unsafe impl Send for BulletWorld {}

impl std::fmt::Debug for BulletWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BulletWorld")
            .field("scene", &self.model.scene().name)
            .field("state", &self.state)
            .field("physics_steps", &self.steps)
            .field("diverged", &self.diverged)
            .finish_non_exhaustive()
    }
}

impl BulletWorld {
    pub(crate) fn new(model: Model, plan: Plan) -> Result<Self> {
        let handle = Handle::create(&plan)?;
        let sizes: Vec<usize> = plan.trees.iter().map(|t| t.links.len()).collect();
        let zeros = |n: &usize| vec![0.0; *n];
        let nq = model.nq();
        let mut world = Self {
            tau: vec![0.0; nq],
            tree_tau: sizes.iter().map(zeros).collect(),
            tree_q: sizes.iter().map(zeros).collect(),
            tree_qd: sizes.iter().map(zeros).collect(),
            state: JointState::at_rest(vec![0.0; nq]),
            poses: Vec::new(),
            contacts: 0,
            steps: 0,
            diverged: false,
            model,
            plan,
            handle,
        };
        world.read()?;
        Ok(world)
    }

    /// Reads the joint state from Bullet into model order, updates the body poses and the
    /// contact count.
    fn read(&mut self) -> Result<()> {
        for (t, (q, qd)) in self.tree_q.iter_mut().zip(&mut self.tree_qd).enumerate() {
            // SAFETY: the world is live; `q` and `qd` hold the multibody's link count each.
            check(unsafe {
                pilqr_bt_get_joint_state(
                    self.handle.0.as_ptr(),
                    t as i32,
                    q.as_mut_ptr(),
                    qd.as_mut_ptr(),
                    q.len() as i32,
                )
            })?;
        }
        for (j, &(t, l)) in self.plan.joint_slot.iter().enumerate() {
            self.state.q[j] = self.tree_q[t][l];
            self.state.qd[j] = self.tree_qd[t][l];
        }
        self.model.body_poses(&self.state.q, &mut self.poses)?;
        let mut count = 0;
        // SAFETY: the world is live; `count` is writable.
        check(unsafe {
            pilqr_bt_contact_count(
                self.handle.0.as_ptr(),
                self.model.scene().contact.margin,
                &mut count,
            )
        })?;
        self.contacts = count as usize;
        Ok(())
    }

    /// One physics step with the joint forces in `self.tau`; the joint rates are checked
    /// against the scene's speed limit.
    fn physics_step(&mut self) -> Result<()> {
        for (j, &(t, l)) in self.plan.joint_slot.iter().enumerate() {
            self.tree_tau[t][l] = self.tau[j];
        }
        let world = self.handle.0.as_ptr();
        for (t, tau) in self.tree_tau.iter().enumerate() {
            // SAFETY: the world is live; `tau` holds the multibody's link count.
            check(unsafe {
                pilqr_bt_set_joint_torques(world, t as i32, tau.as_ptr(), tau.len() as i32)
            })?;
        }
        // SAFETY: the world is live and used by this thread only.
        let status = unsafe { pilqr_bt_step(world) };
        self.steps += 1;
        if status != PILQR_BT_OK {
            return Err(PhysicsError::Diverged {
                step: self.steps,
                what: last_error(),
            });
        }
        let max_speed = self.model.scene().max_speed;
        for (t, qd) in self.tree_qd.iter_mut().enumerate() {
            // SAFETY: as in `read`; only velocities are read.
            check(unsafe {
                pilqr_bt_get_joint_state(
                    world,
                    t as i32,
                    std::ptr::null_mut(),
                    qd.as_mut_ptr(),
                    qd.len() as i32,
                )
            })?;
            if let Some((l, v)) = qd
                .iter()
                .enumerate()
                .find(|(_, v)| v.is_nan() || v.abs() > max_speed)
            {
                return Err(PhysicsError::Diverged {
                    step: self.steps,
                    what: format!(
                        "multibody {t} joint {l} rate {v:e} beyond max_speed {max_speed:e}"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Body `b`'s world pose as Bullet's multibody places it (its link transform composed with
    /// the body's fixed place in the link), rather than by the model's kinematics as
    /// [`World::body_pose`] reports it; the two agree to round-off.
    pub fn simulated_body_pose(&self, b: usize) -> Result<Isometry3<f64>> {
        let nb = self.plan.body_link.len();
        let &(t, l) = self
            .plan
            .body_link
            .get(b)
            .ok_or_else(|| PhysicsError::InvalidInput {
                what: "b".into(),
                reason: format!("body {b} out of range (the scene has {nb})"),
            })?;
        let (mut p, mut r) = ([0.0; 3], [0.0; 4]);
        // SAFETY: the world is live; `p` and `r` are writable for 3 and 4 values.
        check(unsafe {
            pilqr_bt_get_link_pose(
                self.handle.0.as_ptr(),
                t as i32,
                l as i32,
                p.as_mut_ptr(),
                r.as_mut_ptr(),
            )
        })?;
        let link = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::new_normalize(Quaternion::new(r[3], r[0], r[1], r[2])),
        );
        Ok(link * self.plan.link_from_body[b])
    }

    /// Steps whose contact and joint LCP Bullet's Dantzig solver failed to solve since the
    /// last reset (Bullet then falls back to projected Gauss–Seidel iterations, which are not
    /// exact for the armature rows); 0 in every scene the tests run.
    pub fn solver_fallbacks(&self) -> Result<usize> {
        let mut n = 0;
        // SAFETY: the world is live; `n` is writable.
        check(unsafe { pilqr_bt_solver_fallbacks(self.handle.0.as_ptr(), &mut n) })?;
        Ok(n as usize)
    }
}

impl World for BulletWorld {
    fn model(&self) -> &Model {
        &self.model
    }

    fn reset(&mut self, state: &JointState) -> Result<()> {
        self.model.check_state(state)?;
        self.handle = Handle::create(&self.plan)?;
        for (j, &(t, l)) in self.plan.joint_slot.iter().enumerate() {
            self.tree_q[t][l] = state.q[j];
            self.tree_qd[t][l] = state.qd[j];
        }
        for (t, (q, qd)) in self.tree_q.iter().zip(&self.tree_qd).enumerate() {
            // SAFETY: the world is live; `q` and `qd` hold the multibody's link count each.
            check(unsafe {
                pilqr_bt_set_joint_state(
                    self.handle.0.as_ptr(),
                    t as i32,
                    q.as_ptr(),
                    qd.as_ptr(),
                    q.len() as i32,
                )
            })?;
        }
        self.steps = 0;
        self.diverged = false;
        self.read()
    }

    fn step(&mut self, ctrl: &[f64]) -> Result<()> {
        if self.diverged {
            return Err(PhysicsError::InvalidInput {
                what: "world".into(),
                reason: "the simulation diverged: reset the world before stepping it".into(),
            });
        }
        self.model.joint_forces(ctrl, &mut self.tau)?;
        for _ in 0..self.model.scene().substeps {
            if let Err(e) = self.physics_step() {
                self.diverged = true;
                return Err(e);
            }
        }
        if let Err(e) = self.read() {
            self.diverged = true;
            return Err(e);
        }
        let max_speed = self.model.scene().max_speed;
        let velocities = self.model.body_velocities(&self.state)?;
        for (b, (v, w)) in velocities.iter().enumerate() {
            let speed = v.norm().max(w.norm());
            if speed.is_nan() || speed > max_speed {
                self.diverged = true;
                return Err(PhysicsError::Diverged {
                    step: self.steps,
                    what: format!(
                        "body {b} \"{}\" speed {speed:e} > max_speed {max_speed:e}",
                        self.model.scene().bodies[b].name
                    ),
                });
            }
        }
        Ok(())
    }

    fn joint_state(&self) -> &JointState {
        &self.state
    }

    fn site_position(&self, s: usize) -> Point3<f64> {
        self.model.site_position(s, &self.poses)
    }

    fn body_pose(&self, b: usize) -> Isometry3<f64> {
        self.poses[b]
    }

    fn contact_count(&self) -> usize {
        self.contacts
    }

    fn physics_steps(&self) -> u64 {
        self.steps
    }
}
