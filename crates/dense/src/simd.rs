//! Which instruction set the kernels run on: detected once at run time, capped by the
//! environment variable `PILQR_SIMD`, and the same for the whole process.
//!
//! | `PILQR_SIMD` | [`Level::current`] |
//! | --- | --- |
//! | unset, empty or `native` | the widest the CPU has ([`Level::detected`]) |
//! | `portable` or `avx2` | at most [`Level::Avx2`]: the AVX-512 paths are never taken |
//! | `scalar` | [`Level::Scalar`]: no explicit SIMD (the baseline target's code) |
//!
//! Any other value is reported once on stderr and treated as `native`. The switch governs the
//! kernels of this crate and the per-step bodies compiled through [`with_wide_simd`]; faer's
//! own kernels choose their instruction set themselves.
//!
//! Results do not depend on the level: the product kernel does the same fused multiply-adds in
//! the same order on every level ([`crate::gemm`]), and [`with_wide_simd`] only widens
//! vectorisation of loops whose floating-point operations the compiler may not reorder or fuse.

use std::cell::Cell;
use std::sync::OnceLock;

/// Environment variable capping the instruction set (see the module docs).
pub const SIMD_VAR: &str = "PILQR_SIMD";

/// An instruction-set level of the kernels, from the narrowest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// No explicit SIMD: one lane, `f64::mul_add` for fused multiply-adds. Every target.
    Scalar,
    /// x86-64 AVX2 with FMA: 4 lanes.
    Avx2,
    /// x86-64 AVX-512F: 8 lanes.
    Avx512,
}

