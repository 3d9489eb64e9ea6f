//! A validated scene with its joint table, kinematics and joint-space mass matrix.

use nalgebra::{
    DMatrix, Isometry3, Matrix3, Matrix3xX, Point3, Translation3, UnitQuaternion, Vector3,
};

use crate::error::{invalid_input, invalid_scene, Result};
use crate::scene::{Body, Geom, Joint, JointKind, JointState, Scene, Shape};

/// A validated [`Scene`] and what every backend derives from it: the joints in model order
/// (the order of the bodies that carry them), each body's chain of ancestor joints, the
/// forward kinematics, site Jacobians and the joint-space mass matrix including armature.
#[derive(Clone, Debug)]
pub struct Model {
    scene: Scene,
    /// `joint_body[j]` = the body joint `j` moves.
    joint_body: Vec<usize>,
    /// `body_joint[b]` = the joint of body `b`, if any.
    body_joint: Vec<Option<usize>>,
    /// Joints that move body `b`, root first.
    chain: Vec<Vec<usize>>,
    /// Unit joint axes in their body frames.
    axis: Vec<Vector3<f64>>,
}

/// A joint's world-frame axis and anchor at some configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointFrame {
    /// Hinge or slide.
    pub kind: JointKind,
    /// Unit axis in the world frame.
    pub axis: Vector3<f64>,
    /// The hinge pivot in the world frame (the body-frame anchor, moved with the body).
    pub anchor: Point3<f64>,
}

/// Every site's world position and translational Jacobian at one configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct SiteKinematics {
    /// World positions, one per site.
    pub positions: Vec<Point3<f64>>,
    /// `∂p/∂q`, 3 × nq, one per site.
    pub jacobians: Vec<Matrix3xX<f64>>,
}

/// Bodies welded together (no joint between them) move as one rigid body: a group is a root
/// body (one with a joint, or a body of the world with none) and the bodies welded to it.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidGroup {
    /// The group's root body.
    pub root: usize,
    /// Its bodies, the root first, in scene order.
    pub members: Vec<usize>,
    /// The compound mass.
    pub mass: f64,
    /// The compound centre of mass in the root's body frame.
    pub com: Vector3<f64>,
    /// The compound inertia tensor about `com`, root-frame axes (symmetrised).
    pub inertia: Matrix3<f64>,
    /// The compensated mass `Σ gravcomp_w m_w` ([`crate::Body::gravcomp`]): a backend
    /// cancels gravity on the group by the force `−gravcomp_mass · g` at `gravcomp_point`
    /// (0 when no member is compensated; exactly `mass` when every member has gravcomp 1).
    pub gravcomp_mass: f64,
    /// Where that force acts, in the root's body frame: the members' centres of mass weighted
    /// by `gravcomp_w m_w`, which is exactly `com` when every member has the same gravcomp
    /// (the force then has no moment about the centre of mass).
    pub gravcomp_point: Vector3<f64>,
}

/// The scene's bodies partitioned into [`RigidGroup`]s (see [`Model::rigid_groups`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidGroups {
    /// The groups, in the order of their roots.
    pub groups: Vec<RigidGroup>,
    /// `body_group[b]` = the group of body `b`.
    pub body_group: Vec<usize>,
    /// `body_offset[b]` = body `b`'s frame in its group's centre-of-mass frame (origin at the
    /// compound centre of mass, axes of the root's frame).
    pub body_offset: Vec<Isometry3<f64>>,
}

impl Model {
    /// Validates `scene` ([`Scene::validate`]) and derives the joint table.
    pub fn new(scene: Scene) -> Result<Self> {
        scene.validate()?;
        let nb = scene.bodies.len();
        let mut joint_body = Vec::new();
        let mut body_joint = vec![None; nb];
        let mut chain: Vec<Vec<usize>> = Vec::with_capacity(nb);
        let mut axis = Vec::new();
        for (b, body) in scene.bodies.iter().enumerate() {
            let mut c = body.parent.map(|p| chain[p].clone()).unwrap_or_default();
            if let Some(j) = &body.joint {
                body_joint[b] = Some(joint_body.len());
                c.push(joint_body.len());
                joint_body.push(b);
                axis.push(j.axis.normalize());
            }
            chain.push(c);
        }
        Ok(Self {
            scene,
            joint_body,
            body_joint,
            chain,
            axis,
        })
    }

