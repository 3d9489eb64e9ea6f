//! [`OdeWorld`]: one ODE world built from a scene, stepped, reset and read.

mod build;

pub(crate) use build::build;

use std::f64::consts::{FRAC_PI_2, TAU};
use std::ffi::{c_int, c_void};

use nalgebra::{
    Isometry3, Matrix3, Matrix3xX, Point3, Quaternion, Translation3, UnitQuaternion, Vector3,
};
use ode_sys::*;
use physics::{JointKind, JointState, Model, PhysicsError, Result, World};

use crate::contact::{near_callback, Collider};
use crate::params::OdeParams;
use crate::sys::{engine_error, ode_thread, Handles, OdeThread};

/// Speeds above this (m/s or rad/s) are divergence whatever `Scene::max_speed` says: far
/// beyond it ODE's arithmetic overflows and its internal assertions abort the process.
pub(crate) const SPEED_CAP: f64 = 1e30;
/// A body farther than this from the origin (m) is divergence (and a reset there is refused).
pub(crate) const POSITION_LIMIT: f64 = 1e12;
/// Largest hinge angle a reset accepts (rad): beyond it the unwrapped angle's resolution
/// (its ulp, 1.2e-7 rad at 1e9) becomes too coarse to follow a step.
pub(crate) const HINGE_ANGLE_LIMIT: f64 = 1e9;
/// A control step is refused when a joint force would change the joint's velocity by more
/// than this multiple of the speed limit in one physics step (see [`OdeWorld`]'s docs).
pub(crate) const FORCE_GUARD_FACTOR: f64 = 1e6;

/// One ODE body: a scene body with a joint and every body welded to it.
struct BodyRt {
    id: dBodyID,
    /// The scene body at the root of the welded group (the one with the joint).
    root: usize,
    /// The group's centre of mass in the root body's frame (the ODE body origin).
    com: Vector3<f64>,
    /// The body-frame inertia, if the gyroscopic torque is applied explicitly.
    explicit_gyro: Option<Matrix3<f64>>,
    /// Gravity compensation, if any member is compensated: the world-frame force
    /// `−gravcomp_mass · g` and, in the body frame, where it acts relative to the centre of
    /// mass ([`physics::RigidGroup`]).
    gravcomp: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// One scene joint and the ODE joints that realise it.
struct JointRt {
    kind: JointKind,
    /// The hinge or slider.
    id: dJointID,
    /// The armature / implicit damping row: an AMotor (hinge) or LMotor (slide), if the joint
    /// has armature or implicit damping.
    motor: Option<dJointID>,
    /// A user-mode AMotor carrying the stops of a hinge whose range reaches beyond
    /// ±[`build::HINGE_STOP_LIMIT`], its angle set to the unwrapped q before every step.
    limit: Option<dJointID>,
    /// ODE body indices of the child and (unless it is the world) the parent.
    child: usize,
    parent: Option<usize>,
    armature: f64,
    /// Implicit and explicit shares of the damping, `c_i + c_e = c`.
    c_implicit: f64,
    c_explicit: f64,
    /// A lower bound of the joint's diagonal of `M(q) + A` over all configurations: armature
    /// plus the child group's inertia about the axis (hinge) or the moved subtree's mass
    /// (slide). Used by the force guard.
    inertia_min: f64,
}

/// An ODE world built from a [`physics::Scene`] by [`crate::OdeEngine`].
///
/// Readings ([`World::joint_state`], [`World::site_position`], [`World::body_pose`]) are
/// cached after every successful control step and reset; a failed step leaves them (and the
/// step counter's meaning) at the last good state. After a [`PhysicsError::Diverged`] (or an
/// engine failure) the world refuses to step until [`World::reset`].
///
/// **Force guard.** Before a control step, every joint force `τ_j` is checked against
/// `h |τ_j| / J_min,j ≤ 1e6 · min(max_speed, 1e30)`, `J_min,j` a configuration-independent
/// lower bound of the joint's own inertia (armature plus the child's inertia about the axis,
/// or the moved mass for a slide): with the other joints locked, `h τ_j / (M + A)_jj` is the
/// velocity change the force produces in one physics step, so a force failing the test
/// would drive the joint six orders of magnitude past the divergence threshold in a single
/// step. Such a step is refused with [`PhysicsError::InvalidInput`] and nothing moves; this
/// keeps absurd finite forces (1e300) away from ODE, whose overflowing arithmetic would
/// trip an internal assertion and abort the process. Forces that pass it and still blow up
/// end in [`PhysicsError::Diverged`].
pub struct OdeWorld {
    model: Model,
    params: OdeParams,
    h: f64,
    /// `min(max_speed, SPEED_CAP)`.
    speed_limit: f64,
    bodies: Vec<BodyRt>,
    /// Per scene body: its ODE body index and its frame in that body's frame.
    body_group: Vec<usize>,
    body_offset: Vec<Isometry3<f64>>,
    joints: Vec<JointRt>,
    collider: Collider,
    /// Joint forces of the current control (scratch).
    tau: Vec<f64>,
    /// Unwrapped joint positions and ODE's joint rates after the last physics step / reset.
    track_q: Vec<f64>,
    rate: Vec<f64>,
    /// Public readings after the last successful control step / reset.
    state: JointState,
    ode_poses: Vec<Isometry3<f64>>,
    /// Scratch for the model's kinematics.
    scratch_poses: Vec<Isometry3<f64>>,
    steps: u64,
    contacts: usize,
    /// Why the world must be reset before it steps again.
    failure: Option<PhysicsError>,
    /// Last field: the ODE handles are freed after everything that refers to them.
    handles: Handles,
}

// SAFETY: an `OdeWorld` exclusively owns its ODE world, space, joint group, threading
// implementation and every body, joint and geom in them; nothing is shared with another
// world or global object (each world has its own threading implementation, and `dWorldStep`
// with the self-threaded implementation runs on the calling thread only). ODE objects are not
// tied to the thread that created them, only to a thread that has ODE data, which every
// public entry point that calls ODE ensures first (`ode_thread`). So the world can move to
// another thread. It is not `Sync` (raw pointers): `&OdeWorld` readings only use Rust caches,
// but nothing may step one world from two threads.
unsafe impl Send for OdeWorld {}

fn wrap_check(what: &str, ok: bool, reason: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(PhysicsError::InvalidInput {
            what: what.into(),
            reason: reason(),
        })
    }
}

