//! Hints to the CPU: cache prefetches, and wider vectors where the CPU has them.
//!
//! A team's beliefs do not fit in cache, and fusion reads them in short runs far apart (a
//! footprint's rows are a grid row apart): too short and too scattered for the hardware
//! prefetcher. [`prefetch`] asks for a line ahead of its use. It is only a hint: it reads
//! nothing, changes nothing, and is nothing on targets without one.
//!
//! The binary is built for baseline x86-64 (SSE2, two `f64` or four `f32` lanes), so that it runs
//! on any x86-64 machine. The few loops a run spends most of its time in (fusing footprints,
//! smoothing the predicted map, the gain rates, the greedy goal) are written to vectorise;
//! [`avx2_dispatch!`](crate::avx2_dispatch) compiles such a function a second time with AVX2 enabled and picks that
//! copy at run time on a CPU that has it. Both copies compute the same bits: the compiler may
//! not reorder floating-point operations (no fast-math), and AVX2 adds no fused multiply-add.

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

/// Whether [`avx2_dispatch!`](crate::avx2_dispatch) functions take their AVX2 copy.
///
/// They do when the running CPU has AVX2 (detected once; then a load and a test) and
/// `set_baseline_only` has not turned it off.
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn avx2() -> bool {
    !BASELINE_ONLY.load(std::sync::atomic::Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
}

#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
static BASELINE_ONLY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Choose, process-wide, which copy every [`avx2_dispatch!`](crate::avx2_dispatch) function takes.
///
/// `true` makes each take its baseline copy, `false` (the default) the best copy the CPU runs. This
/// is for the test that compares the two copies' bits (`tests/wide.rs`, which is why it is public).
/// Only x86-64 has two copies.
#[doc(hidden)]
pub fn set_baseline_only(on: bool) {
    BASELINE_ONLY.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// A function compiled twice — for the baseline target, and with AVX2 enabled.
///
/// It calls the AVX2 copy on a CPU that has it (see the module docs; both copies give the same
/// bits). Takes a free function with no type parameters (lifetimes are fine); its body is inlined
/// into both copies, and with it the `#[inline]` helpers it calls.
#[macro_export]
#[doc(hidden)]
macro_rules! avx2_dispatch {
    (
        $(#[$attr:meta])*
        $vis:vis fn $name:ident$(<$($lt:lifetime),+>)?($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$attr])*
        $vis fn $name$(<$($lt),+>)?($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn kernel$(<$($lt),+>)?($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            if $crate::hint::avx2() {
                #[target_feature(enable = "avx2")]
                #[allow(clippy::too_many_arguments)]
                fn wide$(<$($lt),+>)?($($arg: $ty),*) $(-> $ret)? {
                    kernel($($arg),*)
                }
                // SAFETY: `wide` needs AVX2 and nothing else, and this CPU has it (just checked).
                return unsafe { wide($($arg),*) };
            }
            kernel($($arg),*)
        }
    };
}
