//! Per-body gravity compensation and per-geom contact materials (docs/engines.md §2.1): the
//! shared scenes of `physics::conformance` against their analytic values.
//!
//! One file for every backend: each backend's test binary includes it
//! (`#[path = "../../../physics/tests/backend/materials.rs"] mod materials;`) beside a
//! `common` module with `build(&Scene) -> impl World` and `solver_is_exact(&world, what)`.

use crate::common::{build, solver_is_exact};
use physics::conformance::*;
use physics::World;

/// Semi-implicit Euler from rest under a constant acceleration `a` (along −z): after `n`
/// steps `q̇ = −a h n` and `q = −a h² n (n + 1) / 2`.
fn euler_fall(a: f64, n: usize) -> (f64, f64) {
    let n = n as f64;
    (-a * H * H * n * (n + 1.0) / 2.0, -a * H * n)
}

#[test]
fn gravcomp_scales_the_fall() {
    let n = 200;
    for gravcomp in [0.0, 0.25, 0.5, 1.0] {
        let mut w = build(&gravcomp_slide(gravcomp));
        for _ in 0..n {
            w.step(&[0.0]).unwrap();
        }
        let s = w.joint_state();
        let (q, qd) = euler_fall((1.0 - gravcomp) * G, n);
        println!(
            "gravcomp {gravcomp}: q {} (Euler {q}), q̇ {} (Euler {qd})",
            s.q[0], s.qd[0]
        );
        if gravcomp == 1.0 {
            assert_eq!(
                (s.q[0], s.qd[0]),
                (0.0, 0.0),
                "gravity-free: exactly at rest"
            );
        } else {
            assert!((s.q[0] - q).abs() <= 1e-9 * q.abs(), "{} vs {q}", s.q[0]);
            assert!(
                (s.qd[0] - qd).abs() <= 1e-9 * qd.abs(),
                "{} vs {qd}",
                s.qd[0]
            );
        }
    }
}

#[test]
fn gravcomp_of_welded_bodies_acts_at_each_centre_of_mass() {
    // One physics step from rest: q̇ = h τ / (M + A), τ the uncompensated weights' torque.
    for (rod, weight) in [(1.0, 0.0), (0.0, 1.0), (0.5, 0.25), (0.0, 0.0), (1.0, 1.0)] {
        let mut w = build(&gravcomp_lever(rod, weight));
        let m = w.model().mass_matrix(&[0.0]).unwrap()[(0, 0)];
        w.step(&[0.0]).unwrap();
        let got = w.joint_state().qd[0];
        let want = H * lever_torque(rod, weight) / m;
        println!("lever gravcomp ({rod}, {weight}): q̇ {got:e}, h τ / M = {want:e}");
        if want == 0.0 {
            assert_eq!(got, 0.0, "fully compensated: exactly at rest");
        } else {
            assert!((got - want).abs() <= 1e-6 * want.abs(), "{got} vs {want}");
        }
    }
}

/// Slides the puck of `scene` at 2 m/s and checks μ g and v² / (2 μ g) within 1 % (the
/// Euler step slides `v h / 2` less: 0.15 % at μ = 0.15).
fn check_slide(scene: &physics::Scene, mu: f64) {
    let v0 = 2.0;
    let mut w = build(scene);
    let slide = slide_puck(&mut w, v0).unwrap();
    let (a, d) = (mu * G, v0 * v0 / (2.0 * mu * G));
    println!(
        "{}: deceleration {:.4} m/s² (μ g = {a:.4}, {:+.2} %), distance {:.4} m (v²/2μg = {d:.4}, \
         {:+.2} %), drift {:e}",
        scene.name,
        slide.deceleration,
        100.0 * (slide.deceleration / a - 1.0),
        slide.distance,
        100.0 * (slide.distance / d - 1.0),
        slide.drift
    );
    assert!((slide.deceleration - a).abs() <= 0.01 * a, "{slide:?}");
    assert!((slide.distance - d).abs() <= 0.01 * d, "{slide:?}");
    assert!(slide.drift < 1e-6, "{slide:?}");
    solver_is_exact(&w, &scene.name);
}

#[test]
fn puck_decelerates_at_its_geoms_friction() {
    // The puck's own μ 0.15 against a frictionless floor (and scene): max(0.15, 0).
    check_slide(&puck(Some(0.15), None, None), 0.15);
}

#[test]
fn pair_friction_is_the_larger_of_the_two_geoms() {
    // Floor 0.3 against the puck's 0.15: the floor wins; the scene's 0.05 loses to both.
    check_slide(&puck(Some(0.15), None, Some(0.3)), 0.3);
    let mut s = puck(Some(0.15), None, None);
    s.contact.friction = Some(0.05);
    check_slide(&s, 0.15);
    // No override at all: the scene's μ.
    let mut s = puck(None, None, None);
    s.contact.friction = Some(0.2);
    check_slide(&s, 0.2);
}

#[test]
fn wall_rebound_is_the_pairs_restitution() {
    // Velocity-level restitution: the rebound is e v, up to what the soft contact's push out of
    // its penetration (ERP) adds or the impact's few steps lose: within 2 % of v.
    let v0 = 1.0;
    for (wall, puck_e, e) in [(0.5, None, 0.5), (0.3, Some(0.8), 0.8), (0.0, None, 0.0)] {
        let mut w = build(&puck_and_wall(wall, puck_e));
        let v = rebound_puck(&mut w, v0).unwrap();
        println!(
            "wall e {wall}, puck e {puck_e:?}: rebound {:.4} v (pair e = {e})",
            -v / v0
        );
        assert!((-v / v0 - e).abs() <= 0.02, "rebound {v} for e = {e}");
        solver_is_exact(&w, &format!("wall e {wall}"));
    }
}

#[test]
fn the_scenes_own_materials_as_overrides_change_no_bit() {
    for scene in [create_drop(), puck(None, None, None)] {
        let overridden = with_scene_materials(scene.clone());
        assert_ne!(scene, overridden);
        let mut a = build(&scene);
        let mut b = build(&overridden);
        assert_eq!(
            rollout_bits(&mut a).unwrap(),
            rollout_bits(&mut b).unwrap(),
            "{}",
            scene.name
        );
    }
}

#[test]
fn material_and_gravcomp_scenes_repeat_bit_for_bit() {
    // A fresh world, the same world after a reset, and another fresh world agree exactly.
    let scene = puck(Some(0.15), Some(0.3), Some(0.3));
    let mut a = build(&scene);
    let first = slide_puck(&mut a, 2.0).unwrap();
    a.reset(&physics::JointState::at_rest(vec![0.0; 4]))
        .unwrap();
    assert_eq!(slide_puck(&mut a, 2.0).unwrap(), first);
    assert_eq!(slide_puck(&mut build(&scene), 2.0).unwrap(), first);
    let scene = puck_and_wall(0.5, Some(0.2));
    let v = rebound_puck(&mut build(&scene), 1.0).unwrap();
    assert_eq!(
        v.to_bits(),
        rebound_puck(&mut build(&scene), 1.0).unwrap().to_bits()
    );
    let lever = gravcomp_lever(0.5, 0.25);
    let (mut a, mut b) = (build(&lever), build(&lever));
    assert_eq!(rollout_bits(&mut a).unwrap(), rollout_bits(&mut b).unwrap());
}
