//! The shim against analytic mechanics and its own contract: a pendulum's small-angle period and
//! energy, a two-link chain's joint-space response against the analytic mass matrix, a box coming
//! to rest on a plane, errors on bad input, the scalar size, and bit-identical results on two
//! threads. No test is timed.

use bullet_sys::*;
use std::f64::consts::PI;
use std::ptr;

const G: f64 = 9.81;

/// A world owned by a test: destroyed on drop.
struct World(*mut pilqr_bt_world);

impl World {
    fn new(gz: f64, h: f64) -> World {
        let mut w = ptr::null_mut();
        // SAFETY: `w` is valid for one pointer write.
        let s = unsafe { pilqr_bt_world_create(0.0, 0.0, gz, h, &mut w) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        World(w)
    }

    fn add_chain(&self, links: &[pilqr_bt_link]) -> Result<i32, (pilqr_bt_status, String)> {
        let desc = chain_desc(links);
        let mut index = -1;
        // SAFETY: the world is live and used on this thread only; `desc.links` points to
        // `num_links` links that outlive the call; `index` is writable.
        let s = unsafe { pilqr_bt_add_chain(self.0, &desc, &mut index) };
        if s == PILQR_BT_OK {
            Ok(index)
        } else {
            Err((s, last_error()))
        }
    }

    fn step(&self) {
        // SAFETY: the world is live and used on this thread only.
        let s = unsafe { pilqr_bt_step(self.0) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    fn torques(&self, chain: i32, tau: &[f64]) {
        // SAFETY: the world is live; `tau` is valid for `tau.len()` reads.
        let s =
            unsafe { pilqr_bt_set_joint_torques(self.0, chain, tau.as_ptr(), tau.len() as i32) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    fn joints(&self, chain: i32, n: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
        // SAFETY: the world is live; `q` and `qd` are valid for `n` writes each.
        let s = unsafe {
            pilqr_bt_get_joint_state(self.0, chain, q.as_mut_ptr(), qd.as_mut_ptr(), n as i32)
        };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
        (q, qd)
    }

    fn set_joints(&self, chain: i32, q: &[f64], qd: &[f64]) {
        assert_eq!(q.len(), qd.len());
        // SAFETY: the world is live; `q` and `qd` are valid for `q.len()` reads each.
        let s = unsafe {
            pilqr_bt_set_joint_state(self.0, chain, q.as_ptr(), qd.as_ptr(), q.len() as i32)
        };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }

    /// Position, quaternion (x, y, z, w), linear and angular velocity of a box.
    fn box_state(&self, b: i32) -> [f64; 13] {
        let mut s = [0.0; 13];
        let (p, rest) = s.split_at_mut(3);
        let (r, rest) = rest.split_at_mut(4);
        let (v, w) = rest.split_at_mut(3);
        // SAFETY: the world is live; the four outputs are valid for 3, 4, 3 and 3 writes.
        let status = unsafe {
            pilqr_bt_get_box_state(
                self.0,
                b,
                p.as_mut_ptr(),
                r.as_mut_ptr(),
                v.as_mut_ptr(),
                w.as_mut_ptr(),
            )
        };
        assert_eq!(status, PILQR_BT_OK, "{}", last_error());
        s
    }
}

impl Drop for World {
    fn drop(&mut self) {
        // SAFETY: the handle is live and not used after this.
        let s = unsafe { pilqr_bt_world_destroy(self.0) };
        assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    }
}

// SAFETY: a world is used by one thread at a time (it is moved, never shared), which the shim
// allows: distinct worlds share nothing but the mutex around creation and destruction.
unsafe impl Send for World {}

fn chain_desc(links: &[pilqr_bt_link]) -> pilqr_bt_chain_desc {
    pilqr_bt_chain_desc {
        base_position: [0.0, 0.0, 1.0],
        base_orientation: [0.0, 0.0, 0.0, 1.0],
        links: links.as_ptr(),
        num_links: links.len() as i32,
    }
}

/// A revolute link about `axis` whose COM lies `to_com` from its joint, which lies `to_joint`
/// from its parent's COM; collides with nothing.
fn link(
    parent: i32,
    mass: f64,
    inertia: [f64; 3],
    axis: [f64; 3],
    to_joint: [f64; 3],
    to_com: [f64; 3],
) -> pilqr_bt_link {
    pilqr_bt_link {
        parent,
        mass,
        inertia,
        rot_parent_to_this: [0.0, 0.0, 0.0, 1.0],
        axis,
        parent_to_joint: to_joint,
        joint_to_com: to_com,
        damping: 0.0,
        collider_radius: 0.01,
        friction: 0.0,
        group: 1,
        mask: 0,
    }
}

#[test]
fn scalar_is_double() {
    // SAFETY: no arguments, no preconditions.
    let size = unsafe { pilqr_bt_scalar_size() };
    assert_eq!(size, 8);
    assert_eq!(size as usize, std::mem::size_of::<f64>());
}

/// A pendulum: 1 kg at L = 0.5 m below a hinge about y, I_yy = 0.01 kg m² about its COM, released
/// from 0.05 rad. Small-angle period T = 2π √(J / (m g L)), J = I_yy + m L²; the energy
/// ½ J q̇² + m g L (1 − cos q) stays put over a period (semi-implicit Euler at h = 0.002).
#[test]
fn pendulum_period_and_energy() {
    let (m, l, iyy, h, q0) = (1.0, 0.5, 0.01, 0.002, 0.05);
    let world = World::new(-G, h);
    let c = world
        .add_chain(&[link(
            -1,
            m,
            [0.01, iyy, 0.01],
            [0.0, 1.0, 0.0],
            [0.0; 3],
            [0.0, 0.0, -l],
        )])
        .unwrap();
    world.set_joints(c, &[q0], &[0.0]);
    let j = iyy + m * l * l;
    let period = 2.0 * PI * (j / (m * G * l)).sqrt();
    let energy = |q: f64, qd: f64| 0.5 * j * qd * qd + m * G * l * (1.0 - q.cos());
    let e0 = energy(q0, 0.0);
    // Downward zero crossings of q (from + to −), interpolated linearly within the step.
    let mut crossings = Vec::new();
    let (mut prev, mut max_energy_err) = (q0, 0.0f64);
    let steps = (2.5 * period / h) as usize;
    for k in 1..=steps {
        world.step();
        let (q, qd) = world.joints(c, 1);
        if prev > 0.0 && q[0] <= 0.0 {
            crossings.push(h * ((k - 1) as f64 + prev / (prev - q[0])));
        }
        prev = q[0];
        if (k as f64) * h <= period {
            max_energy_err = max_energy_err.max((energy(q[0], qd[0]) - e0).abs() / e0);
        }
    }
    assert!(crossings.len() >= 2, "crossings {crossings:?}");
    let measured = crossings[1] - crossings[0];
    let err = (measured - period).abs() / period;
    eprintln!(
        "pendulum: period {measured:.5} s against {period:.5} s (relative error {err:.2e}); \
         energy within {max_energy_err:.2e} relative over a period"
    );
    assert!(err < 0.02, "period {measured} against {period}");
    assert!(max_energy_err < 0.01, "energy drift {max_energy_err}");
}

/// A planar two-link chain (hinges about z, no gravity) at q = (0.3, −0.7) from rest: one step of
/// a unit torque gives q̇ = h M(q)⁻¹ τ for the analytic mass matrix
/// M₁₁ = I₁ + I₂ + m₁c₁² + m₂(l₁² + c₂² + 2 l₁ c₂ cos q₂), M₁₂ = I₂ + m₂(c₂² + l₁ c₂ cos q₂),
/// M₂₂ = I₂ + m₂ c₂².
#[test]
fn two_link_response_matches_analytic_mass_matrix() {
    let (m1, m2, l1, c1, c2, i1, i2, h) = (1.2, 0.7, 0.4, 0.18, 0.15, 0.011, 0.004, 0.002);
    let q = [0.3f64, -0.7];
    let z = [0.0, 0.0, 1.0];
    let links = [
        link(-1, m1, [0.02, 0.02, i1], z, [0.0; 3], [c1, 0.0, 0.0]),
        link(
            0,
            m2,
            [0.01, 0.01, i2],
            z,
            [l1 - c1, 0.0, 0.0],
            [c2, 0.0, 0.0],
        ),
    ];
    let cq2 = q[1].cos();
    let m11 = i1 + i2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * cq2);
    let m12 = i2 + m2 * (c2 * c2 + l1 * c2 * cq2);
    let m22 = i2 + m2 * c2 * c2;
    let det = m11 * m22 - m12 * m12;
    let mut worst = 0.0f64;
    for tau in [[1.0, 0.0], [0.0, 1.0]] {
        let world = World::new(0.0, h);
        let c = world.add_chain(&links).unwrap();
        world.set_joints(c, &q, &[0.0, 0.0]);
        world.torques(c, &tau);
        world.step();
        let (_, qd) = world.joints(c, 2);
        let acc = [qd[0] / h, qd[1] / h];
        let expected = [
            (m22 * tau[0] - m12 * tau[1]) / det,
            (-m12 * tau[0] + m11 * tau[1]) / det,
        ];
        let norm = expected[0].hypot(expected[1]);
        let err = (acc[0] - expected[0]).hypot(acc[1] - expected[1]) / norm;
        eprintln!(
            "two-link, tau = {tau:?}: q̈ = {acc:?}, M⁻¹τ = {expected:?}, relative error {err:.2e}"
        );
        worst = worst.max(err);
        // The torque acted for one step only: the next step, free of torque, keeps q̇ (no gravity,
        // velocity-dependent terms of order h).
        world.step();
        let (_, qd2) = world.joints(c, 2);
        assert!((qd2[0] - qd[0]).abs() < 1e-2 * qd[0].abs().max(qd[1].abs()));
    }
    assert!(worst < 1e-3, "relative error {worst}");
}

/// Joint damping c is the torque −c·q̇ applied before each step: with no gravity a single link
/// spinning at q̇₀ follows the explicit recursion q̇ₖ₊₁ = q̇ₖ (1 − h c / J), J = I_yy + m L².
#[test]
fn joint_damping_is_a_torque() {
    let (m, l, iyy, c, h, qd0) = (0.8, 0.3, 0.02, 0.05, 0.002, 1.5);
    let world = World::new(0.0, h);
    let mut damped = link(
        -1,
        m,
        [0.01, iyy, 0.01],
        [0.0, 1.0, 0.0],
        [0.0; 3],
        [0.0, 0.0, -l],
    );
    damped.damping = c;
    let ch = world.add_chain(&[damped]).unwrap();
    world.set_joints(ch, &[0.0], &[qd0]);
    let j = iyy + m * l * l;
    let mut expected = qd0;
    for _ in 0..200 {
        world.step();
        expected *= 1.0 - h * c / j;
    }
    let (_, qd) = world.joints(ch, 1);
    eprintln!("damping: q̇ = {} after 0.4 s, recursion {expected}", qd[0]);
    assert!(
        (qd[0] - expected).abs() < 1e-9 * qd0,
        "{} against {expected}",
        qd[0]
    );
}

/// A 0.1 m box (0.5 kg, margin 0.001 m, friction 0.5) dropped from 0.3 m onto the plane z = 0
/// comes to rest on it with its centre at its half size.
#[test]
fn box_comes_to_rest_on_plane() {
    let world = World::new(-G, 0.002);
    let plane = pilqr_bt_plane_desc {
        normal: [0.0, 0.0, 1.0],
        constant: 0.0,
        friction: 0.5,
        margin: 0.001,
        group: 1,
        mask: -1,
    };
    // SAFETY: the world is live; `plane` is a valid description.
    let s = unsafe { pilqr_bt_add_plane(world.0, &plane) };
    assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    let half = 0.05;
    let desc = pilqr_bt_box_desc {
        half_extents: [half; 3],
        mass: 0.5,
        position: [0.0, 0.0, 0.3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        friction: 0.5,
        margin: 0.001,
        group: 1,
        mask: -1,
    };
    let mut b = -1;
    // SAFETY: the world is live; `desc` is valid and `b` writable.
    let s = unsafe { pilqr_bt_add_box(world.0, &desc, &mut b) };
    assert_eq!(s, PILQR_BT_OK, "{}", last_error());
    assert_eq!(b, 0);
    for _ in 0..1500 {
        world.step();
    }
    let st = world.box_state(b);
    let speed = st[7..10]
        .iter()
        .chain(&st[10..13])
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    let mut contacts = 0;
    // SAFETY: the world is live; `contacts` is writable.
    let status = unsafe { pilqr_bt_contact_count(world.0, &mut contacts) };
    assert_eq!(status, PILQR_BT_OK);
    eprintln!(
        "box: rest height {:.6} m (half size {half}), |v| + |w| = {speed:.2e}, {contacts} contacts, \
         position {:?}, orientation {:?}",
        st[2],
        &st[0..3],
        &st[3..7]
    );
    assert!((st[2] - half).abs() < 3e-3, "height {}", st[2]);
    assert!(speed < 1e-2, "still moving: {speed}");
    assert!(contacts >= 1);
}

#[test]
fn bad_input_is_an_error_with_a_message() {
    let world = World::new(-G, 0.002);
    let y = [0.0, 1.0, 0.0];
    let good = link(-1, 1.0, [0.01; 3], y, [0.0; 3], [0.0, 0.0, -0.5]);

    let mut orphan = good;
    orphan.parent = 3;
    let (s, msg) = world.add_chain(&[good, orphan]).unwrap_err();
    assert_eq!(s, PILQR_BT_ERR_RANGE);
    assert!(
        msg.contains("link 1") && msg.contains("parent index 3 out of range"),
        "{msg}"
    );

    let mut massless = good;
    massless.mass = -1.0;
    let (s, msg) = world.add_chain(&[massless]).unwrap_err();
    assert_eq!(s, PILQR_BT_ERR_INVALID);
    assert!(msg.contains("link 0: mass must be positive"), "{msg}");

    let mut zero_axis = good;
    zero_axis.axis = [0.0; 3];
    let (s, msg) = world.add_chain(&[zero_axis]).unwrap_err();
    assert_eq!(s, PILQR_BT_ERR_INVALID);
    assert!(msg.contains("axis must be non-zero"), "{msg}");

    // Nothing was added by the failed calls: the first chain gets index 0.
    assert_eq!(world.add_chain(&[good]), Ok(0));
    assert_eq!(last_error(), "");

    // SAFETY: null worlds and null outputs are allowed and reported.
    unsafe {
        assert_eq!(pilqr_bt_step(ptr::null_mut()), PILQR_BT_ERR_NULL);
        assert_eq!(last_error(), "pilqr_bt_step: world is null");
        let mut q = [0.0];
        let s = pilqr_bt_get_joint_state(ptr::null(), 0, q.as_mut_ptr(), ptr::null_mut(), 1);
        assert_eq!(s, PILQR_BT_ERR_NULL);
        assert!(last_error().contains("world is null"));
        let mut out = ptr::null_mut();
        assert_eq!(
            pilqr_bt_world_create(0.0, 0.0, -G, 0.0, &mut out),
            PILQR_BT_ERR_INVALID
        );
        assert!(
            last_error().contains("step h must be positive"),
            "{}",
            last_error()
        );
        assert!(out.is_null());
        assert_eq!(
            pilqr_bt_world_create(0.0, 0.0, -G, 0.01, ptr::null_mut()),
            PILQR_BT_ERR_NULL
        );
        assert!(last_error().contains("out is null"));
        // Wrong chain index and wrong joint count.
        let s = pilqr_bt_get_joint_state(world.0, 5, q.as_mut_ptr(), ptr::null_mut(), 1);
        assert_eq!(s, PILQR_BT_ERR_RANGE);
        assert!(
            last_error().contains("chain index 5 out of range"),
            "{}",
            last_error()
        );
        let s = pilqr_bt_set_joint_torques(world.0, 0, [1.0, 2.0].as_ptr(), 2);
        assert_eq!(s, PILQR_BT_ERR_RANGE);
        assert!(
            last_error().contains("n = 2 but the chain has 1 joints"),
            "{}",
            last_error()
        );
        let s = pilqr_bt_set_joint_torques(world.0, 0, [f64::NAN].as_ptr(), 1);
        assert_eq!(s, PILQR_BT_ERR_INVALID);
        assert!(
            last_error().contains("tau[0] is not finite"),
            "{}",
            last_error()
        );
        let mut st = [0.0; 3];
        let s = pilqr_bt_get_box_state(
            world.0,
            0,
            st.as_mut_ptr(),
            ptr::null_mut(),
            ptr::null_mut(),
            ptr::null_mut(),
        );
        assert_eq!(s, PILQR_BT_ERR_RANGE);
        assert!(
            last_error().contains("box index 0 out of range"),
            "{}",
            last_error()
        );
        // Destroying null is a no-op.
        assert_eq!(pilqr_bt_world_destroy(ptr::null_mut()), PILQR_BT_OK);
    }
}

/// A world with a two-link arm hanging over a plane, a box on the plane that the arm can hit
/// (colliders in group 1, mask all), driven by a torque sequence that depends on the step only.
/// Returns every joint and box state bit pattern.
fn run(variant: f64, steps: usize) -> Vec<u64> {
    let world = World::new(-G, 0.002);
    let plane = pilqr_bt_plane_desc {
        normal: [0.0, 0.0, 1.0],
        constant: 0.0,
        friction: 0.7,
        margin: 0.001,
        group: 1,
        mask: -1,
    };
    // SAFETY: the world is live; `plane` is valid.
    assert_eq!(unsafe { pilqr_bt_add_plane(world.0, &plane) }, PILQR_BT_OK);
    let y = [0.0, 1.0, 0.0];
    let mut links = [
        link(-1, 1.0, [0.01; 3], y, [0.0; 3], [0.0, 0.0, -0.3]),
        link(0, 0.5, [0.005; 3], y, [0.0, 0.0, -0.3], [0.0, 0.0, -0.25]),
    ];
    for l in &mut links {
        l.mask = -1;
        l.collider_radius = 0.05;
        l.damping = 0.05;
    }
    // The base at 0.75 m: the arm (reach 0.85 m + 0.05 m spheres) strikes the plane and the box.
    let mut chain = chain_desc(&links);
    chain.base_position = [0.0, 0.0, 0.75];
    let mut c = -1;
    // SAFETY: the world is live; `chain.links` points to the two links; `c` is writable.
    let status = unsafe { pilqr_bt_add_chain(world.0, &chain, &mut c) };
    assert_eq!(status, PILQR_BT_OK);
    let desc = pilqr_bt_box_desc {
        half_extents: [0.05, 0.05, 0.05],
        mass: 0.3,
        position: [0.1, 0.0, 0.05],
        orientation: [0.0, 0.0, 0.0, 1.0],
        friction: 0.7,
        margin: 0.001,
        group: 1,
        mask: -1,
    };
    let mut b = -1;
    // SAFETY: the world is live; `desc` is valid and `b` writable.
    let status = unsafe { pilqr_bt_add_box(world.0, &desc, &mut b) };
    assert_eq!(status, PILQR_BT_OK);
    world.set_joints(c, &[0.8 + variant, -0.4], &[0.0, 0.0]);
    let (mut out, mut max_contacts) = (Vec::new(), 0);
    for k in 0..steps {
        let t = k as f64 * 0.002;
        world.torques(c, &[2.0 * (3.0 * t).sin(), -(5.0 * t + variant).cos()]);
        world.step();
        let (q, qd) = world.joints(c, 2);
        out.extend(q.iter().chain(&qd).map(|v| v.to_bits()));
        out.extend(world.box_state(b).iter().map(|v| v.to_bits()));
        let mut contacts = 0;
        // SAFETY: the world is live; `contacts` is writable.
        let status = unsafe { pilqr_bt_contact_count(world.0, &mut contacts) };
        assert_eq!(status, PILQR_BT_OK);
        max_contacts = max_contacts.max(contacts);
    }
    // The box on the plane alone has at most 4 contact points: the arm touched something.
    assert!(max_contacts > 4, "at most {max_contacts} contacts");
    out
}

#[test]
fn two_threads_match_serial_bit_for_bit() {
    let steps = 600;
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
    // Worlds moved to other threads after creation step identically too.
    let worlds: Vec<World> = (0..2).map(|_| World::new(-G, 0.002)).collect();
    std::thread::scope(|s| {
        for w in worlds {
            s.spawn(move || {
                let c = w
                    .add_chain(&[link(
                        -1,
                        1.0,
                        [0.01; 3],
                        [0.0, 1.0, 0.0],
                        [0.0; 3],
                        [0.0, 0.0, -0.5],
                    )])
                    .unwrap();
                w.set_joints(c, &[0.2], &[0.0]);
                for _ in 0..100 {
                    w.step();
                }
                assert!(w.joints(c, 1).0[0] < 0.2);
            });
        }
    });
}
