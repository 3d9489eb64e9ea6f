//! The shim through its raw bindings, against analytic mechanics and its own contract.
//!
//! Physics checked (docs/engines.md §3.1: one step is `(M + A)(q̇⁺ − q̇) = h (τ − c q̇⁺ − bias)`
//! under implicit damping, `… − c q̇ …` under explicit damping, then `q⁺ = q + h q̇⁺`):
//!
//! * a pendulum follows the semi-implicit Euler recursion of `J q̈ = −m g L sin q`, its period is
//!   the small-oscillation one (with the amplitude correction) and its energy stays put;
//! * a two-link planar arm's one-step response from rest is `Δq̇ = h (M + A + h C_impl)⁻¹ τ` for the
//!   analytic two-link mass matrix, with and without armature, with rotated link frames and a
//!   pivot offset;
//! * a prismatic link gets `Δv = h (F + m g·u) / (m + J_a)`;
//! * damped joints decay as `q̇⁺ = J q̇ / (J + c h)` (implicit) or `q̇⁺ = q̇ (1 − c h / J)`
//!   (explicit);
//! * a joint limit holds a joint driven into it and lets it leave;
//! * sphere colliders do not pass through a static plane or box when the collision bits match by
//!   MuJoCo's OR rule, and do when they do not; contacts are counted;
//! * link poses equal the forward kinematics of Bullet's frame conventions as the header states
//!   them;
//!
//! and the contract: the scalar size, every entry point's errors and messages, bit-identical
//! results on two threads (also beside a world whose LCP fails), and no fallback of the Dantzig
//! solver (checked when each world drops) but where one is provoked.
//! No test is timed.

use bullet_sys::*;
use std::f64::consts::PI;
use std::ptr;

const G: f64 = 9.81;
const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

// ---------------------------------------------------------------------------------------------
// A world owned by a test, and description helpers.

/// A world owned by a test: destroyed on drop, after checking that the Dantzig solver never fell
/// back to projected Gauss-Seidel (unless `allow_fallbacks`).
struct World {
    ptr: *mut pilqr_bt_world,
    allow_fallbacks: bool,
}

