//! A MuJoCo model (MJCF) of a [`Scene`]: MuJoCo as the yardstick of the backends.
//!
//! [`to_mjcf`] writes the XML of a model that MuJoCo simulates as our engines simulate the
//! scene, so that torque sequences replayed through MuJoCo give reference trajectories
//! (`scripts/mujoco_reference.py`, docs/engines.md §3.7). It is a development tool: no crate
//! needs MuJoCo.
//!
//! **What is written.** `compiler angle="radian" inertiafromgeom="false"` (every body's
//! `inertial` is the scene's: `mass`, `pos` = centre of mass, `fullinertia` = the tensor about
//! it, `ixx iyy izz ixy ixz iyz`); bodies nested by parent with `pos` and `quat` (MuJoCo's
//! order `w x y z`); a `hinge` or `slide` per jointed body with `pos` = anchor, `axis`,
//! `limited` and `range`, `damping`, `armature`; every geom (`box`, `sphere`, `capsule`,
//! `cylinder`; `plane` in the world body only) with `size`, `pos`, `quat`, `contype`,
//! `conaffinity`, `condim`, `margin`, `solref`; static geoms and world sites in `worldbody`;
//! one `motor` per actuator (`joint`, `gear`, `ctrllimited`, `ctrlrange`); `option` with the
//! scene's `timestep` and `gravity` and the chosen [`MjcfIntegrator`]; a body's `gravcomp`
//! when it is positive ([`crate::Body::gravcomp`], MuJoCo's attribute of the same meaning).
//! Every number is written with Rust's round-trip formatting (`{:?}`), so MuJoCo reads back
//! the same `f64`.
//!
//! **Contacts.** `solref = "τ ζ"` (time constant and damping ratio of
//! [`crate::ContactParams`]) and `margin` on every geom; `condim = 1` (frictionless normal
//! contact) without friction, `condim = 3` with `friction = "μ 0 0"` otherwise. When a geom
//! overrides the friction ([`crate::Geom::friction`]), every geom states its own coefficient
//! ([`crate::ContactParams::geom_material`]): `condim = 3` with `friction = "μ 0 0"` when it
//! is positive, `condim = 1` with `friction = "0 0 0"` when not, so that MuJoCo's pair rule
//! (the larger condim, the larger friction) is ours ([`crate::Material::combine`]). Nothing more
//! is needed for the pair filters: MuJoCo's own (geoms of one body or one welded group, and of
//! a parent and its child unless the parent is the world) are those of our engines
//! ([`crate::Geom::conaffinity`]; a body jointed to the world meets static geometry in both).
//!
//! **What MuJoCo cannot express**, and what is done instead:
//!
//! * a coefficient of restitution: a scene with `restitution > 0` is rejected
//!   ([`crate::PhysicsError::InvalidScene`]); a geom's own restitution
//!   ([`crate::Geom::restitution`]) is not exported (MuJoCo's contacts are plastic): such a
//!   model differs from the scene in its bounces only;
//! * [`crate::ContactParams::max_contacts`]: MuJoCo's collision functions choose the number of
//!   contacts per pair (noted in a comment of the file);
//! * [`Scene::substeps`] and [`Scene::max_speed`]: not model properties in MuJoCo (the
//!   substeps are noted in a comment; the replay script steps that many times per control);
//! * joint limits and contacts are soft in MuJoCo (default `solimp`, limits with MuJoCo's
//!   default `solreflimit`); our engines use hard stops (docs/tasks.md §0.6-6);
//! * with friction, MuJoCo's pyramidal cone is not ODE's per-direction friction box.
//!
//! MuJoCo requires unique names per kind; joint names must also be non-empty, because the
//! replay script finds joints (and so the model's joint order) by name. A violation, a body
//! called `world`, or a scene failing [`Scene::validate`] is a
//! [`crate::PhysicsError::InvalidScene`].

use std::collections::HashSet;
use std::fmt::{self, Write as _};

use nalgebra::{Isometry3, Vector3};

use crate::error::{invalid_scene, Result};
use crate::scene::{Geom, JointKind, Scene, Shape};

