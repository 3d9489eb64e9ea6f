//! Building an [`OdeWorld`] from a scene: welded groups and their compound mass, ODE bodies at
//! the centre of mass, geoms, joints with their stops and armature rows.

use std::f64::consts::PI;
use std::ffi::{c_int, c_ulong};
use std::ptr;

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use ode_sys::*;
use physics::{Geom, JointKind, JointState, Model, PhysicsError, Result, Scene, Shape};

use super::{BodyRt, JointRt, OdeWorld, SPEED_CAP};
use crate::contact::Collider;
use crate::params::{GyroscopicScheme, OdeParams};
use crate::sys::{colliders, engine_error, ode_thread, Handles, OdeThread, CLASSES};

/// Hinge ranges within `[−HINGE_STOP_LIMIT, HINGE_STOP_LIMIT]` use the hinge's own stops;
/// wider ones a user-mode AMotor fed the unwrapped angle. The hinge's angle wraps at ±π, so a
/// hinge stop close to ±π would see an overshooting joint jump to the other stop and push
/// it the wrong way round; 0.5 rad of overshoot room makes that impossible in practice.
pub(crate) const HINGE_STOP_LIMIT: f64 = PI - 0.5;

/// Largest `contact.max_contacts` ODE accepts (`dCollide` takes it in 16 bits).
const MAX_CONTACTS: usize = 0xffff;

/// Inertia tensors with a smaller eigenvalue ratio are refused: ODE asserts (and aborts) when
/// its Cholesky-based positive-definiteness test fails, which round-off can cause near
/// singularity.
const MIN_INERTIA_RATIO: f64 = 1e-12;

fn invalid(what: impl Into<String>, reason: impl Into<String>) -> PhysicsError {
    PhysicsError::InvalidScene {
        what: what.into(),
        reason: reason.into(),
    }
}

fn class_index(shape: &Shape) -> usize {
    match shape {
        Shape::Box { .. } => 0,
        Shape::Sphere { .. } => 1,
        Shape::Capsule { .. } => 2,
        Shape::Cylinder { .. } => 3,
        Shape::Plane => 4,
    }
}

/// A geom to create: owner group (None = static), pose in the owner's ODE body frame (world
/// frame if static), and a label for messages.
struct GeomPlan<'a> {
    group: Option<usize>,
    geom: &'a Geom,
    pose: Isometry3<f64>,
    label: String,
}

