//! faer vs nalgebra on the dense kernels of a trajectory-centric RL iteration, at the sizes the
//! reference tasks produce (`n = 4 … 82`: `dU`, `dX`, `dX + dU` of the benchmark tasks).
//!
//! Run with `cargo bench -p pilqr-benches --bench linalg_backends` (add
//! `-- --warm-up-time 0.3 --measurement-time 1` for a quick pass). Benchmark names carry the
//! size: `chol_solve/faer/n36`.
//!
//! Both backends work on dynamically sized, column-major matrices with every output and
//! workspace allocated once outside the timed loop:
//! * **faer** — sequential (`Par::Seq`), in place: `linalg::matmul::matmul` into a `MatMut`,
//!   `linalg::cholesky::llt::factor::cholesky_in_place` with a preallocated `MemBuffer`,
//!   `linalg::triangular_solve::solve_{lower,upper}_triangular_in_place`.
//! * **nalgebra** — `DMatrix`, `gemm` into a preallocated matrix (matrixmultiply for sizes above
//!   nalgebra's small-size cutoff), `Cholesky::new` on a recycled buffer
//!   (`unpack_dirty` gives it back) and `solve_mut`. Transposed operands are strided views of
//!   the same storage, so neither side copies a transpose.
//!
//! Operations (inputs from a fixed seed; SPD matrices are `A·Aᵀ + n·I`):
//! * `chol_solve`   — factor an `n×n` SPD matrix and solve for `n` right-hand sides;
//! * `chol_solve1`  — the same with one right-hand side;
//! * `matmul`       — `C = A·B`, all `n×n`;
//! * `sandwich`     — `C = A·Σ·Aᵀ` (two products through a preallocated temporary), the
//!   covariance propagation of a forward pass;
//! * `weighted_gram` — `C = Yᵀ·diag(w)·Y` with `Y` of `1881×76` (the EM's sufficient statistics
//!   of the dynamics prior), at `n = 76` only; `faer_lower` computes the lower triangle only.
//!
//! * `small_gemm` — faer's `matmul` (triangular `matmul` for a lower part) against
//!   `dense::gemm::matmul` on the per-step products of an LQR backward pass at the pusher size:
//!   `V·Fm` (36×36·36×40), the lower triangle of `Fmᵀ·(V Fm)` (40×36·36×40, `Fmᵀ` stored
//!   column-major) and the lower triangle of `Q_xu·K` (36×4·4×36), at every SIMD level the CPU
//!   has (`dense_avx512`, `dense_avx2`, `dense_scalar`: the scalar level's fused multiply-adds
//!   are library calls on a baseline x86-64 build, so it is a fallback, not a fast path).
//!
//! Before timing, every pair of results is checked to agree to `1e-9` relative.

// This benchmark measures faer's kernels themselves (workspace code calls them through
// dense::faer_kernels, clippy.toml).
#![allow(clippy::disallowed_methods)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self as tri, BlockStructure};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatRef, Par};
use nalgebra::{DMatrix, Dyn, MatrixView};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::hint::black_box;

/// The matrix sizes benchmarked: `dU`, `dX`, `dX + dU` and feature sizes of the reference tasks.
const SIZES: [usize; 10] = [4, 6, 10, 20, 36, 40, 42, 44, 76, 82];
/// Rows of the data matrix of the weighted Gram product (samples × steps of the EM fit).
const GRAM_ROWS: usize = 1881;
/// Column count of the weighted Gram product.
const GRAM_COLS: usize = 76;
/// Relative tolerance of the cross-check between backends.
const CHECK_TOL: f64 = 1e-9;

/// A dense test matrix stored once and handed to both backends.
struct Dense {
    faer: Mat<f64>,
    na: DMatrix<f64>,
}

impl Dense {
    /// `rows × cols` standard-normal entries drawn from `rng`.
    fn random(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> Self {
        let faer = Mat::from_fn(rows, cols, |_, _| rng.sample::<f64, _>(StandardNormal));
        Self::from_faer(faer)
    }

    /// `A·Aᵀ + n·I` for a random `n×n` `A`: symmetric positive definite, well conditioned.
    fn spd(rng: &mut ChaCha8Rng, n: usize) -> Self {
        let a = Self::random(rng, n, n).faer;
        let mut s = &a * a.transpose();
        for i in 0..n {
            s[(i, i)] += n as f64;
        }
        Self::from_faer(s)
    }

    /// Copies a faer matrix into both representations.
    fn from_faer(faer: Mat<f64>) -> Self {
        let na = DMatrix::from_fn(faer.nrows(), faer.ncols(), |i, j| faer[(i, j)]);
        Self { faer, na }
    }
}

/// The transpose of a column-major `DMatrix` as a strided view (no copy).
fn na_t(m: &DMatrix<f64>) -> MatrixView<'_, f64, Dyn, Dyn, Dyn, Dyn> {
    let (r, c) = m.shape();
    MatrixView::from_slice_with_strides_generic(m.as_slice(), Dyn(c), Dyn(r), Dyn(r), Dyn(1))
}

