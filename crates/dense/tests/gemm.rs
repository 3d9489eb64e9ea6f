//! `dense::gemm::matmul` against a naive triple loop, at every SIMD level the CPU supports (each
//! giving the same bits), on random shapes that cover every block size of the kernel (row tails
//! 1 … 24, column chunks 8/4/2/1), strided views inside
//! larger matrices (whose surroundings, and with `Part::Lower` the upper triangle, must stay
//! untouched), transposed operands (faer's path), both accumulation modes, both parts, and
//! `matmul_symmetric_rhs` with NaN above the symmetric operand's diagonal (never to be read),
//! and `matmul_lower_onto_packed` against scaling the packed triangle into `dst` first.

use dense::gemm::{matmul, matmul_lower_onto_packed, matmul_symmetric_rhs, Part};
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
    /// `rhs` is symmetric (`k = n`) and given by its lower triangle.
    symmetric: bool,
    alpha: f64,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0usize..60,
        0usize..45,
        0usize..50,
        (0usize..3, 0usize..3),
        any::<(bool, bool, bool, bool, bool)>(),
        prop_oneof![Just(1.0), Just(-1.0), -3.0..3.0f64],
        any::<u64>(),
    )
        .prop_map(
            |(m, n, k, off, (lt, rt, add, lower, symmetric), alpha, seed)| {
                // A symmetric rhs is square (`k = n`); a lower-triangle dst is square (`n = m`).
                let n = if lower { m } else { n };
                let k = if symmetric { n } else { k };
                Case {
                    m,
                    n,
                    k,
                    off,
                    lhs_transposed: lt,
                    rhs_transposed: rt,
                    add,
                    lower,
                    symmetric,
                    alpha,
                    seed,
                }
            },
        )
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
        if c.symmetric {
            // NaN above the view's diagonal: any read of it poisons the result.
            for p in 0..k {
                for j in p + 1..n {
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
        let product = if c.symmetric { matmul_symmetric_rhs } else { matmul };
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
        let rhs_at = |p: usize, j: usize| {
            if c.symmetric {
                rhs[(p.max(j), p.min(j))]
            } else {
                rhs[(p, j)]
            }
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

/// On the kernel's path (contiguous columns), at every level, the symmetric-operand product is bit for bit the
/// product with the mirrored operand: the same sums in the same order.
#[test]
fn symmetric_rhs_is_bit_identical_to_the_mirrored_product() {
    for level in Level::supported() {
        with_level(level, || symmetric_rhs_at_level(level));
    }
}

fn symmetric_rhs_at_level(level: Level) {
    for (m, n, part) in [
        (40, 36, Part::Full),
        (42, 38, Part::Full),
        (7, 9, Part::Full),
        (36, 36, Part::Lower),
        (17, 17, Part::Lower),
        (1, 1, Part::Full),
    ] {
        let a = filled(m, n, 5);
        let full = filled(n, n, 6);
        let sym = Mat::<f64>::from_fn(n, n, |i, j| full[(i.max(j), i.min(j))]);
        let lower = Mat::<f64>::from_fn(n, n, |i, j| if i >= j { sym[(i, j)] } else { f64::NAN });
        let mut want = Mat::<f64>::zeros(m, n);
        let mut got = Mat::<f64>::zeros(m, n);
        matmul(
            want.as_mut(),
            Accum::Replace,
            a.as_ref(),
            sym.as_ref(),
            0.5,
            part,
        );
        matmul_symmetric_rhs(
            got.as_mut(),
            Accum::Replace,
            a.as_ref(),
            lower.as_ref(),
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
