//! The backends held to MuJoCo (issue 16, "MuJoCo as the yardstick"; docs/engines.md §3.7).
//!
//! `make mujoco-reference` (`scripts/mujoco_reference.py`) replays fixed control sequences
//! through MuJoCo on the MJCF that [`physics::mjcf::to_mjcf`] writes for each task's scene and
//! stores the trajectories in `tests/data/mujoco/` with the MuJoCo version, integrator and the
//! SHA-256 of the MJCF text. The tests here need neither MuJoCo nor the network:
//!
//! * the MJCF of every task scene still hashes to what MuJoCo simulated (a changed scene
//!   fails until the data are regenerated);
//! * **contact-free** sequences (the reacher's and the door's seeded torques, the pusher's small
//!   motions): every joint within `2 % of its excursion + 0.002` (rad or m) of MuJoCo's over the first
//!   second and within `5 % + 0.005` over the whole sequence (the largest error over the
//!   window, against the largest excursion from the start over the window);
//! * **contact outcomes** (the pusher's strike per condition): the block's final planar
//!   displacement within 30 % of MuJoCo's in length and 20° in direction, and the first control
//!   step that moves the block within 0.1 s of MuJoCo's;
//! * **the door's hook** (condition 0, issue 17): the scripted hook-and-pull
//!   ([`tasks::door::opening::ScriptedOpening`], its IK targets 0.1 rad inside the joint
//!   ranges) recorded closed loop on ODE and replayed open loop by MuJoCo and both engines for
//!   3.2 s (the pull catches the handle at step 36 on all three and drags the door open; later
//!   the open-loop torques lose it on MuJoCo and push the wrist flex into its limit): the
//!   minimum hinge angle over the sequence within 30 % of MuJoCo's, and below −0.2 rad on both
//!   sides so that the door was opened.
//!
//! Each figure is printed (`--nocapture`) per engine, task, condition and sequence, as the share
//! of its tolerance used; `step_sizes_against_mujoco` prints the worst shares at h = 0.002,
//! 0.005 and 0.01 and the largest of these steps within every tolerance, per task (the door's
//! contact-free joints leave their tolerance at h = 0.01). A backend joins with
//! one line, `yardstick!(bullet, physics_bullet::BulletEngine::default());` (and the crate as a
//! dev-dependency).
//!
//! The stored reference is MuJoCo's RK4 at the scenes' own h = 0.002 (a converged solution of
//! the same model); `make mujoco-reference MUJOCO_INTEGRATOR=euler` writes MuJoCo's Euler
//! instead, the method of our engines (against it ODE agrees to about 1e-7 rad contact-free).

use std::path::{Path, PathBuf};

use physics::mjcf::{to_mjcf, MjcfIntegrator};
use physics::{Engine, Scene};
use sha2::{Digest, Sha256};
use tasks::door::{self, DoorConfig};
use tasks::pusher::{self, PusherConfig};
use tasks::reacher::{self, ReacherConfig};
use tasks::yardstick::{
    self, block_outcome, joint_minimum, worst_joint, MujocoReference, ReferenceSequence, Replay,
    DIRECTION_DEG, DISPLACEMENT, FIRST_CONTACT_S, FREE_AT_1S, FREE_AT_END, HINGE_MINIMUM,
    OPENED_BEYOND,
};

macro_rules! yardstick {
    ($name:ident, $engine:expr) => {
        mod $name {
            #[test]
            fn reacher_contact_free_joints_follow_mujoco() {
                super::contact_free(&$engine, "reacher");
            }

            #[test]
            fn pusher_contact_free_joints_follow_mujoco() {
                super::contact_free(&$engine, "pusher");
            }

            #[test]
            fn pusher_contact_outcomes_follow_mujoco() {
                super::contact_outcomes(&$engine);
            }

            #[test]
            fn door_contact_free_joints_follow_mujoco() {
                super::contact_free(&$engine, "door");
            }

            #[test]
            fn door_hook_opens_the_door_as_far_as_on_mujoco() {
                super::door_opening(&$engine);
            }

            #[test]
            fn step_sizes_against_mujoco() {
                super::step_sizes(&$engine);
            }
        }
    };
}

yardstick!(ode, physics_ode::OdeEngine::default());
yardstick!(bullet, physics_bullet::BulletEngine::default());

