//! Small dense products `C ← β C + α A B` for the per-time-step loops: the `dX`-sized sandwiches
//! of the LQR backward pass (`Fmᵀ V`, `(Fmᵀ V) Fm`, `Q_xu K`) and of the forward pass.
//!
//! At these sizes (`m, n, k ≈ 4 … 80`) faer's general `matmul` spends much of its time in
//! dispatch and packing (`benches/README.md`: 3.25 µs for a 36×36 · 36×40 product whose fused
//! multiply-adds take ≈ 1.4 µs at the CPU's peak). [`matmul`] therefore runs a register-blocked
//! kernel of its own, written once over the vector width and instantiated for each
//! [`Level`], chosen at run time ([`Level::current`]):
//!
//! | level | lanes | block of `C` (accumulator registers) |
//! | --- | --- | --- |
//! | AVX-512F | 8 | 24 × 8 (24 zmm of 32) |
//! | AVX2 + FMA | 4 | 8 × 6 (12 ymm of 16; 12 × 4 left none spare and spilled) |
//! | scalar | 1 | 3 × 4 |
//!
//! No packing: `A` is read as contiguous columns, the row tail through masked loads (which never
//! touch memory outside the masked lanes); `B` is broadcast entry by entry, so `B` may have any
//! strides. A product whose `A` or `C` does not have contiguous columns, or whose `A` exceeds
//! [`KERNEL_MAX_LHS`], goes to faer instead (through [`crate::faer_kernels`], which clears the
//! upper SIMD state after it).
//!
//! Each entry is one sequential sum over the inner dimension, `c_ij = β c_ij + α Σ_p a_ip b_pj`
//! (fused multiply-adds, `p` ascending): **the same bits at every level**, and agreement with
//! faer's results to round-off, not bit for bit.

use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, MatMut, MatRef, Par};

use crate::faer_kernels::triangular_matmul;
use crate::simd::Level;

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
    product(dst, Onto::Accum(accum), lhs, rhs, alpha, part, Rhs::General);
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
    let shape = Rhs::SymmetricLower;
    square_rhs_product(dst, accum, lhs, rhs_lower, alpha, part, shape);
}

/// [`matmul`] with an upper-triangular `rhs`: its entries below the diagonal are never read and
/// count as zeros, so the product skips them (half the multiply-adds of a square `rhs`), e.g.
/// the whitening `Z = X L⁻ᵀ` by an inverse Cholesky factor. On the kernel's path the result is
/// bit for bit that of [`matmul`] on `rhs` with its strict lower triangle zeroed (for finite
/// `lhs`; the skipped terms are exact zeros); faer's path agrees to round-off.
///
/// Panics as [`matmul`] does, and if `rhs_upper` is not square.
pub fn matmul_upper_rhs(
    dst: MatMut<'_, f64>,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    rhs_upper: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
) {
    let shape = Rhs::UpperTriangular;
    square_rhs_product(dst, accum, lhs, rhs_upper, alpha, part, shape);
}

/// The product of [`matmul_symmetric_rhs`] and [`matmul_upper_rhs`]: `rhs` must be square.
fn square_rhs_product(
    dst: MatMut<'_, f64>,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
    shape: Rhs,
) {
    assert!(
        rhs.nrows() == rhs.ncols(),
        "gemm: a {shape:?} rhs must be square, got {}×{}",
        rhs.nrows(),
        rhs.ncols()
    );
    product(dst, Onto::Accum(accum), lhs, rhs, alpha, part, shape);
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
    product(dst, onto, lhs, rhs, alpha, Part::Lower, Rhs::General);
}

/// Which entries of `rhs` a product reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Rhs {
    /// Every entry.
    General,
    /// A symmetric matrix by its lower triangle ([`matmul_symmetric_rhs`]).
    SymmetricLower,
    /// An upper-triangular matrix, zeros below the diagonal ([`matmul_upper_rhs`]).
    UpperTriangular,
}

/// What a product is added onto.
#[derive(Clone, Copy)]
enum Onto<'a> {
    /// `dst` itself ([`Accum::Add`]) or nothing ([`Accum::Replace`]).
    Accum(Accum),
    /// `β·S`, `S` a packed lower triangle ([`matmul_lower_onto_packed`]).
    PackedLower { src: &'a [f64], beta: f64 },
}