    /// The scene this model was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Number of joints `nq` (= number of velocities).
    pub fn nq(&self) -> usize {
        self.joint_body.len()
    }

    /// Number of actuators `dU`.
    pub fn nu(&self) -> usize {
        self.scene.actuators.len()
    }

    /// The joints in model order with the body each moves.
    pub fn joints(&self) -> impl ExactSizeIterator<Item = (usize, &Joint)> + '_ {
        self.joint_body.iter().map(|&b| {
            let joint = self.scene.bodies[b].joint.as_ref();
            (b, joint.expect("joint_body lists bodies with joints")) // ok: Model::new builds joint_body from bodies with joints
        })
    }

    /// The body joint `j` moves.
    pub fn joint_body(&self, j: usize) -> usize {
        self.joint_body[j]
    }

    /// The joint of body `b`, if it has one.
    pub fn body_joint(&self, b: usize) -> Option<usize> {
        self.body_joint[b]
    }

    /// The joints that move body `b` (its own and its ancestors'), root first.
    pub fn chain(&self, b: usize) -> &[usize] {
        &self.chain[b]
    }

    /// Checks a joint state's lengths and finiteness.
    pub fn check_state(&self, state: &JointState) -> Result<()> {
        check_vec("state.q", &state.q, self.nq())?;
        check_vec("state.qd", &state.qd, self.nq())
    }

    /// The joint forces of a control vector: `τ[joint] += gear · clamp(ctrl[i], range)` for
    /// every actuator `i` (`ctrl`: `dU`, `tau`: `nq`, overwritten). Fails on a wrong length
    /// or a non-finite control.
    pub fn joint_forces(&self, ctrl: &[f64], tau: &mut [f64]) -> Result<()> {
        check_vec("ctrl", ctrl, self.nu())?;
        if tau.len() != self.nq() {
            return Err(invalid_input(
                "tau",
                format!("length {} != nq {}", tau.len(), self.nq()),
            ));
        }
        tau.fill(0.0);
        for (a, &u) in self.scene.actuators.iter().zip(ctrl) {
            tau[a.joint] += a.gear * clamp_ctrl(u, a.ctrl_range);
        }
        Ok(())
    }

    /// The controls the actuators actually apply: `ctrl` clamped into each actuator's range.
    pub fn applied_controls(&self, ctrl: &[f64]) -> Result<Vec<f64>> {
        check_vec("ctrl", ctrl, self.nu())?;
        Ok(self
            .scene
            .actuators
            .iter()
            .zip(ctrl)
            .map(|(a, &u)| clamp_ctrl(u, a.ctrl_range))
            .collect())
    }

    /// The rigid groups: a body without a joint (validation guarantees it has a parent) joins
    /// its parent's group; the compound mass properties follow from the bodies' placements at
    /// `q = 0`, `m = Σ m_w`, `c = Σ m_w p_w / m` and `I = Σ R_w I_w R_wᵀ + m_w (|d_w|² 1 − d_w d_wᵀ)`
    /// with `d_w = p_w − c` (the parallel-axis theorem), everything in the root's frame.
    pub fn rigid_groups(&self) -> RigidGroups {
        let bodies = &self.scene.bodies;
        let nb = bodies.len();
        // Body poses at q = 0, where every joint motion is the identity.
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(nb);
        for body in bodies {
            let parent = body.parent.map_or_else(Isometry3::identity, |p| poses[p]);
            poses.push(parent * body.pose);
        }
        let mut body_group = vec![0usize; nb];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for (b, body) in bodies.iter().enumerate() {
            body_group[b] = match (body.joint.is_none(), body.parent) {
                (true, Some(p)) => body_group[p],
                _ => {
                    members.push(Vec::new());
                    members.len() - 1
                }
            };
            members[body_group[b]].push(b);
        }
        let mut groups = Vec::with_capacity(members.len());
        let mut body_offset = vec![Isometry3::identity(); nb];
        for m in members {
            let root = m[0];
            let to_root = poses[root].inverse();
            let rel: Vec<Isometry3<f64>> = m.iter().map(|&w| to_root * poses[w]).collect();
            let mass: f64 = m.iter().map(|&w| bodies[w].inertial.mass).sum();
            let com = m.iter().zip(&rel).fold(Vector3::zeros(), |acc, (&w, r)| {
                let i = &bodies[w].inertial;
                acc + i.mass * (r * Point3::from(i.com)).coords
            }) / mass;
            let mut inertia = Matrix3::zeros();
            for (&w, r) in m.iter().zip(&rel) {
                let i = &bodies[w].inertial;
                let rot = r.rotation.to_rotation_matrix();
                let d = (r * Point3::from(i.com)).coords - com;
                inertia += rot.matrix() * i.inertia * rot.matrix().transpose()
                    + i.mass * (Matrix3::identity() * d.norm_squared() - d * d.transpose());
            }
            inertia = 0.5 * (inertia + inertia.transpose());
            for (&w, r) in m.iter().zip(&rel) {
                body_offset[w] = Translation3::from(-com) * r;
            }
            let gravcomp_mass: f64 = m
                .iter()
                .map(|&w| bodies[w].gravcomp * bodies[w].inertial.mass)
                .sum();
            let uniform = m
                .iter()
                .all(|&w| bodies[w].gravcomp == bodies[root].gravcomp);
            let gravcomp_point = if uniform {
                com
            } else {
                m.iter().zip(&rel).fold(Vector3::zeros(), |acc, (&w, r)| {
                    let b = &bodies[w];
                    acc + b.gravcomp * b.inertial.mass * (r * Point3::from(b.inertial.com)).coords
                }) / gravcomp_mass
            };
            groups.push(RigidGroup {
                root,
                members: m,
                mass,
                com,
                inertia,
                gravcomp_mass,
                gravcomp_point,
            });
        }
        RigidGroups {
            groups,
            body_group,
            body_offset,
        }
    }

    /// World poses of every body frame at configuration `q` (`nq`): `P_b = P_parent · pose_b ·
    /// J_b(q_b)`, `J` a rotation about the axis through the anchor (hinge) or a translation
    /// along the axis (slide). `out` is resized to the number of bodies.
    pub fn body_poses(&self, q: &[f64], out: &mut Vec<Isometry3<f64>>) -> Result<()> {
        check_vec("q", q, self.nq())?;
        out.clear();
        for (b, body) in self.scene.bodies.iter().enumerate() {
            let parent = body.parent.map_or_else(Isometry3::identity, |p| out[p]);
            let mut pose = parent * body.pose;
            if let (Some(j), Some(joint)) = (self.body_joint[b], &body.joint) {
                pose *= self.joint_motion(j, joint, q[j]);
            }
            out.push(pose);
        }
        Ok(())
    }

    fn joint_motion(&self, j: usize, joint: &Joint, qj: f64) -> Isometry3<f64> {
        let a = self.axis[j];
        match joint.kind {
            JointKind::Hinge => {
                let r = UnitQuaternion::from_scaled_axis(a * qj);
                let c = joint.anchor.coords;
                Isometry3::from_parts(Translation3::from(c - r * c), r)
            }
            JointKind::Slide => {
                Isometry3::from_parts(Translation3::from(a * qj), UnitQuaternion::identity())
            }
        }
    }

    /// World axis and anchor of every joint, given the body poses from [`Model::body_poses`].
    pub fn joint_frames(&self, poses: &[Isometry3<f64>]) -> Vec<JointFrame> {
        let mut frames = Vec::with_capacity(self.nq());
        self.joint_frames_into(poses, &mut frames);
        frames
    }

    /// [`Model::joint_frames`] into a reused buffer (resized to `nq`).
    pub fn joint_frames_into(&self, poses: &[Isometry3<f64>], out: &mut Vec<JointFrame>) {
        out.clear();
        out.extend(self.joints().enumerate().map(|(j, (b, joint))| JointFrame {
            kind: joint.kind,
            axis: poses[b].rotation * self.axis[j],
            anchor: poses[b] * joint.anchor,
        }));
    }

    /// World position of site `s` given the body poses.
    pub fn site_position(&self, s: usize, poses: &[Isometry3<f64>]) -> Point3<f64> {
        let site = &self.scene.sites[s];
        site.body.map_or(site.pos, |b| poses[b] * site.pos)
    }

    /// World positions of every site at configuration `q`.
    pub fn site_positions(&self, q: &[f64]) -> Result<Vec<Point3<f64>>> {
        let mut poses = Vec::new();
        self.body_poses(q, &mut poses)?;
        Ok((0..self.scene.sites.len())
            .map(|s| self.site_position(s, &poses))
            .collect())
    }

    /// The translational Jacobian `∂p/∂q` (3 × nq) of a world point `p` fixed on body `body`
    /// (`None` = the world: zero), given the joint frames: column `j` of a hinge in the body's
    /// chain is `a_j × (p − anchor_j)`, of a slide `a_j`, zero otherwise.
    pub fn point_jacobian(
        &self,
        body: Option<usize>,
        p: &Point3<f64>,
        frames: &[JointFrame],
        out: &mut Matrix3xX<f64>,
    ) {
        zero_resize(out, self.nq());
        let Some(b) = body else { return };
        for &j in &self.chain[b] {
            let f = &frames[j];
            let col = match f.kind {
                JointKind::Hinge => f.axis.cross(&(p - f.anchor)),
                JointKind::Slide => f.axis,
            };
            out.set_column(j, &col);
        }
    }

    /// The angular Jacobian `∂ω/∂q̇` (3 × nq) of body `b`: hinge axes of its chain.
    pub fn angular_jacobian(&self, b: usize, frames: &[JointFrame], out: &mut Matrix3xX<f64>) {
        zero_resize(out, self.nq());
        for &j in &self.chain[b] {
            if frames[j].kind == JointKind::Hinge {
                out.set_column(j, &frames[j].axis);
            }
        }
    }

    /// Site positions (`nsite`) and their Jacobians (3 × nq each) at configuration `q`.
    pub fn site_jacobians(&self, q: &[f64]) -> Result<SiteKinematics> {
        let mut poses = Vec::new();
        self.body_poses(q, &mut poses)?;
        let frames = self.joint_frames(&poses);
        let mut points = Vec::with_capacity(self.scene.sites.len());
        let mut jacs = Vec::with_capacity(self.scene.sites.len());
        for (s, site) in self.scene.sites.iter().enumerate() {
            let p = self.site_position(s, &poses);
            let mut jac = Matrix3xX::zeros(self.nq());
            self.point_jacobian(site.body, &p, &frames, &mut jac);
            points.push(p);
            jacs.push(jac);
        }
        Ok(SiteKinematics {
            positions: points,
            jacobians: jacs,
        })
    }

    /// Linear velocity of every body's centre of mass and its angular velocity (world frame)
    /// at state `(q, q̇)`: `v = J_v(com) q̇`, `ω = J_ω q̇`. What a maximal-coordinate engine
    /// needs to reset its bodies exactly.
    pub fn body_velocities(&self, state: &JointState) -> Result<Vec<(Vector3<f64>, Vector3<f64>)>> {
        self.check_state(state)?;
        let mut poses = Vec::new();
        self.body_poses(&state.q, &mut poses)?;
        let frames = self.joint_frames(&poses);
        let mut jv = Matrix3xX::zeros(self.nq());
        let mut jw = Matrix3xX::zeros(self.nq());
        let qd = nalgebra::DVector::from_column_slice(&state.qd);
        Ok((0..self.scene.bodies.len())
            .map(|b| {
                let com = poses[b] * Point3::from(self.scene.bodies[b].inertial.com);
                self.point_jacobian(Some(b), &com, &frames, &mut jv);
                self.angular_jacobian(b, &frames, &mut jw);
                (&jv * &qd, &jw * &qd)
            })
            .collect())
    }

    /// The joint-space mass matrix `M(q) + diag(J_a)` (nq × nq):
    /// `Σ_b m_b J_v(com_b)ᵀ J_v(com_b) + J_ω,bᵀ R_b I_b R_bᵀ J_ω,b`, plus each joint's armature
    /// on the diagonal (MuJoCo's definition, docs/engines.md §3.1).
    pub fn mass_matrix(&self, q: &[f64]) -> Result<DMatrix<f64>> {
        let mut poses = Vec::new();
        self.body_poses(q, &mut poses)?;
        let frames = self.joint_frames(&poses);
        let n = self.nq();
        let mut m = DMatrix::zeros(n, n);
        let mut jv = Matrix3xX::zeros(n);
        let mut jw = Matrix3xX::zeros(n);
        for (b, body) in self.scene.bodies.iter().enumerate() {
            let inertial = &body.inertial;
            let com = poses[b] * Point3::from(inertial.com);
            self.point_jacobian(Some(b), &com, &frames, &mut jv);
            self.angular_jacobian(b, &frames, &mut jw);
            let r = poses[b].rotation.to_rotation_matrix();
            let i_world = r.matrix() * inertial.inertia * r.matrix().transpose();
            m += inertial.mass * jv.transpose() * &jv + jw.transpose() * i_world * &jw;
        }
        for (j, (_, joint)) in self.joints().enumerate() {
            m[(j, j)] += joint.armature;
        }
        Ok(m)
    }
}