/// Panics unless the faer and nalgebra results agree to [`CHECK_TOL`] relative to the largest entry.
fn check_same(what: &str, f: MatRef<'_, f64>, n: &DMatrix<f64>) {
    assert_eq!((f.nrows(), f.ncols()), n.shape(), "{what}: shapes differ");
    let (mut diff, mut scale) = (0.0_f64, 1e-300_f64);
    for j in 0..f.ncols() {
        for i in 0..f.nrows() {
            diff = diff.max((f[(i, j)] - n[(i, j)]).abs());
            scale = scale.max(n[(i, j)].abs());
        }
    }
    assert!(
        diff <= CHECK_TOL * scale,
        "{what}: faer and nalgebra differ by {diff:e} (scale {scale:e})"
    );
}

/// Preallocated faer state for a Cholesky factor-and-solve of an `n×n` system.
struct FaerChol {
    l: Mat<f64>,
    x: Mat<f64>,
    buf: MemBuffer,
}

impl FaerChol {
    fn new(n: usize, nrhs: usize) -> Self {
        let buf = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        Self {
            l: Mat::zeros(n, n),
            x: Mat::zeros(n, nrhs),
            buf,
        }
    }

    /// Factors `s = L Lᵀ` into `self.l` and overwrites `self.x` with `s⁻¹ b`.
    fn run(&mut self, s: MatRef<'_, f64>, b: MatRef<'_, f64>) {
        self.l.copy_from(s);
        cholesky_in_place(
            self.l.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.buf),
            Default::default(),
        )
        .expect("SPD input");
        self.x.copy_from(b);
        solve_lower_triangular_in_place(self.l.as_ref(), self.x.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(self.l.transpose(), self.x.as_mut(), Par::Seq);
    }
}

/// Preallocated nalgebra state for a Cholesky factor-and-solve; the factor's storage is recycled.
struct NaChol {
    l: Option<DMatrix<f64>>,
    x: DMatrix<f64>,
}

impl NaChol {
    fn new(n: usize, nrhs: usize) -> Self {
        Self {
            l: Some(DMatrix::zeros(n, n)),
            x: DMatrix::zeros(n, nrhs),
        }
    }

    /// Factors `s` and overwrites `self.x` with `s⁻¹ b`.
    fn run(&mut self, s: &DMatrix<f64>, b: &DMatrix<f64>) {
        let mut l = self.l.take().expect("buffer present");
        l.copy_from(s);
        let chol = l.cholesky().expect("SPD input");
        self.x.copy_from(b);
        chol.solve_mut(&mut self.x);
        self.l = Some(chol.unpack_dirty());
    }
}

/// `chol_solve` (n right-hand sides) and `chol_solve1` (one).
fn bench_chol(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
    for (group_name, rhs_of) in [("chol_solve", None), ("chol_solve1", Some(1))] {
        let mut group = c.benchmark_group(group_name);
        for n in SIZES {
            let nrhs = rhs_of.unwrap_or(n);
            let s = Dense::spd(&mut rng, n);
            let b = Dense::random(&mut rng, n, nrhs);
            let mut f = FaerChol::new(n, nrhs);
            let mut g = NaChol::new(n, nrhs);
            f.run(s.faer.as_ref(), b.faer.as_ref());
            g.run(&s.na, &b.na);
            check_same(&format!("{group_name} n={n}"), f.x.as_ref(), &g.x);

            group.bench_function(BenchmarkId::new("faer", format!("n{n}")), |bch| {
                bch.iter(|| {
                    f.run(black_box(s.faer.as_ref()), black_box(b.faer.as_ref()));
                    black_box(f.x[(0, 0)]);
                })
            });
            group.bench_function(BenchmarkId::new("nalgebra", format!("n{n}")), |bch| {
                bch.iter(|| {
                    g.run(black_box(&s.na), black_box(&b.na));
                    black_box(g.x[(0, 0)]);
                })
            });
        }
        group.finish();
    }
}

