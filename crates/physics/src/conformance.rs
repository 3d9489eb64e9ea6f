//! Reference scenes and probes that every backend's tests hold it to: small models that
//! exercise what the tasks need (armature on light links, 3-D chains with non-diagonal
//! inertia, slides on rotating parents, welded bodies, limits, contacts, bitmask filtering),
//! and the joint-space inertia probe of docs/engines.md §3.1. Not the paper's tasks (those are
//! in the `tasks` crate).

use nalgebra::{DMatrix, Isometry3, Matrix3, Point3, UnitQuaternion, Vector3};

use crate::error::{invalid_input, Result};
use crate::puck::HOCKEY_PUCK;
use crate::scene::{Actuator, Body, Geom, Inertial, Joint, JointState, Scene, Shape, Site};
use crate::{Model, World};

/// The physics step of the reference scenes, s.
pub const H: f64 = 0.002;

/// A torque motor with gear 1 and no control clamp on each joint, in joint order.
pub fn motors(scene: &mut Scene) {
    let nq = scene.bodies.iter().filter(|b| b.joint.is_some()).count();
    for j in 0..nq {
        scene.actuators.push(Actuator {
            name: format!("m{j}"),
            joint: j,
            gear: 1.0,
            ctrl_range: None,
        });
    }
}

