//! `dense::gemm::matmul` against a naive triple loop, at every SIMD level the CPU supports (each
//! giving the same bits), on random shapes that cover every block size of the kernel (row tails
//! 1 … 24, column chunks 8/4/2/1), strided views inside
//! larger matrices (whose surroundings, and with `Part::Lower` the upper triangle, must stay
//! untouched), transposed operands (faer's path), both accumulation modes, both parts, and
//! `matmul_symmetric_rhs` with NaN above the symmetric operand's diagonal and `matmul_upper_rhs`
//! with NaN below the triangular operand's (never to be read), and `matmul_lower_onto_packed`
//! against scaling the packed triangle into `dst` first.

use dense::gemm::{matmul, matmul_lower_onto_packed, matmul_symmetric_rhs, matmul_upper_rhs, Part};
use dense::{with_level, Level};
use faer::{Accum, Mat};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 400,
        rng_seed: RngSeed::Fixed(20_261_214),
        ..ProptestConfig::default()
    }
}

/// A deterministic pseudo-random matrix (entries in [−1, 1)).
fn filled(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    Mat::from_fn(rows, cols, |_, _| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    })
}

/// The shape of a product's `rhs`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum RhsKind {
    /// Every entry ([`matmul`]).
    General,
    /// Symmetric, given by its lower triangle ([`matmul_symmetric_rhs`]).
    Symmetric,
    /// Upper triangular ([`matmul_upper_rhs`]).
    Upper,
}

impl RhsKind {
    /// Whether the product reads `rhs`'s entry `(p, j)`.
    fn reads(self, p: usize, j: usize) -> bool {
        match self {
            RhsKind::General => true,
            RhsKind::Symmetric => p >= j,
            RhsKind::Upper => p <= j,
        }
    }
}