/// `matmul`: `C = A·B`, all `n×n`.
fn bench_matmul(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0002);
    let mut group = c.benchmark_group("matmul");
    for n in SIZES {
        let a = Dense::random(&mut rng, n, n);
        let b = Dense::random(&mut rng, n, n);
        let mut cf = Mat::<f64>::zeros(n, n);
        let mut cn = DMatrix::<f64>::zeros(n, n);
        matmul(
            cf.as_mut(),
            Accum::Replace,
            a.faer.as_ref(),
            b.faer.as_ref(),
            1.0,
            Par::Seq,
        );
        cn.gemm(1.0, &a.na, &b.na, 0.0);
        check_same(&format!("matmul n={n}"), cf.as_ref(), &cn);

        group.bench_function(BenchmarkId::new("faer", format!("n{n}")), |bch| {
            bch.iter(|| {
                matmul(
                    cf.as_mut(),
                    Accum::Replace,
                    black_box(a.faer.as_ref()),
                    black_box(b.faer.as_ref()),
                    1.0,
                    Par::Seq,
                );
                black_box(cf[(0, 0)]);
            })
        });
        group.bench_function(BenchmarkId::new("nalgebra", format!("n{n}")), |bch| {
            bch.iter(|| {
                cn.gemm(1.0, black_box(&a.na), black_box(&b.na), 0.0);
                black_box(cn[(0, 0)]);
            })
        });
    }
    group.finish();
}

/// `sandwich`: `C = A·Σ·Aᵀ` through a preallocated temporary `A·Σ`.
fn bench_sandwich(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0003);
    let mut group = c.benchmark_group("sandwich");
    for n in SIZES {
        let a = Dense::random(&mut rng, n, n);
        let sigma = Dense::spd(&mut rng, n);
        let (mut tf, mut cf) = (Mat::<f64>::zeros(n, n), Mat::<f64>::zeros(n, n));
        let (mut tn, mut cn) = (DMatrix::<f64>::zeros(n, n), DMatrix::<f64>::zeros(n, n));
        let faer_run =
            |tf: &mut Mat<f64>, cf: &mut Mat<f64>, a: MatRef<'_, f64>, s: MatRef<'_, f64>| {
                matmul(tf.as_mut(), Accum::Replace, a, s, 1.0, Par::Seq);
                matmul(
                    cf.as_mut(),
                    Accum::Replace,
                    tf.as_ref(),
                    a.transpose(),
                    1.0,
                    Par::Seq,
                );
            };
        let na_run =
            |tn: &mut DMatrix<f64>, cn: &mut DMatrix<f64>, a: &DMatrix<f64>, s: &DMatrix<f64>| {
                tn.gemm(1.0, a, s, 0.0);
                cn.gemm(1.0, &*tn, &na_t(a), 0.0);
            };
        faer_run(&mut tf, &mut cf, a.faer.as_ref(), sigma.faer.as_ref());
        na_run(&mut tn, &mut cn, &a.na, &sigma.na);
        check_same(&format!("sandwich n={n}"), cf.as_ref(), &cn);

        group.bench_function(BenchmarkId::new("faer", format!("n{n}")), |bch| {
            bch.iter(|| {
                faer_run(
                    &mut tf,
                    &mut cf,
                    black_box(a.faer.as_ref()),
                    black_box(sigma.faer.as_ref()),
                );
                black_box(cf[(0, 0)]);
            })
        });
        group.bench_function(BenchmarkId::new("nalgebra", format!("n{n}")), |bch| {
            bch.iter(|| {
                na_run(&mut tn, &mut cn, black_box(&a.na), black_box(&sigma.na));
                black_box(cn[(0, 0)]);
            })
        });
    }
    group.finish();
}

