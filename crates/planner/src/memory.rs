//! Process-wide allocator setting for programs that evaluate many missions.
//!
//! One `check` of a 10-minute mission at 100 Hz allocates its sample columns afresh
//! (≈ 17 MB: states, the chain's outputs, the energy trace). glibc serves blocks above
//! its mmap threshold (128 KiB by default, adapted upwards up to 32 MiB) with fresh
//! mappings and trims freed memory at the top of its heaps back to the kernel, so every
//! evaluation pays ≈ 4 400 page faults and the kernel's zeroing of those pages — about a
//! sixth of the evaluation on one core. [`retain_freed_memory`] raises both thresholds
//! at start-up so that the second and later evaluations reuse the freed blocks. It
//! changes no result, only where memory comes from; the resident size stays the peak of
//! one evaluation (freed memory is reused, not accumulated).

/// The mmap threshold set by [`retain_freed_memory`]: glibc's upper limit on 64-bit
/// targets, 32 MiB (one sample column of a 10-minute, 100 Hz mission is 0.5 MB).
pub const MMAP_THRESHOLD_BYTES: usize = 32 << 20;

/// The trim threshold set by [`retain_freed_memory`]: up to 256 MiB of freed memory at
/// the top of a heap is kept for reuse instead of being returned to the kernel.
pub const TRIM_THRESHOLD_BYTES: usize = 256 << 20;

/// Tells the C allocator to keep freed memory for reuse (see the module docs). Call it
/// once at start-up, before the evaluations; the `sortie` binary and the benchmarks do.
/// Returns whether the setting took effect: `true` with glibc on Linux, `false`
/// elsewhere (other allocators need no such setting or have their own).
pub fn retain_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` only sets two of glibc's allocator parameters; the values are
        // within the ranges glibc accepts (it returns 0 for values it refuses).
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES as libc::c_int) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES as libc::c_int) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// glibc accepts both values (it refuses an mmap threshold above 32 MiB), and the
    /// allocator still works afterwards: a 64 MB block (above the threshold, so mapped)
    /// and many column-sized blocks allocate, fill and free.
    #[test]
    fn the_setting_is_accepted_and_allocation_still_works() {
        let ok = retain_freed_memory();
        if cfg!(all(target_os = "linux", target_env = "gnu")) {
            assert!(ok, "glibc refused the thresholds");
        } else {
            assert!(!ok);
        }
        let big = vec![1.5f64; 8 << 20];
        assert_eq!(big.iter().sum::<f64>(), 1.5 * (8 << 20) as f64);
        for k in 0..50 {
            let col = vec![k as f64; 60_001];
            assert_eq!(col[60_000], k as f64);
        }
    }
}