pub(crate) fn build(params: &OdeParams, scene: &Scene) -> Result<OdeWorld> {
    params.validate()?;
    let model = Model::new(scene.clone())?;
    let scene = model.scene();
    if scene.contact.max_contacts > MAX_CONTACTS {
        return Err(invalid(
            "contact.max_contacts",
            format!(
                "{} exceeds ODE's limit of {MAX_CONTACTS} contacts per pair",
                scene.contact.max_contacts
            ),
        ));
    }
    let nb = scene.bodies.len();
    let mut poses = Vec::new();
    model.body_poses(&vec![0.0; model.nq()], &mut poses)?;
    let frames = model.joint_frames(&poses);

    // Welded groups, each one ODE body at its compound centre of mass.
    let physics::RigidGroups {
        groups,
        body_group,
        body_offset,
    } = model.rigid_groups();
    for gr in &groups {
        let eig = gr.inertia.symmetric_eigenvalues();
        if eig.min() <= MIN_INERTIA_RATIO * eig.max() {
            let welded = if gr.members.len() > 1 {
                format!(" with the {} bodies welded to it", gr.members.len() - 1)
            } else {
                String::new()
            };
            return Err(invalid(
                format!(
                    "bodies[{}] \"{}\".inertial.inertia",
                    gr.root, scene.bodies[gr.root].name
                ),
                format!(
                    "the compound inertia{welded} has eigenvalues {:e}…{:e}: too ill-conditioned \
                     for ODE's mass check (ratio must exceed {MIN_INERTIA_RATIO:e})",
                    eig.min(),
                    eig.max()
                ),
            ));
        }
    }

    // Geoms, and the pairs ODE could not collide.
    let grow = if params.inflate_margin {
        0.5 * scene.contact.margin
    } else {
        0.0
    };
    let mut plans = Vec::new();
    for (b, body) in scene.bodies.iter().enumerate() {
        for (g, geom) in body.geoms.iter().enumerate() {
            plans.push(GeomPlan {
                group: Some(body_group[b]),
                geom,
                pose: body_offset[b] * geom.pose,
                label: format!("bodies[{b}] \"{}\".geoms[{g}]", body.name),
            });
        }
    }
    for (g, geom) in scene.static_geoms.iter().enumerate() {
        plans.push(GeomPlan {
            group: None,
            geom,
            pose: geom.pose,
            label: format!("static_geoms[{g}]"),
        });
    }
    let t = ode_thread()?;
    check_colliders(&model, &body_group, &plans, t)?;

    let handles = Handles::new(t)?;
    let world = handles.world;
    let g = scene.gravity;
    // SAFETY: the world is live; the values are finite (validated). ERP and CFM are set before
    // any joint is created, as joints copy them into their stops.
    unsafe {
        dWorldSetGravity(world, g.x, g.y, g.z);
        dWorldSetERP(world, params.joint_erp);
        dWorldSetCFM(world, params.joint_cfm);
    }

    let mut bodies = Vec::with_capacity(groups.len());
    for gr in &groups {
        let explicit_gyro = (params.gyroscopic == GyroscopicScheme::Explicit).then_some(gr.inertia);
        // SAFETY: the world is live; a created body is owned by it (freed by dWorldDestroy
        // when `handles` drops, on success or error).
        let id = unsafe { dBodyCreate(world) };
        if id.is_null() {
            return Err(engine_error("dBodyCreate failed"));
        }
        let pose = poses[gr.root] * Translation3::from(gr.com);
        let (p, r, i) = (pose.translation.vector, pose.rotation, &gr.inertia);
        let mut mass = dMass::default();
        // SAFETY: `mass` is a valid out-parameter; mass > 0 and the inertia (about the centre
        // of mass, the body origin, in the body frame) is symmetric positive definite with a
        // safe condition number (checked above), so dBodySetMass's internal check passes.
        // The quaternion is ODE's (w, x, y, z) order.
        unsafe {
            dMassSetParameters(
                &mut mass,
                gr.mass,
                0.0,
                0.0,
                0.0,
                i[(0, 0)],
                i[(1, 1)],
                i[(2, 2)],
                i[(0, 1)],
                i[(0, 2)],
                i[(1, 2)],
            );
            dBodySetMass(id, &mass);
            dBodySetPosition(id, p.x, p.y, p.z);
            dBodySetQuaternion(id, [r.w, r.i, r.j, r.k].as_ptr());
            dBodySetFiniteRotationMode(id, c_int::from(params.finite_rotation));
            dBodySetGyroscopicMode(id, c_int::from(explicit_gyro.is_none()));
        }
        // The compensating force −gravcomp_mass·g, at its point relative to the centre of mass
        // (the ODE body origin) in the body frame.
        let gravcomp =
            (gr.gravcomp_mass > 0.0).then(|| (-gr.gravcomp_mass * g, gr.gravcomp_point - gr.com));
        bodies.push(BodyRt {
            id,
            root: gr.root,
            com: gr.com,
            explicit_gyro,
            gravcomp,
        });
    }

    for (index, plan) in plans.iter().enumerate() {
        let body = plan.group.map_or(ptr::null_mut(), |g| bodies[g].id);
        // SAFETY: the space and body (if any) are live; sizes are positive (validated) and
        // planes are static (validated).
        unsafe { add_geom(handles.space, body, plan, index, grow) }?;
    }
    let materials = plans
        .iter()
        .map(|p| scene.contact.geom_material(p.geom))
        .collect();

    let mut joints = Vec::with_capacity(model.nq());
    for (j, (b, joint)) in model.joints().enumerate() {
        let child = body_group[b];
        let parent = scene.bodies[b].parent.map(|p| body_group[p]);
        let cid = bodies[child].id;
        let pid = parent.map_or(ptr::null_mut(), |p| bodies[p].id);
        let f = &frames[j];
        let (a, c) = (f.axis, f.anchor);
        let c_implicit = params.implicit_damping(joint.damping);
        let needs_motor = joint.armature > 0.0 || c_implicit > 0.0;
        let mut limit = None;
        let mut motor = None;
        let name = format!("joint {j} \"{}\"", joint.name);
        // SAFETY: the world and both bodies are live; created joints belong to the world (no
        // group) and are freed with it. Every handle is null-checked before use. Axis and
        // anchor are finite and the axis is a unit vector. `dJointAttach(joint, child,
        // parent-or-null)`: a positive hinge torque / slider force then increases q, and the
        // motor rows measure ω_child − ω_parent along the axis (resp. the slide rate).
        let id = unsafe {
            match joint.kind {
                JointKind::Hinge => {
                    let id = created(dJointCreateHinge(world, ptr::null_mut()), &name)?;
                    dJointAttach(id, cid, pid);
                    dJointSetHingeAnchor(id, c.x, c.y, c.z);
                    dJointSetHingeAxis(id, a.x, a.y, a.z);
                    if let Some((lo, hi)) = joint.range {
                        if lo >= -HINGE_STOP_LIMIT && hi <= HINGE_STOP_LIMIT {
                            dJointSetHingeParam(id, dParamLoStop as c_int, lo);
                            dJointSetHingeParam(id, dParamHiStop as c_int, hi);
                        } else {
                            // Stops on their own AMotor: never on the armature motor's row (at a
                            // stop ODE would apply ±FMax·fudge = ∞ as a torque and abort).
                            let l = amotor(world, cid, pid, &a, &name)?;
                            dJointSetAMotorParam(l, dParamLoStop as c_int, lo);
                            dJointSetAMotorParam(l, dParamHiStop as c_int, hi);
                            limit = Some(l);
                        }
                    }
                    if needs_motor {
                        let m = amotor(world, cid, pid, &a, &name)?;
                        dJointSetAMotorParam(m, dParamFMax as c_int, dInfinity);
                        motor = Some(m);
                    }
                    id
                }
                JointKind::Slide => {
                    let id = created(dJointCreateSlider(world, ptr::null_mut()), &name)?;
                    dJointAttach(id, cid, pid);
                    dJointSetSliderAxis(id, a.x, a.y, a.z);
                    if let Some((lo, hi)) = joint.range {
                        dJointSetSliderParam(id, dParamLoStop as c_int, lo);
                        dJointSetSliderParam(id, dParamHiStop as c_int, hi);
                    }
                    if needs_motor {
                        let m = created(dJointCreateLMotor(world, ptr::null_mut()), &name)?;
                        dJointAttach(m, cid, pid);
                        dJointSetLMotorNumAxes(m, 1);
                        dJointSetLMotorAxis(m, 0, 1, a.x, a.y, a.z);
                        dJointSetLMotorParam(m, dParamFMax as c_int, dInfinity);
                        motor = Some(m);
                    }
                    id
                }
            }
        };
        let inertia_min = joint.armature
            + match joint.kind {
                JointKind::Hinge => {
                    let gr = &groups[child];
                    let rot = poses[gr.root].rotation.to_rotation_matrix();
                    let i_world = rot.matrix() * gr.inertia * rot.matrix().transpose();
                    let d = (poses[gr.root] * Point3::from(gr.com)) - c;
                    a.dot(&(i_world * a)) + gr.mass * d.cross(&a).norm_squared()
                }
                JointKind::Slide => (0..nb)
                    .filter(|&w| model.chain(w).contains(&j))
                    .map(|w| scene.bodies[w].inertial.mass)
                    .sum(),
            };
        joints.push(JointRt {
            kind: joint.kind,
            id,
            motor,
            limit,
            child,
            parent,
            armature: joint.armature,
            c_implicit,
            c_explicit: joint.damping - c_implicit,
            inertia_min,
        });
    }

    let collider = Collider::new(
        world,
        handles.contacts,
        &scene.contact,
        params,
        scene.timestep,
        materials,
    );
    let nq = model.nq();
    let mut w = OdeWorld {
        params: *params,
        h: scene.timestep,
        speed_limit: scene.max_speed.min(SPEED_CAP),
        ode_poses: vec![Isometry3::identity(); bodies.len()],
        bodies,
        body_group,
        body_offset,
        joints,
        collider,
        tau: vec![0.0; nq],
        track_q: vec![0.0; nq],
        rate: vec![0.0; nq],
        state: JointState::at_rest(vec![0.0; nq]),
        scratch_poses: Vec::with_capacity(nb),
        steps: 0,
        contacts: 0,
        failure: None,
        handles,
        model,
    };
    w.cache_poses();
    Ok(w)
}

