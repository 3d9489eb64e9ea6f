//! # dense — small dense kernels for per-time-step loops
//!
//! The trajectory optimisers of this workspace spend their time in products and factorisations
//! of matrices with a few to a hundred rows, once per time step: the LQR backward pass
//! (`Q = C + Fmᵀ V Fm`, `K = −Q_uu⁻¹ Q_ux`, `V = Q_xx + Q_xu K`; Levine & Abbeel 2014, and the
//! PILQR paper's §3.1 and appendix 8.1), the forward pass `Σ_{t+1} = Fm Σ_t Fmᵀ + Σ_dyn`, and the
//! `N × N` Gram systems of ridge regression. At these sizes a general BLAS spends more time
//! deciding and packing than multiplying. This crate holds the kernels for them and the
//! machinery that chooses their instruction set:
//!
//! | module | holds |
//! | --- | --- |
//! | [`gemm`] | `C ← βC + αAB` on the full matrix or its lower triangle, with a symmetric `B` read by its lower triangle, or onto a packed triangle `β·S`: one register-blocked kernel written over the vector width, faer for the rest |
//! | [`small`] | unblocked Cholesky factor, solves and inverse on packed column-major slices, for the `dU × dU` systems of policy updates and the `N × N` Gram matrices of the sample form of ridge regression |
//! | [`faer_kernels`] | faer's products, triangular solves and inverse, and Cholesky factor, each followed by [`clear_upper_simd_state`]; the workspace's `clippy.toml` disallows calling them any other way |
//! | [`simd`] | the run-time [`Level`] (AVX-512F, AVX2 + FMA, scalar), the `PILQR_SIMD` switch, [`with_wide_simd`] for per-step bodies, and [`clear_upper_simd_state`] after faer kernels |
//!
//! Every level gives the same bits (the product kernel does the same fused multiply-adds in the
//! same order at every width), so what runs on these kernels does not depend on the machine
//! (faer's kernels, used for larger products, choose their own instruction set), and
//! `PILQR_SIMD=portable` (no AVX-512) or `PILQR_SIMD=scalar` test the other paths on any CPU.
//!
//! ```
//! use dense::gemm::{matmul, Part};
//! use faer::{mat, Accum, Mat};
//!
//! let a = mat![[1.0, 2.0], [3.0, 4.0]];
//! let b = mat![[0.5, 0.0], [0.0, 2.0]];
//! let mut c = Mat::<f64>::zeros(2, 2);
//! matmul(c.as_mut(), Accum::Replace, a.as_ref(), b.as_ref(), 1.0, Part::Full);
//! assert_eq!(c, mat![[0.5, 4.0], [1.5, 8.0]]);
//! ```
#![deny(missing_docs)]

pub mod faer_kernels;
pub mod gemm;
pub mod simd;
pub mod small;

pub use simd::{clear_upper_simd_state, with_level, with_wide_simd, Level};

/// `dst = beta·dst + alpha·lhs·rhs` on `f64` matrices, sequential: the full product of
/// [`gemm::matmul`] (its own kernel at the small per-step sizes, faer's otherwise, followed by
/// [`clear_upper_simd_state`] so that scalar code after it runs at full speed). Use it instead of
/// faer's in loops that mix products with scalar arithmetic.
#[inline]
pub fn matmul(
    mut dst: impl faer::mat::AsMatMut<T = f64, Rows = usize, Cols = usize>,
    beta: faer::Accum,
    lhs: impl faer::mat::AsMatRef<T = f64, Rows = usize, Cols = usize>,
    rhs: impl faer::mat::AsMatRef<T = f64, Rows = usize, Cols = usize>,
    alpha: f64,
) {
    let (dst, lhs, rhs) = (dst.as_mat_mut(), lhs.as_mat_ref(), rhs.as_mat_ref());
    gemm::matmul(dst, beta, lhs, rhs, alpha, gemm::Part::Full);
}
