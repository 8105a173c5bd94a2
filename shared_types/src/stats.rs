//! Latency summaries and counters each process publishes about once a second (for
//! `cinepilot top`).

use crate::message;
use crate::validate::{count, Invalid, Message};
use crate::{message_common, Stamp};

/// Most series one summary carries (cycle time plus one end-to-end series per input).
pub const MAX_SERIES: usize = 8;

/// A fixed-size, NUL-padded ASCII name.
pub type Name = [u8; 24];

/// Writes `s` into a [`Name`], truncating at 23 bytes.
pub fn name(s: &str) -> Name {
    let mut out = [0u8; 24];
    for (o, b) in out.iter_mut().zip(s.bytes().take(23)) {
        *o = b;
    }
    out
}

/// Reads a [`Name`] back (up to the first NUL; non-UTF-8 becomes '?').
pub fn name_str(n: &Name) -> String {
    let end = n.iter().position(|&b| b == 0).unwrap_or(n.len());
    String::from_utf8_lossy(&n[..end]).into_owned()
}

message! {
    /// Percentiles of one latency series since the process started [us].
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct LatencySeries (version = 1, layout = 0x0c3a_2c09_7847_064d) {
        /// `cycle` for compute time, `e2e.<input>` for end-to-end latency from an input's origin.
        pub name: Name => text,
        pub count: u64 => value,
        /// Deadline misses of this series (input deadlines for inputs, cycle deadline for cycle).
        pub misses: u64 => value,
        /// Messages dropped as invalid (inputs only).
        pub invalid: u64 => value,
        pub p50_us: u64 => value,
        pub p90_us: u64 => value,
        pub p99_us: u64 => value,
        pub p999_us: u64 => value,
        pub max_us: u64 => value,
    }
}

/// Most counters one summary carries.
pub const MAX_COUNTERS: usize = 48;

message! {
    /// One of a stage's named counters (frames dropped, setpoints sent, scans refused), its value
    /// since the process started.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct StageCounter (version = 1, layout = 0x91dc_70c5_c06e_c2e6) {
        pub name: Name => text,
        pub value: u64 => value,
    }
}

message! {
    /// One process's summary.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct StageStats (version = 3, layout = 0x5bce_35f1_b954_2c82) {
        pub stamp: Stamp => stamp,
        pub process: Name => text,
        pub pid: u32 => value,
        pub n_series: u32 => count(series),
        /// [s] since the process started.
        pub uptime_s: f64 => value,
        pub series: [LatencySeries; MAX_SERIES] => list(n_series),
        /// What the stage is waiting for, if anything ("waiting for ATTITUDE: ..."), NUL-padded
        /// UTF-8, cut at [`STATUS_LEN`] bytes; empty when it is not waiting.
        pub status: [u8; STATUS_LEN] => text,
        pub n_counters: u32 => count(counters),
        pub _pad: u32 => pad,
        /// The stage's counters, in the order it registered them.
        pub counters: [StageCounter; MAX_COUNTERS] => list(n_counters),
    }
}

/// Room for a stage's status line [bytes].
pub const STATUS_LEN: usize = 160;

/// Writes `s` into a status field, cut at a character boundary.
pub fn status(s: &str) -> [u8; STATUS_LEN] {
    let mut out = [0u8; STATUS_LEN];
    let mut end = s.len().min(STATUS_LEN);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// Reads a status field back (up to the first NUL; invalid UTF-8 is replaced).
pub fn status_str(s: &[u8; STATUS_LEN]) -> String {
    let end = s.iter().position(|&b| b == 0).unwrap_or(s.len());
    String::from_utf8_lossy(&s[..end]).into_owned()
}

impl Message for StageStats {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        count("n_series", self.n_series, MAX_SERIES)?;
        count("n_counters", self.n_counters, MAX_COUNTERS)?;
        crate::validate::finite("uptime_s", self.uptime_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_summary_claiming_more_counters_than_it_holds_is_refused() {
        let mut st = <StageStats as Message>::zeroed();
        st.n_counters = MAX_COUNTERS as u32;
        assert!(st.validate().is_ok());
        st.n_counters += 1;
        let e = st.validate().unwrap_err();
        assert_eq!(e.field, "n_counters");
    }
}