fn rot_z(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

/// Planar two-link arm about z (links 0.4 and 0.3 m along x, capsule geoms, explicit
/// inertia), armature `armature`, damping `damping`, and a "hand" welded to link 1 with an
/// offset, a rotation and its own inertia (exercises merging). Sites at the tips.
pub fn planar_arm(armature: [f64; 2], damping: [f64; 2]) -> Scene {
    let mut s = Scene::new("planar-arm", H, 1);
    let l = [0.4, 0.3];
    let m = [1.1, 0.6];
    for k in 0..2usize {
        let pose = if k == 0 {
            Isometry3::identity()
        } else {
            Isometry3::translation(l[0], 0.0, 0.0)
        };
        let inertial = Inertial::diagonal(
            m[k],
            Vector3::new(0.5 * l[k], 0.0, 0.0),
            Vector3::new(2e-3, m[k] * l[k] * l[k] / 12.0, m[k] * l[k] * l[k] / 12.0),
        );
        s.add_body(
            Body::new(format!("link{k}"), k.checked_sub(1), pose, inertial)
                .with_joint(
                    Joint::hinge(format!("j{k}"), Vector3::z())
                        .with_damping_armature(damping[k], armature[k]),
                )
                .with_geom(Geom::capsule_between(
                    Point3::origin(),
                    Point3::new(l[k], 0.0, 0.0),
                    0.03,
                )),
        );
    }
    let mut hand_inertia = Matrix3::new(2e-3, 3e-4, -1e-4, 3e-4, 1.5e-3, 2e-4, -1e-4, 2e-4, 1e-3);
    hand_inertia = 0.5 * (hand_inertia + hand_inertia.transpose());
    s.add_body(
        Body::new(
            "hand",
            Some(1),
            Isometry3::from_parts(
                Vector3::new(l[1], 0.02, 0.01).into(),
                UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
            ),
            Inertial {
                mass: 0.35,
                com: Vector3::new(0.04, -0.01, 0.02),
                inertia: hand_inertia,
            },
        )
        .with_geom(Geom::new(
            Shape::Sphere { radius: 0.04 },
            Isometry3::translation(0.04, 0.0, 0.0),
        )),
    );
    s.sites.push(Site {
        name: "elbow".into(),
        body: Some(1),
        pos: Point3::origin(),
    });
    s.sites.push(Site {
        name: "fingertip".into(),
        body: Some(2),
        pos: Point3::new(0.08, 0.01, -0.02),
    });
    motors(&mut s);
    s
}

/// A 3-D chain like the door arm's wrist (docs/engines.md §3.1): hinge axes z → y → x, fixed
/// rotations of 0.8 and 0.2 rad about z between the links, masses 1.36, 0.0168 (tiny
/// inertia) and 0.9 kg, armature 0.04, damping 1 / 0.1 / 1; the last link has a full
/// (non-diagonal) inertia tensor.
pub fn chain_3d() -> Scene {
    let mut s = Scene::new("chain-3d", H, 1);
    let axes = [Vector3::z(), Vector3::y(), Vector3::x()];
    let poses = [
        Isometry3::identity(),
        Isometry3::from_parts(Vector3::new(0.3, 0.0, 0.05).into(), rot_z(0.8)),
        Isometry3::from_parts(Vector3::new(0.05, 0.0, 0.0).into(), rot_z(0.2)),
    ];
    let inertia2 = {
        let i = Matrix3::new(4e-3, 5e-4, -3e-4, 5e-4, 6e-3, 2e-4, -3e-4, 2e-4, 3e-3);
        0.5 * (i + i.transpose())
    };
    let inertials = [
        Inertial::diagonal(
            1.36,
            Vector3::new(0.15, 0.0, 0.0),
            Vector3::new(0.004, 0.011, 0.012),
        ),
        Inertial::diagonal(
            0.0168,
            Vector3::new(0.02, 0.0, 0.0),
            Vector3::new(1e-6, 4e-6, 4e-6),
        ),
        Inertial {
            mass: 0.9,
            com: Vector3::new(0.1, 0.02, -0.01),
            inertia: inertia2,
        },
    ];
    let damping = [1.0, 0.1, 1.0];
    for k in 0..3usize {
        s.add_body(
            Body::new(
                format!("link{k}"),
                k.checked_sub(1),
                poses[k],
                inertials[k].clone(),
            )
            .with_joint(
                Joint::hinge(format!("j{k}"), axes[k]).with_damping_armature(damping[k], 0.04),
            ),
        );
    }
    if let Some(j) = s.bodies[2].joint.as_mut() {
        j.anchor = Point3::new(0.01, 0.0, 0.0);
    }
    motors(&mut s);
    s
}

/// A hinge about z carrying a telescoping slide along its x axis (exercises the LMotor row on
/// a rotating parent): link (1.0 kg) and slider block (0.4 kg), armature 0.3 and 0.5,
/// damping 0.2 and 0.7, the slide limited to [−0.25, 0.4].
pub fn hinge_slide() -> Scene {
    let mut s = Scene::new("hinge-slide", H, 1);
    s.add_body(
        Body::new(
            "arm",
            None,
            Isometry3::identity(),
            Inertial::diagonal(
                1.0,
                Vector3::new(0.2, 0.0, 0.0),
                Vector3::new(1e-3, 0.013, 0.013),
            ),
        )
        .with_joint(Joint::hinge("turn", Vector3::z()).with_damping_armature(0.2, 0.3)),
    );
    s.add_body(
        Body::new(
            "slider",
            Some(0),
            Isometry3::translation(0.3, 0.05, 0.0),
            Inertial::diagonal(
                0.4,
                Vector3::new(0.03, 0.01, 0.0),
                Vector3::new(2e-4, 3e-4, 4e-4),
            ),
        )
        .with_joint(
            Joint::slide("extend", Vector3::new(1.0, 0.2, 0.0))
                .with_damping_armature(0.7, 0.5)
                .with_range(-0.25, 0.4),
        ),
    );
    motors(&mut s);
    s
}

/// One block on a slide from the world along `axis`, mass `m`, armature `armature`.
pub fn slide_block(axis: Vector3<f64>, m: f64, armature: f64, damping: f64) -> Scene {
    let mut s = Scene::new("slide-block", H, 1);
    s.add_body(
        Body::new(
            "block",
            None,
            Isometry3::translation(0.1, -0.2, 0.3),
            Inertial::diagonal(
                m,
                Vector3::new(0.01, 0.0, 0.0),
                Vector3::new(1e-3, 1e-3, 1e-3),
            ),
        )
        .with_joint(Joint::slide("x", axis).with_damping_armature(damping, armature)),
    );
    s.sites.push(Site {
        name: "centre".into(),
        body: Some(0),
        pos: Point3::origin(),
    });
    motors(&mut s);
    s
}

/// A single body on a hinge about `axis` through the origin: a rod of mass `m` with its
/// centre of mass at `com`, a full inertia tensor, armature and damping.
pub fn pendulum(axis: Vector3<f64>, com: Vector3<f64>, armature: f64, damping: f64) -> Scene {
    let mut s = Scene::new("pendulum", H, 1);
    let i = {
        let i = Matrix3::new(3e-3, 4e-4, 1e-4, 4e-4, 5e-3, -2e-4, 1e-4, -2e-4, 4e-3);
        0.5 * (i + i.transpose())
    };
    s.add_body(
        Body::new(
            "rod",
            None,
            Isometry3::identity(),
            Inertial {
                mass: 0.8,
                com,
                inertia: i,
            },
        )
        .with_joint(Joint::hinge("j", axis).with_damping_armature(damping, armature)),
    );
    s.sites.push(Site {
        name: "tip".into(),
        body: Some(0),
        pos: Point3::new(0.3, 0.1, -0.05),
    });
    motors(&mut s);
    s
}

/// A box (half extent `half`, mass 0.5 kg) on a vertical slide from the world, starting with
/// its centre at height `z0` above a static ground plane `z ≤ 0`, gravity on. Bits of the
/// box and the plane as given.
pub fn dropped_box(z0: f64, box_bits: (u32, u32), plane_bits: (u32, u32)) -> Scene {
    let mut s = Scene::new("dropped-box", H, 10);
    s.gravity = Vector3::new(0.0, 0.0, -9.81);
    let half = 0.05;
    s.add_body(
        Body::new(
            "box",
            None,
            Isometry3::translation(0.0, 0.0, z0),
            Inertial::diagonal(0.5, Vector3::zeros(), Vector3::repeat(0.5 * 0.02 / 12.0)),
        )
        .with_joint(Joint::slide("z", Vector3::z()))
        .with_geom(
            Geom::new(
                Shape::Box {
                    half_extents: Vector3::repeat(half),
                },
                Isometry3::identity(),
            )
            .with_collision(box_bits.0, box_bits.1),
        ),
    );
    s.static_geoms.push(
        Geom::new(Shape::Plane, Isometry3::identity()).with_collision(plane_bits.0, plane_bits.1),
    );
    motors(&mut s);
    s
}

/// A box (0.5 kg, half 0.05) on a plane, free to move vertically (a light carrier on a z
/// slide) and along x (the box's slide on the carrier), gravity on; joint 1 pushes along x.
pub fn pushed_box(friction: Option<f64>) -> Scene {
    let mut s = Scene::new("pushed-box", H, 10);
    s.gravity = Vector3::new(0.0, 0.0, -9.81);
    s.contact.friction = friction;
    s.add_body(
        Body::new(
            "carrier",
            None,
            Isometry3::translation(0.0, 0.0, 0.052),
            Inertial::diagonal(1e-3, Vector3::zeros(), Vector3::repeat(1e-7)),
        )
        .with_joint(Joint::slide("z", Vector3::z())),
    );
    s.add_body(
        Body::new(
            "box",
            Some(0),
            Isometry3::identity(),
            Inertial::diagonal(0.5, Vector3::zeros(), Vector3::repeat(0.5 * 0.02 / 12.0)),
        )
        .with_joint(Joint::slide("x", Vector3::x()))
        .with_geom(Geom::new(
            Shape::Box {
                half_extents: Vector3::repeat(0.05),
            },
            Isometry3::identity(),
        )),
    );
    s.static_geoms
        .push(Geom::new(Shape::Plane, Isometry3::identity()));
    motors(&mut s);
    s
}

/// A contact-rich planar scene for determinism: the planar arm (armature, damping, hinge
/// stops on the elbow) sweeping through a block on x/y slides (armature 0.04 each), no
/// gravity, 5 substeps.
pub fn sweeper() -> Scene {
    let mut s = planar_arm([0.1, 0.04], [0.5, 0.3]);
    s.name = "sweeper".into();
    s.substeps = 5;
    if let Some(j) = s.bodies[1].joint.as_mut() {
        j.range = Some((-2.0, 2.0));
    }
    s.add_body(
        Body::new(
            "block-y",
            None,
            Isometry3::translation(0.45, 0.25, 0.0),
            Inertial::diagonal(1e-3, Vector3::zeros(), Vector3::repeat(1e-7)),
        )
        .with_joint(Joint::slide("y", Vector3::y()).with_damping_armature(0.07, 0.04)),
    );
    s.add_body(
        Body::new(
            "block",
            Some(3),
            Isometry3::identity(),
            Inertial::diagonal(0.05, Vector3::zeros(), Vector3::repeat(1e-4)),
        )
        .with_joint(Joint::slide("x", Vector3::x()).with_damping_armature(0.07, 0.04))
        .with_geom(Geom::new(
            Shape::Box {
                half_extents: Vector3::repeat(0.05),
            },
            Isometry3::identity(),
        )),
    );
    s
}

/// Joint-space inertia probe (docs/engines.md §3.1): from rest at `q`, a torque `scale` on
/// joint `j` for one physics step gives `Δq̇ = h M_eff⁻¹ e_j scale`; returns `M_eff`, the
/// inverse of the matrix of those columns. The world's scene must have one physics step per
/// control step and one unclamped, unit-gear motor per joint in joint order (as [`motors`]
/// adds).
pub fn probe_inertia<W: World + ?Sized>(
    world: &mut W,
    q: &[f64],
    scale: f64,
) -> Result<DMatrix<f64>> {
    let n = q.len();
    let scene = world.model().scene();
    let h = scene.timestep;
    if scene.substeps != 1 {
        return Err(invalid_input(
            "scene.substeps",
            format!(
                "the probe needs one physics step per control step (the scene has {})",
                scene.substeps
            ),
        ));
    }
    let mut cols = DMatrix::zeros(n, n);
    for j in 0..n {
        world.reset(&JointState::at_rest(q.to_vec()))?;
        let mut u = vec![0.0; n];
        u[j] = scale;
        world.step(&u)?;
        for i in 0..n {
            cols[(i, j)] = world.joint_state().qd[i] / (h * scale);
        }
    }
    cols.try_inverse()
        .ok_or_else(|| invalid_input("probe_inertia", "the probed response is singular"))
}

/// `max |a − b| / max |b|`.
pub fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max() / b.abs().max()
}