/// `weighted_gram`: `C = Yᵀ·diag(w)·Y`, `Y` of `1881×76`, through a preallocated `diag(w)·Y`.
fn bench_weighted_gram(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0004);
    let (m, n) = (GRAM_ROWS, GRAM_COLS);
    let y = Dense::random(&mut rng, m, n);
    let w: Vec<f64> = (0..m).map(|_| rng.random_range(0.1..1.0)).collect();
    let (mut ywf, mut cf) = (Mat::<f64>::zeros(m, n), Mat::<f64>::zeros(n, n));
    let (mut ywn, mut cn) = (DMatrix::<f64>::zeros(m, n), DMatrix::<f64>::zeros(n, n));

    /// `dst[:, j] = w ∘ src[:, j]` on contiguous columns.
    fn scale_rows(dst: &mut [f64], src: &[f64], w: &[f64]) {
        for ((d, s), wi) in dst.iter_mut().zip(src).zip(w) {
            *d = wi * s;
        }
    }
    let faer_scale = |ywf: &mut Mat<f64>, y: &Mat<f64>, w: &[f64]| {
        for j in 0..y.ncols() {
            scale_rows(ywf.col_as_slice_mut(j), y.col_as_slice(j), w);
        }
    };
    let na_scale = |ywn: &mut DMatrix<f64>, y: &DMatrix<f64>, w: &[f64]| {
        let rows = y.nrows();
        for (dst, src) in ywn
            .as_mut_slice()
            .chunks_exact_mut(rows)
            .zip(y.as_slice().chunks_exact(rows))
        {
            scale_rows(dst, src, w);
        }
    };

    faer_scale(&mut ywf, &y.faer, &w);
    matmul(
        cf.as_mut(),
        Accum::Replace,
        ywf.transpose(),
        y.faer.as_ref(),
        1.0,
        Par::Seq,
    );
    na_scale(&mut ywn, &y.na, &w);
    cn.gemm(1.0, &na_t(&ywn), &y.na, 0.0);
    check_same("weighted_gram", cf.as_ref(), &cn);
    let mut cl = Mat::<f64>::zeros(n, n);
    tri::matmul(
        cl.as_mut(),
        BlockStructure::TriangularLower,
        Accum::Replace,
        ywf.transpose(),
        BlockStructure::Rectangular,
        y.faer.as_ref(),
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    for j in 0..n {
        for i in 0..j {
            cl[(i, j)] = cl[(j, i)];
        }
    }
    check_same("weighted_gram lower", cl.as_ref(), &cn);

    let mut group = c.benchmark_group("weighted_gram");
    let id = format!("n{n}");
    group.bench_function(BenchmarkId::new("faer", &id), |bch| {
        bch.iter(|| {
            faer_scale(&mut ywf, black_box(&y.faer), black_box(&w));
            matmul(
                cf.as_mut(),
                Accum::Replace,
                ywf.transpose(),
                y.faer.as_ref(),
                1.0,
                Par::Seq,
            );
            black_box(cf[(0, 0)]);
        })
    });
    group.bench_function(BenchmarkId::new("faer_lower", &id), |bch| {
        bch.iter(|| {
            faer_scale(&mut ywf, black_box(&y.faer), black_box(&w));
            tri::matmul(
                cl.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Replace,
                ywf.transpose(),
                BlockStructure::Rectangular,
                y.faer.as_ref(),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            );
            black_box(cl[(0, 0)]);
        })
    });
    group.bench_function(BenchmarkId::new("nalgebra", &id), |bch| {
        bch.iter(|| {
            na_scale(&mut ywn, black_box(&y.na), black_box(&w));
            cn.gemm(1.0, &na_t(&ywn), &y.na, 0.0);
            black_box(cn[(0, 0)]);
        })
    });
    group.finish();
}

fn bench_small_gemm(c: &mut Criterion) {
    use dense::gemm::{self, Part};
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut group = c.benchmark_group("small_gemm");
    // (name, m, n, k, part)
    let shapes = [
        ("V_Fm_36x40x36", 36, 40, 36, Part::Full),
        ("FmT_VFm_lower_40x40x36", 40, 40, 36, Part::Lower),
        ("Qxu_K_lower_36x36x4", 36, 36, 4, Part::Lower),
    ];
    for (name, m, n, k, part) in shapes {
        let a = Dense::random(&mut rng, m, k).faer;
        let b = Dense::random(&mut rng, k, n).faer;
        let mut ours = Mat::<f64>::zeros(m, n);
        let mut theirs = Mat::<f64>::zeros(m, n);
        let faer_product = |dst: &mut Mat<f64>| match part {
            Part::Full => matmul(
                dst.as_mut(),
                Accum::Replace,
                a.as_ref(),
                b.as_ref(),
                1.0,
                Par::Seq,
            ),
            Part::Lower => tri::matmul(
                dst.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Replace,
                a.as_ref(),
                BlockStructure::Rectangular,
                b.as_ref(),
                BlockStructure::Rectangular,
                1.0,
                Par::Seq,
            ),
        };
        faer_product(&mut theirs);
        gemm::matmul(
            ours.as_mut(),
            Accum::Replace,
            a.as_ref(),
            b.as_ref(),
            1.0,
            part,
        );
        for j in 0..n {
            for i in j * usize::from(part == Part::Lower)..m {
                let (x, y) = (ours[(i, j)], theirs[(i, j)]);
                assert!(
                    (x - y).abs() <= CHECK_TOL * (1.0 + y.abs()),
                    "{name} ({i}, {j})"
                );
            }
        }
        group.bench_function(BenchmarkId::new("faer", name), |bch| {
            bch.iter(|| faer_product(black_box(&mut theirs)))
        });
        // The kernel at every SIMD level this CPU has (`dense_<level>`): one run compares them.
        for level in dense::Level::supported() {
            let id = BenchmarkId::new(format!("dense_{level:?}").to_lowercase(), name);
            group.bench_function(id, |bch| {
                dense::with_level(level, || {
                    bch.iter(|| {
                        gemm::matmul(
                            black_box(&mut ours).as_mut(),
                            Accum::Replace,
                            a.as_ref(),
                            b.as_ref(),
                            1.0,
                            part,
                        )
                    })
                })
            });
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_chol,
    bench_matmul,
    bench_sandwich,
    bench_weighted_gram,
    bench_small_gemm
);
criterion_main!(benches);