/// Zeroes `m`, reallocating only when it does not have `n` columns.
fn zero_resize(m: &mut Matrix3xX<f64>, n: usize) {
    if m.ncols() == n {
        m.fill(0.0);
    } else {
        *m = Matrix3xX::zeros(n);
    }
}

fn clamp_ctrl(u: f64, range: Option<(f64, f64)>) -> f64 {
    range.map_or(u, |(lo, hi)| u.clamp(lo, hi))
}

fn check_vec(what: &str, v: &[f64], len: usize) -> Result<()> {
    if v.len() != len {
        return Err(invalid_input(what, format!("length {} != {len}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid_input(
            format!("{what}[{i}]"),
            format!("{} is not finite", v[i]),
        ));
    }
    Ok(())
}

impl Scene {
    /// Checks everything a backend relies on: positive step and substeps; finite gravity;
    /// every body with a parent before it, a finite placement, positive finite mass, a
    /// symmetric positive-definite inertia; bodies welded to the world rejected (use
    /// [`Scene::static_geoms`]); joints with a non-zero axis, ordered finite limits,
    /// non-negative damping and armature; geoms with positive finite sizes (planes only in
    /// static geometry) and friction (finite, ≥ 0) and restitution (in `[0, 1]`) overrides in
    /// range; gravity compensation in `[0, 1]`; actuators on existing joints with a finite
    /// non-zero gear; sites on existing bodies; a valid contact model.
    pub fn validate(&self) -> Result<()> {
        positive("timestep", self.timestep)?;
        positive("max_speed", self.max_speed)?;
        if self.substeps == 0 {
            return Err(invalid_scene("substeps", "must be at least 1"));
        }
        finite_vec("gravity", &self.gravity)?;
        let mut nq = 0;
        for (b, body) in self.bodies.iter().enumerate() {
            let w = format!("bodies[{b}] \"{}\"", body.name);
            validate_body(&w, b, body)?;
            nq += usize::from(body.joint.is_some());
        }
        for (g, geom) in self.static_geoms.iter().enumerate() {
            validate_geom(&format!("static_geoms[{g}]"), geom, true)?;
        }
        for (i, a) in self.actuators.iter().enumerate() {
            let w = format!("actuators[{i}] \"{}\"", a.name);
            if a.joint >= nq {
                return Err(invalid_scene(
                    format!("{w}.joint"),
                    format!("joint {} does not exist (the scene has {nq})", a.joint),
                ));
            }
            if !a.gear.is_finite() || a.gear == 0.0 {
                return Err(invalid_scene(
                    format!("{w}.gear"),
                    format!("{} must be finite and non-zero", a.gear),
                ));
            }
            if let Some(r) = a.ctrl_range {
                ordered(&format!("{w}.ctrl_range"), r)?;
            }
        }
        for (s, site) in self.sites.iter().enumerate() {
            let w = format!("sites[{s}] \"{}\"", site.name);
            if let Some(b) = site.body.filter(|&b| b >= self.bodies.len()) {
                return Err(invalid_scene(
                    format!("{w}.body"),
                    format!("body {b} does not exist"),
                ));
            }
            finite_vec(&format!("{w}.pos"), &site.pos.coords)?;
        }
        let c = &self.contact;
        positive("contact.time_constant", c.time_constant)?;
        positive("contact.damping_ratio", c.damping_ratio)?;
        if let Some(mu) = c.friction {
            non_negative("contact.friction", mu)?;
        }
        unit_interval("contact.restitution", c.restitution)?;
        non_negative("contact.margin", c.margin)?;
        if c.max_contacts == 0 {
            return Err(invalid_scene("contact.max_contacts", "must be at least 1"));
        }
        Ok(())
    }
}

fn validate_body(w: &str, b: usize, body: &Body) -> Result<()> {
    match body.parent {
        Some(p) if p >= b => {
            return Err(invalid_scene(
                format!("{w}.parent"),
                format!("parent {p} must come before the body (index {b})"),
            ))
        }
        None if body.joint.is_none() => {
            return Err(invalid_scene(
                w,
                "a body welded to the world is static: put its geoms in static_geoms",
            ))
        }
        _ => {}
    }
    finite_pose(&format!("{w}.pose"), &body.pose)?;
    unit_interval(&format!("{w}.gravcomp"), body.gravcomp)?;
    let inertial = &body.inertial;
    positive(&format!("{w}.inertial.mass"), inertial.mass)?;
    finite_vec(&format!("{w}.inertial.com"), &inertial.com)?;
    check_inertia(&format!("{w}.inertial.inertia"), &inertial.inertia)?;
    if let Some(j) = &body.joint {
        let wj = format!("{w}.joint \"{}\"", j.name);
        finite_vec(&format!("{wj}.axis"), &j.axis)?;
        if j.axis.norm() < 1e-9 {
            return Err(invalid_scene(format!("{wj}.axis"), "is zero"));
        }
        finite_vec(&format!("{wj}.anchor"), &j.anchor.coords)?;
        if let Some(r) = j.range {
            ordered(&format!("{wj}.range"), r)?;
        }
        non_negative(&format!("{wj}.damping"), j.damping)?;
        non_negative(&format!("{wj}.armature"), j.armature)?;
    }
    for (g, geom) in body.geoms.iter().enumerate() {
        validate_geom(&format!("{w}.geoms[{g}]"), geom, false)?;
    }
    Ok(())
}

fn validate_geom(w: &str, geom: &Geom, is_static: bool) -> Result<()> {
    finite_pose(&format!("{w}.pose"), &geom.pose)?;
    if let Some(mu) = geom.friction {
        non_negative(&format!("{w}.friction"), mu)?;
    }
    if let Some(e) = geom.restitution {
        unit_interval(&format!("{w}.restitution"), e)?;
    }
    match geom.shape {
        Shape::Box { half_extents } => {
            for i in 0..3 {
                positive(&format!("{w}.half_extents[{i}]"), half_extents[i])?;
            }
        }
        Shape::Sphere { radius } => positive(&format!("{w}.radius"), radius)?,
        Shape::Capsule {
            radius,
            half_length,
        }
        | Shape::Cylinder {
            radius,
            half_length,
        } => {
            positive(&format!("{w}.radius"), radius)?;
            positive(&format!("{w}.half_length"), half_length)?;
        }
        Shape::Plane if !is_static => {
            return Err(invalid_scene(w, "a plane can only be static geometry"))
        }
        Shape::Plane => {}
    }
    Ok(())
}

fn check_inertia(w: &str, i: &Matrix3<f64>) -> Result<()> {
    if i.iter().any(|x| !x.is_finite()) {
        return Err(invalid_scene(w, "has a non-finite entry"));
    }
    let scale = i.abs().max().max(f64::MIN_POSITIVE);
    if (i - i.transpose()).abs().max() > 1e-12 * scale {
        return Err(invalid_scene(w, "is not symmetric"));
    }
    let min_eig = i.symmetric_eigenvalues().min();
    if min_eig <= 0.0 {
        return Err(invalid_scene(
            w,
            format!("is not positive definite (smallest eigenvalue {min_eig:e})"),
        ));
    }
    Ok(())
}

fn positive(w: &str, x: f64) -> Result<()> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(invalid_scene(w, format!("{x} must be positive and finite")))
    }
}

fn non_negative(w: &str, x: f64) -> Result<()> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(invalid_scene(
            w,
            format!("{x} must be non-negative and finite"),
        ))
    }
}

fn unit_interval(w: &str, x: f64) -> Result<()> {
    if (0.0..=1.0).contains(&x) {
        Ok(())
    } else {
        Err(invalid_scene(w, format!("{x} is not in [0, 1]")))
    }
}

fn ordered(w: &str, (lo, hi): (f64, f64)) -> Result<()> {
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok(())
    } else {
        Err(invalid_scene(
            w,
            format!("({lo}, {hi}) must be finite with lower < upper"),
        ))
    }
}

fn finite_vec(w: &str, v: &Vector3<f64>) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(invalid_scene(
            format!("{w}[{i}]"),
            format!("{} is not finite", v[i]),
        )),
        None => Ok(()),
    }
}

fn finite_pose(w: &str, pose: &Isometry3<f64>) -> Result<()> {
    finite_vec(&format!("{w}.translation"), &pose.translation.vector)?;
    if pose.rotation.coords.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid_scene(
            format!("{w}.rotation"),
            "has a non-finite entry",
        ))
    }
}