/// `M(q) + A + h C_i`: the matrix the implicit step inverts (C_i = diag(c) for implicit
/// damping, from rest the explicit part contributes nothing).
pub fn expected_inertia(model: &Model, q: &[f64], implicit: bool) -> Result<DMatrix<f64>> {
    let mut m = model.mass_matrix(q)?;
    if implicit {
        let h = model.scene().timestep;
        for (j, (_, joint)) in model.joints().enumerate() {
            m[(j, j)] += h * joint.damping;
        }
    }
    Ok(m)
}

/// A deterministic control sequence (a few incommensurate sines) of `n` steps for `nu`
/// actuators, amplitude `amp`.
pub fn controls(n: usize, nu: usize, amp: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|t| {
            (0..nu)
                .map(|i| amp * (0.37 * t as f64 * (1.0 + 0.61 * i as f64) + i as f64).sin())
                .collect()
        })
        .collect()
}

/// A small contact scene for leak checks (`make valgrind`): an arm with armature, damping and
/// a stop beyond π swinging about a vertical axis, and a box on slides on the ground that it
/// pushes; friction 0.5, gravity on.
pub fn create_drop() -> Scene {
    let mut s = Scene::new("create-drop", H, 5);
    s.gravity = Vector3::new(0.0, 0.0, -9.81);
    s.contact.friction = Some(0.5);
    // An arm swinging about a vertical axis, with armature, damping and a stop beyond π.
    s.add_body(
        Body::new(
            "arm",
            None,
            Isometry3::translation(0.0, 0.0, 0.05),
            Inertial::diagonal(
                1.0,
                Vector3::new(0.2, 0.0, 0.0),
                Vector3::new(1e-3, 0.013, 0.013),
            ),
        )
        .with_joint(
            Joint::hinge("swing", Vector3::z())
                .with_damping_armature(0.5, 0.04)
                .with_range(-3.3, 3.3),
        )
        .with_geom(Geom::capsule_between(
            Point3::origin(),
            Point3::new(0.4, 0.0, 0.0),
            0.03,
        )),
    );
    // A box on the ground: a light carrier on a vertical slide, the box on a slide along y.
    s.add_body(
        Body::new(
            "carrier",
            None,
            Isometry3::translation(0.3, 0.2, 0.06),
            Inertial::diagonal(1e-3, Vector3::zeros(), Vector3::repeat(1e-7)),
        )
        .with_joint(Joint::slide("z", Vector3::z())),
    );
    s.add_body(
        Body::new(
            "box",
            Some(1),
            Isometry3::identity(),
            Inertial::diagonal(0.2, Vector3::zeros(), Vector3::repeat(3e-4)),
        )
        .with_joint(Joint::slide("y", Vector3::y()).with_damping_armature(0.07, 0.04))
        .with_geom(Geom::new(
            Shape::Box {
                half_extents: Vector3::repeat(0.05),
            },
            Isometry3::identity(),
        )),
    );
    s.static_geoms
        .push(Geom::new(Shape::Plane, Isometry3::identity()));
    s.actuators.push(Actuator {
        name: "swing".into(),
        joint: 0,
        gear: 1.0,
        ctrl_range: Some((-2.0, 2.0)),
    });
    s
}