#[derive(Debug, Clone)]
struct Case {
    m: usize,
    n: usize,
    k: usize,
    /// Offsets of the views inside their parent matrices.
    off: (usize, usize),
    lhs_transposed: bool,
    rhs_transposed: bool,
    add: bool,
    lower: bool,
    /// Which entries of `rhs` (square unless `General`) the product reads.
    rhs: RhsKind,
    alpha: f64,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0usize..60,
        0usize..45,
        0usize..50,
        (0usize..3, 0usize..3),
        any::<(bool, bool, bool, bool)>(),
        prop_oneof![
            Just(RhsKind::General),
            Just(RhsKind::Symmetric),
            Just(RhsKind::Upper)
        ],
        prop_oneof![Just(1.0), Just(-1.0), -3.0..3.0f64],
        any::<u64>(),
    )
        .prop_map(|(m, n, k, off, (lt, rt, add, lower), rhs, alpha, seed)| {
            // A structured rhs is square (`k = n`); a lower-triangle dst is square (`n = m`).
            let n = if lower { m } else { n };
            let k = if rhs == RhsKind::General { k } else { n };
            Case {
                m,
                n,
                k,
                off,
                lhs_transposed: lt,
                rhs_transposed: rt,
                add,
                lower,
                rhs,
                alpha,
                seed,
            }
        })
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn agrees_with_the_naive_product(c in case()) {
        let (m, n, k) = (c.m, c.n, c.k);
        let (r0, c0) = c.off;
        // Parents one row and column larger than the views on each side.
        let lhs_parent = if c.lhs_transposed {
            filled(k + r0 + 1, m + c0 + 1, c.seed)
        } else {
            filled(m + r0 + 1, k + c0 + 1, c.seed)
        };
        let mut rhs_parent = if c.rhs_transposed {
            filled(n + r0 + 1, k + c0 + 1, c.seed ^ 1)
        } else {
            filled(k + r0 + 1, n + c0 + 1, c.seed ^ 1)
        };
        // NaN where a structured rhs must not be read: any read of it poisons the result.
        for p in 0..k {
            for j in 0..n {
                if !c.rhs.reads(p, j) {
                    let (i, jj) = if c.rhs_transposed { (j, p) } else { (p, j) };
                    rhs_parent[(i + r0, jj + c0)] = f64::NAN;
                }
            }
        }
        let lhs = if c.lhs_transposed {
            lhs_parent.submatrix(r0, c0, k, m).transpose()
        } else {
            lhs_parent.submatrix(r0, c0, m, k)
        };
        let rhs = if c.rhs_transposed {
            rhs_parent.submatrix(r0, c0, n, k).transpose()
        } else {
            rhs_parent.submatrix(r0, c0, k, n)
        };
        let before = filled(m + r0 + 1, n + c0 + 1, c.seed ^ 2);
        let product = match c.rhs {
            RhsKind::General => matmul,
            RhsKind::Symmetric => matmul_symmetric_rhs,
            RhsKind::Upper => matmul_upper_rhs,
        };
        // The product at every level this CPU supports: the same bits on each.
        let at_levels: Vec<Mat<f64>> = Level::supported()
            .into_iter()
            .map(|level| {
                let mut dst_parent = before.clone();
                with_level(level, || {
                    product(
                        dst_parent.submatrix_mut(r0, c0, m, n),
                        if c.add { Accum::Add } else { Accum::Replace },
                        lhs,
                        rhs,
                        c.alpha,
                        if c.lower { Part::Lower } else { Part::Full },
                    )
                });
                dst_parent
            })
            .collect();
        for other in &at_levels[1..] {
            for j in 0..n + c0 + 1 {
                for i in 0..m + r0 + 1 {
                    prop_assert_eq!(other[(i, j)].to_bits(), at_levels[0][(i, j)].to_bits(), "levels differ at ({}, {})", i, j);
                }
            }
        }
        let dst_parent = &at_levels[0];
        let rhs_at = |p: usize, j: usize| match c.rhs {
            RhsKind::General => rhs[(p, j)],
            RhsKind::Symmetric => rhs[(p.max(j), p.min(j))],
            RhsKind::Upper if p <= j => rhs[(p, j)],
            RhsKind::Upper => 0.0,
        };
        for j in 0..n + c0 + 1 {
            for i in 0..m + r0 + 1 {
                let got = dst_parent[(i, j)];
                let inside = (r0..r0 + m).contains(&i) && (c0..c0 + n).contains(&j);
                // A lower-triangle product leaves the entries above the diagonal untouched.
                let above = c.lower && inside && i - r0 < j - c0;
                if !inside || above {
                    prop_assert_eq!(got.to_bits(), before[(i, j)].to_bits(), "outside ({}, {})", i, j);
                    continue;
                }
                let (vi, vj) = (i - r0, j - c0);
                let mut want = 0.0;
                let mut scale = 0.0;
                for p in 0..k {
                    want += lhs[(vi, p)] * rhs_at(p, vj);
                    scale += (lhs[(vi, p)] * rhs_at(p, vj)).abs();
                }
                let base = if c.add { before[(i, j)] } else { 0.0 };
                let want = base + c.alpha * want;
                let tol = 1e-14 * (1.0 + base.abs() + c.alpha.abs() * scale);
                prop_assert!((got - want).abs() <= tol, "({}, {}): {} vs {}", vi, vj, got, want);
            }
        }
    }
}

/// `Replace` never reads the destination: NaN garbage there does not leak into the result.
#[test]
fn replace_ignores_nan_in_the_destination() {
    for (m, n, k) in [(36, 40, 36), (5, 3, 7), (24, 8, 1)] {
        let (a, b) = (filled(m, k, 3), filled(k, n, 4));
        let mut c = Mat::<f64>::from_fn(m, n, |_, _| f64::NAN);
        matmul(
            c.as_mut(),
            Accum::Replace,
            a.as_ref(),
            b.as_ref(),
            1.0,
            Part::Full,
        );
        let want = &a * &b;
        for j in 0..n {
            for i in 0..m {
                assert!((c[(i, j)] - want[(i, j)]).abs() < 1e-13, "({i}, {j})");
            }
        }
    }
}

/// On the kernel's path (contiguous columns), at every level, the symmetric-operand product is
/// bit for bit the product with the mirrored operand: the same sums in the same order.
#[test]
fn symmetric_rhs_is_bit_identical_to_the_mirrored_product() {
    for level in Level::supported() {
        with_level(level, || structured_rhs_at_level(level, RhsKind::Symmetric));
    }
}

/// On the kernel's path, at every level, the upper-triangular product is bit for bit the product
/// with the strict lower triangle zeroed (the terms it skips are exact zeros).
#[test]
fn upper_rhs_is_bit_identical_to_the_zero_filled_product() {
    for level in Level::supported() {
        with_level(level, || structured_rhs_at_level(level, RhsKind::Upper));
    }
}

