//! Cache hints.
//!
//! A team's beliefs do not fit in cache, and fusion reads them in short runs far apart (a
//! footprint's rows are a grid row apart): too short and too scattered for the hardware
//! prefetcher. [`prefetch`] asks for a line ahead of its use. It is only a hint: it reads nothing, changes nothing, and is nothing on targets
//! without one.

/// Ask the memory system for the cache line holding `x`, without waiting for it.
#[inline(always)]
pub fn prefetch<T: ?Sized>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `_mm_prefetch` needs SSE, which every x86-64 CPU has; a prefetch reads nothing
    // and cannot fault, and `x` is a live reference anyway.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(x).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}