/// A body's ODE state: position, orientation, linear and angular velocity (world frame).
struct Kin {
    pos: Vector3<f64>,
    rot: UnitQuaternion<f64>,
    vel: Vector3<f64>,
    avel: Vector3<f64>,
}

/// Reads a body's state.
///
/// # Safety
/// `b` is a live body.
unsafe fn kin(b: dBodyID) -> Kin {
    // SAFETY: for a live body ODE returns pointers to its 3-vectors (dVector3, 4 reals) and
    // quaternion (w, x, y, z), valid until the body changes; they are copied at once.
    unsafe {
        let v3 = |p: *const dReal| Vector3::new(*p, *p.add(1), *p.add(2));
        let q = dBodyGetQuaternion(b);
        Kin {
            pos: v3(dBodyGetPosition(b)),
            rot: UnitQuaternion::new_normalize(Quaternion::new(
                *q,
                *q.add(1),
                *q.add(2),
                *q.add(3),
            )),
            vel: v3(dBodyGetLinearVel(b)),
            avel: v3(dBodyGetAngularVel(b)),
        }
    }
}

impl OdeWorld {
    /// The engine settings the world was built with.
    pub fn params(&self) -> &OdeParams {
        &self.params
    }

    /// ODE's own joint readings, for diagnostics: hinge angles as `dJointGetHingeAngle`
    /// reports them (relative to the build pose `q = 0`, wrapped into `(−π, π]`), slider
    /// positions, and the rates the armature rows use (`dJointGetHingeAngleRate`; for slides
    /// the slide rate of the LMotor row, see the crate docs).
    pub fn engine_readings(&self) -> Result<JointState> {
        let _t = ode_thread()?;
        let mut out = JointState::at_rest(vec![0.0; self.joints.len()]);
        for j in 0..self.joints.len() {
            out.q[j] = self.raw_position(j);
            out.qd[j] = self.raw_rate(j);
        }
        Ok(out)
    }

