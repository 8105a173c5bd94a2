//! Time on the bus: CLOCK_MONOTONIC nanoseconds, shared by every process on the machine.

use crate::message;

/// Monotonic time now, in nanoseconds (CLOCK_MONOTONIC, the same clock in every process).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

message! {
    /// The first field of every message.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct Stamp (version = 1, layout = 0xe3df_b9bc_3da5_4286) {
        /// Per-publisher sequence number, +1 per message; a gap means messages were lost or dropped.
        pub seq: u64 => value,
        /// [ns, CLOCK_MONOTONIC] time of the measurement this message derives from (frame capture,
        /// GPS fix reception, state reception). End-to-end latency is `receive time - t_origin_ns`.
        pub t_origin_ns: u64 => value,
        /// [ns, CLOCK_MONOTONIC] time the message was published.
        pub t_publish_ns: u64 => value,
    }
}