/// One reference file of `tests/data/mujoco/` with its file name and integrator.
struct Reference {
    file: String,
    integrator: MjcfIntegrator,
    data: MujocoReference,
}

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mujoco")
}

fn references(task: &str) -> Vec<Reference> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(data_dir())
        .expect("tests/data/mujoco exists (make mujoco-reference)")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    let refs: Vec<Reference> = paths
        .iter()
        .map(|p| {
            let file = p.file_name().unwrap().to_string_lossy().into_owned();
            let data = MujocoReference::read(p).unwrap_or_else(|e| panic!("{e}"));
            let integrator = match data.integrator.as_str() {
                "RK4" => MjcfIntegrator::Rk4,
                "Euler" => MjcfIntegrator::Euler,
                other => panic!("{file}: integrator {other}"),
            };
            Reference {
                file,
                integrator,
                data,
            }
        })
        .filter(|r| r.data.task == task)
        .collect();
    assert!(!refs.is_empty(), "no MuJoCo reference for the {task}");
    refs
}

/// The scene the task runs for a reference's condition.
fn task_scene(task: &str, condition: usize) -> Scene {
    let task = match task {
        "reacher" => reacher::task(&ReacherConfig::default()).unwrap(),
        "pusher" => pusher::task(&PusherConfig::default()).unwrap(),
        "door" => door::task(&DoorConfig::default()).unwrap(),
        other => panic!("unknown task {other}"),
    };
    task.conditions[condition].model.scene().clone()
}

/// The scene with physics step `h` (the control period kept).
fn with_step(scene: &Scene, h: f64) -> Scene {
    let dt = scene.control_period();
    let mut s = scene.clone();
    s.substeps = (dt / h).round() as usize;
    s.timestep = dt / s.substeps as f64;
    s
}

fn replay<E: Engine>(engine: &E, scene: &Scene, seq: &ReferenceSequence) -> Replay {
    let mut world = engine.build(scene).unwrap();
    yardstick::replay(&mut world, &seq.initial(), &seq.ctrl)
        .unwrap_or_else(|f| panic!("{}: control step {}: {}", seq.name, f.t, f.error))
}

/// The contact-free figures of one sequence: the share of the tolerance used at 1 s and at
/// the end, and a line describing them.
fn free_figures(mj: &ReferenceSequence, ours: &Replay, dt: f64) -> (f64, f64, String) {
    let n1 = ((1.0 / dt).round() as usize).min(mj.ctrl.len());
    let end = mj.ctrl.len();
    let (j1, e1, b1) = worst_joint(&mj.q, &ours.q, n1, FREE_AT_1S);
    let (je, ee, be) = worst_joint(&mj.q, &ours.q, end, FREE_AT_END);
    let line = format!(
        "1 s: joint {j1} off by {e1:.2e} of {b1:.2e} ({:.1} %); end ({:.1} s): joint {je} off by \
         {ee:.2e} of {be:.2e} ({:.1} %)",
        100.0 * e1 / b1,
        end as f64 * dt,
        100.0 * ee / be
    );
    (e1 / b1, ee / be, line)
}

fn contact_free<E: Engine>(engine: &E, task: &str) {
    for r in references(task) {
        let scene = task_scene(&r.data.task, r.data.condition);
        for seq in r.data.sequences.iter().filter(|s| !s.is_contact()) {
            let ours = replay(engine, &scene, seq);
            let (at_1s, at_end, line) = free_figures(seq, &ours, scene.control_period());
            eprintln!(
                "{} {}-{} {} vs MuJoCo {} {:?}: {line}",
                engine.name(),
                r.data.task,
                r.data.condition,
                seq.name,
                r.data.mujoco_version,
                r.integrator
            );
            assert!(
                at_1s <= 1.0 && at_end <= 1.0,
                "{} {}: {} beyond the contact-free tolerance: {line}",
                engine.name(),
                r.file,
                seq.name
            );
        }
    }
}

