//! Checking a peer's `time_boot_ms` against the link's own clock, so that one spoofed or
//! corrupted time stamp cannot lock the real telemetry out.
//!
//! Ordering samples by the peer's stamp alone lets a single LOCAL_POSITION_NED stamped 5 s
//! ahead become "the last one", after which the real stream is dropped as out of order until
//! its clock catches up. [`PeerClock`] instead estimates the offset between the peer's boot
//! clock and ours (the reception time): the median of the last accepted `(now_ms - boot_ms)`
//! pairs, which one outlier cannot move. Against that estimate:
//! - a stamp further ahead than the tolerance is refused and does not become the last stamp;
//! - a stamp after the last one is accepted (a late but ordered packet too);
//! - a stamp a little behind the last one is a reordered datagram and dropped;
//! - refused stamps (far ahead, or far behind: a reboot restarting from 0) that agree with each
//!   other while the followed stream has gone quiet are another clock: after
//!   [`RESYNC_SAMPLES`] of them in a row the estimate re-synchronises on it. Any accepted sample
//!   in between starts the count over, so a spoofer cannot pull the estimate away from a live
//!   stream, while a rebooted flight controller (its old stream ends) is followed within a
//!   couple of samples, and so is the real stream when the very first sample was a spoof.

use mavlink_conventions::fields::boot_ms_after;

/// Accepted offsets the estimate is the median of.
const WINDOW: usize = 7;
/// Consistent refused samples in a row, with no accepted one between, that re-synchronise.
pub const RESYNC_SAMPLES: u32 = 3;

/// What to do with one time-stamped sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// In order: use it.
    Accept,
    /// The peer's clock restarted or jumped (consistently): use it; the estimate now follows
    /// the new clock.
    Resync,
    /// Older than the last sample by less than the tolerance: a reordered datagram.
    Reordered,
    /// Further ahead of the stream than the tolerance allows: refused.
    AheadOfStream,
    /// Further behind the last sample than the tolerance: refused unless it repeats.
    Behind,
}

/// A run of refused samples that agree with each other: perhaps the real clock.
#[derive(Debug, Clone, Copy)]
struct Rival {
    offset_ms: i64,
    last_boot_ms: u32,
    count: u32,
}

/// The offset between a peer's boot clock and ours, and the last accepted stamp.
#[derive(Debug, Clone)]
pub struct PeerClock {
    tolerance_ms: i64,
    offsets_ms: [i64; WINDOW],
    n_offsets: usize,
    next: usize,
    last_boot_ms: Option<u32>,
    rival: Option<Rival>,
}

impl PeerClock {
    /// `tolerance_s`: how far a stamp may run ahead of the estimate (and how far back a
    /// reordered datagram may be).
    pub fn new(tolerance_s: f64) -> Self {
        Self {
            tolerance_ms: (tolerance_s * 1e3) as i64,
            offsets_ms: [0; WINDOW],
            n_offsets: 0,
            next: 0,
            last_boot_ms: None,
            rival: None,
        }
    }

    /// The last accepted stamp.
    pub fn last_boot_ms(&self) -> Option<u32> {
        self.last_boot_ms
    }

    /// [ms] the estimated `now_ms - boot_ms` of the stream followed.
    pub fn offset_ms(&self) -> Option<i64> {
        if self.n_offsets == 0 {
            return None;
        }
        let mut v = self.offsets_ms;
        let v = &mut v[..self.n_offsets];
        v.sort_unstable();
        Some(v[v.len() / 2])
    }

    /// Judges a sample stamped `boot_ms` by the peer and received at `now_ns` (ours).
    pub fn check(&mut self, now_ns: u64, boot_ms: u32) -> Verdict {
        let offset_ms = (now_ns / 1_000_000) as i64 - boot_ms as i64;
        let (Some(last), Some(estimate)) = (self.last_boot_ms, self.offset_ms()) else {
            self.accept(offset_ms, boot_ms);
            return Verdict::Accept;
        };
        let verdict = if offset_ms < estimate - self.tolerance_ms {
            Verdict::AheadOfStream
        } else if boot_ms_after(boot_ms, last) {
            Verdict::Accept
        } else if (last.wrapping_sub(boot_ms) as i64) <= self.tolerance_ms {
            Verdict::Reordered
        } else {
            Verdict::Behind
        };
        match verdict {
            Verdict::Accept => self.accept(offset_ms, boot_ms),
            Verdict::AheadOfStream | Verdict::Behind if self.rival_agrees(offset_ms, boot_ms) => {
                (self.n_offsets, self.next) = (0, 0);
                self.accept(offset_ms, boot_ms);
                return Verdict::Resync;
            }
            _ => {}
        }
        verdict
    }

    fn accept(&mut self, offset_ms: i64, boot_ms: u32) {
        self.offsets_ms[self.next] = offset_ms;
        self.next = (self.next + 1) % WINDOW;
        self.n_offsets = (self.n_offsets + 1).min(WINDOW);
        self.last_boot_ms = Some(boot_ms);
        self.rival = None;
    }

