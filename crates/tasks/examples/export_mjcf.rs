//! Writes what `scripts/mujoco_reference.py` replays through MuJoCo (docs/engines.md §3.7):
//! for the reacher (condition 0) and each pusher condition, one JSON file with the scene's
//! MJCF ([`physics::mjcf::to_mjcf`]), our `Model::mass_matrix` at a few configurations, and
//! fixed control sequences from the condition's initial state:
//!
//! * reacher: three seeded contact-free sequences of smooth torques (sums of sines), 100
//!   control steps (2 s);
//! * pusher: `free`, small smooth motions about the start pose that never reach the block (sines
//!   with phases per condition), and
//!   `push`, the shoulder swung through the block and past it (the elbows and the roll held
//!   straight) so that the arm strikes and carries it; 100 control steps (5 s) each. Both are
//!   planned by PD control on a contact-free joint-space model and stored open loop;
//! * door (condition 0): `free`, seeded smooth torques (sums of sines, each joint's amplitude
//!   scaled by its diagonal of `M(x₀)`) that keep the hook well away from the door, and `hook`,
//!   the scripted hook-and-pull ([`tasks::door::opening::ScriptedOpening`]) run closed loop on
//!   ODE with its torques clamped and rounded to 10 significant digits (as the script rounds)
//!   and stored open loop; 100 control steps (5 s) and 64 (3.2 s, see [`HOOK_STEPS`]).
//!
//! ```text
//! cargo run -p tasks --example export_mjcf -- OUT_DIR [euler|rk4]
//! ```
//!
//! It also writes, with mass matrices only (no sequences), physics' conformance scenes
//! (`physics::conformance`: planar arm with a welded hand, 3-D chain, hinge with slide, sweeper).
//! The integrator (default `rk4`) goes into the MJCF's `option`.

use std::f64::consts::PI;
use std::path::PathBuf;

use nalgebra::{DMatrix, DVector};
use physics::mjcf::{to_mjcf, MjcfIntegrator};
use physics::{conformance, Engine, JointState, Model, World};
use physics_ode::OdeEngine;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use tasks::door::opening::ScriptedOpening;
use tasks::door::{self, DoorConfig};
use tasks::pusher::{self, PusherConfig};
use tasks::reacher::{self, ReacherConfig};

