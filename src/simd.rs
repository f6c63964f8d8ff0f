//! Running a hot loop compiled for AVX2 when the CPU has it.
//!
//! The crate is built for the baseline x86-64 (SSE2), so that the binary
//! runs anywhere; the few kernels that are worth it are also compiled with
//! AVX2 enabled, and chosen at run time. Only the vector width changes, not
//! the arithmetic (no fused multiply-add is enabled), so the results are
//! the same bit for bit on either path.
//!
//! A kernel is declared with [`dispatch!`]: its body is compiled twice,
//! once in a function with the `avx2` target feature. Its body must be
//! plain code or `#[inline(always)]` calls: anything it calls without
//! being inlined stays on the baseline. (The first version passed a
//! closure to a generic AVX2 function: LLVM did not inline the closure,
//! and the kernels ran on SSE registers, as the disassembly showed.)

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

/// `fn name(args) -> R { body }` becomes `fn name(avx2: bool, args) -> R`,
/// running `body` compiled for AVX2 when `avx2` is true and the CPU has it
/// ([`has_avx2`]), and compiled for the baseline otherwise. Type
/// parameters take one bound each (`fn f<S: Trait>(...)`).
macro_rules! dispatch {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident $(<$($g:ident: $bound:path),*>)?
            ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$meta])*
        #[inline]
        $vis fn $name $(<$($g: $bound),*>)? (avx2: bool, $($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable $(<$($g: $bound),*>)? ($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn wide $(<$($g: $bound),*>)? ($($arg: $ty),*) $(-> $ret)? {
                portable($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            if avx2 && $crate::simd::has_avx2() {
                // SAFETY: the CPU reports AVX2, checked just above.
                return unsafe { wide($($arg),*) };
            }
            let _ = avx2;
            portable($($arg),*)
        }
    };
}
pub(crate) use dispatch;