/// The product behind [`matmul`], [`matmul_symmetric_rhs`] and [`matmul_upper_rhs`] (`shape`:
/// which entries of `rhs` to read) and [`matmul_lower_onto_packed`] (`onto`).
fn product(
    mut dst: MatMut<'_, f64>,
    onto: Onto<'_>,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    part: Part,
    shape: Rhs,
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
    if m * k <= KERNEL_MAX_LHS && lhs.row_stride() == 1 && dst.row_stride() == 1 {
        let (src, beta) = match onto {
            Onto::PackedLower { src, beta } => (src.as_ptr(), beta),
            Onto::Accum(_) => (core::ptr::null(), 0.0),
        };
        let op = kernel::Operands {
            m,
            n,
            k,
            a: lhs.as_ptr(),
            lda: lhs.col_stride(),
            b: rhs.as_ptr(),
            rsb: rhs.row_stride(),
            csb: rhs.col_stride(),
            b_symmetric: shape == Rhs::SymmetricLower,
            b_upper: shape == Rhs::UpperTriangular,
            c: dst.as_ptr_mut(),
            ldc: dst.col_stride(),
            alpha,
            add: matches!(onto, Onto::Accum(Accum::Add)),
            src,
            beta,
            lower: part == Part::Lower,
        };
        // SAFETY: `Level::current` is supported by the CPU. The pointers and strides come from
        // faer views of the stated shapes, so every `a + i + p·lda` (i < m, p < k), `b + p·rsb +
        // j·csb` (p < k, j < n; with `b_symmetric` also the swapped `(j, p)`, in bounds since
        // `rhs` is square; with `b_upper` only `p ≤ j`) and `c + i + j·ldc` (i < m, j < n) is in bounds, with unit row
        // strides for `a` and `c` as checked; `dst` is a unique mutable view, so `c` aliases
        // neither `a` nor `b`. A packed source holds `m(m+1)/2` entries (checked by
        // `matmul_lower_onto_packed`), of which only those of the lower triangle are read.
        unsafe { run_kernel(Level::current(), &op) };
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
        triangular_matmul(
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
    match shape {
        Rhs::SymmetricLower => {
            // lhs·tril(rhs) + lhs·(strict tril(rhs))ᵀ, each reading only the lower triangle.
            faer_product(dst.as_mut(), accum, rhs, BlockStructure::TriangularLower);
            let strict_upper = BlockStructure::StrictTriangularUpper;
            faer_product(dst, Accum::Add, rhs.transpose(), strict_upper);
        }
        Rhs::UpperTriangular => faer_product(dst, accum, rhs, BlockStructure::TriangularUpper),
        Rhs::General => faer_product(dst, accum, rhs, BlockStructure::Rectangular),
    }
}

/// The register-blocked kernel, written once over the vector width ([`isa::Isa`]) and
/// instantiated for AVX-512F, AVX2 + FMA and one scalar lane.
mod kernel {
    use super::isa::Isa;

    /// `C (m×n, column stride ldc, unit row stride) ← [C +] α A B` with `A` `m×k` (column stride
    /// `lda`, unit row stride) and `B` `k×n` (strides `rsb`, `csb`); with `lower`, only the
    /// blocks that meet the lower triangle are computed and only its entries stored; with
    /// `b_symmetric`, `B`'s entry `(p, j)` is read at `(max(p, j), min(p, j))`; with `b_upper`,
    /// only `B`'s entries `p ≤ j` are read, the others being zeros.
    pub(crate) struct Operands {
        pub(crate) m: usize,
        pub(crate) n: usize,
        pub(crate) k: usize,
        pub(crate) a: *const f64,
        pub(crate) lda: isize,
        pub(crate) b: *const f64,
        pub(crate) rsb: isize,
        pub(crate) csb: isize,
        /// `B` is symmetric and read by its lower triangle only (`k = n`).
        pub(crate) b_symmetric: bool,
        /// `B` is upper triangular and read on and above its diagonal only (`k = n`).
        pub(crate) b_upper: bool,
        pub(crate) c: *mut f64,
        pub(crate) ldc: isize,
        pub(crate) alpha: f64,
        pub(crate) add: bool,
        /// When not null: `C ← β·S + α A B` with `S` packed lower (`C` square, `lower`), read
        /// at `src + j·m − j(j−1)/2 + (i − j)` for entry `(i, j)`; `add` is then ignored.
        pub(crate) src: *const f64,
        pub(crate) beta: f64,
        pub(crate) lower: bool,
    }

    /// Runs the product in blocks: columns in chunks of `I::COLS`, the rest in chunks of 4, 2, 1;
    /// rows in chunks of `I::ROWS · I::LANES` from row 0 (or, with `lower`, from the
    /// block's first column).
    ///
    /// # Safety
    /// The CPU must support `I`'s instructions, and the operands must describe valid,
    /// non-overlapping (`C` against `A`, `B`) memory as [`Operands`] says.
    #[inline(always)]
    pub(crate) unsafe fn gemm<I: Isa>(isa: I, op: &Operands) {
        // SAFETY: as this function's.
        unsafe {
            match (op.b_symmetric, op.b_upper, !op.src.is_null()) {
                (true, _, _) => sweep::<I, true, false, false>(isa, op),
                (false, true, _) => sweep::<I, false, true, false>(isa, op),
                (false, false, true) => sweep::<I, false, false, true>(isa, op),
                (false, false, false) => sweep::<I, false, false, false>(isa, op),
            }
        }
    }

    /// [`gemm`] for `op.b_symmetric == SYM`, `op.b_upper == UPPER` and a packed source
    /// (`!op.src.is_null()`) `== ONTO` (separate bodies, so that the general product's loops carry
    /// nothing of the others; a symmetric or triangular `B` never comes with a packed source).
    ///
    /// # Safety
    /// As [`gemm`].
    #[inline(always)]
    unsafe fn sweep<I: Isa, const SYM: bool, const UPPER: bool, const ONTO: bool>(
        isa: I,
        op: &Operands,
    ) {
        let mr_max = I::ROWS * I::LANES;
        let mut j0 = 0;
        while j0 < op.n {
            let rest = op.n - j0;
            let nr = if rest >= I::COLS {
                I::COLS
            } else if rest >= 4 {
                4
            } else if rest >= 2 {
                2
            } else {
                1
            };
            let mut i0 = if op.lower { j0 } else { 0 };
            while i0 < op.m {
                let mr = (op.m - i0).min(mr_max);
                let vectors = mr.div_ceil(I::LANES);
                let tail = mr - (vectors - 1) * I::LANES;
                // SAFETY: the block `[i0, i0+mr) × [j0, j0+nr)` lies inside `C`, its rows inside
                // `A` and its columns inside `B`; the caller guarantees the rest.
                unsafe {
                    if tail < I::LANES {
                        block_of::<I, SYM, UPPER, ONTO, true>(isa, op, i0, j0, vectors, nr, tail);
                    } else {
                        block_of::<I, SYM, UPPER, ONTO, false>(isa, op, i0, j0, vectors, nr, tail);
                    }
                }
                i0 += mr;
            }
            j0 += nr;
        }
    }

    /// [`block`] for `vectors` row vectors and `nr` columns, with the last row vector partial
    /// (`MASKED`, `tail < LANES`) or whole.
    ///
    /// # Safety
    /// As [`block`].
    #[inline(always)]
    unsafe fn block_of<
        I: Isa,
        const SYM: bool,
        const UPPER: bool,
        const ONTO: bool,
        const MASKED: bool,
    >(
        isa: I,
        op: &Operands,
        i0: usize,
        j0: usize,
        vectors: usize,
        nr: usize,
        tail: usize,
    ) {
        // SAFETY: as this function's.
        unsafe {
            match (vectors, nr) {
                (3, 8) => block::<I, 3, 8, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (2, 6) => block::<I, 2, 6, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (1, 6) => block::<I, 1, 6, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (3, 4) => block::<I, 3, 4, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (3, 2) => block::<I, 3, 2, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (3, _) => block::<I, 3, 1, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (2, 8) => block::<I, 2, 8, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (2, 4) => block::<I, 2, 4, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (2, 2) => block::<I, 2, 2, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (2, _) => block::<I, 2, 1, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (_, 8) => block::<I, 1, 8, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (_, 4) => block::<I, 1, 4, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (_, 2) => block::<I, 1, 2, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
                (_, _) => block::<I, 1, 1, SYM, UPPER, ONTO, MASKED>(isa, op, i0, j0, tail),
            }
        }
    }

    /// One block of `C`: rows `i0 … i0 + LANES·(V−1) + tail`, columns `j0 … j0+C`. The last of
    /// the `V` row vectors holds `tail` rows: fewer than `LANES` exactly when `MASKED` (loaded
    /// through a mask; a whole block keeps no mask in a register, which on AVX2 would take one
    /// of the 16 the 3 × 4 block needs).
    ///
    /// # Safety
    /// As [`gemm`], with the block inside `C`.
    #[inline(always)]
    unsafe fn block<
        I: Isa,
        const V: usize,
        const C: usize,
        const SYM: bool,
        const UPPER: bool,
        const ONTO: bool,
        const MASKED: bool,
    >(
        isa: I,
        op: &Operands,
        i0: usize,
        j0: usize,
        tail: usize,
    ) {
        let lanes = I::LANES;
        let mut acc = [[isa.zero(); C]; V];
        // One inner index `p`: `A`'s column segment times the row of `B` whose `C` entries are
        // `B_j` (`j < C`), accumulated into the block.
        macro_rules! rank_one {
            ($p:expr, $j:ident => $b:expr) => {{
                let ap = op.a.add(i0).offset($p as isize * op.lda);
                let mut a = [isa.zero(); V];
                for (v, a) in a.iter_mut().enumerate() {
                    *a = if MASKED && v + 1 == V {
                        isa.load_lanes(ap.add(v * lanes), 0, tail)
                    } else {
                        isa.load(ap.add(v * lanes))
                    };
                }
                for $j in 0..C {
                    let b = isa.splat($b);
                    for v in 0..V {
                        acc[v][$j] = isa.mul_add(a[v], b, acc[v][$j]);
                    }
                }
            }};
        }
        // SAFETY: all pointer arithmetic, loads and stores below stay in bounds: rows
        // `i0 + LANES·v + lane` of the lanes loaded or stored are `< m`, columns `j0 + j < n`,
        // inner indices `p < k` (and, for a symmetric `B`, `k = n`, so `(j0 + j, p)` is inside
        // `B` too); a packed source is read on the stored lanes only, entries `i ≥ j` of its
        // triangle; lanes outside a partial load or store are neither read nor written.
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
            // An upper-triangular `B` has zeros in the block's columns from row `j0 + C` on, and
            // its `C × C` diagonal square is taken after the rows above it.
            let p_end = if UPPER { j0s } else { k };
            for p in p0..p_end {
                let bp = op.b.offset(p * rs + j0s * cs);
                rank_one!(p, j => *bp.offset(j as isize * cs));
            }
            if UPPER {
                // Row `j0 + q` of the square holds entries `j ≥ q` on or above the diagonal.
                for q in 0..C {
                    let p = j0s + q as isize;
                    let bp = op.b.offset(p * rs + j0s * cs);
                    rank_one!(p, j => if j >= q { *bp.offset(j as isize * cs) } else { 0.0 });
                }
            }
            // The stores below index the block by loop counters the compiler need not unroll: a
            // copy for them keeps `acc` itself in registers through the inner loops (indexed
            // dynamically, it would live in memory, every update a store).
            let acc = core::hint::black_box(acc);
            let alpha = isa.splat(op.alpha);
            let c0 = op.c.add(i0).offset(j0 as isize * op.ldc);
            // With `lower`, a block starting on the diagonal (`i0 = j0`) holds entries above it
            // in column `j`: its rows `i0 + r` with `r < j`.
            let on_diagonal = op.lower && i0 == j0;
            for j in 0..C {
                let cj = c0.offset(j as isize * op.ldc);
                for (v, acc) in acc.iter().enumerate() {
                    // The lanes `lo..hi` of row vector `v` to store.
                    let hi = if v + 1 == V { tail } else { lanes };
                    let lo = if on_diagonal {
                        j.saturating_sub(v * lanes).min(hi)
                    } else {
                        0
                    };
                    if lo == hi {
                        continue;
                    }
                    let ptr = cj.add(v * lanes);
                    // Whole vectors by plain loads and stores (masked ones are slower, much so
                    // for stores on some CPUs).
                    let whole = lo == 0 && hi == lanes;
                    let r = if ONTO {
                        // Column `jj` of the packed triangle starts at `jj·m − jj(jj−1)/2`;
                        // rows above the diagonal are not loaded (`lo`).
                        let jj = j0 + j;
                        let row = i0 + v * lanes;
                        // (`start ≥ jj`, so the subtraction cannot wrap.)
                        let start = jj * op.m - jj * jj.saturating_sub(1) / 2;
                        let at = start - jj + row;
                        let s = if whole {
                            isa.load(op.src.wrapping_add(at))
                        } else {
                            isa.load_lanes(op.src.wrapping_add(at), lo, hi)
                        };
                        let s = isa.mul(isa.splat(op.beta), s);
                        isa.mul_add(acc[j], alpha, s)
                    } else if op.add {
                        let c = if whole {
                            isa.load(ptr)
                        } else {
                            isa.load_lanes(ptr, lo, hi)
                        };
                        isa.mul_add(acc[j], alpha, c)
                    } else {
                        isa.mul(acc[j], alpha)
                    };
                    if whole {
                        isa.store(ptr, r);
                    } else {
                        isa.store_lanes(ptr, lo, hi, r);
                    }
                }
            }
        }
    }
}

/// The vector operations the kernel uses, for each instruction set: full loads, loads and
/// stores of a lane range `lo..hi` (the other lanes neither read nor written), broadcast,
/// multiply and fused multiply-add (one rounding, on every level, so that every level gives the
/// same bits).
mod isa {
    /// One instruction set's vectors of `LANES` doubles.
    pub(crate) trait Isa: Copy {
        /// The vector type.
        type V: Copy;
        /// Doubles per vector.
        const LANES: usize;
        /// Row vectors per block of `C` (1 … 3).
        const ROWS: usize;
        /// Columns of `C` per block (8, 6 or 4): with `ROWS`, as many accumulators as leave
        /// registers for `A` and `B`.
        const COLS: usize;
        /// All lanes 0.
        fn zero(self) -> Self::V;
        /// All lanes `x`.
        fn splat(self, x: f64) -> Self::V;
        /// `a·b`, per lane.
        fn mul(self, a: Self::V, b: Self::V) -> Self::V;
        /// `a·b + c`, per lane, rounded once.
        fn mul_add(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
        /// `LANES` doubles from `p`.
        ///
        /// # Safety
        /// `p .. p + LANES` readable, and the CPU supports the instruction set.
        unsafe fn load(self, p: *const f64) -> Self::V;
        /// Stores the `LANES` doubles of `v` at `p`.
        ///
        /// # Safety
        /// `p .. p + LANES` writable, and the CPU supports the instruction set.
        unsafe fn store(self, p: *mut f64, v: Self::V);
        /// Lanes `lo..hi` from `p + lo ..`, the others 0 (`lo < hi ≤ LANES`).
        ///
        /// # Safety
        /// `p + lo .. p + hi` readable, and the CPU supports the instruction set.
        unsafe fn load_lanes(self, p: *const f64, lo: usize, hi: usize) -> Self::V;
        /// Stores lanes `lo..hi` of `v` at `p + lo ..` (`lo < hi ≤ LANES`).
        ///
        /// # Safety
        /// `p + lo .. p + hi` writable, and the CPU supports the instruction set.
        unsafe fn store_lanes(self, p: *mut f64, lo: usize, hi: usize, v: Self::V);
    }

    /// One lane, on every target.
    #[derive(Clone, Copy)]
    pub(crate) struct Scalar;

    impl Isa for Scalar {
        type V = f64;
        const LANES: usize = 1;
        const ROWS: usize = 3;
        const COLS: usize = 4;
        #[inline(always)]
        fn zero(self) -> f64 {
            0.0
        }
        #[inline(always)]
        fn splat(self, x: f64) -> f64 {
            x
        }
        #[inline(always)]
        fn mul(self, a: f64, b: f64) -> f64 {
            a * b
        }
        #[inline(always)]
        fn mul_add(self, a: f64, b: f64, c: f64) -> f64 {
            a.mul_add(b, c)
        }
        #[inline(always)]
        unsafe fn load(self, p: *const f64) -> f64 {
            // SAFETY: the caller's contract.
            unsafe { *p }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64, v: f64) {
            // SAFETY: the caller's contract.
            unsafe { *p = v }
        }
        #[inline(always)]
        unsafe fn load_lanes(self, p: *const f64, _lo: usize, _hi: usize) -> f64 {
            // SAFETY: the caller's contract (`lo = 0`, `hi = 1`).
            unsafe { *p }
        }
        #[inline(always)]
        unsafe fn store_lanes(self, p: *mut f64, _lo: usize, _hi: usize, v: f64) {
            // SAFETY: the caller's contract (`lo = 0`, `hi = 1`).
            unsafe { *p = v }
        }
    }

    #[cfg(target_arch = "x86_64")]
    pub(crate) use x86::{Avx2, Avx512};

    #[cfg(target_arch = "x86_64")]
    mod x86 {
        use core::arch::x86_64::{
            __m256d, __m256i, __m512d, __mmask8, _mm256_andnot_si256, _mm256_fmadd_pd,
            _mm256_loadu_pd, _mm256_loadu_si256, _mm256_maskload_pd, _mm256_maskstore_pd,
            _mm256_mul_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_storeu_pd, _mm512_fmadd_pd,
            _mm512_loadu_pd, _mm512_mask_storeu_pd, _mm512_maskz_loadu_pd, _mm512_mul_pd,
            _mm512_set1_pd, _mm512_setzero_pd, _mm512_storeu_pd,
        };

        use super::Isa;

        /// AVX2 + FMA: 16 ymm registers, 2 × 6 accumulators (3 × 4 would leave no register
        /// spare, and the compiler spilled an accumulator on every inner iteration).
        #[derive(Clone, Copy)]
        pub(crate) struct Avx2;

        /// `-1` (all bits) in lanes `< n` of the 4 read from `PREFIX[4 − n ..]`.
        static PREFIX: [i64; 8] = [-1, -1, -1, -1, 0, 0, 0, 0];

        impl Avx2 {
            /// The lane mask of `lo..hi` (`lo ≤ hi ≤ 4`).
            #[inline(always)]
            fn mask(lo: usize, hi: usize) -> __m256i {
                // SAFETY: `4 − n ∈ 0..=4`, so the 4 lanes read lie inside `PREFIX`; AVX2 is
                // the instruction set this type stands for (checked before dispatch).
                unsafe {
                    let below =
                        |n: usize| _mm256_loadu_si256(PREFIX.as_ptr().add(4 - n).cast::<__m256i>());
                    _mm256_andnot_si256(below(lo), below(hi))
                }
            }
        }

        // SAFETY (every `unsafe` block below): the type is only used after the run-time check
        // for AVX2 and FMA; memory is the callers' contract.
        impl Isa for Avx2 {
            type V = __m256d;
            const LANES: usize = 4;
            const ROWS: usize = 2;
            const COLS: usize = 6;
            #[inline(always)]
            fn zero(self) -> __m256d {
                // SAFETY: see the impl.
                unsafe { _mm256_setzero_pd() }
            }
            #[inline(always)]
            fn splat(self, x: f64) -> __m256d {
                // SAFETY: see the impl.
                unsafe { _mm256_set1_pd(x) }
            }
            #[inline(always)]
            fn mul(self, a: __m256d, b: __m256d) -> __m256d {
                // SAFETY: see the impl.
                unsafe { _mm256_mul_pd(a, b) }
            }
            #[inline(always)]
            fn mul_add(self, a: __m256d, b: __m256d, c: __m256d) -> __m256d {
                // SAFETY: see the impl.
                unsafe { _mm256_fmadd_pd(a, b, c) }
            }
            #[inline(always)]
            unsafe fn load(self, p: *const f64) -> __m256d {
                // SAFETY: see the impl.
                unsafe { _mm256_loadu_pd(p) }
            }
            #[inline(always)]
            unsafe fn store(self, p: *mut f64, v: __m256d) {
                // SAFETY: see the impl.
                unsafe { _mm256_storeu_pd(p, v) }
            }
            #[inline(always)]
            unsafe fn load_lanes(self, p: *const f64, lo: usize, hi: usize) -> __m256d {
                // SAFETY: see the impl; masked-out lanes are not accessed.
                unsafe { _mm256_maskload_pd(p, Self::mask(lo, hi)) }
            }
            #[inline(always)]
            unsafe fn store_lanes(self, p: *mut f64, lo: usize, hi: usize, v: __m256d) {
                // SAFETY: see the impl; masked-out lanes are not accessed.
                unsafe { _mm256_maskstore_pd(p, Self::mask(lo, hi), v) }
            }
        }

        /// AVX-512F: 32 zmm registers, 3 × 8 accumulators.
        #[derive(Clone, Copy)]
        pub(crate) struct Avx512;

        impl Avx512 {
            /// The lane mask of `lo..hi` (`lo ≤ hi ≤ 8`).
            #[inline(always)]
            fn mask(lo: usize, hi: usize) -> __mmask8 {
                ((0xffu16 << lo) & ((1u16 << hi) - 1)) as __mmask8
            }
        }

        // SAFETY (every `unsafe` block below): the type is only used after the run-time check
        // for AVX-512F; memory is the callers' contract.
        impl Isa for Avx512 {
            type V = __m512d;
            const LANES: usize = 8;
            const ROWS: usize = 3;
            const COLS: usize = 8;
            #[inline(always)]
            fn zero(self) -> __m512d {
                // SAFETY: see the impl.
                unsafe { _mm512_setzero_pd() }
            }
            #[inline(always)]
            fn splat(self, x: f64) -> __m512d {
                // SAFETY: see the impl.
                unsafe { _mm512_set1_pd(x) }
            }
            #[inline(always)]
            fn mul(self, a: __m512d, b: __m512d) -> __m512d {
                // SAFETY: see the impl.
                unsafe { _mm512_mul_pd(a, b) }
            }
            #[inline(always)]
            fn mul_add(self, a: __m512d, b: __m512d, c: __m512d) -> __m512d {
                // SAFETY: see the impl.
                unsafe { _mm512_fmadd_pd(a, b, c) }
            }
            #[inline(always)]
            unsafe fn load(self, p: *const f64) -> __m512d {
                // SAFETY: see the impl.
                unsafe { _mm512_loadu_pd(p) }
            }
            #[inline(always)]
            unsafe fn store(self, p: *mut f64, v: __m512d) {
                // SAFETY: see the impl.
                unsafe { _mm512_storeu_pd(p, v) }
            }
            #[inline(always)]
            unsafe fn load_lanes(self, p: *const f64, lo: usize, hi: usize) -> __m512d {
                // SAFETY: see the impl; masked-out lanes are not accessed.
                unsafe { _mm512_maskz_loadu_pd(Self::mask(lo, hi), p) }
            }
            #[inline(always)]
            unsafe fn store_lanes(self, p: *mut f64, lo: usize, hi: usize, v: __m512d) {
                // SAFETY: see the impl; masked-out lanes are not accessed.
                unsafe { _mm512_mask_storeu_pd(p, Self::mask(lo, hi), v) }
            }
        }
    }
}

/// Runs the kernel at `level`.
///
/// # Safety
/// The CPU must support `level`, and the operands must be valid as [`kernel::Operands`] says.
unsafe fn run_kernel(level: Level, op: &kernel::Operands) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        unsafe fn avx512(op: &kernel::Operands) {
            // SAFETY: as `run_kernel`'s.
            unsafe { kernel::gemm(isa::Avx512, op) }
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn avx2(op: &kernel::Operands) {
            // SAFETY: as `run_kernel`'s.
            unsafe { kernel::gemm(isa::Avx2, op) }
        }
        match level {
            // SAFETY: as this function's.
            Level::Avx512 => return unsafe { avx512(op) },
            // SAFETY: as this function's.
            Level::Avx2 => return unsafe { avx2(op) },
            Level::Scalar => {}
        }
    }
    // SAFETY: as this function's.
    unsafe { kernel::gemm(isa::Scalar, op) }
}
