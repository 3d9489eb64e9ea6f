//! Mass properties of solid primitives at a density, as MuJoCo computes them for
//! `inertiafromgeom` (docs/tasks.md §0.6-7): the tasks give the engines explicit inertias, so
//! parts the reference sizes by density (finger segments, the door's handle, the plug) are
//! computed here once.
//!
//! * Box of full sides `a, b, c`: `m = ρ a b c`, `I = m/12 · (b² + c², a² + c², a² + b²)`.
//! * Capsule of radius `r` and cylinder length `h` (MuJoCo's formula: a cylinder plus two
//!   hemispheres whose moments are taken about the capsule's centre):
//!   `m_c = ρ π r² h`, `m_s = ρ 4/3 π r³`, `m = m_c + m_s`,
//!   `I_axial = m_c r²/2 + m_s · 2r²/5`,
//!   `I_⊥ = m_c (3r² + h²)/12 + m_s (2r²/5 + h²/4 + 3hr/8)`.

use nalgebra::{Matrix3, Point3, Vector3};
use physics::Inertial;

/// A solid box of half extents `half` and density `density` centred on its body's origin,
/// axes along the body's.
pub fn solid_box(density: f64, half: [f64; 3]) -> Inertial {
    let [a, b, c] = half.map(|h| 2.0 * h);
    let m = density * a * b * c;
    let i = [b * b + c * c, a * a + c * c, a * a + b * b].map(|s| m * s / 12.0);
    Inertial::diagonal(m, Vector3::zeros(), Vector3::from(i))
}

/// A solid box as [`solid_box`], centred at `centre` of its body's frame (axes along the body's).
pub fn solid_box_at(density: f64, half: [f64; 3], centre: [f64; 3]) -> Inertial {
    Inertial {
        com: Vector3::from(centre),
        ..solid_box(density, half)
    }
}

/// A solid capsule of `radius` whose axis runs from `a` to `b` (MuJoCo `fromto`), density
/// `density`: MuJoCo's capsule mass and moments (module doc), centre of mass at the axis's
/// midpoint, the tensor expressed in the body's axes, `I = I_⊥ 𝟙 + (I_axial − I_⊥) n nᵀ` with
/// `n` the unit axis. A zero-length axis gives a sphere.
pub fn capsule(density: f64, a: Point3<f64>, b: Point3<f64>, radius: f64) -> Inertial {
    let d = b - a;
    let h = d.norm();
    let r2 = radius * radius;
    let m_c = density * std::f64::consts::PI * r2 * h;
    let m_s = density * 4.0 * std::f64::consts::PI * r2 * radius / 3.0;
    let axial = m_c * r2 / 2.0 + m_s * 2.0 * r2 / 5.0;
    let perp = m_c * (3.0 * r2 + h * h) / 12.0
        + m_s * (2.0 * r2 / 5.0 + h * h / 4.0 + 3.0 * h * radius / 8.0);
    let n = if h > 0.0 { d / h } else { Vector3::x() };
    Inertial {
        mass: m_c + m_s,
        com: (a.coords + b.coords) / 2.0,
        inertia: Matrix3::identity() * perp + n * n.transpose() * (axial - perp),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The door's finger (docs/tasks.md §3.1: capsule x 0→0.15, r 0.015, MuJoCo's 0.12017 kg,
    /// moments 1.32e-5 and 2.975e-4) and a hand computation for a tilted segment.
    #[test]
    fn capsule_matches_mujoco_and_a_hand_computation() {
        let f = capsule(1000.0, Point3::origin(), Point3::new(0.15, 0.0, 0.0), 0.015);
        assert!((f.mass - 0.12017).abs() < 5e-6, "{}", f.mass);
        assert!((f.inertia[(0, 0)] - 1.32e-5).abs() < 5e-8);
        assert!((f.inertia[(1, 1)] - 2.975e-4).abs() < 5e-8);
        assert!((f.inertia[(2, 2)] - 2.975e-4).abs() < 5e-8);
        assert_eq!(f.com, Vector3::new(0.075, 0.0, 0.0));
        // A finger segment of the 7-DoF arm (docs/tasks.md §4: ≈ 0.033 kg), axis in the x–y
        // plane: by hand, h = |(0.09137, 0.00495)|, r = 0.01.
        let (dx, dy, r) = (0.09137, 0.00495, 0.01);
        let g = capsule(1000.0, Point3::origin(), Point3::new(dx, dy, 0.0), r);
        let h: f64 = (dx * dx + dy * dy).sqrt();
        let pi = std::f64::consts::PI;
        let (mc, ms) = (1000.0 * pi * r * r * h, 1000.0 * 4.0 / 3.0 * pi * r * r * r);
        assert!((g.mass - (mc + ms)).abs() < 1e-15);
        assert!((g.mass - 0.033).abs() < 2e-4, "{}", g.mass);
        let axial = mc * r * r / 2.0 + ms * 0.4 * r * r;
        let perp = mc * (3.0 * r * r + h * h) / 12.0
            + ms * (0.4 * r * r + h * h / 4.0 + 3.0 * h * r / 8.0);
        let (c, s) = (dx / h, dy / h);
        let want = [
            [axial * c * c + perp * s * s, (axial - perp) * c * s, 0.0],
            [(axial - perp) * c * s, axial * s * s + perp * c * c, 0.0],
            [0.0, 0.0, perp],
        ];
        for (i, row) in want.iter().enumerate() {
            for (j, w) in row.iter().enumerate() {
                assert!((g.inertia[(i, j)] - w).abs() < 1e-15, "I[{i},{j}]");
            }
        }
        assert!((g.com - Vector3::new(dx / 2.0, dy / 2.0, 0.0)).norm() < 1e-17);
    }

    #[test]
    fn box_moments_are_the_solid_box_formula() {
        let b = solid_box_at(500.0, [0.1, 0.01, 0.03], [0.1, 0.0, -0.8]);
        let m = 500.0 * 0.2 * 0.02 * 0.06;
        assert!((b.mass - m).abs() < 1e-15);
        assert!((b.inertia[(0, 0)] - m * (0.02f64.powi(2) + 0.06f64.powi(2)) / 12.0).abs() < 1e-18);
        assert!((b.inertia[(2, 2)] - m * (0.2f64.powi(2) + 0.02f64.powi(2)) / 12.0).abs() < 1e-18);
        assert_eq!(b.inertia[(0, 1)], 0.0);
        assert_eq!(b.com, Vector3::new(0.1, 0.0, -0.8));
    }
}
