//! From a [`physics::Model`] to the shim's flat description: one fixed-base multibody per tree
//! of the scene, one link per rigid group (a jointed body and the bodies welded to it) in a
//! frame at the group's centre of mass along the principal axes of its inertia.

use bullet_sys::{
    pilqr_bt_link, pilqr_bt_material_pair, pilqr_bt_shape, pilqr_bt_world_desc, PILQR_BT_BOX,
    PILQR_BT_CAPSULE, PILQR_BT_CYLINDER, PILQR_BT_PLANE, PILQR_BT_PRISMATIC, PILQR_BT_REVOLUTE,
    PILQR_BT_SPHERE,
};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use physics::{
    ContactParams, DampingScheme, Geom, JointKind, Material, Model, PhysicsError, Result, Scene,
    Shape,
};

use crate::BulletParams;

/// One multibody: its links and each link's shapes (the links' shape pointers are set from
/// these when the world is created).
pub(crate) struct TreePlan {
    pub(crate) links: Vec<pilqr_bt_link>,
    pub(crate) shapes: Vec<Vec<pilqr_bt_shape>>,
}

/// Everything needed to create the native world, kept to recreate it on every reset.
pub(crate) struct Plan {
    /// The world's settings; its `material_pairs` pointer is set from `material_pairs` when the
    /// world is created.
    pub(crate) desc: pilqr_bt_world_desc,
    /// The pair table of the scene's materials (see [`Materials`]).
    pub(crate) material_pairs: Vec<pilqr_bt_material_pair>,
    pub(crate) trees: Vec<TreePlan>,
    pub(crate) statics: Vec<(pilqr_bt_shape, u32, u32)>,
    /// `joint_slot[j]` = (multibody, link) of model joint `j`.
    pub(crate) joint_slot: Vec<(usize, usize)>,
    /// `body_link[b]` = (multibody, link) of body `b`'s rigid group.
    pub(crate) body_link: Vec<(usize, usize)>,
    /// `link_from_body[b]` = body `b`'s frame in its link's frame.
    pub(crate) link_from_body: Vec<Isometry3<f64>>,
}

fn invalid(what: impl Into<String>, reason: impl Into<String>) -> PhysicsError {
    PhysicsError::InvalidScene {
        what: what.into(),
        reason: reason.into(),
    }
}

fn quat(r: &UnitQuaternion<f64>) -> [f64; 4] {
    [r.i, r.j, r.k, r.w]
}

fn vec3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The principal axes of a symmetric positive definite tensor as a rotation `R` (columns the
/// axes) and the moments, `I = R diag(λ) Rᵀ`; a diagonal tensor keeps its own axes.
fn principal_axes(inertia: &Matrix3<f64>) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let off = [inertia[(0, 1)], inertia[(0, 2)], inertia[(1, 2)]];
    if off.iter().all(|&x| x == 0.0) {
        return (UnitQuaternion::identity(), inertia.diagonal());
    }
    let eig = inertia.symmetric_eigen();
    let mut axes = eig.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    (rotation, eig.eigenvalues)
}

/// The scene's distinct geom materials when some geom overrides the scene's friction or
/// restitution (none otherwise: every contact then keeps the world's values, as before geoms had
/// materials), and the shim's table of their pairs: the entry of two materials is set to their
/// combination ([`Material::combine`]) unless that is the scene's own material, which Bullet's
/// per-object values already give.
struct Materials {
    contact: ContactParams,
    distinct: Vec<Material>,
}

impl Materials {
    fn new(scene: &Scene) -> Self {
        let geoms = scene
            .bodies
            .iter()
            .flat_map(|b| &b.geoms)
            .chain(&scene.static_geoms);
        let mut distinct = Vec::new();
        if geoms
            .clone()
            .any(|g| g.friction.is_some() || g.restitution.is_some())
        {
            for g in geoms {
                let m = scene.contact.geom_material(g);
                if !distinct.contains(&m) {
                    distinct.push(m);
                }
            }
        }
        Self {
            contact: scene.contact.clone(),
            distinct,
        }
    }