/// Control steps of every sequence but the door's hook.
const STEPS: usize = 100;
/// Control steps of the door's hook (3.2 s): the hook is in the gap by 1.5 s, the pull catches
/// the handle at 1.8 s on MuJoCo and on both engines and drags the door open, which then coasts
/// until the hook catches it again (after 2.7 s on Bullet, 2.9 s on ODE, 3.2 s on MuJoCo), to
/// about −0.3 rad. Later, with the arm wrapped round the opening door, the open-loop torques
/// lose the handle on MuJoCo (3.4 s) and drive its wrist flex into the limit (3.5 s), which the
/// script refuses.
const HOOK_STEPS: usize = 64;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(
        args.next()
            .ok_or("usage: export_mjcf OUT_DIR [euler|rk4]")?,
    );
    let integrator = match args.next().as_deref() {
        None | Some("rk4") => MjcfIntegrator::Rk4,
        Some("euler") => MjcfIntegrator::Euler,
        Some(other) => return Err(format!("unknown integrator {other:?}: euler or rk4").into()),
    };
    std::fs::create_dir_all(&out)?;

    let task = reacher::task(&ReacherConfig::default())?;
    let cond = &task.conditions[0];
    let sequences = (0..3)
        .map(|seed| {
            let ctrl = smooth_torques(seed, &[0.03; 2], reacher::CONTROL_PERIOD);
            sequence(
                &format!("torques-seed{seed}"),
                "contact-free",
                &cond.initial,
                &ctrl,
            )
        })
        .collect();
    write_case(
        &out,
        "reacher",
        0,
        &cond.model,
        integrator,
        &[vec![0.0, 0.0], vec![0.7, -1.2], vec![-2.0, 2.5]],
        sequences,
    )?;

    let task = pusher::task(&PusherConfig::default())?;
    for (c, cond) in task.conditions.iter().enumerate() {
        let model = &cond.model;
        let (block, _) = pusher::CONDITIONS[c];
        // A positive shoulder angle turns the arm from +x towards −z (docs/tasks.md §2.1).
        let bearing = (-block[1]).atan2(block[0]);
        let free = plan_pd(model, &cond.initial, |t| {
            let phase = |j: usize| (j + 2 * c) as f64;
            let wiggle = |j: usize, a: f64| a * (0.9 * (j as f64 + 1.0) * t + phase(j)).sin();
            [
                wiggle(0, 0.06),
                wiggle(1, 0.06),
                wiggle(2, 0.06),
                wiggle(3, 0.3),
            ]
        });
        let target = bearing + 0.3 * bearing.signum();
        let push = plan_pd(model, &cond.initial, |t| {
            [target * min_jerk((t / 3.5).min(1.0)), 0.0, 0.0, 0.0]
        });
        write_case(
            &out,
            "pusher",
            c,
            model,
            integrator,
            &[
                vec![0.0; 6],
                vec![0.4, -0.8, 1.1, 0.5, 0.1, -0.2],
                vec![-1.5, 2.0, -0.6, -2.8, 0.0, 0.0],
            ],
            vec![
                sequence("free", "contact-free", &cond.initial, &free),
                sequence("push", "contact", &cond.initial, &push),
            ],
        )?;
    }
    let task = door::task(&DoorConfig::default())?;
    let cond = &task.conditions[0];
    let m0 = cond.model.mass_matrix(&cond.initial.q)?;
    // ≈ 1.5 rad/s² per joint and sine: excursions of 0.13 to 0.52 rad; the wrist roll (±0.04
    // rad, damping 10) gets a fixed 0.3 N·m, 8 mrad.
    let amplitudes: Vec<f64> = (0..6)
        .map(|j| if j == 5 { 0.3 } else { 1.5 * m0[(j, j)] })
        .collect();
    let free = smooth_torques(7, &amplitudes, door::CONTROL_PERIOD);
    let hook = scripted_opening_on_ode(cond.model.clone(), &cond.initial)?;
    write_case(
        &out,
        "door",
        0,
        &cond.model,
        integrator,
        &[
            cond.initial.q.clone(),
            vec![-0.6, 0.3, -1.0, -1.2, -0.8, 0.02, -0.3],
            vec![0.8, 1.0, -2.5, -0.3, -1.5, -0.03, -1.2],
        ],
        vec![
            sequence("free", "contact-free", &cond.initial, &free),
            sequence("hook", "contact", &cond.initial, &hook),
        ],
    )?;
    // Mass matrices only: physics' conformance scenes, for rotated bodies and joints, welded
    // bodies, non-diagonal inertia and slides on rotating parents.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for scene in [
        conformance::planar_arm([1.0, 0.04], [0.5, 0.5]),
        conformance::chain_3d(),
        conformance::hinge_slide(),
        conformance::sweeper(),
    ] {
        let model = Model::new(scene)?;
        let mut configurations = vec![vec![0.0; model.nq()]];
        for _ in 0..2 {
            configurations.push(
                (0..model.nq())
                    .map(|_| rng.random_range(-0.2..0.2))
                    .collect(),
            );
        }
        let name = format!("conformance_{}", model.scene().name);
        write_case(
            &out,
            &name,
            0,
            &model,
            integrator,
            &configurations,
            Vec::new(),
        )?;
    }
    eprintln!(
        "wrote the reacher, 4 pusher conditions, the door and 4 conformance scenes to {}",
        out.display()
    );
    Ok(())
}

