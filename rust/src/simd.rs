//! Run-time CPU feature dispatch for the dual-number kernels.
//!
//! The kernels are generic and fully inlined; compiling one more copy inside a
//! `#[target_feature(enable = "avx2,fma")]` function lets the compiler use
//! 256-bit vectors for the derivative lanes (about 1.5-2x on the rollout)
//! without making the build require those features: the copy runs only when
//! the CPU reports them. (An AVX-512 copy measured no faster here.)

/// Evaluate `$call` through an AVX2+FMA-compiled copy when available.
macro_rules! dispatch {
    ($call:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn fast<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU supports the features `fast` is compiled for.
                unsafe {
                    fast(
                        #[inline(always)]
                        || $call,
                    )
                }
            } else {
                $call
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $call
        }
    }};
}
pub(crate) use dispatch;