/// The contact figures of one sequence: `(displacement error, direction error in degrees,
/// first-contact difference in s, line)`.
fn contact_figures(seq: &ReferenceSequence, ours: &Replay, dt: f64) -> (f64, f64, f64, String) {
    let mj_block = seq.block().expect("the pusher's reference has the block");
    let (mj_first, mj_d) = block_outcome(&mj_block);
    assert_eq!(
        mj_first, seq.first_block_motion_step,
        "{}: the stored first motion step",
        seq.name
    );
    let (first, d) = block_outcome(ours.block.as_ref().unwrap());
    let mj_first = mj_first.expect("MuJoCo's block moves");
    let Some(first) = first else {
        return (1.0, 180.0, f64::INFINITY, "the block never moved".into());
    };
    let displacement = (d.norm() - mj_d.norm()).abs() / mj_d.norm();
    let direction = d.angle(&mj_d).to_degrees();
    let timing = (first as f64 - mj_first as f64).abs() * dt;
    let line = format!(
        "block moved {:.4} m vs {:.4} m ({:+.1} %), direction off by {direction:.2}°, first \
         contact (first block motion) at step {first} vs {mj_first} ({timing:.2} s; MuJoCo's \
         first contact at step {})",
        d.norm(),
        mj_d.norm(),
        100.0 * (d.norm() - mj_d.norm()) / mj_d.norm(),
        seq.first_contact_step
            .map_or("none".into(), |t| t.to_string())
    );
    (displacement, direction, timing, line)
}

fn contact_outcomes<E: Engine>(engine: &E) {
    for r in references("pusher") {
        let scene = task_scene(&r.data.task, r.data.condition);
        for seq in r.data.sequences.iter().filter(|s| s.is_contact()) {
            let ours = replay(engine, &scene, seq);
            let (displacement, direction, timing, line) =
                contact_figures(seq, &ours, scene.control_period());
            eprintln!(
                "{} {}-{} {} vs MuJoCo {} {:?}: {line}",
                engine.name(),
                r.data.task,
                r.data.condition,
                seq.name,
                r.data.mujoco_version,
                r.integrator
            );
            assert!(
                displacement <= DISPLACEMENT
                    && direction <= DIRECTION_DEG
                    && timing <= FIRST_CONTACT_S + 1e-9,
                "{} {}: {} beyond the contact tolerances (30 %, 20°, 0.1 s): {line}",
                engine.name(),
                r.file,
                seq.name
            );
        }
    }
}

/// The door's figures of a contact sequence: `(share of the hinge tolerance used, MuJoCo's
/// minimum, ours, line)`, the share `|θ_min − θ̂_min| / (HINGE_MINIMUM · |θ̂_min|)`.
fn hinge_figures(seq: &ReferenceSequence, ours: &Replay) -> (f64, f64, f64, String) {
    let (mj_t, mj_min) = joint_minimum(&seq.q, door::HINGE).expect("the door's reference");
    let (t, min) = joint_minimum(&ours.q, door::HINGE).expect("the door's replay");
    let share = (min - mj_min).abs() / (HINGE_MINIMUM * mj_min.abs());
    let step = |t: Option<usize>| t.map_or("the start".into(), |t| format!("step {t}"));
    let line = format!(
        "minimum hinge angle {min:.4} rad (after {}) vs MuJoCo's {mj_min:.4} (after {}): {:+.1} %, \
         {:.1} % of the tolerance; first contact at step {} vs MuJoCo's {}",
        step(t),
        step(mj_t),
        100.0 * (min - mj_min) / mj_min.abs(),
        100.0 * share,
        ours.contacts
            .iter()
            .position(|&c| c > 0)
            .map_or("none".into(), |t| t.saturating_sub(1).to_string()),
        seq.first_contact_step
            .map_or("none".into(), |t| t.to_string())
    );
    (share, mj_min, min, line)
}

/// The door's hook-and-pull: the minimum hinge angle within [`HINGE_MINIMUM`] of MuJoCo's, both
/// beyond [`OPENED_BEYOND`].
fn door_opening<E: Engine>(engine: &E) {
    let mut checked = 0;
    for r in references("door") {
        let scene = task_scene(&r.data.task, r.data.condition);
        for seq in r.data.sequences.iter().filter(|s| s.is_contact()) {
            let ours = replay(engine, &scene, seq);
            let (share, mj_min, min, line) = hinge_figures(seq, &ours);
            eprintln!(
                "{} {}-{} {} vs MuJoCo {} {:?}: {line}",
                engine.name(),
                r.data.task,
                r.data.condition,
                seq.name,
                r.data.mujoco_version,
                r.integrator
            );
            assert!(
                mj_min < OPENED_BEYOND && min < OPENED_BEYOND,
                "{} {}: {}: the door must open beyond {OPENED_BEYOND} rad on both: {line}",
                engine.name(),
                r.file,
                seq.name
            );
            assert!(
                share <= 1.0,
                "{} {}: {} beyond the hinge tolerance (30 %): {line}",
                engine.name(),
                r.file,
                seq.name
            );
            checked += 1;
        }
    }
    assert!(checked > 0, "no door contact sequence");
}

