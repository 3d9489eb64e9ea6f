//! Bytes → a product `C ← [C +] α·A·B` on views of any shape, offset and orientation (full or
//! lower triangle, plain or symmetric `B` read by its lower triangle, or onto a packed triangle)
//! → `dense::gemm` at every SIMD level the CPU has: every level gives the same bits, the result
//! agrees with a naive sum to round-off, and nothing outside the written part changes.
#![no_main]

use dense::gemm::{matmul, matmul_lower_onto_packed, matmul_symmetric_rhs, Part};
use dense::{with_level, Level};
use faer::{Accum, Mat};
use libfuzzer_sys::fuzz_target;
use pilqr_fuzz::ByteReader;

fuzz_target!(|data: &[u8]| {
    let mut r = ByteReader::new(data);
    let flags = r.byte();
    let (lower, symmetric, onto) = (flags & 1 != 0, flags & 2 != 0, flags & 4 != 0);
    let (lhs_t, add) = (flags & 8 != 0, flags & 16 != 0);
    let m = r.size(30);
    let n = if lower || onto { m } else { r.size(30) };
    let k = if symmetric && !onto { n } else { r.size(30) };
    let off = r.size(3) - 1;
    // Entries in [−1, 1]: the products stay finite and the round-off bound below is meaningful.
    let entry = |r: &mut ByteReader| (r.byte() as f64 - 127.5) / 127.5;
    let lhs_parent = if lhs_t {
        Mat::from_fn(k + off, m + off, |_, _| entry(&mut r))
    } else {
        Mat::from_fn(m + off, k + off, |_, _| entry(&mut r))
    };
    let rhs = Mat::from_fn(k, n, |_, _| entry(&mut r));
    let before = Mat::from_fn(m + off, n + off, |_, _| entry(&mut r));
    let packed: Vec<f64> = (0..n * (n + 1) / 2).map(|_| entry(&mut r)).collect();
    let (alpha, beta) = (entry(&mut r), entry(&mut r));
    let lhs = if lhs_t {
        lhs_parent.submatrix(off, off, k, m).transpose()
    } else {
        lhs_parent.submatrix(off, off, m, k)
    };
    // A symmetric `B` as its lower triangle, with NaN above: never to be read.
    let rhs_sym = Mat::from_fn(k, n, |i, j| {
        if i >= j {
            rhs[(i, j)]
        } else {
            f64::NAN
        }
    });
    let sym_at = |p: usize, j: usize| rhs[(p.max(j), p.min(j))];
    let part = if lower || onto { Part::Lower } else { Part::Full };
    let accum = if add { Accum::Add } else { Accum::Replace };
    let run = || {
        let mut c = before.clone();
        let dst = c.submatrix_mut(off, off, m, n);
        if onto {
            matmul_lower_onto_packed(dst, lhs, rhs.as_ref(), alpha, &packed, beta);
        } else if symmetric {
            matmul_symmetric_rhs(dst, accum, lhs, rhs_sym.as_ref(), alpha, part);
        } else {
            matmul(dst, accum, lhs, rhs.as_ref(), alpha, part);
        }
        c
    };
    let results: Vec<Mat<f64>> = Level::supported()
        .into_iter()
        .map(|level| with_level(level, run))
        .collect();
    let c = &results[0];
    for other in &results[1..] {
        for j in 0..n + off {
            for i in 0..m + off {
                assert_eq!(other[(i, j)].to_bits(), c[(i, j)].to_bits(), "levels differ at ({i}, {j})");
            }
        }
    }
    for j in 0..n + off {
        for i in 0..m + off {
            let inside = (off..off + m).contains(&i) && (off..off + n).contains(&j);
            if !inside || (part == Part::Lower && i - off < j - off) {
                assert_eq!(c[(i, j)].to_bits(), before[(i, j)].to_bits(), "({i}, {j}) written");
                continue;
            }
            let (vi, vj) = (i - off, j - off);
            let b = |p: usize| if symmetric && !onto { sym_at(p, vj) } else { rhs[(p, vj)] };
            let sum: f64 = (0..k).map(|p| lhs[(vi, p)] * b(p)).sum();
            let scale: f64 = (0..k).map(|p| (lhs[(vi, p)] * b(p)).abs()).sum();
            let base = if onto {
                // Column `vj` of the packed triangle starts at vj·n − vj(vj−1)/2.
                let start = vj * n - vj * vj.saturating_sub(1) / 2;
                beta * packed[start + vi - vj]
            } else if add {
                before[(i, j)]
            } else {
                0.0
            };
            let want = base + alpha * sum;
            let tol = 1e-13 * (1.0 + base.abs() + alpha.abs() * scale);
            assert!((c[(i, j)] - want).abs() <= tol, "({vi}, {vj}): {} vs {want}", c[(i, j)]);
        }
    }
});