/// Creates `count` worlds of [`create_drop`] with `engine`, steps each 10 control steps with the
/// arm driven and drops it; returns the contacts seen in all (a leak check runs this under
/// valgrind: `make valgrind`).
pub fn create_step_drop<E: crate::Engine>(engine: &E, count: usize) -> Result<usize> {
    let scene = create_drop();
    let mut contacts = 0;
    for _ in 0..count {
        let mut world = engine.build(&scene)?;
        for _ in 0..10 {
            world.step(&[2.0])?;
            contacts += world.contact_count();
        }
    }
    Ok(contacts)
}

/// The worst relative error of the [`probe_inertia`] matrix against [`expected_inertia`] over
/// `configs` (each printed with both matrices), `implicit` as the world's damping scheme.
pub fn inertia_error<W: World + ?Sized>(
    world: &mut W,
    configs: &[Vec<f64>],
    scale: f64,
    implicit: bool,
) -> Result<f64> {
    let model = world.model().clone();
    let mut worst: f64 = 0.0;
    for q in configs {
        let m = probe_inertia(world, q, scale)?;
        let want = expected_inertia(&model, q, implicit)?;
        let e = rel_err(&m, &want);
        println!(
            "{} q = {q:?} implicit {implicit}: max rel error {e:.2e}\n probe {m:.6}\n model {want:.6}",
            model.scene().name
        );
        worst = worst.max(e);
    }
    Ok(worst)
}

