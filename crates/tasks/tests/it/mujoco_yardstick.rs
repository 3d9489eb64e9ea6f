//! The backends held to MuJoCo (issue 16, "MuJoCo as the yardstick"; docs/engines.md §3.7).
//!
//! `make mujoco-reference` (`scripts/mujoco_reference.py`) replays fixed control sequences
//! through MuJoCo on the MJCF that [`physics::mjcf::to_mjcf`] writes for each task's scene and
//! stores the trajectories in `tests/data/mujoco/` with the MuJoCo version, integrator and the
//! SHA-256 of the MJCF text. The tests here need neither MuJoCo nor the network:
//!
//! * the MJCF of every task scene still hashes to what MuJoCo simulated (a changed scene
//!   fails until the data are regenerated);
//! * **contact-free** sequences (the reacher's seeded torques, the pusher's small motions):
//!   every joint within `2 % of its excursion + 0.002` (rad or m) of MuJoCo's over the first
//!   second and within `5 % + 0.005` over the whole sequence (the largest error over the
//!   window, against the largest excursion from the start over the window);
//! * **contact outcomes** (the pusher's strike per condition): the block's final planar
//!   displacement within 30 % of MuJoCo's in length and 20° in direction, and the first control
//!   step that moves the block within 0.1 s of MuJoCo's.
//!
//! Each figure is printed (`--nocapture`) per engine, task, condition and sequence, as the share
//! of its tolerance used; `step_sizes_against_mujoco` prints the worst shares at h = 0.002,
//! 0.005 and 0.01 and the largest of these steps within every tolerance. A backend joins with
//! one line, `yardstick!(bullet, physics_bullet::BulletEngine::default());` (and the crate as a
//! dev-dependency).
//!
//! The stored reference is MuJoCo's RK4 at the scenes' own h = 0.002 (a converged solution of
//! the same model); `make mujoco-reference MUJOCO_INTEGRATOR=euler` writes MuJoCo's Euler
//! instead, the method of our engines (against it ODE agrees to about 1e-7 rad contact-free).

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use physics::mjcf::{to_mjcf, MjcfIntegrator};
use physics::{Engine, JointState, Scene, World};
use serde_json::Value;
use tasks::pusher::{self, PusherConfig};
use tasks::reacher::{self, ReacherConfig};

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
            fn step_sizes_against_mujoco() {
                super::step_sizes(&$engine);
            }
        }
    };
}

yardstick!(ode, physics_ode::OdeEngine::default());
yardstick!(bullet, physics_bullet::BulletEngine::default());

/// Contact-free tolerance at 1 s and at the end: `(relative to the excursion, absolute)`.
const FREE_AT_1S: (f64, f64) = (0.02, 0.002);
const FREE_AT_END: (f64, f64) = (0.05, 0.005);
/// Contact outcomes: relative displacement, direction (degrees), first contact (s).
const DISPLACEMENT: f64 = 0.30;
const DIRECTION_DEG: f64 = 20.0;
const FIRST_CONTACT_S: f64 = 0.1;
/// A block displaced by more than this (m) has been touched.
const BLOCK_MOVED: f64 = 1e-9;

/// One reference file of `tests/data/mujoco/`.
struct Reference {
    file: String,
    task: String,
    condition: usize,
    mujoco_version: String,
    integrator: MjcfIntegrator,
    mjcf_sha256: String,
    sequences: Vec<Sequence>,
}

/// One replayed control sequence with MuJoCo's states after every control step (`T + 1`).
struct Sequence {
    name: String,
    contact: bool,
    initial: JointState,
    ctrl: Vec<Vec<f64>>,
    q: Vec<Vec<f64>>,
    block: Option<Vec<Point3<f64>>>,
    first_block_motion: Option<usize>,
    /// MuJoCo's first control step with a contact (within the margin, possibly before any force).
    first_contact: Option<usize>,
}

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mujoco")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("an array").iter().map(floats).collect()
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
        .map(|p| read_reference(p))
        .filter(|r| r.task == task)
        .collect();
    assert!(!refs.is_empty(), "no MuJoCo reference for the {task}");
    refs
}