/// `Ok(id)` unless ODE returned null.
fn created(id: dJointID, name: &str) -> Result<dJointID> {
    if id.is_null() {
        Err(engine_error(format!(
            "cannot create an ODE joint for {name}"
        )))
    } else {
        Ok(id)
    }
}

/// A one-axis user-mode AMotor between `child` and `parent` (or the world) about the world
/// axis `a`, the axis anchored to the child (`rel = 1`), as the hinge.
///
/// # Safety
/// The world and bodies are live; this thread has ODE data.
unsafe fn amotor(
    world: dWorldID,
    child: dBodyID,
    parent: dBodyID,
    a: &Vector3<f64>,
    name: &str,
) -> Result<dJointID> {
    // SAFETY: the caller's contract; the motor is null-checked before use.
    unsafe {
        let m = created(dJointCreateAMotor(world, ptr::null_mut()), name)?;
        dJointAttach(m, child, parent);
        dJointSetAMotorMode(m, dAMotorUser as c_int);
        dJointSetAMotorNumAxes(m, 1);
        dJointSetAMotorAxis(m, 0, 1, a.x, a.y, a.z);
        Ok(m)
    }
}

/// Creates a planned geom in `space`, inflated by `grow`, on `body` (null = static) with its
/// collision bits (ODE's category/collide test `(cat₁ & col₂) || (cat₂ & col₁)` is MuJoCo's
/// contype/conaffinity rule, so category = contype and collide = conaffinity) and `index` (of
/// its material in the collider) as its data.
///
/// # Safety
/// `space` and `body` (unless null) are live; this thread has ODE data; the geom is valid
/// (positive sizes, planes only static).
unsafe fn add_geom(
    space: dSpaceID,
    body: dBodyID,
    plan: &GeomPlan,
    index: usize,
    grow: f64,
) -> Result<()> {
    let p = plan.pose.translation.vector;
    let r = plan.pose.rotation;
    let q = [r.w, r.i, r.j, r.k];
    // SAFETY: the caller's contract; the geom is null-checked before use, belongs to the space
    // (destroyed with it), and offsets are set only on geoms with a body.
    unsafe {
        let g = match plan.geom.shape {
            Shape::Box { half_extents: e } => dCreateBox(
                space,
                2.0 * (e.x + grow),
                2.0 * (e.y + grow),
                2.0 * (e.z + grow),
            ),
            Shape::Sphere { radius } => dCreateSphere(space, radius + grow),
            Shape::Capsule {
                radius,
                half_length,
            } => dCreateCapsule(space, radius + grow, 2.0 * half_length),
            Shape::Cylinder {
                radius,
                half_length,
            } => dCreateCylinder(space, radius + grow, 2.0 * (half_length + grow)),
            Shape::Plane => {
                // The half space z ≤ 0 of the plane's frame: n·x ≤ d with n = R ẑ, d = n·t.
                let n = r * Vector3::z();
                dCreatePlane(space, n.x, n.y, n.z, n.dot(&p) + grow)
            }
        };
        if g.is_null() {
            return Err(engine_error(format!(
                "cannot create the geom {}",
                plan.label
            )));
        }
        if plan.geom.shape != Shape::Plane {
            if body.is_null() {
                dGeomSetPosition(g, p.x, p.y, p.z);
                dGeomSetQuaternion(g, q.as_ptr());
            } else {
                dGeomSetBody(g, body);
                dGeomSetOffsetPosition(g, p.x, p.y, p.z);
                dGeomSetOffsetQuaternion(g, q.as_ptr());
            }
        }
        dGeomSetData(g, ptr::without_provenance_mut(index));
        dGeomSetCategoryBits(g, c_ulong::from(plan.geom.contype));
        dGeomSetCollideBits(g, c_ulong::from(plan.geom.conaffinity));
    }
    Ok(())
}