/// `kind`'s product (NaN in the entries it must not read) against [`matmul`] on the whole
/// operand it stands for, at shapes around the kernel's block edges.
fn structured_rhs_at_level(level: Level, kind: RhsKind) {
    for (m, n, part) in [
        (40, 36, Part::Full),
        (42, 38, Part::Full),
        (7, 9, Part::Full),
        (36, 36, Part::Lower),
        (17, 17, Part::Lower),
        (1, 1, Part::Full),
        (104, 76, Part::Full),
    ] {
        let a = filled(m, n, 5);
        let raw = filled(n, n, 6);
        let whole = Mat::<f64>::from_fn(n, n, |p, j| match kind {
            RhsKind::Symmetric => raw[(p.max(j), p.min(j))],
            RhsKind::Upper if p > j => 0.0,
            _ => raw[(p, j)],
        });
        let given = Mat::<f64>::from_fn(n, n, |p, j| {
            if kind.reads(p, j) {
                whole[(p, j)]
            } else {
                f64::NAN
            }
        });
        let product = match kind {
            RhsKind::General => matmul,
            RhsKind::Symmetric => matmul_symmetric_rhs,
            RhsKind::Upper => matmul_upper_rhs,
        };
        let mut want = Mat::<f64>::zeros(m, n);
        let mut got = Mat::<f64>::zeros(m, n);
        matmul(
            want.as_mut(),
            Accum::Replace,
            a.as_ref(),
            whole.as_ref(),
            0.5,
            part,
        );
        product(
            got.as_mut(),
            Accum::Replace,
            a.as_ref(),
            given.as_ref(),
            0.5,
            part,
        );
        for j in 0..n {
            for i in 0..m {
                if part == Part::Lower && i < j {
                    continue;
                }
                let (g, w) = (got[(i, j)], want[(i, j)]);
                assert_eq!(
                    g.to_bits(),
                    w.to_bits(),
                    "{level:?} {m}×{n} ({i}, {j}): {g} vs {w}"
                );
            }
        }
    }
}

/// `β·S + α·A·B` onto a packed lower triangle equals, bit for bit on the kernel's path (and to
/// round-off on faer's, with a transposed `lhs`), unpacking `β·S` into `dst` and adding the
/// product; the upper triangle (NaN here) stays untouched.
#[test]
fn product_onto_a_packed_triangle_equals_unpacking_it_first() {
    for level in Level::supported() {
        with_level(level, || onto_packed_at_level(level));
    }
}

fn onto_packed_at_level(level: Level) {
    for n in [1, 2, 7, 8, 9, 23, 24, 25, 36, 40, 44] {
        for k in [0, 1, 4, 36, 41] {
            for lhs_transposed in [false, true] {
                let lhs_parent = if lhs_transposed {
                    filled(k, n, 7)
                } else {
                    filled(n, k, 7)
                };
                let lhs = if lhs_transposed {
                    lhs_parent.transpose()
                } else {
                    lhs_parent.as_ref()
                };
                let rhs = filled(k, n, 8);
                let full = filled(n, n, 9);
                let packed: Vec<f64> = (0..n)
                    .flat_map(|j| (j..n).map(move |i| (i, j)))
                    .map(|(i, j)| full[(i, j)])
                    .collect();
                let (alpha, beta) = (0.75, -1.25);
                let upper_nan =
                    Mat::<f64>::from_fn(n, n, |i, j| if i < j { f64::NAN } else { 3.0 });
                let mut got = upper_nan.clone();
                matmul_lower_onto_packed(got.as_mut(), lhs, rhs.as_ref(), alpha, &packed, beta);
                let mut want = upper_nan.clone();
                for j in 0..n {
                    for i in j..n {
                        want[(i, j)] = beta * full[(i, j)];
                    }
                }
                matmul(
                    want.as_mut(),
                    Accum::Add,
                    lhs,
                    rhs.as_ref(),
                    alpha,
                    Part::Lower,
                );
                for j in 0..n {
                    for i in 0..n {
                        let (g, w) = (got[(i, j)], want[(i, j)]);
                        let what =
                            format!("{level:?} n {n} k {k} transposed {lhs_transposed} ({i}, {j})");
                        if i < j {
                            assert!(g.is_nan(), "{what}: upper triangle written");
                        } else if lhs_transposed {
                            assert!(
                                (g - w).abs() <= 1e-13 * (1.0 + w.abs()),
                                "{what}: {g} vs {w}"
                            );
                        } else {
                            assert_eq!(g.to_bits(), w.to_bits(), "{what}: {g} vs {w}");
                        }
                    }
                }
            }
        }
    }
}
