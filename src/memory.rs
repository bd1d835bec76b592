//! How the process's heap keeps what it frees: the SLAM and the merger drop and allocate grids and
//! fields of megabytes all the time (a local map regrown, a submap frozen, a pair's fields).

/// Keeps freed blocks in the heap instead of handing them back to the kernel. glibc returns
/// blocks that large when they are freed, and the next one is faulted in again page by page (a
/// tenth of Acapulco's time, by `perf`). Kept (blocks up to glibc's largest mmap threshold,
/// 32 MiB, and no trimming of the heap's top) they are reused: on Edmonton's log 96 000 page
/// faults instead of 260 000 and 0.78–0.92 of the CPU time, for 11 % more peak memory (341 →
/// 378 MB). Does nothing but on glibc.
///
/// # Safety
///
/// Call it before any other thread of the process exists: glibc's `mallopt` must not race
/// another thread's first allocation.
pub unsafe fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: the caller guarantees no other thread exists; mallopt only sets tunables.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}