/// Refuses a scene in which two geoms may touch (bits match, different bodies not directly
/// jointed, not both static) but the linked ODE has no collider for their classes: ODE would
/// silently generate no contacts.
fn check_colliders(
    model: &Model,
    body_group: &[usize],
    plans: &[GeomPlan],
    t: OdeThread,
) -> Result<()> {
    let table = colliders(t);
    let scene = model.scene();
    let jointed = |a: usize, b: usize| {
        model.joints().any(|(c, _)| {
            let child = body_group[c];
            let parent = scene.bodies[c].parent.map(|p| body_group[p]);
            (child == a && parent == Some(b)) || (child == b && parent == Some(a))
        })
    };
    for (i, p1) in plans.iter().enumerate() {
        for p2 in &plans[i + 1..] {
            let skip = match (p1.group, p2.group) {
                (None, None) => true,
                (Some(a), Some(b)) => a == b || jointed(a, b),
                _ => false,
            };
            if skip || !p1.geom.may_collide(p2.geom) {
                continue;
            }
            let (c1, c2) = (class_index(&p1.geom.shape), class_index(&p2.geom.shape));
            if !table[c1][c2] {
                return Err(invalid(
                    format!("{} and {}", p1.label, p2.label),
                    format!(
                        "may collide, but the linked ODE has no {}–{} collider (it would report \
                         no contacts): change a shape or the collision bits",
                        CLASSES[c1].1, CLASSES[c2].1
                    ),
                ));
            }
        }
    }
    Ok(())
}