    /// Counts a refused sample into the rival run; whether the run is now long enough.
    fn rival_agrees(&mut self, offset_ms: i64, boot_ms: u32) -> bool {
        let r = match self.rival {
            Some(r)
                if (offset_ms - r.offset_ms).abs() <= self.tolerance_ms
                    && boot_ms_after(boot_ms, r.last_boot_ms) =>
            {
                Rival {
                    offset_ms,
                    last_boot_ms: boot_ms,
                    count: r.count + 1,
                }
            }
            _ => Rival {
                offset_ms,
                last_boot_ms: boot_ms,
                count: 1,
            },
        };
        self.rival = Some(r);
        r.count >= RESYNC_SAMPLES
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// A sample stamped `boot_ms` by the peer, received at our `t_ms`.
    fn feed(c: &mut PeerClock, t_ms: u64, boot_ms: u32) -> Verdict {
        c.check(t_ms * MS, boot_ms)
    }

    #[test]
    fn a_spoof_far_ahead_is_refused_and_the_real_stream_goes_on() {
        let mut c = PeerClock::new(0.5);
        // Real stream: boot time 60 s ahead of ours, 20 ms latency jitter.
        for i in 0..20u64 {
            assert_eq!(
                feed(
                    &mut c,
                    1000 + i * 33,
                    (61_000 + i * 33 - (i % 3) * 7) as u32
                ),
                Verdict::Accept
            );
        }
        let t = 1000 + 20 * 33;
        assert_eq!(
            feed(&mut c, t, (61_000 + 20 * 33 + 5000) as u32),
            Verdict::AheadOfStream
        );
        assert_eq!(c.last_boot_ms(), Some(61_000 + 19 * 33 - 7));
        for i in 20..40u64 {
            let v = feed(&mut c, 1000 + i * 33 + 5, (61_000 + i * 33) as u32);
            assert_eq!(v, Verdict::Accept, "sample {i}");
        }
    }

    #[test]
    fn small_reorderings_are_dropped_and_late_packets_in_order_kept() {
        let mut c = PeerClock::new(0.5);
        assert_eq!(feed(&mut c, 0, 50_000), Verdict::Accept);
        assert_eq!(feed(&mut c, 10, 49_990), Verdict::Reordered);
        assert_eq!(feed(&mut c, 20, 50_000), Verdict::Reordered, "a duplicate");
        // Delivered 2 s late but after the last: in order.
        assert_eq!(feed(&mut c, 2030, 50_030), Verdict::Accept);
    }

    #[test]
    fn a_reboot_is_followed_within_a_couple_of_samples() {
        let mut c = PeerClock::new(0.5);
        for i in 0..30u64 {
            assert_eq!(
                feed(&mut c, i * 33, (90_000 + i * 33) as u32),
                Verdict::Accept
            );
        }
        // Silent 3 s (rebooting), then the clock restarts from 0.
        let v: Vec<Verdict> = (0..4u64)
            .map(|i| feed(&mut c, 4000 + i * 33, (i * 33) as u32))
            .collect();
        assert_eq!(
            v,
            [
                Verdict::Behind,
                Verdict::Behind,
                Verdict::Resync,
                Verdict::Accept
            ]
        );
        assert_eq!(c.last_boot_ms(), Some(99));
    }

    #[test]
    fn a_spoof_as_the_very_first_sample_is_left_behind() {
        let mut c = PeerClock::new(0.5);
        assert_eq!(
            feed(&mut c, 0, 65_000),
            Verdict::Accept,
            "nothing to judge by"
        );
        let v: Vec<Verdict> = (1..5u64)
            .map(|i| feed(&mut c, i * 33, (60_000 + i * 33) as u32))
            .collect();
        assert_eq!(&v[2..], [Verdict::Resync, Verdict::Accept]);
    }

    #[test]
    fn spoofs_between_live_samples_never_resynchronise() {
        let mut c = PeerClock::new(0.5);
        for i in 0..100u64 {
            assert_eq!(
                feed(&mut c, i * 33, (60_000 + i * 33) as u32),
                Verdict::Accept
            );
            // A consistent spoofed stream 5 s ahead, interleaved with the real one.
            let spoof = feed(&mut c, i * 33 + 1, (65_000 + i * 33) as u32);
            assert_eq!(spoof, Verdict::AheadOfStream, "sample {i}");
        }
    }

    #[test]
    fn the_32_bit_wrap_is_in_order() {
        let mut c = PeerClock::new(0.5);
        let start = u32::MAX - 100;
        for i in 0..10u32 {
            let v = feed(&mut c, 5000 + i as u64 * 33, start.wrapping_add(i * 33));
            assert_eq!(v, Verdict::Accept, "sample {i}");
        }
    }
}