fn read_reference(path: &Path) -> Reference {
    let file = path.file_name().unwrap().to_string_lossy().into_owned();
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{file}: {e}"));
    let text = |k: &str| {
        v[k].as_str()
            .unwrap_or_else(|| panic!("{file}: {k}"))
            .to_owned()
    };
    let integrator = match text("integrator").as_str() {
        "RK4" => MjcfIntegrator::Rk4,
        "Euler" => MjcfIntegrator::Euler,
        other => panic!("{file}: integrator {other}"),
    };
    let sequences = v["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| Sequence {
            name: s["name"].as_str().unwrap().to_owned(),
            contact: s["kind"] == "contact",
            initial: JointState {
                q: floats(&s["q0"]),
                qd: floats(&s["qd0"]),
            },
            ctrl: rows(&s["ctrl"]),
            q: rows(&s["q"]),
            block: s.get("block_pos").map(|b| {
                rows(b)
                    .iter()
                    .map(|p| Point3::new(p[0], p[1], p[2]))
                    .collect()
            }),
            first_block_motion: s
                .get("first_block_motion_step")
                .and_then(Value::as_u64)
                .map(|t| t as usize),
            first_contact: s["first_contact_step"].as_u64().map(|t| t as usize),
        })
        .collect();
    Reference {
        task: text("task"),
        condition: v["condition"].as_u64().unwrap() as usize,
        mujoco_version: text("mujoco_version"),
        integrator,
        mjcf_sha256: text("mjcf_sha256"),
        sequences,
        file,
    }
}