/// MuJoCo's integrator, written as `option/integrator`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MjcfIntegrator {
    /// Semi-implicit Euler with implicit joint damping (`Euler`, MuJoCo's default, with the
    /// `eulerdamp` flag on): the method of our engines (docs/engines.md §3.1).
    #[default]
    Euler,
    /// Fourth-order Runge–Kutta (`RK4`), as the reference models declare.
    Rk4,
}

impl MjcfIntegrator {
    /// The attribute value MuJoCo reads (`"Euler"`, `"RK4"`).
    pub fn mjcf_name(self) -> &'static str {
        match self {
            Self::Euler => "Euler",
            Self::Rk4 => "RK4",
        }
    }
}

/// The MJCF text of `scene` with the given integrator (see the module docs for what is
/// written and what cannot be). Fails with [`crate::PhysicsError::InvalidScene`] when the
/// scene is invalid, has restitution, or has names MuJoCo would reject.
pub fn to_mjcf(scene: &Scene, integrator: MjcfIntegrator) -> Result<String> {
    scene.validate()?;
    check_names(scene)?;
    if scene.contact.restitution > 0.0 {
        return Err(invalid_scene(
            "contact.restitution",
            format!(
                "{} > 0: MuJoCo has no coefficient of restitution",
                scene.contact.restitution
            ),
        ));
    }
    let mut children = vec![Vec::new(); scene.bodies.len()];
    let mut roots = Vec::new();
    for (b, body) in scene.bodies.iter().enumerate() {
        match body.parent {
            Some(p) => children[p].push(b),
            None => roots.push(b),
        }
    }
    let friction_overrides = scene
        .bodies
        .iter()
        .flat_map(|b| &b.geoms)
        .chain(&scene.static_geoms)
        .any(|g| g.friction.is_some());
    let writer = Writer {
        scene,
        children: &children,
        friction_overrides,
    };
    let mut out = String::new();
    writer
        .write(&mut out, &roots, integrator)
        .expect("fmt::Write for String never fails"); // ok: writing into a String is infallible
    Ok(out)
}

/// Rejects duplicate names within a kind, empty joint names and a body called `world`.
fn check_names(scene: &Scene) -> Result<()> {
    /// The first `(what, name)` whose non-empty name an earlier item has too.
    fn unique<'a>(items: impl Iterator<Item = (String, &'a str)>) -> Result<()> {
        let mut seen = HashSet::new();
        for (what, name) in items {
            if !name.is_empty() && !seen.insert(name) {
                return Err(invalid_scene(
                    format!("{what} \"{name}\""),
                    "MuJoCo needs unique names: an earlier one has the same name",
                ));
            }
        }
        Ok(())
    }
    let bodies = scene.bodies.iter().enumerate();
    unique(
        bodies
            .clone()
            .map(|(b, body)| (format!("bodies[{b}]"), body.name.as_str())),
    )?;
    if let Some((b, _)) = bodies.clone().find(|(_, body)| body.name == "world") {
        return Err(invalid_scene(
            format!("bodies[{b}] \"world\""),
            "MuJoCo reserves the name of the world body",
        ));
    }
    let joints = bodies.filter_map(|(b, body)| {
        let joint = body.joint.as_ref()?;
        Some((format!("bodies[{b}].joint"), joint.name.as_str()))
    });
    if let Some((what, _)) = joints.clone().find(|(_, name)| name.is_empty()) {
        return Err(invalid_scene(
            what,
            "needs a name: the replay script finds joints by name",
        ));
    }
    unique(joints)?;
    let actuators = scene.actuators.iter().enumerate();
    unique(actuators.map(|(i, a)| (format!("actuators[{i}]"), a.name.as_str())))?;
    let sites = scene.sites.iter().enumerate();
    unique(sites.map(|(i, site)| (format!("sites[{i}]"), site.name.as_str())))
}

struct Writer<'a> {
    scene: &'a Scene,
    children: &'a [Vec<usize>],
    /// Whether any geom overrides the scene's friction: every geom then states its own.
    friction_overrides: bool,
}