    /// The state of ODE body `i`.
    fn body_kin(&self, i: usize) -> Kin {
        // SAFETY: the world's bodies live as long as the world (freed by dWorldDestroy when
        // `handles` drops).
        unsafe { kin(self.bodies[i].id) }
    }

    /// Joint `j`'s position as ODE reports it (hinges wrapped).
    fn raw_position(&self, j: usize) -> f64 {
        let jr = &self.joints[j];
        // SAFETY: the joint and its bodies belong to this world and live as long as it; the
        // getters only read them.
        unsafe {
            match jr.kind {
                JointKind::Hinge => dJointGetHingeAngle(jr.id),
                JointKind::Slide => dJointGetSliderPosition(jr.id),
            }
        }
    }

    /// The joint rate the armature row constrains: `dJointGetHingeAngleRate` for a hinge;
    /// for a slide `a·(v₁ − v₂) + ½ ((p₂ − p₁) × a)·(ω₁ + ω₂)` (the LMotor row, with ODE's
    /// torque decoupling), which equals the exact slide rate `a·(v₁ − v₂ − ω₂ × (p₁ − p₂))`
    /// while the slider holds `ω₁ = ω₂` (ODE's `dJointGetSliderPositionRate` omits the
    /// rotation term and is wrong on a rotating parent).
    fn raw_rate(&self, j: usize) -> f64 {
        let jr = &self.joints[j];
        match jr.kind {
            // SAFETY: the hinge belongs to this world and lives as long as it.
            JointKind::Hinge => unsafe { dJointGetHingeAngleRate(jr.id) },
            JointKind::Slide => {
                let mut a = [0.0; 4];
                // SAFETY: the slider belongs to this world; `a` has room for a dVector3.
                unsafe { dJointGetSliderAxis(jr.id, a.as_mut_ptr()) };
                let a = Vector3::new(a[0], a[1], a[2]);
                let k1 = self.body_kin(jr.child);
                match jr.parent {
                    None => a.dot(&k1.vel),
                    Some(p) => {
                        let k2 = self.body_kin(p);
                        a.dot(&(k1.vel - k2.vel))
                            + 0.5 * (k2.pos - k1.pos).cross(&a).dot(&(k1.avel + k2.avel))
                    }
                }
            }
        }
    }

    /// Caches the ODE body poses for the readings.
    fn cache_poses(&mut self) {
        for i in 0..self.bodies.len() {
            let k = self.body_kin(i);
            self.ode_poses[i] = Isometry3::from_parts(Translation3::from(k.pos), k.rot);
        }
    }

    /// Refuses forces that would accelerate a joint absurdly in one step (the force guard).
    fn guard_forces(&self) -> Result<()> {
        let guard = FORCE_GUARD_FACTOR * self.speed_limit;
        for (j, jr) in self.joints.iter().enumerate() {
            let dv = self.h * self.tau[j].abs() / jr.inertia_min;
            if dv > guard || dv.is_nan() {
                let (b, joint) = self.model.joints().nth(j).expect("joint index in range"); // ok: j < nq by the loop
                return Err(PhysicsError::InvalidInput {
                    what: format!("ctrl (joint {j} \"{}\" of body {b})", joint.name),
                    reason: format!(
                        "force {:e} against the joint's least inertia J_min = {:e} changes its \
                         velocity by h·|τ|/J_min = {dv:e} in one physics step, more than \
                         {FORCE_GUARD_FACTOR:e} × the speed limit {:e}: refused (the step would \
                         diverge at once)",
                        self.tau[j], jr.inertia_min, self.speed_limit
                    ),
                });
            }
        }
        Ok(())
    }