/// The scene the task runs for a reference's condition.
fn task_scene(task: &str, condition: usize) -> Scene {
    let task = match task {
        "reacher" => reacher::task(&ReacherConfig::default()).unwrap(),
        "pusher" => pusher::task(&PusherConfig::default()).unwrap(),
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

/// An engine's replay of a sequence: joint positions after every control step (`T + 1`) and
/// the block's world position, if the scene has a block.
struct Replay {
    q: Vec<Vec<f64>>,
    block: Option<Vec<Point3<f64>>>,
}

fn replay<E: Engine>(engine: &E, scene: &Scene, seq: &Sequence) -> Replay {
    let mut world = engine.build(scene).unwrap();
    world.reset(&seq.initial).unwrap();
    let block = scene.body_index("block");
    let mut out = Replay {
        q: Vec::with_capacity(seq.ctrl.len() + 1),
        block: block.map(|_| Vec::new()),
    };
    let record = |w: &E::World, out: &mut Replay| {
        out.q.push(w.joint_state().q.clone());
        if let (Some(b), Some(pos)) = (block, out.block.as_mut()) {
            pos.push(Point3::from(w.body_pose(b).translation.vector));
        }
    };
    record(&world, &mut out);
    for (t, u) in seq.ctrl.iter().enumerate() {
        world
            .step(u)
            .unwrap_or_else(|e| panic!("{}: control step {t}: {e}", seq.name));
        record(&world, &mut out);
    }
    out
}

/// The worst joint over the first `n + 1` states: `(joint, error, bound)` with the largest
/// `error / bound`, `bound = rel · excursion + abs`.
fn worst_joint(mj: &[Vec<f64>], ours: &[Vec<f64>], n: usize, tol: (f64, f64)) -> (usize, f64, f64) {
    let nq = mj[0].len();
    (0..nq)
        .map(|j| {
            let excursion = (0..=n)
                .map(|t| (mj[t][j] - mj[0][j]).abs())
                .fold(0.0, f64::max);
            let error = (0..=n)
                .map(|t| (ours[t][j] - mj[t][j]).abs())
                .fold(0.0, f64::max);
            (j, error, tol.0 * excursion + tol.1)
        })
        .max_by(|a, b| (a.1 / a.2).total_cmp(&(b.1 / b.2)))
        .unwrap()
}

/// The contact-free figures of one sequence: the share of the tolerance used at 1 s and at
/// the end, and a line describing them.
fn free_figures(mj: &Sequence, ours: &Replay, dt: f64) -> (f64, f64, String) {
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

/// The first index after which the block has moved, and its final planar displacement.
fn block_outcome(block: &[Point3<f64>]) -> (Option<usize>, Vector3<f64>) {
    let moved = block
        .iter()
        .position(|p| (p - block[0]).amax() > BLOCK_MOVED)
        .map(|t| t - 1);
    let d = block[block.len() - 1] - block[0];
    (moved, Vector3::new(d.x, 0.0, d.z))
}

fn contact_free<E: Engine>(engine: &E, task: &str) {
    for r in references(task) {
        let scene = task_scene(&r.task, r.condition);
        for seq in r.sequences.iter().filter(|s| !s.contact) {
            let ours = replay(engine, &scene, seq);
            let (at_1s, at_end, line) = free_figures(seq, &ours, scene.control_period());
            eprintln!(
                "{} {}-{} {} vs MuJoCo {} {:?}: {line}",
                engine.name(),
                r.task,
                r.condition,
                seq.name,
                r.mujoco_version,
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
fn contact_figures(seq: &Sequence, ours: &Replay, dt: f64) -> (f64, f64, f64, String) {
    let mj_block = seq
        .block
        .as_ref()
        .expect("the pusher's reference has the block");
    let (mj_first, mj_d) = block_outcome(mj_block);
    assert_eq!(
        mj_first, seq.first_block_motion,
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
        seq.first_contact.map_or("none".into(), |t| t.to_string())
    );
    (displacement, direction, timing, line)
}

fn contact_outcomes<E: Engine>(engine: &E) {
    for r in references("pusher") {
        let scene = task_scene(&r.task, r.condition);
        for seq in r.sequences.iter().filter(|s| s.contact) {
            let ours = replay(engine, &scene, seq);
            let (displacement, direction, timing, line) =
                contact_figures(seq, &ours, scene.control_period());
            eprintln!(
                "{} {}-{} {} vs MuJoCo {} {:?}: {line}",
                engine.name(),
                r.task,
                r.condition,
                seq.name,
                r.mujoco_version,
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

/// The measurement of the step-size question: every sequence replayed at h = 0.002,
/// 0.005 and 0.01 (the control period kept), the worst share of each tolerance printed per
/// task, and the largest h within all of them. Nothing is asserted beyond the replays running:
/// the tests above hold the scenes' own step.
fn step_sizes<E: Engine>(engine: &E) {
    for task in ["reacher", "pusher"] {
        let refs = references(task);
        let mut largest = None;
        for h in [0.002, 0.005, 0.01] {
            let (mut free, mut disp, mut dir, mut first) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for r in &refs {
                let scene = with_step(&task_scene(&r.task, r.condition), h);
                let dt = scene.control_period();
                for seq in &r.sequences {
                    let ours = replay(engine, &scene, seq);
                    if seq.contact {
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
                && disp <= DISPLACEMENT
                && dir <= DIRECTION_DEG
                && first <= FIRST_CONTACT_S + 1e-9;
            if within {
                largest = Some(h);
            }
            let contact = if task == "pusher" {
                format!(
                    "; contacts: displacement {:.1} %, direction {dir:.2}°, first contact {first:.2} s",
                    100.0 * disp
                )
            } else {
                String::new()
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
    for task in ["reacher", "pusher"] {
        for r in references(task) {
            let scene = task_scene(&r.task, r.condition);
            let mjcf = to_mjcf(&scene, r.integrator).unwrap();
            assert_eq!(
                sha256_hex(mjcf.as_bytes()),
                r.mjcf_sha256,
                "{}: the {} scene of condition {} no longer writes the MJCF MuJoCo simulated: \
                 regenerate the data with `make mujoco-reference`",
                r.file,
                r.task,
                r.condition
            );
            for seq in &r.sequences {
                assert_eq!(seq.q.len(), seq.ctrl.len() + 1, "{} {}", r.file, seq.name);
                assert_eq!(
                    seq.initial.q.len(),
                    scene.bodies.iter().filter(|b| b.joint.is_some()).count()
                );
            }
            eprintln!(
                "{}: MuJoCo {} {:?}, h = {}, {} sequences, MJCF hash matches",
                r.file,
                r.mujoco_version,
                r.integrator,
                scene.timestep,
                r.sequences.len()
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 5, "the reacher and four pusher conditions");
}

/// SHA-256 (FIPS 180-4) of `data`, lower-case hex: the scripts' `hashlib.sha256`.
fn sha256_hex(data: &[u8]) -> String {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] = [
        0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab,
        0x5be0cd19,
    ];
    let mut msg = data.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((data.len() as u64) * 8).to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for (i, word) in block.chunks_exact(4).enumerate() {
            w[i] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for i in 16..64 {
            let s0 = w[i - 15].rotate_right(7) ^ w[i - 15].rotate_right(18) ^ (w[i - 15] >> 3);
            let s1 = w[i - 2].rotate_right(17) ^ w[i - 2].rotate_right(19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16]
                .wrapping_add(s0)
                .wrapping_add(w[i - 7])
                .wrapping_add(s1);
        }
        let [mut a, mut b, mut c, mut d, mut e, mut f, mut g, mut hh] = h;
        for i in 0..64 {
            let s1 = e.rotate_right(6) ^ e.rotate_right(11) ^ e.rotate_right(25);
            let ch = (e & f) ^ (!e & g);
            let t1 = hh
                .wrapping_add(s1)
                .wrapping_add(ch)
                .wrapping_add(K[i])
                .wrapping_add(w[i]);
            let s0 = a.rotate_right(2) ^ a.rotate_right(13) ^ a.rotate_right(22);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            let t2 = s0.wrapping_add(maj);
            hh = g;
            g = f;
            f = e;
            e = d.wrapping_add(t1);
            d = c;
            c = b;
            b = a;
            a = t1.wrapping_add(t2);
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e, f, g, hh]) {
            *x = x.wrapping_add(y);
        }
    }
    h.iter().map(|x| format!("{x:08x}")).collect()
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
