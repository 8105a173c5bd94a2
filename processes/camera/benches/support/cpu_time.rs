//! The calling thread's CPU time, for the benchmarks that report it beside the wall time (a
//! thread descheduled on a loaded machine spends wall time but no CPU time). Shared by the camera's
//! render benchmark and the detector's benchmark, each including it with `#[path]`.

/// [ms] CPU time of the calling thread.
pub fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}
