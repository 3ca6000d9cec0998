//! What the CPU running the binary offers.
//!
//! The binary targets baseline x86-64 (no AVX2, no FMA), so it runs on any such CPU; the kernels
//! that use AVX2 (the multigrid smoother, the transfers, the collision pre-test) are compiled
//! with `#[target_feature(enable = "avx2")]` and chosen at run time through [`has_avx2`], and
//! plain loops the compiler vectorises (the CG vector loops, the splat's merge) get an AVX2 twin
//! through `avx2_twins!`. Each is bit-identical to its portable loop, so which CPU ran a step
//! never changes its result.

/// Whether the AVX2 kernels can run here (x86-64 with AVX2; `std` caches the answer).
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

/// Defines each listed function twice: as written (baseline x86-64, four floats a register) and
/// compiled for AVX2 (eight), chosen at run time, for loops the compiler vectorises on its own.
/// `fn name / name_avx2 = body(args) -> R;` makes `name` call `body` (which must be
/// `#[inline(always)]`) through the AVX2 twin where the CPU has AVX2; `body::<true>(args)` picks
/// one instance of a body generic over a constant. No fused multiply-add is enabled, so both
/// give the same bits; only the width differs.
macro_rules! avx2_twins {
    ($($(#[$doc:meta])* fn $name:ident / $avx2:ident = $body:ident $(::<$generic:tt>)? ($($arg:ident: $ty:ty),*) $(-> $ret:ty)?;)*) => {$(
        $(#[$doc])*
        fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if $crate::sim::cpu::has_avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { $avx2($($arg),*) };
            }
            $body $(::<$generic>)? ($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $body $(::<$generic>)? ($($arg),*)
        }
    )*};
}

pub(crate) use avx2_twins;