/// One case file: `OUT/<task>-<condition>.json` (and the MJCF beside it).
fn write_case(
    out: &std::path::Path,
    task: &str,
    condition: usize,
    model: &Model,
    integrator: MjcfIntegrator,
    configurations: &[Vec<f64>],
    sequences: Vec<Value>,
) -> Result<(), Box<dyn std::error::Error>> {
    let scene = model.scene();
    let mjcf = to_mjcf(scene, integrator)?;
    let mass: Vec<Value> = configurations
        .iter()
        .map(|q| {
            let m = model.mass_matrix(q)?;
            let rows: Vec<Vec<f64>> = (0..m.nrows())
                .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
                .collect();
            Ok(json!({ "q": q, "M": rows }))
        })
        .collect::<physics::Result<_>>()?;
    let joints: Vec<&str> = model.joints().map(|(_, j)| j.name.as_str()).collect();
    let stem = format!("{task}-{condition}");
    let case = json!({
        "task": task,
        "condition": condition,
        "integrator": integrator.mjcf_name(),
        "timestep": scene.timestep,
        "substeps": scene.substeps,
        "joints": joints,
        "block_body": scene.body_index("block").map(|b| scene.bodies[b].name.clone()),
        "hinge_joint": joints.iter().find(|&&n| n == "door_hinge"),
        "mjcf": mjcf,
        "mass_matrices": mass,
        "sequences": sequences,
    });
    std::fs::write(out.join(format!("{stem}.xml")), &mjcf)?;
    std::fs::write(
        out.join(format!("{stem}.json")),
        serde_json::to_string_pretty(&case)?,
    )?;
    Ok(())
}

fn sequence(name: &str, kind: &str, initial: &JointState, ctrl: &[Vec<f64>]) -> Value {
    json!({ "name": name, "kind": kind, "q0": initial.q, "qd0": initial.qd, "ctrl": ctrl })
}

/// `STEPS` controls of smooth torques, one per entry of `amplitudes`, at control period `dt`:
/// per actuator a sum of three sines with seeded amplitudes (up to its entry each),
/// frequencies (0.5–2 Hz) and phases.
fn smooth_torques(seed: u64, amplitudes: &[f64], dt: f64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let waves: Vec<Vec<(f64, f64, f64)>> = amplitudes
        .iter()
        .map(|&amplitude| {
            (0..3)
                .map(|_| {
                    (
                        rng.random_range(0.3..1.0) * amplitude,
                        2.0 * PI * rng.random_range(0.5..2.0),
                        rng.random_range(0.0..2.0 * PI),
                    )
                })
                .collect()
        })
        .collect();
    (0..STEPS)
        .map(|t| {
            let t = t as f64 * dt;
            waves
                .iter()
                .map(|w| w.iter().map(|(a, f, p)| a * (f * t + p).sin()).sum())
                .collect()
        })
        .collect()
}

/// [`HOOK_STEPS`] controls of the door's scripted hook-and-pull, closed loop on ODE: each control
/// clamped to the actuators' range and rounded to 10 significant digits before it is applied,
/// so that replaying the stored sequence repeats the run exactly.
fn scripted_opening_on_ode(
    model: std::sync::Arc<Model>,
    initial: &JointState,
) -> Result<Vec<Vec<f64>>, Box<dyn std::error::Error>> {
    let mut world = OdeEngine::default().build(model.scene())?;
    // The IK keeps the joint targets 0.1 rad inside their ranges: the PD's overshoot then
    // stays clear of the limits, where MuJoCo's soft ones and our engines' hard ones differ.
    let mut script = ScriptedOpening::new(model.clone(), initial)?.with_joint_margin(0.1)?;
    world.reset(initial)?;
    let mut raw = vec![0.0; model.nu()];
    let mut ctrl = Vec::with_capacity(HOOK_STEPS);
    let mut min_hinge = initial.q[door::HINGE];
    for t in 0..HOOK_STEPS {
        let s = world.joint_state().clone();
        script.control(t, &s.q, &s.qd, &mut raw)?;
        let u: Vec<f64> = model
            .applied_controls(&raw)?
            .iter()
            .map(|v| format!("{v:.9e}").parse::<f64>())
            .collect::<Result<_, _>>()?;
        world.step(&u)?;
        min_hinge = min_hinge.min(world.joint_state().q[door::HINGE]);
        ctrl.push(u);
    }
    eprintln!("door hook: the scripted opening on ODE reaches a hinge angle of {min_hinge:.3} rad");
    Ok(ctrl)
}