impl World {
    fn new(desc: &pilqr_bt_world_desc) -> World {
        let mut w = ptr::null_mut();
        // SAFETY: `desc` is a valid description and `w` is valid for one pointer write.
        let s = unsafe { pilqr_bt_world_create(desc, &mut w) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        assert!(!w.is_null());
        World {
            ptr: w,
            allow_fallbacks: false,
        }
    }

    fn try_add(&self, links: &[pilqr_bt_link]) -> Result<i32, (pilqr_bt_status, String)> {
        let desc = pilqr_bt_multibody_desc {
            links: links.as_ptr(),
            num_links: links.len() as i32,
        };
        let mut index = -1;
        // SAFETY: the world is live and used on this thread only; `desc.links` points to
        // `num_links` links whose shape pointers are valid for their `num_shapes` reads for the
        // duration of the call (the callers keep the shape arrays alive); `index` is writable.
        let s = unsafe { pilqr_bt_add_multibody(self.ptr, &desc, &mut index) };
        if s == PILQR_BT_OK {
            Ok(index)
        } else {
            Err((s, last_error()))
        }
    }

    fn add(&self, links: &[pilqr_bt_link]) -> i32 {
        self.try_add(links)
            .unwrap_or_else(|(s, m)| panic!("add_multibody: status {s}: {m}"))
    }

    fn add_static(&self, shape: &pilqr_bt_shape, contype: u32, conaffinity: u32) {
        // SAFETY: the world is live; `shape` is a valid shape description.
        let s = unsafe { pilqr_bt_add_static(self.ptr, shape, contype, conaffinity) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    fn torques(&self, mb: i32, tau: &[f64]) {
        // SAFETY: the world is live; `tau` is valid for `tau.len()` reads.
        let s = unsafe { pilqr_bt_set_joint_torques(self.ptr, mb, tau.as_ptr(), tau.len() as i32) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    fn step(&self) {
        // SAFETY: the world is live and used on this thread only.
        let s = unsafe { pilqr_bt_step(self.ptr) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    fn state(&self, mb: i32, n: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
        // SAFETY: the world is live; `q` and `qd` are valid for `n` writes each.
        let s = unsafe {
            pilqr_bt_get_joint_state(self.ptr, mb, q.as_mut_ptr(), qd.as_mut_ptr(), n as i32)
        };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        (q, qd)
    }

    fn set_state(&self, mb: i32, q: &[f64], qd: &[f64]) {
        assert_eq!(q.len(), qd.len());
        // SAFETY: the world is live; `q` and `qd` are valid for `q.len()` reads each.
        let s = unsafe {
            pilqr_bt_set_joint_state(self.ptr, mb, q.as_ptr(), qd.as_ptr(), q.len() as i32)
        };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    /// World position and orientation (x, y, z, w) of a link's COM frame.
    fn pose(&self, mb: i32, link: i32) -> (V3, [f64; 4]) {
        let (mut p, mut r) = ([0.0; 3], [0.0; 4]);
        // SAFETY: the world is live; `p` and `r` are valid for 3 and 4 writes.
        let s =
            unsafe { pilqr_bt_get_link_pose(self.ptr, mb, link, p.as_mut_ptr(), r.as_mut_ptr()) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        (p, r)
    }

    fn contacts(&self, margin: f64) -> i32 {
        let mut n = -1;
        // SAFETY: the world is live; `n` is writable.
        let s = unsafe { pilqr_bt_contact_count(self.ptr, margin, &mut n) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        n
    }

    fn fallbacks(&self) -> i32 {
        let mut n = -1;
        // SAFETY: the world is live; `n` is writable.
        let s = unsafe { pilqr_bt_solver_fallbacks(self.ptr, &mut n) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        n
    }
}

impl Drop for World {
    fn drop(&mut self) {
        let fallbacks = self.fallbacks();
        // SAFETY: the handle is live and not used after this.
        let s = unsafe { pilqr_bt_world_destroy(self.ptr) };
        if !std::thread::panicking() {
            assert_eq!(s, PILQR_BT_OK, "{}", last_error());
            assert!(
                self.allow_fallbacks || fallbacks == 0,
                "the Dantzig solver fell back to PGS in {fallbacks} steps"
            );
        }
    }
}

// SAFETY: a world is used by one thread at a time (it is moved, never shared), which the shim
// allows: distinct worlds share nothing but the mutex around creation, addition and destruction.
unsafe impl Send for World {}

/// Limit and contact ERP 0.2, no contact CFM, frictionless (as the pusher and the door), no
/// restitution, margin 1 mm, implicit damping. Friction rows get no mixing, so frictional
/// contacts on a tree with fewer degrees of freedom than contact rows make a singular LCP that
/// Dantzig may not solve (`fallbacks_count_a_singular_friction_lcp`).
fn world_desc(gravity: V3, h: f64) -> pilqr_bt_world_desc {
    pilqr_bt_world_desc {
        gravity,
        h,
        limit_erp: 0.2,
        contact_erp: 0.2,
        contact_cfm: 0.0,
        friction: 0.0,
        restitution: 0.0,
        shape_margin: 1e-3,
        implicit_damping: 1,
        material_pairs: std::ptr::null(),
        num_materials: 0,
    }
}

fn link(
    joint: pilqr_bt_joint_kind,
    parent: i32,
    mass: f64,
    inertia: V3,
    axis: V3,
    parent_com_to_pivot: V3,
    pivot_to_com: V3,
) -> pilqr_bt_link {
    pilqr_bt_link {
        parent,
        joint: joint as i32,
        mass,
        inertia,
        rot_parent_to_this: IDENTITY,
        axis,
        parent_com_to_pivot,
        pivot_to_com,
        ..Default::default()
    }
}

/// A revolute link with no damping, armature, limit or shape.
fn revolute(
    parent: i32,
    mass: f64,
    inertia: V3,
    axis: V3,
    to_pivot: V3,
    to_com: V3,
) -> pilqr_bt_link {
    link(
        PILQR_BT_REVOLUTE,
        parent,
        mass,
        inertia,
        axis,
        to_pivot,
        to_com,
    )
}

/// A prismatic link with no damping, armature, limit or shape.
fn prismatic(
    parent: i32,
    mass: f64,
    inertia: V3,
    axis: V3,
    to_pivot: V3,
    to_com: V3,
) -> pilqr_bt_link {
    link(
        PILQR_BT_PRISMATIC,
        parent,
        mass,
        inertia,
        axis,
        to_pivot,
        to_com,
    )
}

/// Gives a link `shapes` (which must outlive the link's addition) and collision bits.
fn with_shapes(
    mut l: pilqr_bt_link,
    shapes: &[pilqr_bt_shape],
    contype: u32,
    conaffinity: u32,
) -> pilqr_bt_link {
    l.shapes = shapes.as_ptr();
    l.num_shapes = shapes.len() as i32;
    l.contype = contype;
    l.conaffinity = conaffinity;
    l
}

fn shape(
    kind: pilqr_bt_shape_kind,
    size: V3,
    position: V3,
    orientation: [f64; 4],
) -> pilqr_bt_shape {
    pilqr_bt_shape {
        kind: kind as i32,
        size,
        position,
        orientation,
        material: 0,
    }
}

fn sphere(radius: f64, position: V3) -> pilqr_bt_shape {
    shape(PILQR_BT_SPHERE, [radius, 0.0, 0.0], position, IDENTITY)
}

/// The static floor z ≤ 0.
fn floor() -> pilqr_bt_shape {
    shape(PILQR_BT_PLANE, [0.0; 3], [0.0; 3], IDENTITY)
}

// ---------------------------------------------------------------------------------------------
// Small linear algebra, written from the definitions (no quaternion product is shared with the
// shim: rotations are compared as matrices).

fn norm(v: V3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn normalize(v: V3) -> V3 {
    let n = norm(v);
    [v[0] / n, v[1] / n, v[2] / n]
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(s: f64, v: V3) -> V3 {
    [s * v[0], s * v[1], s * v[2]]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn mat_vec(m: &M3, v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn transpose(m: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = m[j][i];
        }
    }
    t
}

/// Rotation by `angle` about the unit `axis` (right-handed), by Rodrigues' formula.
fn rodrigues(axis: V3, angle: f64) -> M3 {
    let [x, y, z] = normalize(axis);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [c + t * x * x, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, c + t * z * z],
    ]
}

/// The unit quaternion (x, y, z, w) of a rotation by `angle` about `axis`.
fn quat(axis: V3, angle: f64) -> [f64; 4] {
    let a = normalize(axis);
    let (s, c) = (0.5 * angle).sin_cos();
    [s * a[0], s * a[1], s * a[2], c]
}

/// The rotation matrix of a unit Hamilton quaternion (x, y, z, w): `R v = q v q*`.
fn quat_matrix(q: [f64; 4]) -> M3 {
    let [x, y, z, w] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn max_abs_diff(a: &M3, b: &M3) -> f64 {
    let mut m = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            m = m.max((a[i][j] - b[i][j]).abs());
        }
    }
    m
}

fn inverse2(m: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ]
}

fn max_abs2(m: [[f64; 2]; 2]) -> f64 {
    m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()))
}

fn sub2(a: [[f64; 2]; 2], b: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    [
        [a[0][0] - b[0][0], a[0][1] - b[0][1]],
        [a[1][0] - b[1][0], a[1][1] - b[1][1]],
    ]
}

// ---------------------------------------------------------------------------------------------
// Tests.

#[test]
fn scalar_is_double() {
    // SAFETY: no arguments, no preconditions.
    let size = unsafe { pilqr_bt_scalar_size() };
    assert_eq!(size, 8);
    assert_eq!(size as usize, std::mem::size_of::<f64>());
}

/// A pendulum: 1 kg at L = 0.5 m below a hinge about y, I_yy = 0.01 kg m² about its COM, no
/// armature, released from q₀ = 0.05 rad at h = 0.002 s. With J = I_yy + m L² it follows the
/// semi-implicit Euler recursion q̇⁺ = q̇ − h (m g L / J) sin q, q⁺ = q + h q̇⁺ (rounding only);
/// the period between downward zero crossings is T₀ (1 + q₀²/16), T₀ = 2π √(J / (m g L)); the
/// energy ½ J q̇² + m g L (1 − cos q) stays within the O(h ω) band of the method.
#[test]
fn pendulum_period_and_energy() {
    let (m, l, iyy, h, q0) = (1.0, 0.5, 0.01, 0.002, 0.05);
    let world = World::new(&world_desc([0.0, 0.0, -G], h));
    let p = world.add(&[revolute(
        -1,
        m,
        [0.01, iyy, 0.02],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -l],
    )]);
    world.set_state(p, &[q0], &[0.0]);
    let j = iyy + m * l * l;
    let period = 2.0 * PI * (j / (m * G * l)).sqrt() * (1.0 + q0 * q0 / 16.0);
    let energy = |q: f64, qd: f64| 0.5 * j * qd * qd + m * G * l * (1.0 - q.cos());
    let e0 = energy(q0, 0.0);
    let (mut rq, mut rqd) = (q0, 0.0f64);
    let mut crossings = Vec::new();
    let (mut prev, mut energy_err, mut recursion_err) = (q0, 0.0f64, 0.0f64);
    let steps = (2.2 * period / h) as usize;
    for k in 1..=steps {
        world.step();
        let (q, qd) = world.state(p, 1);
        rqd -= h * m * G * l / j * rq.sin();
        rq += h * rqd;
        recursion_err = recursion_err
            .max((q[0] - rq).abs())
            .max(h * (qd[0] - rqd).abs());
        if prev > 0.0 && q[0] <= 0.0 {
            crossings.push(h * ((k - 1) as f64 + prev / (prev - q[0])));
        }
        prev = q[0];
        energy_err = energy_err.max((energy(q[0], qd[0]) - e0).abs() / e0);
    }
    assert!(crossings.len() >= 2, "crossings {crossings:?}");
    let measured = crossings[1] - crossings[0];
    let err = (measured - period).abs() / period;
    eprintln!(
        "pendulum: period {measured:.6} s against {period:.6} s (relative error {err:.2e}); energy \
         within {energy_err:.2e} relative; semi-implicit Euler recursion within {recursion_err:.2e}"
    );
    assert!(err < 1e-3, "period {measured} against {period}");
    assert!(energy_err < 1e-2, "energy drift {energy_err}");
    assert!(
        recursion_err < 1e-10,
        "off the recursion by {recursion_err}"
    );
}

/// The two-link planar arm of the probe (docs/engines.md §3.1), with links as light as the
/// reacher's. Both joints turn about the world z axis; the pivot of the first joint is offset
/// from the world origin and both link frames are rotated (rot_parent_to_this = Z₁, Z₂), so the
/// axes and offsets are given in rotated coordinates. With I₁ = a₁ᵀ diag(I₁) a₁ the inertia
/// about the axis (a the axis in the link frame), the analytic mass matrix is
/// M₁₁ = I₁ + I₂ + m₁c₁² + m₂(l₁² + c₂² + 2 l₁ c₂ cos q₂), M₁₂ = I₂ + m₂(c₂² + l₁ c₂ cos q₂),
/// M₂₂ = I₂ + m₂ c₂². From rest, a torque s e_j for one step gives Δq̇ = h (M + A + h C)⁻¹ e_j s,
/// C the implicit damping (zero under explicit damping); the probe inverts the columns.
#[test]
fn two_link_response_matches_analytic_mass_matrix() {
    let (m1, m2, l1, c1, c2, h) = (0.0356, 0.0356, 0.1, 0.05, 0.06, 0.002);
    let (inertia1, inertia2) = ([3.2e-5, 1.9e-6, 3.1e-5], [4.1e-5, 4.4e-5, 2.0e-6]);
    let z1 = quat([1.0, 2.0, 3.0], 0.9);
    let z2 = quat([-0.4, 1.0, 0.2], 1.7);
    let (zm1, zm2) = (quat_matrix(z1), quat_matrix(z2));
    let z = [0.0, 0.0, 1.0];
    let x = [1.0, 0.0, 0.0];
    // World directions at q = 0 in each link's coordinates: Z maps parent coordinates to the
    // link's, so a world vector v reads Z₁ v in link 1 and Z₂ Z₁ v in link 2.
    let in1 = |v: V3| mat_vec(&zm1, v);
    let in2 = |v: V3| mat_vec(&zm2, mat_vec(&zm1, v));
    let (a1, a2) = (in1(z), in2(z));
    let mut first = revolute(-1, m1, inertia1, a1, [0.1, -0.2, 0.3], scale(c1, in1(x)));
    first.rot_parent_to_this = z1;
    let mut second = revolute(
        0,
        m2,
        inertia2,
        a2,
        scale(l1 - c1, in1(x)),
        scale(c2, in2(x)),
    );
    second.rot_parent_to_this = z2;
    let axial = |i: V3, a: V3| i[0] * a[0] * a[0] + i[1] * a[1] * a[1] + i[2] * a[2] * a[2];
    let (i1, i2) = (axial(inertia1, a1), axial(inertia2, a2));
    let mass_matrix = |q2: f64| {
        let c = q2.cos();
        let m11 = i1 + i2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * c);
        let m12 = i2 + m2 * (c2 * c2 + l1 * c2 * c);
        let m22 = i2 + m2 * c2 * c2;
        [[m11, m12], [m12, m22]]
    };
    // (armature, damping, implicit)
    let cases = [
        ([0.0, 0.0], [0.0, 0.0], true),
        ([1.0, 0.04], [0.0, 0.0], true),
        ([1.0, 0.04], [0.5, 0.05], true),
        ([1.0, 0.04], [0.5, 0.05], false),
    ];
    let mut worst = 0.0f64;
    for (armature, damping, implicit) in cases {
        let mut desc = world_desc([0.0; 3], h);
        desc.implicit_damping = implicit as i32;
        let world = World::new(&desc);
        let mut links = [first, second];
        for k in 0..2 {
            links[k].armature = armature[k];
            links[k].damping = damping[k];
        }
        let arm = world.add(&links);
        for q in [[0.3, -0.7], [-1.1, 2.0]] {
            let s = 1e-3;
            let mut columns = [[0.0; 2]; 2];
            for j in 0..2 {
                world.set_state(arm, &q, &[0.0, 0.0]);
                let mut tau = [0.0; 2];
                tau[j] = s;
                world.torques(arm, &tau);
                world.step();
                let (_, qd) = world.state(arm, 2);
                for i in 0..2 {
                    columns[i][j] = qd[i] / (h * s);
                }
            }
            let probe = inverse2(columns);
            let mut expected = mass_matrix(q[1]);
            let link_only = expected;
            for k in 0..2 {
                expected[k][k] += armature[k] + if implicit { h * damping[k] } else { 0.0 };
            }
            let diff = sub2(probe, expected);
            let err = max_abs2(diff) / max_abs2(expected);
            let err_link = max_abs2(diff) / max_abs2(link_only);
            // The response itself, column by column.
            let response = inverse2(expected);
            let response_err = max_abs2(sub2(columns, response)) / max_abs2(response);
            eprintln!(
                "two-link, armature {armature:?}, damping {damping:?} ({}), q = {q:?}: M probe \
                 error {err:.2e} of max|M + A| ({err_link:.2e} of max|M|), response error \
                 {response_err:.2e}",
                if implicit { "implicit" } else { "explicit" }
            );
            assert!(err < 1e-9, "probe {probe:?} against {expected:?}");
            assert!(err_link < 1e-6, "probe {probe:?} against {expected:?}");
            assert!(
                response_err < 1e-9,
                "response {columns:?} against {response:?}"
            );
            worst = worst.max(err);
        }
    }
    eprintln!("two-link: worst M probe error {worst:.2e}");
}

/// A prismatic link (0.3 kg, armature 0.5 or 0) on a rotated frame, sliding along the world
/// direction u = (1, 0, 1)/√2 under gravity −g z: a force F for k steps from rest gives
/// v_k = k h (F − m g u_z) / (m + J_a) and q_k = h Σ v_i (armature is not weighed by gravity).
#[test]
fn prismatic_response() {
    let (m, f, h) = (0.3, 2.0, 0.002);
    let u = normalize([1.0, 0.0, 1.0]);
    let z = quat([0.3, -1.0, 0.5], 0.8);
    let axis = mat_vec(&quat_matrix(z), u);
    for armature in [0.0, 0.5] {
        let world = World::new(&world_desc([0.0, 0.0, -G], h));
        let mut slider = prismatic(
            -1,
            m,
            [1e-3, 2e-3, 3e-3],
            axis,
            [0.0, 0.0, 0.5],
            [0.02, -0.01, 0.03],
        );
        slider.rot_parent_to_this = z;
        slider.armature = armature;
        let s = world.add(&[slider]);
        let dv = h * (f - m * G * u[2]) / (m + armature);
        let (mut v, mut x, mut err) = (0.0, 0.0, 0.0f64);
        for k in 1..=10 {
            world.torques(s, &[f]);
            world.step();
            let (q, qd) = world.state(s, 1);
            v += dv;
            x += h * v;
            err = err.max((qd[0] - v).abs() / (k as f64 * dv.abs()));
            err = err.max((q[0] - x).abs() / x.abs());
        }
        eprintln!("prismatic, armature {armature}: Δv = {dv:.6e}, relative error {err:.2e}");
        assert!(err < 1e-10, "relative error {err}");
    }
}

/// A single link turning about the world z axis (gravity along it: no torque), with
/// J = I_zz + m d² + J_a, spun at q̇₀ and left alone: under implicit damping
/// q̇⁺ = J q̇ / (J + c h), under explicit damping q̇⁺ = q̇ (1 − c h / J), step by step, with and
/// without armature.
#[test]
fn damped_decay_follows_the_exact_recursions() {
    let (m, d, izz, c, h, qd0) = (0.5, 0.2, 0.004, 0.05, 0.01, 2.0);
    for armature in [0.0, 0.06] {
        for implicit in [true, false] {
            let mut desc = world_desc([0.0, 0.0, -G], h);
            desc.implicit_damping = implicit as i32;
            let world = World::new(&desc);
            let mut l = revolute(
                -1,
                m,
                [0.01, 0.02, izz],
                [0.0, 0.0, 1.0],
                [0.0; 3],
                [d, 0.0, 0.0],
            );
            l.damping = c;
            l.armature = armature;
            let b = world.add(&[l]);
            world.set_state(b, &[0.0], &[qd0]);
            let j = izz + m * d * d + armature;
            let (mut expected, mut other, mut err) = (qd0, qd0, 0.0f64);
            for _ in 0..100 {
                world.step();
                if implicit {
                    expected *= j / (j + c * h);
                    other *= 1.0 - c * h / j;
                } else {
                    expected *= 1.0 - c * h / j;
                    other *= j / (j + c * h);
                }
                let (_, qd) = world.state(b, 1);
                err = err.max((qd[0] - expected).abs() / expected.abs());
            }
            let (_, qd) = world.state(b, 1);
            eprintln!(
                "decay, armature {armature}, {}: q̇ = {:.9} after 1 s, recursion {expected:.9} \
                 (relative error {err:.2e}; the other scheme gives {other:.9})",
                if implicit { "implicit" } else { "explicit" },
                qd[0]
            );
            assert!(err < 1e-10, "relative error {err}");
            // The two schemes differ by far more than the tolerance.
            assert!((qd[0] - other).abs() > 1e-3 * qd[0].abs());
        }
    }
}

/// A revolute joint limited to [−0.3, 0.4] rad and a prismatic one to [−0.05, 0.08] m, with and
/// without armature, driven into the upper limit for 1.2 s and out to the lower one for 1.2 s, at
/// 2 rad/s² or 1 m/s² from rest. Bullet's limit rows act from the step after the limit is
/// crossed, so a joint overshoots by at most one step's travel h |q̇| (here < 4 mrad or 1 mm)
/// before the limit's ERP brings it back; it then rests on the limit, and leaves it when driven
/// the other way.
#[test]
fn joint_limits_hold_and_release() {
    let h = 0.002;
    for armature in [0.0, 0.04] {
        for (kind, lower, upper, acc) in [
            (PILQR_BT_REVOLUTE, -0.3, 0.4, 2.0),
            (PILQR_BT_PRISMATIC, -0.05, 0.08, 1.0),
        ] {
            let world = World::new(&world_desc([0.0, 0.0, -G], h));
            let (mass, d, izz) = (0.2, 0.1, 2e-4);
            let mut l = link(
                kind,
                -1,
                mass,
                [1e-3, 1e-3, izz],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, 0.5],
                [d, 0.0, 0.0],
            );
            let inertia = if kind == PILQR_BT_REVOLUTE {
                izz + mass * d * d + armature
            } else {
                l.axis = [1.0, 0.0, 0.0];
                mass + armature
            };
            l.armature = armature;
            l.limited = 1;
            l.lower = lower;
            l.upper = upper;
            let b = world.add(&[l]);
            let drive = acc * inertia;
            let phase = |tau: f64| {
                let (mut max_q, mut min_q, mut max_rate) =
                    (f64::NEG_INFINITY, f64::INFINITY, 0.0f64);
                for _ in 0..600 {
                    world.torques(b, &[tau]);
                    world.step();
                    let (q, qd) = world.state(b, 1);
                    max_q = max_q.max(q[0]);
                    min_q = min_q.min(q[0]);
                    max_rate = max_rate.max(qd[0].abs());
                }
                let (q, qd) = world.state(b, 1);
                (q[0], qd[0], max_q, min_q, max_rate)
            };
            let (q_in, qd_in, max_q, _, rate_in) = phase(drive);
            let (q_out, qd_out, _, min_q, rate_out) = phase(-drive);
            let name = if kind == PILQR_BT_REVOLUTE {
                "revolute"
            } else {
                "prismatic"
            };
            eprintln!(
                "limit, {name} joint, armature {armature}: held at {q_in:.9} (limit {upper}, \
                 overshoot {:.2e}, one step's travel {:.2e}), left to {q_out:.9} (limit {lower}, \
                 overshoot {:.2e})",
                max_q - upper,
                h * rate_in,
                lower - min_q
            );
            assert!(max_q - upper <= h * rate_in + 1e-9, "overshoot to {max_q}");
            assert!(max_q - upper < 4e-3, "overshoot to {max_q}");
            assert!((q_in - upper).abs() < 1e-6, "held at {q_in}");
            assert!(qd_in.abs() < 1e-4, "still moving: {qd_in}");
            assert!(lower - min_q <= h * rate_out + 1e-9, "overshoot to {min_q}");
            assert!((q_out - lower).abs() < 1e-6, "left to {q_out}");
            assert!(qd_out.abs() < 1e-4, "still moving: {qd_out}");
        }
    }
}

/// A vertical slider (0.2 kg, a 5 cm sphere at its COM, pivot 0.5 m up) falls onto the floor
/// z ≤ 0, pressed by 2 N on top of gravity. With bits that match by the OR rule (either
/// contype & conaffinity is enough) it comes to rest with the sphere on the floor and contacts
/// counted; with bits that match in neither direction it passes through, with no contact.
#[test]
fn collision_bits_follow_the_or_rule() {
    let (r, h) = (0.05, 0.002);
    let ball = [sphere(r, [0.0; 3])];
    // (link contype, link conaffinity, floor contype, floor conaffinity, touches)
    for (lt, la, ft, fa, touches) in [
        (1, 0, 0, 1, true),
        (0, 2, 2, 0, true),
        (3, 3, 1, 1, true),
        (1, 2, 4, 4, false),
        (2, 1, 2, 1, false),
    ] {
        let world = World::new(&world_desc([0.0, 0.0, -G], h));
        world.add_static(&floor(), ft, fa);
        let slider = with_shapes(
            prismatic(
                -1,
                0.2,
                [1e-4; 3],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, 0.5],
                [0.0; 3],
            ),
            &ball,
            lt,
            la,
        );
        let b = world.add(&[slider]);
        let (mut min_z, mut max_contacts) = (f64::INFINITY, 0);
        for _ in 0..400 {
            world.torques(b, &[-2.0]);
            world.step();
            min_z = min_z.min(world.pose(b, 0).0[2]);
            max_contacts = max_contacts.max(world.contacts(1e-3));
        }
        let z = world.pose(b, 0).0[2];
        let contacts = world.contacts(1e-3);
        eprintln!(
            "bits link ({lt}, {la}) floor ({ft}, {fa}): sphere centre at {z:.6} m (lowest \
             {min_z:.6}, radius {r}), {contacts} contacts at the end"
        );
        if touches {
            assert!(min_z > r - 3e-3, "through the floor: {min_z}");
            assert!((z - r).abs() < 3e-3, "rests at {z}");
            assert!(contacts > 0, "no contact counted");
        } else {
            assert!(z < -0.5, "stopped at {z}");
            assert_eq!(max_contacts, 0);
        }
    }
}

/// A pendulum on a hinge about y, 0.3 m above the floor, with a 0.1 m sphere at its COM 0.25 m
/// from the hinge, released at 1.2 rad: gravity swings it down until the sphere touches the floor,
/// where cos q = (0.3 − 0.1) / 0.25 = 0.8; it rests there. With armature 0 and 0.04, without
/// friction and with friction 0.5 (then with contact CFM 1e-6, which keeps the LCP regular).
#[test]
fn revolute_link_rests_on_the_floor() {
    for armature in [0.0, 0.04] {
        for (friction, cfm) in [(0.0, 0.0), (0.5, 1e-6)] {
            let mut desc = world_desc([0.0, 0.0, -G], 0.002);
            desc.friction = friction;
            desc.contact_cfm = cfm;
            let world = World::new(&desc);
            let (q, rest, min_q) = hinge_on_the_floor(&world, armature);
            eprintln!(
                "arm on the floor, armature {armature}, friction {friction}, cfm {cfm}: q = \
                 {q:.6} (contact at {rest:.6}, lowest {min_q:.6})"
            );
            assert!(min_q > rest - 2e-3, "through the floor: {min_q}");
            assert!((q - rest).abs() < 1e-4, "rests at {q}");
        }
    }
}

/// The hinge of `revolute_link_rests_on_the_floor` stepped for 3 s; returns the final angle, the
/// angle of first contact and the lowest angle reached. Checks that contacts were counted and
/// that the arm came to rest.
fn hinge_on_the_floor(world: &World, armature: f64) -> (f64, f64, f64) {
    let (hinge, l, r) = (0.3f64, 0.25, 0.1);
    let ball = [sphere(r, [0.0; 3])];
    world.add_static(&floor(), 1, 1);
    let mut arm = with_shapes(
        revolute(
            -1,
            0.1,
            [4e-4; 3],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, hinge],
            [0.0, 0.0, -l],
        ),
        &ball,
        1,
        1,
    );
    arm.armature = armature;
    arm.damping = 0.01;
    let b = world.add(&[arm]);
    world.set_state(b, &[1.2], &[0.0]);
    let (mut min_q, mut touched) = (f64::INFINITY, false);
    for _ in 0..1500 {
        world.step();
        min_q = min_q.min(world.state(b, 1).0[0]);
        touched |= world.contacts(1e-3) > 0;
    }
    let (q, qd) = world.state(b, 1);
    assert!(touched, "no contact counted");
    assert!(qd[0].abs() < 1e-3, "still moving: {}", qd[0]);
    (q[0], ((hinge - r) / l).acos(), min_q)
}

/// The solver fallback count is live: the hinge of `revolute_link_rests_on_the_floor` with
/// friction 0.5 and no contact CFM rests on one contact whose normal and friction rows act on
/// one degree of freedom, a singular LCP that Dantzig gives up on in most steps, and Bullet's
/// PGS fallback still holds the contact. (If the shim ever regularises friction rows, this test
/// should change to expect no fallback.)
#[test]
fn fallbacks_count_a_singular_friction_lcp() {
    let mut desc = world_desc([0.0, 0.0, -G], 0.002);
    desc.friction = 0.5;
    let mut world = World::new(&desc);
    world.allow_fallbacks = true;
    let (q, rest, min_q) = hinge_on_the_floor(&world, 0.0);
    let fallbacks = world.fallbacks();
    eprintln!(
        "singular friction LCP: {fallbacks} fallbacks in 1500 steps, q = {q:.6} (contact at \
         {rest:.6}, lowest {min_q:.6})"
    );
    assert!(fallbacks > 0);
    assert!(min_q > rest - 5e-3 && (q - rest).abs() < 5e-3, "q = {q}");
}

/// A slider along x (0.2 kg, armature 0 or 0.5, a 5 cm sphere) pushed by 3 N into a static box
/// whose face is at x = 0.4 (the box is rotated about x, which keeps that face): the sphere
/// stops with its centre at 0.35 and contacts are counted. A link's shapes sit in a compound,
/// whose children get contacts only once their bounding boxes overlap the box's: the first
/// impact penetrates by at most one step's travel h |v| before the contact's ERP pushes the
/// sphere out (against the floor, an infinite plane, contacts come ahead of time).
#[test]
fn slider_stops_at_a_static_box() {
    let (r, h) = (0.05, 0.002);
    let ball = [sphere(r, [0.0; 3])];
    for armature in [0.0, 0.5] {
        let world = World::new(&world_desc([0.0, 0.0, -G], h));
        world.add_static(
            &shape(
                PILQR_BT_BOX,
                [0.1, 0.2, 0.2],
                [0.5, 0.0, 0.3],
                quat([1.0, 0.0, 0.0], 0.4),
            ),
            1,
            1,
        );
        let mut slider = with_shapes(
            prismatic(
                -1,
                0.2,
                [1e-4; 3],
                [1.0, 0.0, 0.0],
                [0.0, 0.0, 0.3],
                [0.0; 3],
            ),
            &ball,
            1,
            1,
        );
        slider.armature = armature;
        let b = world.add(&[slider]);
        let (mut max_x, mut touched, mut max_v) = (f64::NEG_INFINITY, false, 0.0f64);
        for _ in 0..600 {
            world.torques(b, &[3.0]);
            world.step();
            max_x = max_x.max(world.pose(b, 0).0[0]);
            max_v = max_v.max(world.state(b, 1).1[0]);
            touched |= world.contacts(1e-3) > 0;
        }
        let x = world.pose(b, 0).0[0];
        eprintln!(
            "slider against a box, armature {armature}: stopped at {x:.9} (face − radius 0.35, \
             furthest {max_x:.6}, one step's travel {:.2e})",
            h * max_v
        );
        assert!(touched);
        assert!(max_x - 0.35 <= h * max_v + 1e-9, "into the box: {max_x}");
        assert!(max_x < 0.35 + 7e-3, "into the box: {max_x}");
        assert!((x - 0.35).abs() < 1e-6, "rests at {x}");
    }
}

/// One link's frame in the world under the header's conventions, from its parent's (R, p):
/// R₀ = R_parent Zᵀ (Z maps parent coordinates to the link's), the pivot at
/// p_parent + R_parent e (e = parent_com_to_pivot), and at q
/// revolute: R = R₀ Rot(a, q), p = pivot + R d;   prismatic: R = R₀, p = pivot + R₀ (d + q a),
/// with a the unit axis and d = pivot_to_com in the link's frame.
fn link_frame(parent: (M3, V3), l: &pilqr_bt_link, q: f64) -> (M3, V3) {
    let (rp, pp) = parent;
    let r0 = mat_mul(&rp, &transpose(&quat_matrix(l.rot_parent_to_this)));
    let pivot = add(pp, mat_vec(&rp, l.parent_com_to_pivot));
    let a = normalize(l.axis);
    if l.joint == PILQR_BT_REVOLUTE as i32 {
        let r = mat_mul(&r0, &rodrigues(a, q));
        (r, add(pivot, mat_vec(&r, l.pivot_to_com)))
    } else {
        (
            r0,
            add(pivot, mat_vec(&r0, add(l.pivot_to_com, scale(q, a)))),
        )
    }
}

fn forward_kinematics(links: &[pilqr_bt_link], q: &[f64]) -> Vec<(M3, V3)> {
    let world = (
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0; 3],
    );
    let mut frames: Vec<(M3, V3)> = Vec::new();
    for (i, l) in links.iter().enumerate() {
        let parent = if l.parent < 0 {
            world
        } else {
            frames[l.parent as usize]
        };
        frames.push(link_frame(parent, l, q[i]));
    }
    frames
}

/// The largest position and rotation-matrix differences between the shim's link poses and the
/// forward kinematics, with the largest deviation of the quaternions' norms from 1.
fn pose_errors(world: &World, mb: i32, links: &[pilqr_bt_link], q: &[f64]) -> (f64, f64, f64) {
    let (mut ep, mut er, mut en) = (0.0f64, 0.0f64, 0.0f64);
    for (i, (r, p)) in forward_kinematics(links, q).iter().enumerate() {
        let (pos, quat) = world.pose(mb, i as i32);
        ep = ep.max(norm([pos[0] - p[0], pos[1] - p[1], pos[2] - p[2]]));
        er = er.max(max_abs_diff(&quat_matrix(quat), r));
        en = en.max((norm([quat[0], quat[1], quat[2]]).hypot(quat[3]) - 1.0).abs());
    }
    (ep, er, en)
}

/// A tree of four links with rotated frames, oblique axes and offsets everywhere: revolute →
/// prismatic → revolute, and a revolute branch on the first link. The poses read from the shim
/// equal the forward kinematics of the stated conventions at q = 0, at a set joint state, and
/// after a step (at the stepped state); a hand-checked case pins the signs: a link on a hinge
/// about z with its COM 1 m along x, turned by +90°, has its COM at (0, 1, 0) (right-handed).
#[test]
fn link_poses_follow_the_frame_conventions() {
    let world = World::new(&world_desc([0.0, 0.0, -G], 0.002));
    let mut links = [
        revolute(
            -1,
            1.0,
            [0.01, 0.02, 0.03],
            [0.3, -0.5, 0.8],
            [0.1, -0.2, 0.35],
            [0.05, 0.2, -0.1],
        ),
        prismatic(
            0,
            0.5,
            [0.004, 0.005, 0.006],
            [1.0, 0.5, -0.2],
            [0.15, 0.05, 0.3],
            [-0.1, 0.12, 0.04],
        ),
        revolute(
            1,
            0.3,
            [0.002, 0.001, 0.003],
            [0.0, 0.0, 1.0],
            [0.2, 0.0, -0.1],
            [0.03, -0.07, 0.11],
        ),
        revolute(
            0,
            0.2,
            [0.001, 0.002, 0.002],
            [1.0, 0.0, 0.0],
            [-0.12, 0.08, 0.0],
            [0.0, 0.15, 0.02],
        ),
    ];
    links[0].rot_parent_to_this = quat([1.0, 1.0, 0.0], 0.7);
    links[1].rot_parent_to_this = quat([0.0, 1.0, 1.0], -1.1);
    links[2].rot_parent_to_this = quat([2.0, -1.0, 0.5], 2.3);
    links[3].rot_parent_to_this = quat([0.0, 0.0, 1.0], PI / 2.0);
    let b = world.add(&links);
    let zero = [0.0; 4];
    let q = [0.6, 0.07, -1.3, 0.9];
    let at_zero = pose_errors(&world, b, &links, &zero);
    world.set_state(b, &q, &[0.0; 4]);
    let at_q = pose_errors(&world, b, &links, &q);
    world.set_state(b, &q, &[0.5, -0.2, 1.0, -0.7]);
    world.step();
    let (stepped, _) = world.state(b, 4);
    let after_step = pose_errors(&world, b, &links, &stepped);
    let show = |(ep, er, en): (f64, f64, f64)| format!("({ep:.1e}, {er:.1e}, {en:.1e})");
    eprintln!(
        "poses (position, rotation matrix, quaternion norm errors): at q = 0 {}, at q = {q:?} {}, \
         after a step {}",
        show(at_zero),
        show(at_q),
        show(after_step)
    );
    for (ep, er, en) in [at_zero, at_q, after_step] {
        assert!(ep < 1e-12 && er < 1e-12 && en < 1e-12);
    }

    // The hand-checked case.
    let world = World::new(&world_desc([0.0; 3], 0.002));
    let b = world.add(&[revolute(
        -1,
        1.0,
        [0.1; 3],
        [0.0, 0.0, 1.0],
        [0.0; 3],
        [1.0, 0.0, 0.0],
    )]);
    world.set_state(b, &[PI / 2.0], &[0.0]);
    let (p, r) = world.pose(b, 0);
    let expected = [0.0, 0.0, (PI / 4.0).sin(), (PI / 4.0).cos()];
    assert!(norm([p[0], p[1] - 1.0, p[2]]) < 1e-15, "{p:?}");
    assert!(
        r.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-15),
        "{r:?}"
    );
}

/// Regression: Bullet keeps the Dantzig LCP's failure flag in a process-wide global (`s_error` in
/// btDantzigLCP.cpp, reset and read by every solve), so a world whose LCP fails (the singular
/// friction LCP of `fallbacks_count_a_singular_friction_lcp`) made concurrent solves in other
/// worlds report failure too: spurious fallbacks to PGS and results that depended on thread
/// timing. The shim serialises the solves; an armature-dominated arm stepped beside the failing
/// world has no fallback and the bits of its serial run.
#[test]
fn dantzig_failure_flag_does_not_leak_across_threads() {
    let arm = || {
        let world = World::new(&world_desc([0.0, 0.0, -G], 0.002));
        let y = [0.0, 1.0, 0.0];
        let mut links = [
            revolute(-1, 0.04, [3e-5; 3], y, [0.0; 3], [0.0, 0.0, -0.05]),
            revolute(0, 0.04, [3e-5; 3], y, [0.0, 0.0, -0.05], [0.0, 0.0, -0.06]),
        ];
        links[0].armature = 1.0;
        links[1].armature = 0.04;
        let a = world.add(&links);
        world.set_state(a, &[0.5, -0.3], &[0.0, 0.0]);
        let mut bits = Vec::new();
        for k in 0..3000 {
            world.torques(a, &[(k as f64 * 0.01).sin(), 0.1]);
            world.step();
            let (q, qd) = world.state(a, 2);
            bits.extend(q.iter().chain(&qd).map(|v| v.to_bits()));
        }
        bits
    };
    let serial = arm();
    let beside = std::thread::scope(|s| {
        let failing = s.spawn(|| {
            let mut desc = world_desc([0.0, 0.0, -G], 0.002);
            desc.friction = 0.5;
            for _ in 0..2 {
                let mut world = World::new(&desc);
                world.allow_fallbacks = true;
                hinge_on_the_floor(&world, 0.0);
            }
        });
        let clean = s.spawn(arm);
        failing.join().unwrap();
        clean.join().unwrap()
    });
    assert!(
        beside == serial,
        "the arm beside a failing world left its serial bits"
    );
}

/// Calls `f` and checks its status and that the last error contains every one of `parts`.
fn expect_error(status: pilqr_bt_status, code: pilqr_bt_status, parts: &[&str]) {
    let msg = last_error();
    assert_eq!(status, code, "status {status} (expected {code}): {msg}");
    for part in parts {
        assert!(msg.contains(part), "{msg:?} lacks {part:?}");
    }
}

#[test]
fn bad_input_is_an_error_with_a_message() {
    use PILQR_BT_ERR_INVALID as INVALID;
    use PILQR_BT_ERR_NULL as NULL;
    use PILQR_BT_ERR_RANGE as RANGE;
    let good_desc = world_desc([0.0, 0.0, -G], 0.002);

    // pilqr_bt_world_create.
    let create = |desc: &pilqr_bt_world_desc| {
        // Not null: the shim must clear it.
        let mut out = ptr::dangling_mut::<pilqr_bt_world>();
        // SAFETY: `desc` is valid and `out` writable; a failed call creates nothing.
        let s = unsafe { pilqr_bt_world_create(desc, &mut out) };
        assert!(out.is_null(), "out set on failure");
        s
    };
    let fn_name = "pilqr_bt_world_create: ";
    // SAFETY: a null output and a null description are allowed and reported.
    let s = unsafe { pilqr_bt_world_create(&good_desc, ptr::null_mut()) };
    expect_error(s, NULL, &[fn_name, "out is null"]);
    let mut out = ptr::null_mut();
    // SAFETY: as above.
    let s = unsafe { pilqr_bt_world_create(ptr::null(), &mut out) };
    expect_error(s, NULL, &[fn_name, "desc is null"]);
    type SpoilDesc = fn(&mut pilqr_bt_world_desc);
    static GRIPPY: [pilqr_bt_material_pair; 1] = [pilqr_bt_material_pair {
        set: 1,
        friction: -0.5,
        restitution: 0.0,
    }];
    static BOUNCY: [pilqr_bt_material_pair; 1] = [pilqr_bt_material_pair {
        set: 1,
        friction: 0.5,
        restitution: 1.5,
    }];
    let bad_descs: [(&str, SpoilDesc); 13] = [
        ("gravity[1] is not finite", |d| d.gravity[1] = f64::NAN),
        ("h must be positive", |d| d.h = 0.0),
        ("h must be positive", |d| d.h = f64::INFINITY),
        ("limit_erp must be in [0, 1]", |d| d.limit_erp = 1.5),
        ("contact_erp must be in [0, 1]", |d| d.contact_erp = -0.1),
        ("contact_cfm must be non-negative", |d| d.contact_cfm = -1.0),
        ("friction must be non-negative", |d| d.friction = f64::NAN),
        ("restitution must be in [0, 1]", |d| d.restitution = 2.0),
        ("shape_margin must be positive", |d| d.shape_margin = 0.0),
        ("shape_margin must be positive", |d| d.shape_margin = -1e-3),
        ("num_materials -1 must be in 0 ... 1024", |d| {
            d.num_materials = -1
        }),
        ("material_pairs[0].friction must be non-negative", |d| {
            d.num_materials = 1;
            d.material_pairs = GRIPPY.as_ptr();
        }),
        ("material_pairs[0].restitution must be in [0, 1]", |d| {
            d.num_materials = 1;
            d.material_pairs = BOUNCY.as_ptr();
        }),
    ];
    for (msg, spoil) in bad_descs {
        let mut d = good_desc;
        spoil(&mut d);
        expect_error(create(&d), INVALID, &[fn_name, msg]);
    }
    let mut d = good_desc;
    d.num_materials = 1;
    expect_error(create(&d), NULL, &[fn_name, "material_pairs is null"]);

    // pilqr_bt_world_destroy: null is a no-op.
    // SAFETY: null is allowed.
    let s = unsafe { pilqr_bt_world_destroy(ptr::null_mut()) };
    assert_eq!(s, PILQR_BT_OK);
    assert_eq!(last_error(), "");

    // pilqr_bt_add_multibody.
    let world = World::new(&good_desc);
    let fn_name = "pilqr_bt_add_multibody: ";
    let ball = [sphere(0.05, [0.0; 3])];
    let good = with_shapes(
        revolute(
            -1,
            1.0,
            [0.01; 3],
            [0.0, 1.0, 0.0],
            [0.0; 3],
            [0.0, 0.0, -0.5],
        ),
        &ball,
        1,
        1,
    );
    let desc = pilqr_bt_multibody_desc {
        links: &good,
        num_links: 1,
    };
    let mut index = -1;
    // SAFETY: null pointers are allowed and reported; the others are valid.
    unsafe {
        let s = pilqr_bt_add_multibody(ptr::null_mut(), &desc, &mut index);
        expect_error(s, NULL, &[fn_name, "world is null"]);
        let s = pilqr_bt_add_multibody(world.ptr, ptr::null(), &mut index);
        expect_error(s, NULL, &[fn_name, "desc is null"]);
        let s = pilqr_bt_add_multibody(world.ptr, &desc, ptr::null_mut());
        expect_error(s, NULL, &[fn_name, "out_index is null"]);
        let empty = pilqr_bt_multibody_desc {
            links: &good,
            num_links: 0,
        };
        let s = pilqr_bt_add_multibody(world.ptr, &empty, &mut index);
        expect_error(
            s,
            INVALID,
            &[fn_name, "num_links must be at least 1 (got 0)"],
        );
        let null_links = pilqr_bt_multibody_desc {
            links: ptr::null(),
            num_links: 2,
        };
        let s = pilqr_bt_add_multibody(world.ptr, &null_links, &mut index);
        expect_error(s, NULL, &[fn_name, "desc->links is null"]);
    }
    assert_eq!(index, -1);
    let mut orphan = good;
    orphan.parent = 3;
    let (s, msg) = world.try_add(&[good, orphan]).unwrap_err();
    assert_eq!(s, RANGE, "{msg}");
    assert!(
        msg.starts_with(fn_name) && msg.contains("links[1].parent 3 out of range"),
        "{msg}"
    );
    let mut own_parent = good;
    own_parent.parent = 0;
    let (s, msg) = world.try_add(&[own_parent]).unwrap_err();
    assert_eq!(s, RANGE, "{msg}");
    assert!(msg.contains("links[0].parent 0 out of range"), "{msg}");
    let mut below = good;
    below.parent = -2;
    assert_eq!(world.try_add(&[below]).unwrap_err().0, RANGE);

    let plane_on_link = [floor()];
    let bad_kind = [shape(9, [0.1; 3], [0.0; 3], IDENTITY)];
    let flat_box = [shape(PILQR_BT_BOX, [0.1, 0.0, 0.1], [0.0; 3], IDENTITY)];
    let thin_capsule = [shape(
        PILQR_BT_CAPSULE,
        [0.1, -1.0, 0.0],
        [0.0; 3],
        IDENTITY,
    )];
    let lost_cylinder = [shape(
        PILQR_BT_CYLINDER,
        [0.1, 0.2, 0.0],
        [0.0, f64::NAN, 0.0],
        IDENTITY,
    )];
    let skew_sphere = [shape(
        PILQR_BT_SPHERE,
        [0.1, 0.0, 0.0],
        [0.0; 3],
        [0.0, 0.0, 0.5, 0.5],
    )];
    let zero_sphere = [sphere(0.0, [0.0; 3]), sphere(0.1, [0.0; 3])];
    type Spoil = Box<dyn Fn(&mut pilqr_bt_link)>;
    let bad_links: Vec<(&str, Spoil)> = vec![
        (
            "links[0].joint 2 is not a joint kind",
            Box::new(|l| l.joint = 2),
        ),
        (
            "links[0].mass must be positive",
            Box::new(|l| l.mass = -1.0),
        ),
        (
            "links[0].mass must be positive",
            Box::new(|l| l.mass = f64::NAN),
        ),
        (
            "links[0].inertia[2] must be positive",
            Box::new(|l| l.inertia[2] = 0.0),
        ),
        (
            "links[0].rot_parent_to_this must be a unit quaternion",
            Box::new(|l| l.rot_parent_to_this = [0.0, 0.0, 0.0, 2.0]),
        ),
        (
            "links[0].rot_parent_to_this[0] is not finite",
            Box::new(|l| l.rot_parent_to_this[0] = f64::NAN),
        ),
        (
            "links[0].axis must be non-zero",
            Box::new(|l| l.axis = [0.0; 3]),
        ),
        (
            "links[0].axis[2] is not finite",
            Box::new(|l| l.axis[2] = f64::INFINITY),
        ),
        (
            "links[0].parent_com_to_pivot[1] is not finite",
            Box::new(|l| l.parent_com_to_pivot[1] = f64::NEG_INFINITY),
        ),
        (
            "links[0].pivot_to_com[0] is not finite",
            Box::new(|l| l.pivot_to_com[0] = f64::NAN),
        ),
        (
            "links[0].gravcomp_force[2] is not finite",
            Box::new(|l| l.gravcomp_force[2] = f64::NAN),
        ),
        (
            "links[0].gravcomp_point[0] is not finite",
            Box::new(|l| l.gravcomp_point[0] = f64::INFINITY),
        ),
        (
            "links[0].damping must be non-negative",
            Box::new(|l| l.damping = -0.1),
        ),
        (
            "links[0].armature must be non-negative",
            Box::new(|l| l.armature = f64::NAN),
        ),
        (
            "links[0]: lower 0.5 exceeds upper 0.25",
            Box::new(|l| {
                l.limited = 1;
                l.lower = 0.5;
                l.upper = 0.25;
            }),
        ),
        (
            "links[0].lower is not finite",
            Box::new(|l| {
                l.limited = 1;
                l.lower = f64::NAN;
            }),
        ),
        (
            "links[0].num_shapes is negative",
            Box::new(|l| l.num_shapes = -1),
        ),
        (
            "links[0].shapes is null",
            Box::new(|l| l.shapes = ptr::null()),
        ),
    ];
    for (part, spoil) in &bad_links {
        let mut l = good;
        spoil(&mut l);
        let (s, msg) = world.try_add(&[l]).unwrap_err();
        let code = if part.contains("is null") {
            NULL
        } else {
            INVALID
        };
        assert_eq!(s, code, "{msg}");
        assert!(
            msg.starts_with(fn_name) && msg.contains(part),
            "{msg:?} lacks {part:?}"
        );
    }
    let bad_shapes: [(&[pilqr_bt_shape], &str); 7] = [
        (
            &plane_on_link,
            "links[0].shapes[0]: a plane can only be static",
        ),
        (&bad_kind, "links[0].shapes[0].kind 9 is not a shape kind"),
        (&flat_box, "links[0].shapes[0].size[1] must be positive"),
        (
            &thin_capsule,
            "links[0].shapes[0].size[1] (half length) must be positive",
        ),
        (
            &lost_cylinder,
            "links[0].shapes[0].position[1] is not finite",
        ),
        (
            &skew_sphere,
            "links[0].shapes[0].orientation must be a unit quaternion",
        ),
        (
            &zero_sphere,
            "links[0].shapes[0].size[0] (radius) must be positive",
        ),
    ];
    for (shapes, part) in bad_shapes {
        let l = with_shapes(good, shapes, 1, 1);
        let (s, msg) = world.try_add(&[l]).unwrap_err();
        assert_eq!(s, INVALID, "{msg}");
        assert!(
            msg.starts_with(fn_name) && msg.contains(part),
            "{msg:?} lacks {part:?}"
        );
    }
    // The second link's problem is reported with its index.
    let mut second = good;
    second.parent = 0;
    second.mass = 0.0;
    let (_, msg) = world.try_add(&[good, second]).unwrap_err();
    assert!(msg.contains("links[1].mass must be positive"), "{msg}");
    // Nothing was added by the failed calls: the first multibody gets index 0.
    assert_eq!(world.try_add(&[good]), Ok(0));
    assert_eq!(last_error(), "");

    // pilqr_bt_add_static.
    let fn_name = "pilqr_bt_add_static: ";
    // SAFETY: null pointers are allowed and reported; the shapes are valid.
    unsafe {
        let s = pilqr_bt_add_static(ptr::null_mut(), &floor(), 1, 1);
        expect_error(s, NULL, &[fn_name, "world is null"]);
        let s = pilqr_bt_add_static(world.ptr, ptr::null(), 1, 1);
        expect_error(s, NULL, &[fn_name, "shape is null"]);
        let s = pilqr_bt_add_static(world.ptr, &bad_kind[0], 1, 1);
        expect_error(s, INVALID, &[fn_name, "shape.kind 9 is not a shape kind"]);
        let s = pilqr_bt_add_static(world.ptr, &flat_box[0], 1, 1);
        expect_error(s, INVALID, &[fn_name, "shape.size[1] must be positive"]);
        let s = pilqr_bt_add_static(world.ptr, &lost_cylinder[0], 1, 1);
        expect_error(s, INVALID, &[fn_name, "shape.position[1] is not finite"]);
        let mut tilted = floor();
        tilted.orientation = [0.0, 0.0, 0.0, 0.0];
        let s = pilqr_bt_add_static(world.ptr, &tilted, 1, 1);
        expect_error(
            s,
            INVALID,
            &[fn_name, "shape.orientation must be a unit quaternion"],
        );
        tilted.orientation[3] = f64::NAN;
        let s = pilqr_bt_add_static(world.ptr, &tilted, 1, 1);
        expect_error(s, INVALID, &[fn_name, "shape.orientation[3] is not finite"]);
        let mut slick = floor();
        slick.material = 1; // the world has no materials
        let s = pilqr_bt_add_static(world.ptr, &slick, 1, 1);
        expect_error(
            s,
            RANGE,
            &[fn_name, "shape.material 1 out of range (0 or 1 ... 0)"],
        );
        assert_eq!(pilqr_bt_add_static(world.ptr, &floor(), 1, 1), PILQR_BT_OK);
    }

    // Per-multibody entry points: a null world, a multibody index out of range, a wrong n,
    // null and non-finite arrays.
    let mb_range = "multibody index 5 out of range (the world has 1)";
    let wrong_n = "n = 2 but the multibody has 1 joints";
    let (mut q, mut qd) = ([0.25], [0.0]);
    let (mut p, mut r) = ([0.0; 3], [0.0; 4]);
    let mut count = -1;
    // SAFETY: null pointers are allowed and reported; the others are valid for the reads and
    // writes named by each function's contract (one joint; 3 and 4 pose values).
    unsafe {
        let f = "pilqr_bt_set_joint_torques: ";
        let s = pilqr_bt_set_joint_torques(ptr::null_mut(), 0, [1.0].as_ptr(), 1);
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_set_joint_torques(world.ptr, 5, [1.0].as_ptr(), 1);
        expect_error(s, RANGE, &[f, mb_range]);
        let s = pilqr_bt_set_joint_torques(world.ptr, -1, [1.0].as_ptr(), 1);
        expect_error(s, RANGE, &[f, "multibody index -1 out of range"]);
        let s = pilqr_bt_set_joint_torques(world.ptr, 0, [1.0, 2.0].as_ptr(), 2);
        expect_error(s, RANGE, &[f, wrong_n]);
        let s = pilqr_bt_set_joint_torques(world.ptr, 0, ptr::null(), 1);
        expect_error(s, NULL, &[f, "tau is null"]);
        let s = pilqr_bt_set_joint_torques(world.ptr, 0, [f64::NAN].as_ptr(), 1);
        expect_error(s, INVALID, &[f, "tau[0] is not finite"]);

        let s = pilqr_bt_step(ptr::null_mut());
        expect_error(s, NULL, &["pilqr_bt_step: world is null"]);
        assert_eq!(last_error(), "pilqr_bt_step: world is null");

        let f = "pilqr_bt_get_joint_state: ";
        let s = pilqr_bt_get_joint_state(ptr::null(), 0, q.as_mut_ptr(), qd.as_mut_ptr(), 1);
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_get_joint_state(world.ptr, 5, q.as_mut_ptr(), qd.as_mut_ptr(), 1);
        expect_error(s, RANGE, &[f, mb_range]);
        let s = pilqr_bt_get_joint_state(world.ptr, 0, q.as_mut_ptr(), qd.as_mut_ptr(), 2);
        expect_error(s, RANGE, &[f, wrong_n]);
        assert_eq!(q, [0.25], "written on failure");
        // Either output may be null.
        let s = pilqr_bt_get_joint_state(world.ptr, 0, q.as_mut_ptr(), ptr::null_mut(), 1);
        assert_eq!(s, PILQR_BT_OK);
        let s = pilqr_bt_get_joint_state(world.ptr, 0, ptr::null_mut(), qd.as_mut_ptr(), 1);
        assert_eq!(s, PILQR_BT_OK);

        let f = "pilqr_bt_set_joint_state: ";
        let (q1, qd1) = ([0.1], [0.2]);
        let s = pilqr_bt_set_joint_state(ptr::null_mut(), 0, q1.as_ptr(), qd1.as_ptr(), 1);
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_set_joint_state(world.ptr, 5, q1.as_ptr(), qd1.as_ptr(), 1);
        expect_error(s, RANGE, &[f, mb_range]);
        let s = pilqr_bt_set_joint_state(world.ptr, 0, [0.1, 0.2].as_ptr(), [0.0, 0.0].as_ptr(), 2);
        expect_error(s, RANGE, &[f, wrong_n]);
        let s = pilqr_bt_set_joint_state(world.ptr, 0, ptr::null(), qd1.as_ptr(), 1);
        expect_error(s, NULL, &[f, "q is null"]);
        let s = pilqr_bt_set_joint_state(world.ptr, 0, q1.as_ptr(), ptr::null(), 1);
        expect_error(s, NULL, &[f, "qd is null"]);
        let s = pilqr_bt_set_joint_state(world.ptr, 0, [f64::NAN].as_ptr(), qd1.as_ptr(), 1);
        expect_error(s, INVALID, &[f, "q[0] is not finite"]);
        let s = pilqr_bt_set_joint_state(world.ptr, 0, q1.as_ptr(), [f64::INFINITY].as_ptr(), 1);
        expect_error(s, INVALID, &[f, "qd[0] is not finite"]);

        let f = "pilqr_bt_get_link_pose: ";
        let s = pilqr_bt_get_link_pose(ptr::null(), 0, 0, p.as_mut_ptr(), r.as_mut_ptr());
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_get_link_pose(world.ptr, 5, 0, p.as_mut_ptr(), r.as_mut_ptr());
        expect_error(s, RANGE, &[f, mb_range]);
        let s = pilqr_bt_get_link_pose(world.ptr, 0, 1, p.as_mut_ptr(), r.as_mut_ptr());
        expect_error(
            s,
            RANGE,
            &[f, "link 1 out of range (the multibody has 1 links)"],
        );
        let s = pilqr_bt_get_link_pose(world.ptr, 0, -1, p.as_mut_ptr(), r.as_mut_ptr());
        expect_error(s, RANGE, &[f, "link -1 out of range"]);
        let s = pilqr_bt_get_link_pose(world.ptr, 0, 0, ptr::null_mut(), r.as_mut_ptr());
        assert_eq!(s, PILQR_BT_OK);
        let s = pilqr_bt_get_link_pose(world.ptr, 0, 0, p.as_mut_ptr(), ptr::null_mut());
        assert_eq!(s, PILQR_BT_OK);

        let f = "pilqr_bt_contact_count: ";
        let s = pilqr_bt_contact_count(ptr::null(), 0.0, &mut count);
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_contact_count(world.ptr, 0.0, ptr::null_mut());
        expect_error(s, NULL, &[f, "out_count is null"]);
        let s = pilqr_bt_contact_count(world.ptr, f64::NAN, &mut count);
        expect_error(s, INVALID, &[f, "margin is not finite"]);
        assert_eq!(count, -1, "written on failure");

        let f = "pilqr_bt_solver_fallbacks: ";
        let s = pilqr_bt_solver_fallbacks(ptr::null(), &mut count);
        expect_error(s, NULL, &[f, "world is null"]);
        let s = pilqr_bt_solver_fallbacks(world.ptr, ptr::null_mut());
        expect_error(s, NULL, &[f, "out_count is null"]);
    }
    // A failed call changed nothing: the state is still the one set before (q = 0), not 0.1 or
    // NaN, and the next step is fine.
    let (q_now, qd_now) = world.state(0, 1);
    assert_eq!((q_now[0], qd_now[0]), (0.0, 0.0));
    world.step();
    assert_eq!(last_error(), "");
}

/// A world with an armature-dominated two-link arm (implicit damping, a limit on the elbow,
/// sphere colliders) swinging down onto the floor and into a static box beside it, and a slider
/// driven into the same box, under torques that depend on the step only. Returns every joint
/// state, link pose and contact count, as bits.
fn run(variant: f64, steps: usize) -> Vec<u64> {
    let world = World::new(&world_desc([0.0, 0.0, -G], 0.002));
    world.add_static(&floor(), 1, 1);
    world.add_static(
        &shape(
            PILQR_BT_BOX,
            [0.05, 0.05, 0.05],
            [-0.3, 0.0, 0.05],
            quat([0.0, 0.0, 1.0], 0.3),
        ),
        1,
        1,
    );
    let ball = [sphere(0.04, [0.0; 3])];
    let y = [0.0, 1.0, 0.0];
    let mut arm = [
        with_shapes(
            revolute(-1, 0.3, [1e-3; 3], y, [0.0, 0.0, 0.45], [0.0, 0.0, -0.2]),
            &ball,
            1,
            1,
        ),
        with_shapes(
            revolute(0, 0.2, [5e-4; 3], y, [0.0, 0.0, -0.2], [0.0, 0.0, -0.15]),
            &ball,
            1,
            1,
        ),
    ];
    arm[0].armature = 0.1;
    arm[1].armature = 0.04;
    arm[0].damping = 0.05;
    arm[1].damping = 0.02;
    arm[1].limited = 1;
    arm[1].lower = -1.0;
    arm[1].upper = 1.0;
    let a = world.add(&arm);
    let slider = with_shapes(
        prismatic(
            -1,
            0.2,
            [1e-4; 3],
            [1.0, 0.0, 0.0],
            [-0.6, 0.0, 0.05],
            [0.0; 3],
        ),
        &ball,
        1,
        1,
    );
    let s = world.add(&[slider]);
    world.set_state(a, &[1.2 + variant, -0.4], &[0.0, 0.0]);
    let (mut out, mut max_contacts) = (Vec::new(), 0);
    for k in 0..steps {
        let t = k as f64 * 0.002;
        world.torques(a, &[-0.5 * (3.0 * t).cos(), (5.0 * t + variant).sin()]);
        world.torques(s, &[1.0]);
        world.step();
        let (q, qd) = world.state(a, 2);
        let (qs, qds) = world.state(s, 1);
        out.extend(
            q.iter()
                .chain(&qd)
                .chain(&qs)
                .chain(&qds)
                .map(|v| v.to_bits()),
        );
        for (mb, link) in [(a, 0), (a, 1), (s, 0)] {
            let (p, r) = world.pose(mb, link);
            out.extend(p.iter().chain(&r).map(|v| v.to_bits()));
        }
        let contacts = world.contacts(1e-3);
        out.push(contacts as u64);
        max_contacts = max_contacts.max(contacts);
    }
    eprintln!("determinism scene, variant {variant}: up to {max_contacts} contacts at once");
    assert!(max_contacts > 1, "at most {max_contacts} contacts");
    out
}

#[test]
fn two_threads_match_serial_bit_for_bit() {
    let steps = 400;
    let serial = [run(0.0, steps), run(0.3, steps)];
    let threads = std::thread::scope(|s| {
        let a = s.spawn(|| run(0.0, steps));
        let b = s.spawn(|| run(0.3, steps));
        [a.join().unwrap(), b.join().unwrap()]
    });
    assert_ne!(serial[0], serial[1]);
    assert!(
        serial == threads,
        "threaded results differ from serial ones"
    );
    // Worlds created here and moved to other threads step identically too.
    let worlds: Vec<World> = (0..2)
        .map(|_| World::new(&world_desc([0.0, 0.0, -G], 0.002)))
        .collect();
    let results: Vec<Vec<u64>> = std::thread::scope(|s| {
        let handles: Vec<_> = worlds
            .into_iter()
            .map(|w| {
                s.spawn(move || {
                    let mut l = revolute(
                        -1,
                        1.0,
                        [0.01; 3],
                        [0.0, 1.0, 0.0],
                        [0.0; 3],
                        [0.0, 0.0, -0.5],
                    );
                    l.armature = 0.1;
                    l.damping = 0.2;
                    let b = w.add(&[l]);
                    w.set_state(b, &[0.2], &[0.0]);
                    let mut bits = Vec::new();
                    for _ in 0..100 {
                        w.step();
                        let (q, qd) = w.state(b, 1);
                        bits.extend([q[0].to_bits(), qd[0].to_bits()]);
                    }
                    assert!(w.state(b, 1).0[0] < 0.2);
                    bits
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(results[0], results[1]);
}