impl Writer<'_> {
    fn write(&self, out: &mut String, roots: &[usize], integrator: MjcfIntegrator) -> fmt::Result {
        let s = self.scene;
        let c = &s.contact;
        writeln!(out, "<mujoco model=\"{}\">", escape(&s.name))?;
        writeln!(
            out,
            "  <!-- physics::mjcf::to_mjcf of the scene \"{}\": {} physics steps of h per \
             control step (dt = {}); at most {} contacts per pair in our engines (MuJoCo's \
             collision functions choose their own number); speed limit {} not expressed -->",
            escape(&s.name),
            s.substeps,
            num(s.control_period()),
            c.max_contacts,
            num(s.max_speed),
        )?;
        writeln!(
            out,
            "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"false\"/>"
        )?;
        writeln!(
            out,
            "  <option timestep=\"{}\" gravity=\"{}\" integrator=\"{}\"/>",
            num(s.timestep),
            vec3(&s.gravity),
            integrator.mjcf_name()
        )?;
        writeln!(out, "  <worldbody>")?;
        for geom in &s.static_geoms {
            self.geom(out, 2, geom)?;
        }
        self.sites(out, 2, None)?;
        for &b in roots {
            self.body(out, 2, b)?;
        }
        writeln!(out, "  </worldbody>")?;
        if !s.actuators.is_empty() {
            writeln!(out, "  <actuator>")?;
            for a in &s.actuators {
                write!(out, "    <motor")?;
                name_attr(out, &a.name)?;
                let joint = escape(self.joint_name(a.joint));
                write!(out, " joint=\"{joint}\" gear=\"{}\"", num(a.gear))?;
                match a.ctrl_range {
                    Some((lo, hi)) => write!(
                        out,
                        " ctrllimited=\"true\" ctrlrange=\"{} {}\"",
                        num(lo),
                        num(hi)
                    )?,
                    None => write!(out, " ctrllimited=\"false\"")?,
                }
                writeln!(out, "/>")?;
            }
            writeln!(out, "  </actuator>")?;
        }
        writeln!(out, "</mujoco>")
    }

    /// The name of the joint with model index `j` (joints are numbered in body order).
    fn joint_name(&self, j: usize) -> &str {
        self.scene
            .bodies
            .iter()
            .filter_map(|b| b.joint.as_ref())
            .nth(j)
            .map_or("", |joint| joint.name.as_str())
    }

    fn body(&self, out: &mut String, depth: usize, b: usize) -> fmt::Result {
        let ind = "  ".repeat(depth);
        let body = &self.scene.bodies[b];
        write!(out, "{ind}<body")?;
        name_attr(out, &body.name)?;
        write!(out, " {}", pose_attrs(&body.pose))?;
        if body.gravcomp > 0.0 {
            write!(out, " gravcomp=\"{}\"", num(body.gravcomp))?;
        }
        writeln!(out, ">")?;
        let i = &body.inertial;
        let t = &i.inertia;
        // The tensor is symmetric (validated); the mean of the two halves is written.
        let off = |r: usize, c: usize| num(0.5 * (t[(r, c)] + t[(c, r)]));
        writeln!(
            out,
            "{ind}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
            vec3(&i.com),
            num(i.mass),
            num(t[(0, 0)]),
            num(t[(1, 1)]),
            num(t[(2, 2)]),
            off(0, 1),
            off(0, 2),
            off(1, 2),
        )?;
        if let Some(j) = &body.joint {
            let kind = match j.kind {
                JointKind::Hinge => "hinge",
                JointKind::Slide => "slide",
            };
            write!(
                out,
                "{ind}  <joint name=\"{}\" type=\"{kind}\" pos=\"{}\" axis=\"{}\"",
                escape(&j.name),
                vec3(&j.anchor.coords),
                vec3(&j.axis)
            )?;
            match j.range {
                Some((lo, hi)) => {
                    write!(out, " limited=\"true\" range=\"{} {}\"", num(lo), num(hi))?
                }
                None => write!(out, " limited=\"false\"")?,
            }
            writeln!(
                out,
                " damping=\"{}\" armature=\"{}\"/>",
                num(j.damping),
                num(j.armature)
            )?;
        }
        for geom in &body.geoms {
            self.geom(out, depth + 1, geom)?;
        }
        self.sites(out, depth + 1, Some(b))?;
        for &child in &self.children[b] {
            self.body(out, depth + 1, child)?;
        }
        writeln!(out, "{ind}</body>")
    }

    fn geom(&self, out: &mut String, depth: usize, geom: &Geom) -> fmt::Result {
        let ind = "  ".repeat(depth);
        let (kind, size) = match geom.shape {
            Shape::Box { half_extents } => ("box", vec3(&half_extents)),
            Shape::Sphere { radius } => ("sphere", num(radius)),
            Shape::Capsule {
                radius,
                half_length,
            } => ("capsule", format!("{} {}", num(radius), num(half_length))),
            Shape::Cylinder {
                radius,
                half_length,
            } => ("cylinder", format!("{} {}", num(radius), num(half_length))),
            // Zero half sizes: an infinite plane (the last number is only the rendering grid).
            Shape::Plane => ("plane", "0 0 1".to_owned()),
        };
        let c = &self.scene.contact;
        let friction = if self.friction_overrides {
            // MuJoCo combines a pair by the larger condim and the larger friction: a
            // frictionless geom must say friction 0 (MuJoCo's default is 1).
            match c.geom_material(geom).friction {
                mu if mu > 0.0 => format!("condim=\"3\" friction=\"{} 0 0\"", num(mu)),
                _ => "condim=\"1\" friction=\"0 0 0\"".to_owned(),
            }
        } else {
            match c.friction {
                Some(mu) => format!("condim=\"3\" friction=\"{} 0 0\"", num(mu)),
                None => "condim=\"1\"".to_owned(),
            }
        };
        writeln!(
            out,
            "{ind}<geom type=\"{kind}\" size=\"{size}\" {} contype=\"{}\" conaffinity=\"{}\" \
             {friction} margin=\"{}\" solref=\"{} {}\"/>",
            pose_attrs(&geom.pose),
            geom.contype,
            geom.conaffinity,
            num(c.margin),
            num(c.time_constant),
            num(c.damping_ratio),
        )
    }

    fn sites(&self, out: &mut String, depth: usize, body: Option<usize>) -> fmt::Result {
        let ind = "  ".repeat(depth);
        for site in self.scene.sites.iter().filter(|s| s.body == body) {
            write!(out, "{ind}<site")?;
            name_attr(out, &site.name)?;
            writeln!(out, " pos=\"{}\"/>", vec3(&site.pos.coords))?;
        }
        Ok(())
    }
}