/// [`pendulum`] about y (centre of mass 0.15 m out, armature 0.04, damping 0.5) limited to
/// `range`.
pub fn limited_pendulum(range: (f64, f64)) -> Scene {
    let mut s = pendulum(Vector3::y(), Vector3::new(0.15, 0.0, 0.0), 0.04, 0.5);
    if let Some(j) = s.bodies[0].joint.as_mut() {
        j.range = Some(range);
    }
    s
}

/// Drives joint 0 with `torque` (other actuators 0) for `steps` control steps; returns
/// (min q₀, max q₀, final q₀, max |q̇₀|).
pub fn drive<W: World + ?Sized>(
    w: &mut W,
    torque: f64,
    steps: usize,
) -> Result<(f64, f64, f64, f64)> {
    let nu = w.model().nu();
    let (mut lo, mut hi, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for _ in 0..steps {
        let mut u = vec![0.0; nu];
        u[0] = torque;
        w.step(&u)?;
        let s = w.joint_state();
        lo = lo.min(s.q[0]);
        hi = hi.max(s.q[0]);
        vmax = vmax.max(s.qd[0].abs());
    }
    Ok((lo, hi, w.joint_state().q[0], vmax))
}

/// The bits of every joint state and contact count of a 300-step rollout of a [`sweeper`]
/// world (contacts, stops, armature) under the controls of `seed`, the shoulder swept round
/// through the block.
pub fn sweeper_rollout_bits<W: World + ?Sized>(w: &mut W, seed: usize) -> Result<Vec<u64>> {
    let nu = w.model().nu();
    let mut bits = Vec::new();
    for mut u in controls(300, nu, 1.5 + 0.1 * seed as f64) {
        u[0] += 1.2;
        w.step(&u)?;
        let s = w.joint_state();
        bits.extend(s.q.iter().chain(&s.qd).map(|x| x.to_bits()));
        bits.push(w.contact_count() as u64);
    }
    Ok(bits)
}

/// Gravity of the reference scenes with weight, m/s² (along −z).
pub const G: f64 = 9.81;

/// A 0.5 kg block on a vertical slide from the world, no geoms, gravity −[`G`] along z and
/// gravity compensation `gravcomp` ([`crate::Body::gravcomp`]): it falls with acceleration
/// `(1 − gravcomp) G`. One physics step per control step.
pub fn gravcomp_slide(gravcomp: f64) -> Scene {
    let mut s = slide_block(Vector3::z(), 0.5, 0.0, 0.0);
    s.name = "gravcomp-slide".into();
    s.gravity = Vector3::new(0.0, 0.0, -G);
    s.bodies[0].gravcomp = gravcomp;
    s
}

/// A lever on a hinge about y through the origin under gravity −[`G`] along z: a 1 kg rod
/// (centre of mass 0.2 m out along x, gravity compensation `rod`) with a 0.5 kg weight welded
/// 0.4 m out (compensation `weight`): one rigid body whose members are compensated differently.
/// The uncompensated weights pull with the torque [`lever_torque`] about the axis. One physics
/// step per control step, one motor.
pub fn gravcomp_lever(rod: f64, weight: f64) -> Scene {
    let mut s = Scene::new("gravcomp-lever", H, 1);
    s.gravity = Vector3::new(0.0, 0.0, -G);
    s.add_body(
        Body::new(
            "rod",
            None,
            Isometry3::identity(),
            Inertial::diagonal(
                1.0,
                Vector3::new(0.2, 0.0, 0.0),
                Vector3::new(1e-3, 0.013, 0.013),
            ),
        )
        .with_joint(Joint::hinge("swing", Vector3::y()))
        .with_gravcomp(rod),
    );
    s.add_body(
        Body::new(
            "weight",
            Some(0),
            Isometry3::translation(0.4, 0.0, 0.0),
            Inertial::diagonal(0.5, Vector3::zeros(), Vector3::repeat(2e-4)),
        )
        .with_gravcomp(weight),
    );
    motors(&mut s);
    s
}

/// The gravity torque about the hinge of [`gravcomp_lever`] at q = 0: each member's
/// uncompensated weight `(1 − gravcomp_w) m_w G` at its lever arm `x_w`,
/// `τ = G Σ (1 − gravcomp_w) m_w x_w` (positive about +y: `(x, 0, 0) × (0, 0, −f)` has y
/// component `x f`).
pub fn lever_torque(rod: f64, weight: f64) -> f64 {
    G * ((1.0 - rod) * 1.0 * 0.2 + (1.0 - weight) * 0.5 * 0.4)
}

/// Radius of the hockey puck of [`puck`], m (ice-hockey size, docs/tasks.md §4).
pub const PUCK_RADIUS: f64 = HOCKEY_PUCK.radius;
/// Half height of the puck, m (0.0254 m tall).
pub const PUCK_HALF_HEIGHT: f64 = HOCKEY_PUCK.half_height;
/// Mass of the puck, kg.
pub const PUCK_MASS: f64 = HOCKEY_PUCK.mass;

/// A hockey puck ([`HOCKEY_PUCK`] on its slides and hinge, [`crate::puck`]) resting on a
/// static floor plane z ≤ 0, gravity −[`G`] along z, frictionless and plastic unless the geoms
/// say otherwise: the puck's cylinder has friction `puck_friction` and restitution
/// `puck_restitution`, the floor friction `floor_friction` (`None`: no override). Coulomb
/// friction μ decelerates the sliding puck by exactly `μ G`. A knob on top of the puck (a
/// sphere that touches nothing) has friction 1 and restitution 1: it must not change the
/// puck's contacts (materials are per geom, not per body). Five physics steps per control
/// step; joints `(z, x, y, spin)`, no motors. The puck starts with its bottom
/// [`crate::ContactParams`]'s margin above the floor.
pub fn puck(
    puck_friction: Option<f64>,
    puck_restitution: Option<f64>,
    floor_friction: Option<f64>,
) -> Scene {
    let mut s = Scene::new("puck", H, 5);
    s.gravity = Vector3::new(0.0, 0.0, -G);
    let mut cylinder = HOCKEY_PUCK.cylinder();
    cylinder.friction = puck_friction;
    cylinder.restitution = puck_restitution;
    let knob = Geom::new(
        Shape::Sphere { radius: 0.01 },
        Isometry3::translation(0.0, 0.0, PUCK_HALF_HEIGHT + 0.02),
    )
    .with_friction(1.0)
    .with_restitution(1.0);
    let z0 = PUCK_HALF_HEIGHT + s.contact.margin;
    HOCKEY_PUCK.add(&mut s, Vector3::new(0.0, 0.0, z0), vec![knob, cylinder]);
    let mut floor = Geom::new(Shape::Plane, Isometry3::identity());
    floor.friction = floor_friction;
    s.static_geoms.push(floor);
    s
}

/// [`puck`] (frictionless, restitution `puck_restitution`) facing a static wall: a box of half
/// extents (0.01, 0.2, 0.05) whose face x = [`WALL_FACE`] is 0.25 m ahead of the puck's edge,
/// restitution `wall_restitution`.
pub fn puck_and_wall(wall_restitution: f64, puck_restitution: Option<f64>) -> Scene {
    let mut s = puck(None, puck_restitution, None);
    s.name = "puck-and-wall".into();
    s.static_geoms.push(
        Geom::new(
            Shape::Box {
                half_extents: Vector3::new(0.01, 0.2, 0.05),
            },
            Isometry3::translation(WALL_FACE + 0.01, 0.0, 0.05),
        )
        .with_restitution(wall_restitution),
    );
    s
}

/// The x of the wall face of [`puck_and_wall`], m.
pub const WALL_FACE: f64 = PUCK_RADIUS + 0.25;

/// The joint-space mass of the puck's translations in [`puck`] (every axis), kg.
pub fn puck_mass() -> f64 {
    HOCKEY_PUCK.joint_mass()
}

/// What [`slide_puck`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PuckSlide {
    /// The deceleration between 0.1 s and 0.5 s after the launch, m/s².
    pub deceleration: f64,
    /// How far the puck slid along x before it stopped, m.
    pub distance: f64,
    /// The largest |y|, |spin| seen: the puck slides straight without turning.
    pub drift: f64,
}

