//! What the CPU running the binary offers.
//!
//! The binary targets baseline x86-64 (no AVX2, no FMA), so it runs on any such CPU; the kernels
//! that use AVX2 (the multigrid smoother, the transfers, the collision pre-test) are compiled
//! with `#[target_feature(enable = "avx2")]` and chosen at run time through [`has_avx2`]. Each
//! is bit-identical to its portable loop, so which CPU ran a step never changes its result.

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