/// The measurement of the step-size question: every sequence replayed at h = 0.002,
/// 0.005 and 0.01 (the control period kept), the worst share of each tolerance printed per
/// task, and the largest h within all of them. Nothing is asserted beyond the replays running:
/// the tests above hold the scenes' own step.
fn step_sizes<E: Engine>(engine: &E) {
    for task in ["reacher", "pusher", "door"] {
        let refs = references(task);
        let mut largest = None;
        for h in [0.002, 0.005, 0.01] {
            let (mut free, mut disp, mut dir, mut first) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut hinge = 0.0f64;
            for r in &refs {
                let scene = with_step(&task_scene(&r.data.task, r.data.condition), h);
                let dt = scene.control_period();
                for seq in &r.data.sequences {
                    let ours = replay(engine, &scene, seq);
                    if seq.is_contact() && task == "door" {
                        let (share, mj_min, min, _) = hinge_figures(seq, &ours);
                        let opened = mj_min < OPENED_BEYOND && min < OPENED_BEYOND;
                        hinge = hinge.max(if opened { share } else { f64::INFINITY });
                    } else if seq.is_contact() {
                        let (a, b, c, _) = contact_figures(seq, &ours, dt);
                        disp = disp.max(a);
                        dir = dir.max(b);
                        first = first.max(c);
                    } else {
                        let (a, b, _) = free_figures(seq, &ours, dt);
                        free = free.max(a.max(b));
                    }
                }
            }
            let within = free <= 1.0
                && hinge <= 1.0
                && disp <= DISPLACEMENT
                && dir <= DIRECTION_DEG
                && first <= FIRST_CONTACT_S + 1e-9;
            if within {
                largest = Some(h);
            }
            let contact = match task {
                "pusher" => format!(
                    "; contacts: displacement {:.1} %, direction {dir:.2}°, first contact {first:.2} s",
                    100.0 * disp
                ),
                "door" => format!(
                    "; hook: minimum hinge angle {:.1} % of the tolerance",
                    100.0 * hinge
                ),
                _ => String::new(),
            };
            eprintln!(
                "{} {task} at h = {h}: contact-free {:.1} % of the tolerance{contact}{}",
                engine.name(),
                100.0 * free,
                if within { "" } else { " — beyond" }
            );
        }
        eprintln!(
            "{} {task}: largest step within the tolerances: {largest:?}",
            engine.name()
        );
    }
}

#[test]
fn the_mujoco_data_were_made_from_the_task_scenes_as_they_are() {
    let mut checked = 0;
    for task in ["reacher", "pusher", "door"] {
        for r in references(task) {
            let scene = task_scene(&r.data.task, r.data.condition);
            let mjcf = to_mjcf(&scene, r.integrator).unwrap();
            assert_eq!(
                sha256_hex(mjcf.as_bytes()),
                r.data.mjcf_sha256,
                "{}: the {} scene of condition {} no longer writes the MJCF MuJoCo simulated: \
                 regenerate the data with `make mujoco-reference`",
                r.file,
                r.data.task,
                r.data.condition
            );
            for seq in &r.data.sequences {
                assert_eq!(seq.q.len(), seq.ctrl.len() + 1, "{} {}", r.file, seq.name);
                assert_eq!(
                    seq.q0.len(),
                    scene.bodies.iter().filter(|b| b.joint.is_some()).count()
                );
            }
            eprintln!(
                "{}: MuJoCo {} {:?}, h = {}, {} sequences, MJCF hash matches",
                r.file,
                r.data.mujoco_version,
                r.integrator,
                scene.timestep,
                r.data.sequences.len()
            );
            checked += 1;
        }
    }
    assert_eq!(
        checked, 6,
        "the reacher, four pusher conditions and the door"
    );
}

/// SHA-256 of `data`, lower-case hex: the scripts' `hashlib.sha256`.
fn sha256_hex(data: &[u8]) -> String {
    Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[test]
fn sha256_matches_the_standard_test_vectors() {
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
    assert_eq!(
        sha256_hex(b""),
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    );
    // Two blocks of padding.
    assert_eq!(
        sha256_hex(b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
    );
}