    /// One physics step with the current joint forces.
    fn physics_step(&mut self, _t: OdeThread) -> Result<()> {
        let h = self.h;
        for (j, jr) in self.joints.iter().enumerate() {
            let qd = self.rate[j];
            // SAFETY: the joints belong to this world; parameters are finite (armature and
            // damping validated, rate finite after the divergence check, K > 0 because a motor
            // exists only when J_a > 0 or c_i > 0).
            unsafe {
                if let Some(m) = jr.motor {
                    // docs/engines.md §3.3: Vel = J_a q̇ / (J_a + c_i h), CFM = 1 / (J_a / h + c_i).
                    let vel = jr.armature * qd / (jr.armature + jr.c_implicit * h);
                    let cfm = 1.0 / (jr.armature / h + jr.c_implicit);
                    match jr.kind {
                        JointKind::Hinge => {
                            dJointSetAMotorParam(m, dParamVel as c_int, vel);
                            dJointSetAMotorParam(m, dParamCFM as c_int, cfm);
                        }
                        JointKind::Slide => {
                            dJointSetLMotorParam(m, dParamVel as c_int, vel);
                            dJointSetLMotorParam(m, dParamCFM as c_int, cfm);
                        }
                    }
                }
                if let Some(l) = jr.limit {
                    dJointSetAMotorAngle(l, 0, self.track_q[j]);
                }
                // Torques are accumulators cleared by every step: apply them every step.
                let f = self.tau[j] - jr.c_explicit * qd;
                if f != 0.0 {
                    match jr.kind {
                        JointKind::Hinge => dJointAddHingeTorque(jr.id, f),
                        JointKind::Slide => dJointAddSliderForce(jr.id, f),
                    }
                }
            }
        }
        for (n, b) in self.bodies.iter().enumerate() {
            if let Some(i) = &b.explicit_gyro {
                let k = self.body_kin(n);
                let r = k.rot.to_rotation_matrix();
                let t = -k
                    .avel
                    .cross(&(r.matrix() * i * r.matrix().transpose() * k.avel));
                // SAFETY: as above; the torque is finite (finite state, checked every step).
                unsafe { dBodyAddTorque(b.id, t.x, t.y, t.z) };
            }
            if let Some((f, p)) = &b.gravcomp {
                // SAFETY: as above; force and point are finite (validated scene). Against
                // ODE's own `m g`, a force of exactly −m g (gravcomp 1) cancels to zero.
                unsafe { dBodyAddForceAtRelPos(b.id, f.x, f.y, f.z, p.x, p.y, p.z) };
            }
        }
        self.collider.count = 0;
        let data = std::ptr::addr_of_mut!(self.collider).cast::<c_void>();
        // SAFETY: the space, world and contact group belong to this world; `data` points to
        // this world's collider, exclusively borrowed (through `&mut self`) during the call,
        // as `near_callback` requires. The group is emptied right after the step, so no
        // contact joint outlives it.
        let ok = unsafe {
            dSpaceCollide(self.handles.space, data, Some(near_callback));
            let ok = dWorldStep(self.handles.world, h);
            dJointGroupEmpty(self.handles.contacts);
            ok
        };
        self.steps += 1;
        self.contacts = self.collider.count;
        if self.collider.panicked {
            return Err(engine_error(
                "the near callback panicked (a bug in physics-ode)",
            ));
        }
        if ok == 0 {
            return Err(engine_error(format!(
                "dWorldStep failed at physics step {} (out of memory)",
                self.steps
            )));
        }
        self.check_bodies()?;
        self.read_joints()
    }

    /// `Diverged` unless every body is finite, within the speed limit and near the origin.
    fn check_bodies(&self) -> Result<()> {
        for (n, b) in self.bodies.iter().enumerate() {
            let k = self.body_kin(n);
            let finite = k
                .pos
                .iter()
                .chain(&k.vel)
                .chain(&k.avel)
                .all(|x| x.is_finite())
                && k.rot.coords.iter().all(|x| x.is_finite());
            let what = if !finite {
                Some("a non-finite position, orientation or velocity".to_string())
            } else if k.vel.norm() > self.speed_limit {
                Some(format!(
                    "speed {:e} m/s > {:e}",
                    k.vel.norm(),
                    self.speed_limit
                ))
            } else if k.avel.norm() > self.speed_limit {
                Some(format!(
                    "angular speed {:e} rad/s > {:e}",
                    k.avel.norm(),
                    self.speed_limit
                ))
            } else if k.pos.amax() > POSITION_LIMIT {
                Some(format!(
                    "position {:e} m from the origin > {POSITION_LIMIT:e}",
                    k.pos.amax()
                ))
            } else {
                None
            };
            if let Some(what) = what {
                let name = &self.model.scene().bodies[b.root].name;
                return Err(PhysicsError::Diverged {
                    step: self.steps,
                    what: format!("body {} \"{name}\" {what}", b.root),
                });
            }
        }
        Ok(())
    }