    /// The shim's material of `geom`: its 1-based place in the list, 0 without materials.
    fn of(&self, geom: &Geom) -> i32 {
        let m = self.contact.geom_material(geom);
        self.distinct
            .iter()
            .position(|d| *d == m)
            .map_or(0, |i| i as i32 + 1)
    }

    fn pairs(&self) -> Vec<pilqr_bt_material_pair> {
        let scene = self.contact.scene_material();
        let mut out = Vec::with_capacity(self.distinct.len() * self.distinct.len());
        for a in &self.distinct {
            for b in &self.distinct {
                let m = a.combine(*b);
                out.push(pilqr_bt_material_pair {
                    set: i32::from(m != scene),
                    friction: m.friction,
                    restitution: m.restitution,
                });
            }
        }
        out
    }
}

/// The shim's description of `geom`, placed by `pose` in its owner's frame and grown by `grow`
/// on every side (a plane moves out along its normal), with its material.
fn shape(geom: &Geom, pose: &Isometry3<f64>, grow: f64, materials: &Materials) -> pilqr_bt_shape {
    let g = grow;
    let (kind, size, pose) = match geom.shape {
        Shape::Box { half_extents } => (PILQR_BT_BOX, vec3(&half_extents.add_scalar(g)), *pose),
        Shape::Sphere { radius } => (PILQR_BT_SPHERE, [radius + g, 0.0, 0.0], *pose),
        Shape::Capsule {
            radius,
            half_length,
        } => (PILQR_BT_CAPSULE, [radius + g, half_length, 0.0], *pose),
        Shape::Cylinder {
            radius,
            half_length,
        } => (PILQR_BT_CYLINDER, [radius + g, half_length + g, 0.0], *pose),
        Shape::Plane => (
            PILQR_BT_PLANE,
            [0.0; 3],
            Translation3::from(pose.rotation * Vector3::z() * g) * pose,
        ),
    };
    pilqr_bt_shape {
        kind: kind as i32,
        size,
        position: vec3(&pose.translation.vector),
        orientation: quat(&pose.rotation),
        material: materials.of(geom),
    }
}

