//! Running a hot loop compiled for AVX2 when the CPU has it.
//!
//! The crate is built for the baseline x86-64 (SSE2), so that the binary
//! runs anywhere; the few kernels that are worth it are inlined into a
//! function compiled with AVX2 enabled, chosen at run time. Only the vector
//! width changes, not the arithmetic (no fused multiply-add is enabled), so
//! the results are the same bit for bit on either path.

/// Whether the CPU has AVX2 (cached by the standard library after the
/// first call).
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Run `f`, compiled for AVX2 when `avx2` is true: pass [`has_avx2`], or a
/// copy of it kept by the caller. `f` should be `#[inline(always)]` code (a
/// closure over such functions), or it stays compiled for the baseline.
#[inline(always)]
pub fn run<R>(avx2: bool, f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if avx2 && has_avx2() {
        // SAFETY: the CPU reports AVX2, checked just above.
        return unsafe { with_avx2(f) };
    }
    let _ = avx2;
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
