//! Small dense products `C ← β C + α A B` for the per-time-step loops: the `dX`-sized sandwiches
//! of the LQR backward pass (`Fmᵀ V`, `(Fmᵀ V) Fm`, `Q_xu K`) and of the forward pass.
//!
//! At these sizes (`m, n, k ≈ 4 … 80`) faer's general `matmul` spends much of its time in
//! dispatch and packing (`benches/README.md`: 3.25 µs for a 36×36 · 36×40 product whose fused
//! multiply-adds take ≈ 1.4 µs at this machine's peak). On CPUs with AVX-512F, [`matmul`] therefore runs a
//! register-blocked kernel of its own: no packing; `C` in blocks of 24 × 8 held in 24 zmm
//! registers; `A` read as contiguous columns, the row tail through masked loads (which never touch
//! memory outside the masked lanes); `B` broadcast entry by entry, so `B` may have any strides.
//! A product whose `A` or `C` does not have contiguous columns, whose `A` exceeds
//! [`KERNEL_MAX_LHS`], and every product on other CPUs, goes to faer instead (followed by
//! [`clear_upper_simd_state`]).
//!
//! Each entry is one sequential sum over the inner dimension, `c_ij = β c_ij + α Σ_p a_ip b_pj`
//! (fused multiply-adds, `p` ascending), so results agree with faer's to round-off, not bit for
//! bit.

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

use crate::linalg::clear_upper_simd_state;

/// Largest `lhs` (`m·k` entries, 64 KiB) the kernel takes: each block column of `C` reads all of
/// `lhs` again, which pays only while `lhs` stays in cache; larger products go to faer's blocked
/// GEMM.
pub const KERNEL_MAX_LHS: usize = 8192;

/// Which entries of `C` a product must produce.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// Every entry.
    Full,
    /// The lower triangle `i ≥ j` (square `C`); entries above the diagonal are neither read nor
    /// written.
    Lower,
}

/// `dst ← dst + α·lhs·rhs` ([`Accum::Add`]) or `dst ← α·lhs·rhs` ([`Accum::Replace`]), on the
/// entries `part` names (the others are left untouched).
///
/// Panics if the shapes do not chain (`dst` is `m × n`, `lhs` `m × k`, `rhs` `k × n`) or `part`
/// is [`Part::Lower`] and `dst` is not square: shapes are fixed by the caller's workspace, not by
/// input data.
pub fn matmul(
    dst: MatMut<'_, f64>,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
) {
    product(dst, Onto::Accum(accum), lhs, rhs, alpha, part, false);
}

/// [`matmul`] with a symmetric `rhs` given by its lower triangle: `rhs_lower`'s entries above
/// the diagonal are never read, so a matrix built on its lower triangle needs no mirroring
/// first. The kernel reads entry `(p, j)` as `(max(p, j), min(p, j))`, keeping every sum in the
/// same order, so its result is bit for bit that of [`matmul`] on the mirrored matrix; faer's
/// path adds two triangular products and agrees to round-off.
///
/// Panics as [`matmul`] does, and if `rhs_lower` is not square.
pub fn matmul_symmetric_rhs(
    dst: MatMut<'_, f64>,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    rhs_lower: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
) {
    assert!(
        rhs_lower.nrows() == rhs_lower.ncols(),
        "gemm::matmul_symmetric_rhs: rhs {}×{} is not square",
        rhs_lower.nrows(),
        rhs_lower.ncols()
    );
    product(dst, Onto::Accum(accum), lhs, rhs_lower, alpha, part, true);
}

/// `dst ← β·S + α·lhs·rhs` on the lower triangle of the square `dst` (the entries above its
/// diagonal are left untouched), where `S` is a symmetric matrix given by its lower triangle
/// packed column by column in `src_packed` (column `j` from row `j` down, `n(n+1)/2` entries):
/// a backward pass's `Q = a·C + …` without unpacking the cost into `dst` first. The kernel
/// computes each entry as `fma(Σ, α, β·s)`, the rounding of scaling `S` into `dst` and adding
/// the product to it.
///
/// Panics if the shapes do not chain, `dst` is not square, or `src_packed` is shorter than
/// `n(n+1)/2`.
pub fn matmul_lower_onto_packed(
    dst: MatMut<'_, f64>,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    src_packed: &[f64],
    beta: f64,
) {
    let n = dst.nrows();
    assert!(
        src_packed.len() >= n * (n + 1) / 2,
        "gemm::matmul_lower_onto_packed: {} packed entries for a {n}×{n} triangle",
        src_packed.len()
    );
    let onto = Onto::PackedLower {
        src: src_packed,
        beta,
    };
    product(dst, onto, lhs, rhs, alpha, Part::Lower, false);
}

