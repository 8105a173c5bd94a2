//! What the sender does between one acknowledgement and the next send, the same for every
//! payload size so that the size is the only thing that differs between the `max` cases.
//!
//! Two things around a send change the latency without being the transport (see the module
//! above for the figures): how long the receiver's CPU rested before the wake-up, and how much
//! memory the sender wrote just before the send (6 MB leave its publish call to run on cold
//! caches and TLB). A camera frame brings both; a 64 B message alone brings neither. So every
//! message writes the same number of bytes (its payload, then a scratch buffer for the rest)
//! and waits the same gap.

use std::time::{Duration, Instant};

/// The sender's work before each send.
#[derive(Debug, Clone, Copy)]
pub struct Conditions {
    /// Bytes written per message, payload included (`0`: the payload only).
    pub written: usize,
    /// From the acknowledgement to the send.
    pub gap: Duration,
}

/// Memory the sender writes after a payload smaller than [`Conditions::written`].
pub struct Scratch(Vec<u8>);

impl Scratch {
    pub fn new(bytes: usize) -> Self {
        // Written once here, so that its pages are mapped before anything is timed.
        Self(vec![1; bytes])
    }

    /// Called once message `index`'s payload of `payload` bytes is written: writes the rest of
    /// `c.written`, then waits until `not_before` (spinning: a sleeping sender would wake late
    /// and stretch the receiver's rest by a variable amount).
    pub fn finish(&mut self, c: Conditions, payload: usize, index: u64, not_before: Instant) {
        let rest = c.written.saturating_sub(payload).min(self.0.len());
        self.0[..rest].fill(index as u8);
        std::hint::black_box(&self.0);
        while Instant::now() < not_before {
            std::hint::spin_loop();
        }
    }
}