    /// Reads every joint after a step: unwraps hinge angles against the previous q and reads
    /// the rates. A hinge angle `a ∈ (−π, π]` (relative to q = 0) becomes
    /// `q = a + 2π k`, `k = round((q_prev − a) / 2π)`, the representative nearest the previous
    /// angle; if it disagrees with the step the rate implies, `|q − q_prev − h q̇| > π/2`, the
    /// joint turned by more than π in one step and cannot be followed: `Diverged`.
    fn read_joints(&mut self) -> Result<()> {
        for j in 0..self.joints.len() {
            let (pos, rate) = (self.raw_position(j), self.raw_rate(j));
            let q = match self.joints[j].kind {
                JointKind::Hinge => {
                    let prev = self.track_q[j];
                    let q = pos + TAU * ((prev - pos) / TAU).round();
                    let mismatch = (q - prev - self.h * rate).abs();
                    if mismatch > FRAC_PI_2 || mismatch.is_nan() {
                        let name = &self.model.joints().nth(j).expect("joint in range").1.name; // ok: j < nq by the loop
                        return Err(PhysicsError::Diverged {
                            step: self.steps,
                            what: format!(
                                "joint {j} \"{name}\" turned by about h·q̇ = {:.3} rad in one \
                                 step (more than π): its angle cannot be unwrapped",
                                self.h * rate
                            ),
                        });
                    }
                    q
                }
                JointKind::Slide => pos,
            };
            self.track_q[j] = q;
            self.rate[j] = rate;
        }
        Ok(())
    }

    /// The ODE body poses and velocities of joint state `state` (validated), by the model's
    /// forward kinematics and Jacobians: each ODE body sits at its group's centre of mass with
    /// its root body's orientation.
    #[allow(clippy::type_complexity)]
    fn placement(
        &mut self,
        state: &JointState,
    ) -> Result<Vec<(Isometry3<f64>, Vector3<f64>, Vector3<f64>)>> {
        self.model.body_poses(&state.q, &mut self.scratch_poses)?;
        let frames = self.model.joint_frames(&self.scratch_poses);
        let qd = nalgebra::DVector::from_column_slice(&state.qd);
        let mut jv = Matrix3xX::zeros(self.model.nq());
        let mut jw = Matrix3xX::zeros(self.model.nq());
        let mut out = Vec::with_capacity(self.bodies.len());
        for b in &self.bodies {
            let pose = self.scratch_poses[b.root] * Translation3::from(b.com);
            let x = Point3::from(pose.translation.vector);
            self.model
                .point_jacobian(Some(b.root), &x, &frames, &mut jv);
            self.model.angular_jacobian(b.root, &frames, &mut jw);
            let (v, w) = (&jv * &qd, &jw * &qd);
            let name = &self.model.scene().bodies[b.root].name;
            wrap_check(
                "state",
                pose.translation.vector.amax() <= POSITION_LIMIT,
                || {
                    format!(
                    "body {} \"{name}\" would be placed {:e} m from the origin (limit {POSITION_LIMIT:e})",
                    b.root,
                    pose.translation.vector.amax()
                )
                },
            )?;
            wrap_check(
                "state.qd",
                v.norm() <= self.speed_limit && w.norm() <= self.speed_limit,
                || {
                    format!(
                        "body {} \"{name}\" would move at {:e} m/s, {:e} rad/s: above the speed \
                         limit {:e}",
                        b.root,
                        v.norm(),
                        w.norm(),
                        self.speed_limit
                    )
                },
            )?;
            out.push((
                pose,
                Vector3::new(v[0], v[1], v[2]),
                Vector3::new(w[0], w[1], w[2]),
            ));
        }
        Ok(out)
    }
}

impl World for OdeWorld {
    fn model(&self) -> &Model {
        &self.model
    }