/// What a product is added onto.
#[derive(Clone, Copy)]
enum Onto<'a> {
    /// `dst` itself ([`Accum::Add`]) or nothing ([`Accum::Replace`]).
    Accum(Accum),
    /// `β·S`, `S` a packed lower triangle ([`matmul_lower_onto_packed`]).
    PackedLower { src: &'a [f64], beta: f64 },
}

/// The product behind [`matmul`], [`matmul_symmetric_rhs`] (`rhs_symmetric`: read `rhs` by its
/// lower triangle) and [`matmul_lower_onto_packed`] (`onto`).
fn product(
    mut dst: MatMut<'_, f64>,
    onto: Onto<'_>,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
    rhs_symmetric: bool,
) {
    let (m, n, k) = (dst.nrows(), dst.ncols(), lhs.ncols());
    assert!(
        lhs.nrows() == m && rhs.nrows() == k && rhs.ncols() == n,
        "gemm::matmul: dst {m}×{n}, lhs {}×{k}, rhs {}×{}",
        lhs.nrows(),
        rhs.nrows(),
        rhs.ncols()
    );
    assert!(
        part == Part::Full || m == n,
        "gemm::matmul: a lower-triangle product needs a square dst, got {m}×{n}"
    );
    if m == 0 || n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if m * k <= KERNEL_MAX_LHS
        && lhs.row_stride() == 1
        && dst.row_stride() == 1
        && std::is_x86_feature_detected!("avx512f")
    {
        let (src, beta) = match onto {
            Onto::PackedLower { src, beta } => (src.as_ptr(), beta),
            Onto::Accum(_) => (core::ptr::null(), 0.0),
        };
        let op = avx512::Operands {
            m,
            n,
            k,
            a: lhs.as_ptr(),
            lda: lhs.col_stride(),
            b: rhs.as_ptr(),
            rsb: rhs.row_stride(),
            csb: rhs.col_stride(),
            b_symmetric: rhs_symmetric,
            c: dst.as_ptr_mut(),
            ldc: dst.col_stride(),
            alpha,
            add: matches!(onto, Onto::Accum(Accum::Add)),
            src,
            beta,
            lower: part == Part::Lower,
        };
        // SAFETY: AVX-512F is available (checked above). The pointers and strides come from faer
        // views of the stated shapes, so every `a + i + p·lda` (i < m, p < k), `b + p·rsb +
        // j·csb` (p < k, j < n; with `b_symmetric` also the swapped `(j, p)`, in bounds since
        // `rhs` is square) and `c + i + j·ldc` (i < m, j < n) is in bounds, with unit row
        // strides for `a` and `c` as checked; `dst` is a unique mutable view, so `c` aliases
        // neither `a` nor `b`. A packed source holds `m(m+1)/2` entries (checked by
        // `matmul_lower_onto_packed`), of which only those of the lower triangle are read.
        unsafe { avx512::gemm(&op) };
        return;
    }
    let accum = match onto {
        Onto::Accum(accum) => accum,
        Onto::PackedLower { src, beta } => {
            // Unpack β·S into the lower triangle, then add the product onto it.
            let mut at = 0;
            for j in 0..n {
                for i in j..m {
                    dst[(i, j)] = beta * src[at + i - j];
                }
                at += m - j;
            }
            Accum::Add
        }
    };
    let dst_structure = match part {
        Part::Full => BlockStructure::Rectangular,
        Part::Lower => BlockStructure::TriangularLower,
    };
    // faer's product of `lhs` with the part `structure` of `rhs`, onto `dst`'s `part`.
    let faer_product = |dst: MatMut<'_, f64>, accum, rhs, structure| {
        triangular::matmul(
            dst,
            dst_structure,
            accum,
            lhs,
            BlockStructure::Rectangular,
            rhs,
            structure,
            alpha,
            Par::Seq,
        )
    };
    if rhs_symmetric {
        // lhs·tril(rhs) + lhs·(strict tril(rhs))ᵀ, each reading only the lower triangle.
        faer_product(dst.as_mut(), accum, rhs, BlockStructure::TriangularLower);
        let strict_upper = BlockStructure::StrictTriangularUpper;
        faer_product(dst, Accum::Add, rhs.transpose(), strict_upper);
    } else {
        faer_product(dst, accum, rhs, BlockStructure::Rectangular);
    }
    clear_upper_simd_state();
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use core::arch::x86_64::{
        __m512d, __mmask8, _mm512_fmadd_pd, _mm512_loadu_pd, _mm512_mask_storeu_pd,
        _mm512_maskz_loadu_pd, _mm512_mul_pd, _mm512_set1_pd, _mm512_setzero_pd,
    };

    /// Lanes of a zmm register.
    const LANES: usize = 8;
    /// Rows of a block of `C`: three registers per column.
    const MR: usize = 3 * LANES;
    /// Columns of a block of `C` (3 × 8 accumulators leave 8 registers for `A` and `B`).
    const NR: usize = 8;

    /// `C (m×n, column stride ldc, unit row stride) ← [C +] α A B` with `A` `m×k` (column stride
    /// `lda`, unit row stride) and `B` `k×n` (strides `rsb`, `csb`); with `lower`, only the
    /// blocks that meet the lower triangle are computed and only its entries stored; with
    /// `b_symmetric`, `B`'s entry `(p, j)` is read at `(max(p, j), min(p, j))`.
    pub(super) struct Operands {
        pub(super) m: usize,
        pub(super) n: usize,
        pub(super) k: usize,
        pub(super) a: *const f64,
        pub(super) lda: isize,
        pub(super) b: *const f64,
        pub(super) rsb: isize,
        pub(super) csb: isize,
        /// `B` is symmetric and read by its lower triangle only (`k = n`).
        pub(super) b_symmetric: bool,
        pub(super) c: *mut f64,
        pub(super) ldc: isize,
        pub(super) alpha: f64,
        pub(super) add: bool,
        /// When not null: `C ← β·S + α A B` with `S` packed lower (`C` square, `lower`), read
        /// at `src + j·m − j(j−1)/2 + (i − j)` for entry `(i, j)`; `add` is then ignored.
        pub(super) src: *const f64,
        pub(super) beta: f64,
        pub(super) lower: bool,
    }

    /// Runs the product in blocks: columns in chunks of 8, 4, 2, 1; rows in chunks of 24 from
    /// row 0 (or, with `lower`, from the block's first column).
    ///
    /// # Safety
    /// AVX-512F must be available and the operands must describe valid, non-overlapping
    /// (`C` against `A`, `B`) memory as [`Operands`] says.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gemm(op: &Operands) {
        // SAFETY: as this function's.
        unsafe {
            match (op.b_symmetric, !op.src.is_null()) {
                (true, _) => sweep::<true, false>(op),
                (false, true) => sweep::<false, true>(op),
                (false, false) => sweep::<false, false>(op),
            }
        }
    }

    /// [`gemm`] for `op.b_symmetric == SYM` and a packed source (`!op.src.is_null()`) `== ONTO`
    /// (separate bodies, so that the general product's loops carry nothing of either; a symmetric
    /// `B` never comes with a packed source).
    ///
    /// # Safety
    /// As [`gemm`].
    #[target_feature(enable = "avx512f")]
    unsafe fn sweep<const SYM: bool, const ONTO: bool>(op: &Operands) {
        let mut j0 = 0;
        while j0 < op.n {
            let rest = op.n - j0;
            let nr = if rest >= NR {
                NR
            } else if rest >= 4 {
                4
            } else if rest >= 2 {
                2
            } else {
                1
            };
            let mut i0 = if op.lower { j0 } else { 0 };
            while i0 < op.m {
                let mr = (op.m - i0).min(MR);
                let vectors = mr.div_ceil(LANES);
                let tail = mr - (vectors - 1) * LANES;
                let mask = (((1u16) << tail) - 1) as __mmask8;
                // SAFETY: the block `[i0, i0+mr) × [j0, j0+nr)` lies inside `C`, its rows inside
                // `A` and its columns inside `B`; the caller guarantees the rest.
                unsafe {
                    match (vectors, nr) {
                        (3, 8) => block::<3, 8, SYM, ONTO>(op, i0, j0, mask),
                        (3, 4) => block::<3, 4, SYM, ONTO>(op, i0, j0, mask),
                        (3, 2) => block::<3, 2, SYM, ONTO>(op, i0, j0, mask),
                        (3, _) => block::<3, 1, SYM, ONTO>(op, i0, j0, mask),
                        (2, 8) => block::<2, 8, SYM, ONTO>(op, i0, j0, mask),
                        (2, 4) => block::<2, 4, SYM, ONTO>(op, i0, j0, mask),
                        (2, 2) => block::<2, 2, SYM, ONTO>(op, i0, j0, mask),
                        (2, _) => block::<2, 1, SYM, ONTO>(op, i0, j0, mask),
                        (_, 8) => block::<1, 8, SYM, ONTO>(op, i0, j0, mask),
                        (_, 4) => block::<1, 4, SYM, ONTO>(op, i0, j0, mask),
                        (_, 2) => block::<1, 2, SYM, ONTO>(op, i0, j0, mask),
                        (_, _) => block::<1, 1, SYM, ONTO>(op, i0, j0, mask),
                    }
                }
                i0 += mr;
            }
            j0 += nr;
        }
    }

    /// One block of `C`: rows `i0 … i0 + 8·(V−1) + popcount(mask)`, columns `j0 … j0+C`.
    /// The last of the `V` row vectors is masked.
    ///
    /// # Safety
    /// As [`gemm`], with the block inside `C`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn block<const V: usize, const C: usize, const SYM: bool, const ONTO: bool>(
        op: &Operands,
        i0: usize,
        j0: usize,
        mask: __mmask8,
    ) {
        let mut acc = [[_mm512_setzero_pd(); C]; V];
        // One inner index `p`: `A`'s column segment times the row of `B` whose `C` entries are
        // `B_j` (`j < C`), accumulated into the block.
        macro_rules! rank_one {
            ($p:expr, $j:ident => $b:expr) => {{
                let ap = op.a.add(i0).offset($p as isize * op.lda);
                let mut a = [_mm512_setzero_pd(); V];
                for (v, a) in a.iter_mut().enumerate() {
                    *a = if v + 1 == V {
                        _mm512_maskz_loadu_pd(mask, ap.add(v * LANES))
                    } else {
                        _mm512_loadu_pd(ap.add(v * LANES))
                    };
                }
                for $j in 0..C {
                    let b = _mm512_set1_pd($b);
                    for v in 0..V {
                        acc[v][$j] = _mm512_fmadd_pd(a[v], b, acc[v][$j]);
                    }
                }
            }};
        }
        // SAFETY: all pointer arithmetic, loads and stores below stay in bounds: rows
        // `i0 + 8v + lane` of unmasked lanes are `< m`, columns `j0 + j < n`, inner indices
        // `p < k` (and, for a symmetric `B`, `k = n`, so `(j0 + j, p)` is inside `B` too); a
        // packed source is read on the stored lanes only, entries `i ≥ j` of its triangle;
        // masked-out lanes are neither read nor written by the masked loads and stores.
        unsafe {
            let (rs, cs) = (op.rsb, op.csb);
            let (j0s, k) = (j0 as isize, op.k as isize);
            let mut p0 = 0;
            if SYM {
                // Rows `p < j0` of the block's columns lie above the diagonal: read them from
                // column `p` (contiguous in `j` for a column-major `B`).
                for p in 0..j0s {
                    let bp = op.b.offset(p * cs + j0s * rs);
                    rank_one!(p, j => *bp.offset(j as isize * rs));
                }
                // The `C × C` square on the diagonal (whole, as `k = n`): row `j0 + q` holds
                // entries `j < q` below the diagonal and the rest on or above it.
                for q in 0..C {
                    let p = j0s + q as isize;
                    let below = op.b.offset(p * rs + j0s * cs);
                    let above = op.b.offset(p * cs + j0s * rs);
                    rank_one!(p, j => if j < q {
                        *below.offset(j as isize * cs)
                    } else {
                        *above.offset(j as isize * rs)
                    });
                }
                p0 = j0s + C as isize;
            }
            for p in p0..k {
                let bp = op.b.offset(p * rs + j0s * cs);
                rank_one!(p, j => *bp.offset(j as isize * cs));
            }
            let alpha = _mm512_set1_pd(op.alpha);
            let c0 = op.c.add(i0).offset(j0 as isize * op.ldc);
            // With `lower`, a block starting on the diagonal (`i0 = j0`, at most 8 columns) has
            // entries above it in its first row vector only: lanes `< j` of column `j`.
            let on_diagonal = op.lower && i0 == j0;
            for j in 0..C {
                let cj = c0.offset(j as isize * op.ldc);
                for (v, acc) in acc.iter().enumerate() {
                    let m = if v + 1 == V { mask } else { 0xff };
                    let m = if on_diagonal && v == 0 {
                        m & (0xff << j)
                    } else {
                        m
                    };
                    let ptr = cj.add(v * LANES);
                    let r: __m512d = if ONTO {
                        // Column `jj` of the packed triangle starts at `jj·m − jj(jj−1)/2`;
                        // rows above the diagonal are masked out (`on_diagonal`).
                        let jj = j0 + j;
                        let row = i0 + v * LANES;
                        // (`start ≥ jj`, so the subtraction cannot wrap.)
                        let start = jj * op.m - jj * jj.saturating_sub(1) / 2;
                        let at = start - jj + row;
                        let s = _mm512_maskz_loadu_pd(m, op.src.wrapping_add(at));
                        let s = _mm512_mul_pd(_mm512_set1_pd(op.beta), s);
                        _mm512_fmadd_pd(acc[j], alpha, s)
                    } else if op.add {
                        _mm512_fmadd_pd(acc[j], alpha, _mm512_maskz_loadu_pd(m, ptr))
                    } else {
                        _mm512_mul_pd(acc[j], alpha)
                    };
                    _mm512_mask_storeu_pd(ptr, m, r);
                }
            }
        }
    }
}