/// The minimum-jerk profile `10s³ − 15s⁴ + 6s⁵` on `s ∈ [0, 1]`.
fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// `STEPS` controls of PD control on the four arm joints, decoupled by the arm's block of the
/// mass matrix, `u = M(q) (ω² (q_d − q) − 2ω q̇)` with ω = 4 rad/s (critically damped; stable
/// with the control held over 0.05 s), clamped to the actuators' range, tracking
/// `reference(t)` on the contact-free joint-space model.
fn plan_pd(
    model: &Model,
    initial: &JointState,
    reference: impl Fn(f64) -> [f64; 4],
) -> Vec<Vec<f64>> {
    let omega = 4.0;
    let scene = model.scene();
    let dt = scene.control_period();
    let substeps = 5;
    let h = dt / substeps as f64;
    let mut s = initial.clone();
    let mut tau = vec![0.0; model.nq()];
    (0..STEPS)
        .map(|t| {
            let qd = reference(t as f64 * dt);
            let m = model.mass_matrix(&s.q).expect("finite q"); // ok: the plan stays finite
            let acc: Vec<f64> = (0..4)
                .map(|j| omega * omega * (qd[j] - s.q[j]) - 2.0 * omega * s.qd[j])
                .collect();
            let raw: Vec<f64> = (0..4)
                .map(|i| (0..4).map(|j| m[(i, j)] * acc[j]).sum())
                .collect();
            let ctrl = model.applied_controls(&raw).expect("four finite controls"); // ok: the pusher has 4 actuators and the plan stays finite
            model.joint_forces(&ctrl, &mut tau).expect("as above"); // ok: as above
            for _ in 0..substeps {
                joint_space_step(model, &mut s, &tau, h);
            }
            ctrl
        })
        .collect()
}

/// Semi-implicit Euler with implicit damping in joint space, contact-free and gravity-free:
/// `(M + A + hC) q̇⁺ = (M + A) q̇ + h (τ − b)`, `q⁺ = q + h q̇⁺`, the bias
/// `b_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k` by central differences of the mass matrix.
fn joint_space_step(model: &Model, s: &mut JointState, tau: &[f64], h: f64) {
    let n = model.nq();
    let mass = |q: &[f64]| model.mass_matrix(q).expect("finite q"); // ok: the plan stays finite
    let m = mass(&s.q);
    let eps = 1e-6;
    let dm: Vec<DMatrix<f64>> = (0..n)
        .map(|k| {
            let (mut qp, mut qm) = (s.q.clone(), s.q.clone());
            qp[k] += eps;
            qm[k] -= eps;
            (mass(&qp) - mass(&qm)) / (2.0 * eps)
        })
        .collect();
    let mut rhs = DVector::zeros(n);
    for i in 0..n {
        let mut b = 0.0;
        for j in 0..n {
            for k in 0..n {
                b += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * s.qd[j] * s.qd[k];
            }
        }
        rhs[i] = (0..n).map(|j| m[(i, j)] * s.qd[j]).sum::<f64>() + h * (tau[i] - b);
    }
    let mut lhs = m;
    for (j, (_, joint)) in model.joints().enumerate() {
        lhs[(j, j)] += h * joint.damping;
    }
    let qd = lhs
        .lu()
        .solve(&rhs)
        .expect("M + A + hC is positive definite"); // ok: a mass matrix plus a non-negative diagonal
    for i in 0..n {
        s.qd[i] = qd[i];
        s.q[i] += h * qd[i];
    }
}
