//! faer's kernels as the workspace calls them: each wrapper runs the faer function of the same
//! name and then [`clear_upper_simd_state`], so that scalar code after it runs at full speed.
//!
//! The workspace's `clippy.toml` disallows the faer functions themselves everywhere else
//! (`clippy::disallowed_methods`, an error under `-D warnings`), so the rule of
//! [`clear_upper_simd_state`] cannot be forgotten: a new call to one of these kernels goes
//! through here. Sequential (`Par::Seq`) or parallel, as the caller says; `f64` only.
#![allow(clippy::disallowed_methods)] // the one place that calls them

use faer::dyn_stack::MemStack;
use faer::linalg::cholesky::llt::factor::{LltError, LltInfo, LltRegularization};
use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, MatMut, MatRef, Par};

use crate::simd::clear_upper_simd_state;

/// `dst ← α·lhs·rhs` or `dst ← dst + α·lhs·rhs` (`faer::linalg::matmul::matmul`).
pub fn matmul(
    dst: MatMut<'_, f64>,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    par: Par,
) {
    faer::linalg::matmul::matmul(dst, accum, lhs, rhs, alpha, par);
    clear_upper_simd_state();
}

/// The product of [`matmul`] on the parts of `dst`, `lhs` and `rhs` that their structures name
/// (`faer::linalg::matmul::triangular::matmul`).
#[allow(clippy::too_many_arguments)] // faer's signature
pub fn triangular_matmul(
    dst: MatMut<'_, f64>,
    dst_structure: BlockStructure,
    accum: Accum,
    lhs: MatRef<'_, f64>,
    lhs_structure: BlockStructure,
    rhs: MatRef<'_, f64>,
    rhs_structure: BlockStructure,
    alpha: f64,
    par: Par,
) {
    faer::linalg::matmul::triangular::matmul(
        dst,
        dst_structure,
        accum,
        lhs,
        lhs_structure,
        rhs,
        rhs_structure,
        alpha,
        par,
    );
    clear_upper_simd_state();
}

/// `rhs ← L⁻¹ rhs` for the lower triangle `L` of `lower`
/// (`faer::linalg::triangular_solve::solve_lower_triangular_in_place`).
pub fn solve_lower_triangular_in_place(lower: MatRef<'_, f64>, rhs: MatMut<'_, f64>, par: Par) {
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(lower, rhs, par);
    clear_upper_simd_state();
}

/// `rhs ← U⁻¹ rhs` for the upper triangle `U` of `upper`
/// (`faer::linalg::triangular_solve::solve_upper_triangular_in_place`).
pub fn solve_upper_triangular_in_place(upper: MatRef<'_, f64>, rhs: MatMut<'_, f64>, par: Par) {
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(upper, rhs, par);
    clear_upper_simd_state();
}

/// `dst ← L⁻¹` (lower triangle) for the lower triangle `L` of `src`
/// (`faer::linalg::triangular_inverse::invert_lower_triangular`).
pub fn invert_lower_triangular(dst: MatMut<'_, f64>, src: MatRef<'_, f64>, par: Par) {
    faer::linalg::triangular_inverse::invert_lower_triangular(dst, src, par);
    clear_upper_simd_state();
}

/// In-place lower Cholesky factor of `a`'s lower triangle with faer's default parameters
/// (`faer::linalg::cholesky::llt::factor::cholesky_in_place`; scratch from
/// `cholesky_in_place_scratch`).
pub fn cholesky_in_place(
    a: MatMut<'_, f64>,
    regularization: LltRegularization<f64>,
    par: Par,
    stack: &mut MemStack,
) -> Result<LltInfo, LltError> {
    let res = faer::linalg::cholesky::llt::factor::cholesky_in_place(
        a,
        regularization,
        par,
        stack,
        Default::default(),
    );
    clear_upper_simd_state();
    res
}