/// Lets a [`puck`] world settle on the floor for 0.1 s, launches the puck along +x at `v0` (a
/// reset to the settled state with that velocity) and steps until it stops (its x velocity is
/// no longer positive) or 3 s have passed.
pub fn slide_puck<W: World + ?Sized>(w: &mut W, v0: f64) -> Result<PuckSlide> {
    let dt = w.model().scene().control_period();
    let steps = |t: f64| (t / dt).round() as usize;
    for _ in 0..steps(0.1) {
        w.step(&[])?;
    }
    let mut state = w.joint_state().clone();
    let x0 = state.q[1];
    state.qd = vec![0.0, v0, 0.0, 0.0];
    w.reset(&state)?;
    let (mut v_early, mut v_late, mut drift) = (f64::NAN, f64::NAN, 0.0f64);
    for n in 1..=steps(3.0) {
        w.step(&[])?;
        let s = w.joint_state();
        drift = drift.max(s.q[2].abs()).max(s.q[3].abs());
        if n == steps(0.1) {
            v_early = s.qd[1];
        }
        if n == steps(0.5) {
            v_late = s.qd[1];
        }
        if s.qd[1] <= 0.0 {
            break;
        }
    }
    Ok(PuckSlide {
        deceleration: (v_early - v_late) / 0.4,
        distance: w.joint_state().q[1] - x0,
        drift,
    })
}