pub(crate) fn plan(params: &BulletParams, model: &Model) -> Result<Plan> {
    params.validate()?;
    let scene = model.scene();
    let nb = scene.bodies.len();
    let mut poses = Vec::new();
    model.body_poses(&vec![0.0; model.nq()], &mut poses)?;
    let frames = model.joint_frames(&poses);
    let groups = model.rigid_groups();
    let grow = if params.inflate_margin {
        0.5 * scene.contact.margin
    } else {
        0.0
    };
    let materials = Materials::new(scene);

    let mut trees: Vec<TreePlan> = Vec::new();
    // Per group: (multibody, link) and the link frame in the world at q = 0.
    let mut group_link: Vec<(usize, usize)> = Vec::with_capacity(groups.groups.len());
    let mut link_pose: Vec<Isometry3<f64>> = Vec::with_capacity(groups.groups.len());
    let mut joint_slot = vec![(0, 0); model.nq()];
    for gr in &groups.groups {
        let root = gr.root;
        let body = &scene.bodies[root];
        let (Some(joint), Some(j)) = (&body.joint, model.body_joint(root)) else {
            // Validation makes every group root a jointed body.
            return Err(invalid(
                format!("bodies[{root}] \"{}\"", body.name),
                "a body of the world without a joint (static geometry belongs in static_geoms)",
            ));
        };
        let (axes, moments) = principal_axes(&gr.inertia);
        if moments.iter().any(|&m| m.is_nan() || m <= 0.0) {
            return Err(invalid(
                format!("bodies[{root}] \"{}\".inertial.inertia", body.name),
                format!("the rigid group's principal moments {moments:?} are not all positive"),
            ));
        }
        let pose = poses[root] * Isometry3::from_parts(Translation3::from(gr.com), axes);
        let parent = body.parent.map(|p| groups.body_group[p]);
        let (tree, parent_link, parent_pose) = match parent {
            Some(pg) => (group_link[pg].0, group_link[pg].1 as i32, link_pose[pg]),
            None => {
                trees.push(TreePlan {
                    links: Vec::new(),
                    shapes: Vec::new(),
                });
                (trees.len() - 1, -1, Isometry3::identity())
            }
        };
        let to_this = pose.rotation.inverse();
        let frame = &frames[j];
        let origin = Point3::from(pose.translation.vector);
        let pivot = match joint.kind {
            JointKind::Hinge => frame.anchor,
            JointKind::Slide => origin,
        };
        // The group's geoms in the link frame; one set of collision bits per link.
        let mut shapes = Vec::new();
        let mut bits: Option<(u32, u32, String)> = None;
        for &w in &gr.members {
            let in_link = pose.inverse() * poses[w];
            for (g, geom) in scene.bodies[w].geoms.iter().enumerate() {
                let label = format!("bodies[{w}] \"{}\".geoms[{g}]", scene.bodies[w].name);
                match &bits {
                    Some((t, a, first)) if (*t, *a) != (geom.contype, geom.conaffinity) => {
                        return Err(invalid(
                            label,
                            format!(
                                "collision bits ({}, {}) differ from those of {first} ({t}, {a}) \
                                 on the same rigid body: the Bullet backend keeps one set per \
                                 rigid body",
                                geom.contype, geom.conaffinity
                            ),
                        ));
                    }
                    Some(_) => {}
                    None => bits = Some((geom.contype, geom.conaffinity, label)),
                }
                shapes.push(shape(geom, &(in_link * geom.pose), grow, &materials));
            }
        }
        let (contype, conaffinity) = bits.map_or((0, 0), |(t, a, _)| (t, a));
        let (limited, lower, upper) = joint.range.map_or((0, 0.0, 0.0), |(l, u)| (1, l, u));
        let link = pilqr_bt_link {
            parent: parent_link,
            joint: match joint.kind {
                JointKind::Hinge => PILQR_BT_REVOLUTE,
                JointKind::Slide => PILQR_BT_PRISMATIC,
            } as i32,
            mass: gr.mass,
            inertia: vec3(&moments),
            rot_parent_to_this: quat(&(to_this * parent_pose.rotation)),
            axis: vec3(&(to_this * frame.axis)),
            parent_com_to_pivot: vec3(&(parent_pose.inverse() * pivot).coords),
            pivot_to_com: vec3(&(to_this * (origin - pivot))),
            damping: joint.damping,
            armature: joint.armature,
            limited,
            lower,
            upper,
            shapes: std::ptr::null(),
            num_shapes: shapes.len() as i32,
            contype,
            conaffinity,
            gravcomp_force: vec3(&(-gr.gravcomp_mass * scene.gravity)),
            gravcomp_point: vec3(
                &(to_this * (poses[root].rotation * (gr.gravcomp_point - gr.com))),
            ),
        };
        let t = &mut trees[tree];
        joint_slot[j] = (tree, t.links.len());
        group_link.push((tree, t.links.len()));
        link_pose.push(pose);
        t.links.push(link);
        t.shapes.push(shapes);
    }

    let mut statics = Vec::with_capacity(scene.static_geoms.len());
    for geom in &scene.static_geoms {
        statics.push((
            shape(geom, &geom.pose, grow, &materials),
            geom.contype,
            geom.conaffinity,
        ));
    }
    let body_link = (0..nb).map(|b| group_link[groups.body_group[b]]).collect();
    let link_from_body = (0..nb)
        .map(|b| link_pose[groups.body_group[b]].inverse() * poses[b])
        .collect();
    let c = &scene.contact;
    let desc = pilqr_bt_world_desc {
        gravity: vec3(&scene.gravity),
        h: scene.timestep,
        limit_erp: params.limit_erp,
        contact_erp: c.erp(scene.timestep),
        contact_cfm: params.contact_cfm,
        friction: c.friction.unwrap_or(0.0),
        restitution: c.restitution,
        shape_margin: params.shape_margin,
        implicit_damping: i32::from(params.damping == DampingScheme::Implicit),
        material_pairs: std::ptr::null(),
        num_materials: materials.distinct.len() as i32,
    };
    Ok(Plan {
        desc,
        material_pairs: materials.pairs(),
        trees,
        statics,
        joint_slot,
        body_link,
        link_from_body,
    })
}