    fn reset(&mut self, state: &JointState) -> Result<()> {
        self.model.check_state(state)?;
        for (j, (_, joint)) in self.model.joints().enumerate() {
            wrap_check(
                &format!("state.q[{j}]"),
                joint.kind == JointKind::Slide || state.q[j].abs() <= HINGE_ANGLE_LIMIT,
                || {
                    format!(
                        "hinge angle {:e} rad beyond ±{HINGE_ANGLE_LIMIT:e}",
                        state.q[j]
                    )
                },
            )?;
        }
        let placement = self.placement(state)?;
        let _t = ode_thread()?;
        for (b, (pose, v, w)) in self.bodies.iter().zip(&placement) {
            let p = pose.translation.vector;
            let r = pose.rotation;
            // SAFETY: the body belongs to this world; all values are finite (checked state,
            // finite kinematics, limits above); the quaternion is ODE's (w, x, y, z).
            unsafe {
                dBodySetPosition(b.id, p.x, p.y, p.z);
                dBodySetQuaternion(b.id, [r.w, r.i, r.j, r.k].as_ptr());
                dBodySetLinearVel(b.id, v.x, v.y, v.z);
                dBodySetAngularVel(b.id, w.x, w.y, w.z);
                dBodySetForce(b.id, 0.0, 0.0, 0.0);
                dBodySetTorque(b.id, 0.0, 0.0, 0.0);
            }
        }
        // SAFETY: the contact group belongs to this world (it is empty after every step
        // anyway; this keeps reset independent of that).
        unsafe { dJointGroupEmpty(self.handles.contacts) };
        self.track_q.clone_from(&state.q);
        self.state.clone_from(state);
        self.steps = 0;
        self.contacts = 0;
        self.failure = None;
        // ODE's view must agree: hinge angles ≡ q (mod 2π) relative to the build pose,
        // slider positions = q.
        for j in 0..self.joints.len() {
            let (pos, rate) = (self.raw_position(j), self.raw_rate(j));
            let q = state.q[j];
            let err = match self.joints[j].kind {
                JointKind::Hinge => (pos - q) - TAU * ((pos - q) / TAU).round(),
                JointKind::Slide => pos - q,
            };
            if err.abs() > 1e-8 * (1.0 + q.abs()) || err.is_nan() {
                let e = engine_error(format!(
                    "after reset joint {j} reads {pos} in ODE, expected {q} (mod 2π for hinges)"
                ));
                self.failure = Some(e.clone());
                return Err(e);
            }
            self.rate[j] = rate;
        }
        self.cache_poses();
        Ok(())
    }

    fn step(&mut self, ctrl: &[f64]) -> Result<()> {
        if let Some(e) = &self.failure {
            return Err(match e {
                PhysicsError::Diverged { step, what } => PhysicsError::Diverged {
                    step: *step,
                    what: format!("{what} (earlier divergence: reset the world first)"),
                },
                PhysicsError::Engine { engine, message } => PhysicsError::Engine {
                    engine,
                    message: format!("{message} (earlier failure: reset the world first)"),
                },
                e => e.clone(),
            });
        }
        self.model.joint_forces(ctrl, &mut self.tau)?;
        self.guard_forces()?;
        let t = ode_thread()?;
        for _ in 0..self.model.scene().substeps {
            if let Err(e) = self.physics_step(t) {
                self.failure = Some(e.clone());
                return Err(e);
            }
        }
        self.state.q.clone_from(&self.track_q);
        self.state.qd.clone_from(&self.rate);
        self.cache_poses();
        Ok(())
    }

    fn joint_state(&self) -> &JointState {
        &self.state
    }

    fn site_position(&self, s: usize) -> Point3<f64> {
        let site = &self.model.scene().sites[s];
        site.body.map_or(site.pos, |b| self.body_pose(b) * site.pos)
    }

    fn body_pose(&self, b: usize) -> Isometry3<f64> {
        self.ode_poses[self.body_group[b]] * self.body_offset[b]
    }

    fn contact_count(&self) -> usize {
        self.contacts
    }

    fn physics_steps(&self) -> u64 {
        self.steps
    }
}