/// Lets a [`puck_and_wall`] world settle for 0.1 s, launches the puck at `v0` towards the wall
/// and returns its x velocity 0.6 s later, after the rebound (the floor is frictionless).
pub fn rebound_puck<W: World + ?Sized>(w: &mut W, v0: f64) -> Result<f64> {
    let dt = w.model().scene().control_period();
    let steps = |t: f64| (t / dt).round() as usize;
    for _ in 0..steps(0.1) {
        w.step(&[])?;
    }
    let mut state = w.joint_state().clone();
    state.qd = vec![0.0, v0, 0.0, 0.0];
    w.reset(&state)?;
    for _ in 0..steps(0.6) {
        w.step(&[])?;
    }
    Ok(w.joint_state().qd[1])
}

/// `scene` with every geom's friction and restitution overridden by the scene's own values
/// (friction 0 where the scene is frictionless): by [`crate::Material::combine`] every contact
/// keeps the scene's material, so a world must step it bit for bit as `scene`.
pub fn with_scene_materials(mut scene: Scene) -> Scene {
    let m = scene.contact.scene_material();
    for g in scene
        .bodies
        .iter_mut()
        .flat_map(|b| &mut b.geoms)
        .chain(&mut scene.static_geoms)
    {
        g.friction = Some(m.friction);
        g.restitution = Some(m.restitution);
    }
    scene
}

/// The bits of every joint state of 200 control steps of `w` under the [`controls`] of
/// amplitude 2 (one per actuator).
pub fn rollout_bits<W: World + ?Sized>(w: &mut W) -> Result<Vec<u64>> {
    let mut bits = Vec::new();
    for u in controls(200, w.model().nu(), 2.0) {
        w.step(&u)?;
        let s = w.joint_state();
        bits.extend(s.q.iter().chain(&s.qd).map(|x| x.to_bits()));
    }
    Ok(bits)
}