impl Level {
    /// Every level, from the narrowest.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// Whether this CPU can run the level.
    pub fn is_supported(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => {
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => std::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest level this CPU supports.
    pub fn detected() -> Level {
        *Level::ALL
            .iter()
            .rev()
            .find(|l| l.is_supported())
            .unwrap_or(&Level::Scalar)
    }

    /// The levels this CPU supports, from the narrowest (for tests and benchmarks that compare
    /// them).
    pub fn supported() -> Vec<Level> {
        Level::ALL
            .into_iter()
            .filter(|l| l.is_supported())
            .collect()
    }

    /// The level the kernels run on: [`Level::detected`] capped by `PILQR_SIMD` (read once per
    /// process) and, inside [`with_level`], by that call's level.
    #[inline]
    pub fn current() -> Level {
        let process = Level::process();
        match THREAD_CAP.with(Cell::get) {
            Some(cap) => process.min(cap),
            None => process,
        }
    }

    /// [`Level::detected`] capped by `PILQR_SIMD`.
    fn process() -> Level {
        static PROCESS: OnceLock<Level> = OnceLock::new();
        *PROCESS.get_or_init(|| {
            let cap = match std::env::var(SIMD_VAR) {
                Err(_) => Level::Avx512,
                Ok(v) => match parse_cap(&v) {
                    Some(cap) => cap,
                    None => {
                        eprintln!(
                            "{SIMD_VAR}={v:?} is not one of native, portable, avx2, scalar; \
                             using native"
                        );
                        Level::Avx512
                    }
                },
            };
            Level::detected().min(cap)
        })
    }
}

thread_local! {
    /// The cap set by [`with_level`] on this thread.
    static THREAD_CAP: Cell<Option<Level>> = const { Cell::new(None) };
}

/// Runs `f` with the kernels of this thread capped at `level` (never above the process's
/// [`Level::current`]): to compare levels in one process, in tests and benchmarks. Nested calls
/// restore the outer cap on return, also when `f` panics.
pub fn with_level<R>(level: Level, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Level>);
    impl Drop for Restore {
        fn drop(&mut self) {
            THREAD_CAP.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(THREAD_CAP.with(|c| c.replace(Some(level))));
    f()
}

/// The cap a value of `PILQR_SIMD` names, `None` when it names none.
fn parse_cap(v: &str) -> Option<Level> {
    match v.trim().to_ascii_lowercase().as_str() {
        "" | "native" => Some(Level::Avx512),
        "portable" | "avx2" => Some(Level::Avx2),
        "scalar" => Some(Level::Scalar),
        _ => None,
    }
}

/// Runs `f` inside a function compiled for [`Level::current`] (AVX-512F, or AVX2 + FMA), so
/// that the loops inlined into `f` vectorise 8 or 4 lanes wide instead of the baseline SSE2's 2;
/// at [`Level::Scalar`] runs `f` as it is. For per-step bodies of small loops over `dX`-sized
/// slices. Mark the closure `#[inline(always)]`, and the functions it calls likewise, so that
/// they are compiled into the wide version rather than called from it.
///
/// Only the width changes: Rust neither reorders nor fuses floating-point operations, so `f`
/// gives the same bits at every level.
#[inline(always)]
pub fn with_wide_simd<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f")]
        fn avx512<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        match Level::current() {
            // SAFETY: `Level::current` is never above what the CPU supports.
            Level::Avx512 => return unsafe { avx512(f) },
            // SAFETY: as above.
            Level::Avx2 => return unsafe { avx2(f) },
            Level::Scalar => {}
        }
    }
    f()
}

/// Clears the upper halves of the vector registers after a faer kernel.
///
/// faer's kernels (AVX2 / AVX-512) can return with the upper halves of the vector registers
/// dirty, and the scalar and baseline SSE code after them (legacy SSE encoding, i.e. all code
/// not compiled through [`with_wide_simd`], and `f64::exp`'s callers) then pays a merge penalty
/// on every vector instruction: measured here, 113 000 `exp` calls took 1.0 ms normally and
/// 30 ms right after one faer product. Call this after a faer kernel and before scalar loops in
/// hot code (this crate's [`crate::gemm`] and [`crate::matmul`] do it for their faer paths). It
/// is safe code: a pulp-dispatched function that touches a 256-bit register, at whose exit the
/// compiler inserts the `vzeroupper`; on other CPUs it does nothing.
#[inline]
pub fn clear_upper_simd_state() {
    use faer::traits::pulp::{Arch, Simd, WithSimd};
    struct ZeroUpper;
    impl WithSimd for ZeroUpper {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) {
            core::hint::black_box(simd.splat_f64s(0.0));
        }
    }
    Arch::new().dispatch(ZeroUpper);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caps_parse_and_order() {
        assert_eq!(parse_cap("portable"), Some(Level::Avx2));
        assert_eq!(parse_cap(" AVX2 "), Some(Level::Avx2));
        assert_eq!(parse_cap("scalar"), Some(Level::Scalar));
        assert_eq!(parse_cap(""), Some(Level::Avx512));
        assert_eq!(parse_cap("native"), Some(Level::Avx512));
        assert_eq!(parse_cap("sse9"), None);
        assert!(Level::Scalar < Level::Avx2 && Level::Avx2 < Level::Avx512);
        assert!(Level::Scalar.is_supported());
        assert!(Level::current() <= Level::detected());
        assert_eq!(Level::supported().last(), Some(&Level::detected()));
    }

    #[test]
    fn with_level_caps_this_thread_and_restores() {
        let outer = Level::current();
        with_level(Level::Scalar, || {
            assert_eq!(Level::current(), Level::Scalar);
            with_level(Level::Avx512, || assert_eq!(Level::current(), outer));
            assert_eq!(Level::current(), Level::Scalar);
            std::thread::spawn(|| assert_eq!(Level::current(), Level::process()))
                .join()
                .unwrap(); // ok: unit test
        });
        assert_eq!(Level::current(), outer);
        let inside = || with_level(Level::Scalar, || panic!("inside")); // ok: unit test
        let _ = std::panic::catch_unwind(inside);
        assert_eq!(Level::current(), outer);
    }
}