/// ` name="…"` unless the name is empty.
fn name_attr(out: &mut String, name: &str) -> fmt::Result {
    if name.is_empty() {
        return Ok(());
    }
    write!(out, " name=\"{}\"", escape(name))
}

/// `pos="x y z" quat="w x y z"` of a pose.
fn pose_attrs(pose: &Isometry3<f64>) -> String {
    let q = pose.rotation;
    format!(
        "pos=\"{}\" quat=\"{} {} {} {}\"",
        vec3(&pose.translation.vector),
        num(q.w),
        num(q.i),
        num(q.j),
        num(q.k)
    )
}

/// A number with round-trip precision: `{:?}` writes the shortest decimal that reads back
/// as the same `f64` (`0.002`, `1e-5`, `2.0`).
fn num(x: f64) -> String {
    format!("{x:?}")
}

fn vec3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", num(v.x), num(v.y), num(v.z))
}

/// XML escaping for attribute values and comments (`&`, `<`, `>`, `"`, and `--`, which would
/// end a comment).
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace("--", "&#45;&#45;")
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::scene::{Actuator, Body, Inertial, Joint, Site};

    /// A three-body chain (hinge, welded hand, slide) with every feature the writer handles.
    fn chain() -> Scene {
        let mut s = Scene::new("chain", 0.002, 5);
        s.gravity = Vector3::new(0.0, 0.0, -9.81);
        s.static_geoms.push(Geom::new(
            Shape::Plane,
            Isometry3::translation(0.0, 0.0, -1.0),
        ));
        let mut inertia = Matrix3::from_diagonal(&Vector3::new(0.3, 0.2, 0.25));
        inertia[(0, 1)] = 0.01;
        inertia[(1, 0)] = 0.01;
        let arm = s.add_body(
            Body::new(
                "arm",
                None,
                Isometry3::translation(0.0, 0.0, 0.1),
                Inertial {
                    mass: 1.5,
                    com: Vector3::new(0.2, 0.0, 0.0),
                    inertia,
                },
            )
            .with_joint(
                Joint::hinge("shoulder", Vector3::y())
                    .with_range(-1.0, 2.0)
                    .with_damping_armature(0.5, 0.04),
            )
            .with_geom(Geom::capsule_between(
                Point3::origin(),
                Point3::new(0.4, 0.0, 0.0),
                0.05,
            )),
        );
        let hand = s.add_body(
            Body::new(
                "hand",
                Some(arm),
                Isometry3::from_parts(
                    Translation3::new(0.4, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
                ),
                Inertial::diagonal(0.2, Vector3::zeros(), Vector3::repeat(1e-3)),
            )
            .with_geom(Geom::new(
                Shape::Sphere { radius: 0.03 },
                Isometry3::identity(),
            )),
        );
        s.add_body(
            Body::new(
                "slider",
                Some(hand),
                Isometry3::identity(),
                Inertial::diagonal(0.1, Vector3::zeros(), Vector3::repeat(1e-4)),
            )
            .with_joint(Joint::slide("slide", Vector3::x()).with_damping_armature(0.07, 0.02))
            .with_geom(
                Geom::new(
                    Shape::Box {
                        half_extents: Vector3::new(0.01, 0.02, 0.03),
                    },
                    Isometry3::identity(),
                )
                .with_collision(2, 1),
            ),
        );
        s.actuators.push(Actuator {
            name: "motor".into(),
            joint: 0,
            gear: 2.0,
            ctrl_range: Some((-1.0, 1.0)),
        });
        s.actuators.push(Actuator {
            name: "push".into(),
            joint: 1,
            gear: 1.0,
            ctrl_range: None,
        });
        s.sites.push(Site {
            name: "tip".into(),
            body: Some(hand),
            pos: Point3::new(0.05, 0.0, 0.0),
        });
        s.sites.push(Site {
            name: "goal".into(),
            body: None,
            pos: Point3::new(1.0, 0.0, 0.5),
        });
        s
    }

    fn count(xml: &str, pat: &str) -> usize {
        xml.matches(pat).count()
    }

    /// The value of attribute `attr` in the first element starting with `start`.
    fn attr<'a>(xml: &'a str, start: &str, attr: &str) -> &'a str {
        let el = &xml[xml.find(start).unwrap_or_else(|| panic!("no {start}"))..];
        let el = &el[..el.find('>').unwrap()];
        let key = format!(" {attr}=\"");
        let v = &el[el.find(&key).unwrap_or_else(|| panic!("no {attr} in {el}")) + key.len()..];
        &v[..v.find('"').unwrap()]
    }

    fn numbers(s: &str) -> Vec<f64> {
        s.split_whitespace().map(|x| x.parse().unwrap()).collect()
    }

    #[test]
    fn every_item_is_written_once() {
        let s = chain();
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert!(xml.starts_with("<mujoco model=\"chain\">\n"));
        assert!(xml.ends_with("</mujoco>\n"));
        assert_eq!(count(&xml, "<body "), 3);
        assert_eq!(count(&xml, "</body>"), 3);
        assert_eq!(count(&xml, "<inertial "), 3);
        assert_eq!(count(&xml, "<joint "), 2);
        assert_eq!(count(&xml, "<geom "), 4);
        assert_eq!(count(&xml, "<motor "), 2);
        assert_eq!(count(&xml, "<site "), 2);
        for name in ["arm", "hand", "slider"] {
            assert_eq!(count(&xml, &format!("<body name=\"{name}\"")), 1, "{name}");
        }
        for name in ["shoulder", "slide"] {
            assert_eq!(count(&xml, &format!("<joint name=\"{name}\"")), 1, "{name}");
        }
        // Nesting: the slider's body opens inside the hand's, which opens inside the arm's.
        let (a, h, sl) = (
            xml.find("name=\"arm\"").unwrap(),
            xml.find("name=\"hand\"").unwrap(),
            xml.find("name=\"slider\"").unwrap(),
        );
        assert!(a < h && h < sl && sl < xml.find("</body>").unwrap());
        // The plane and the world site sit in the world body, before any body.
        assert!(xml.find("type=\"plane\"").unwrap() < a);
        assert!(xml.find("<site name=\"goal\"").unwrap() < a);
        assert_eq!(attr(&xml, "<motor name=\"motor\"", "joint"), "shoulder");
        assert_eq!(attr(&xml, "<motor name=\"motor\"", "ctrlrange"), "-1.0 1.0");
        assert_eq!(attr(&xml, "<motor name=\"push\"", "joint"), "slide");
        assert_eq!(attr(&xml, "<motor name=\"push\"", "ctrllimited"), "false");
        assert_eq!(attr(&xml, "<joint name=\"shoulder\"", "range"), "-1.0 2.0");
        assert_eq!(attr(&xml, "<joint name=\"shoulder\"", "armature"), "0.04");
        assert_eq!(attr(&xml, "<joint name=\"slide\"", "type"), "slide");
        assert_eq!(attr(&xml, "<joint name=\"slide\"", "limited"), "false");
        assert_eq!(attr(&xml, "<option", "integrator"), "Euler");
        assert_eq!(attr(&xml, "<option", "gravity"), "0.0 0.0 -9.81");
        assert_eq!(attr(&xml, "<compiler", "angle"), "radian");
        let rk4 = to_mjcf(&s, MjcfIntegrator::Rk4).unwrap();
        assert_eq!(attr(&rk4, "<option", "integrator"), "RK4");
    }

    #[test]
    fn quaternions_are_w_x_y_z() {
        let xml = to_mjcf(&chain(), MjcfIntegrator::Euler).unwrap();
        // The hand: 0.3 rad about z → (cos 0.15, 0, 0, sin 0.15).
        let q = numbers(attr(&xml, "<body name=\"hand\"", "quat"));
        let want = [0.15f64.cos(), 0.0, 0.0, 0.15f64.sin()];
        assert_eq!(q, want);
        // The arm's capsule runs along +x: z turned onto x, a quarter turn about y.
        let q = numbers(attr(&xml, "<geom type=\"capsule\"", "quat"));
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (got, want) in q.iter().zip([h, 0.0, h, 0.0]) {
            assert!((got - want).abs() < 1e-15, "{q:?}");
        }
        assert_eq!(
            numbers(attr(&xml, "<geom type=\"capsule\"", "pos")),
            [0.2, 0.0, 0.0]
        );
        assert_eq!(
            numbers(attr(&xml, "<geom type=\"capsule\"", "size")),
            [0.05, 0.2]
        );
    }

    #[test]
    fn numbers_read_back_bit_for_bit() {
        let mut s = chain();
        s.timestep = 0.1 + 0.2; // 0.30000000000000004
        s.bodies[0].inertial.mass = 1.0 / 3.0;
        s.bodies[0].joint.as_mut().unwrap().damping = 1e-7;
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(attr(&xml, "<option", "timestep"), "0.30000000000000004");
        let m: f64 = attr(&xml, "<inertial", "mass").parse().unwrap();
        assert_eq!(m.to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(attr(&xml, "<joint name=\"shoulder\"", "damping"), "1e-7");
        let inertia = numbers(attr(&xml, "<inertial", "fullinertia"));
        assert_eq!(inertia, [0.3, 0.2, 0.25, 0.01, 0.0, 0.0]);
    }

    #[test]
    fn contacts_are_frictionless_unless_the_scene_has_friction() {
        let mut s = chain();
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(count(&xml, "condim=\"1\""), 4);
        assert_eq!(count(&xml, "solref=\"0.02 1.0\""), 4);
        assert_eq!(count(&xml, "margin=\"0.002\""), 4);
        assert_eq!(attr(&xml, "<geom type=\"box\"", "contype"), "2");
        assert_eq!(attr(&xml, "<geom type=\"box\"", "conaffinity"), "1");
        s.contact.friction = Some(0.7);
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(count(&xml, "condim=\"3\" friction=\"0.7 0 0\""), 4);
    }

    #[test]
    fn geoms_state_their_own_friction_when_any_overrides_it() {
        // Frictionless scene; the box 0.3, the plane 0.1: every geom states its coefficient,
        // and the others say 0 (MuJoCo's default would be 1, and its pair rule takes the max).
        let mut s = chain();
        s.bodies[2].geoms[0].friction = Some(0.3);
        s.static_geoms[0].friction = Some(0.1);
        s.bodies[2].geoms[0].restitution = Some(0.5); // not exported, not an error
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(
            attr(&xml, "<geom type=\"box\"", "friction"),
            "0.3 0 0",
            "{xml}"
        );
        assert_eq!(attr(&xml, "<geom type=\"box\"", "condim"), "3");
        assert_eq!(attr(&xml, "<geom type=\"plane\"", "friction"), "0.1 0 0");
        assert_eq!(attr(&xml, "<geom type=\"capsule\"", "condim"), "1");
        assert_eq!(attr(&xml, "<geom type=\"capsule\"", "friction"), "0 0 0");
        assert_eq!(count(&xml, "friction="), 4);
        assert_eq!(count(&xml, "restitution"), 0);
        // With the scene's μ 0.7, a geom without an override states 0.7.
        s.contact.friction = Some(0.7);
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(attr(&xml, "<geom type=\"sphere\"", "friction"), "0.7 0 0");
        assert_eq!(attr(&xml, "<geom type=\"box\"", "friction"), "0.3 0 0");
    }

    #[test]
    fn gravcomp_is_written_when_positive() {
        let mut s = chain();
        s.bodies[0].gravcomp = 1.0;
        s.bodies[2].gravcomp = 0.25;
        let xml = to_mjcf(&s, MjcfIntegrator::Euler).unwrap();
        assert_eq!(attr(&xml, "<body name=\"arm\"", "gravcomp"), "1.0");
        assert_eq!(attr(&xml, "<body name=\"slider\"", "gravcomp"), "0.25");
        assert_eq!(
            count(&xml, "gravcomp"),
            2,
            "the hand's 0 is MuJoCo's default"
        );
        assert_eq!(
            count(
                &to_mjcf(&chain(), MjcfIntegrator::Euler).unwrap(),
                "gravcomp"
            ),
            0
        );
    }

    #[test]
    fn what_mujoco_cannot_take_is_a_typed_error() {
        let fails = |s: &Scene, what: &str| match to_mjcf(s, MjcfIntegrator::Euler) {
            Err(crate::PhysicsError::InvalidScene { what: w, .. }) => {
                assert!(w.contains(what), "{w} does not name {what}")
            }
            other => panic!("expected an invalid scene naming {what}, got {other:?}"),
        };
        let mut s = chain();
        s.contact.restitution = 0.5;
        fails(&s, "restitution");
        let mut s = chain();
        s.bodies[2].name = "arm".into();
        fails(&s, "bodies[2]");
        let mut s = chain();
        s.bodies[0].name = "world".into();
        fails(&s, "bodies[0]");
        let mut s = chain();
        s.bodies[2].joint.as_mut().unwrap().name.clear();
        fails(&s, "bodies[2].joint");
        let mut s = chain();
        s.sites[1].name = "tip".into();
        fails(&s, "sites[1]");
        let mut s = chain();
        s.timestep = -1.0;
        fails(&s, "timestep");
    }
}
