//! Why the link is not doing something, said once per wait: when it starts (after a grace
//! period, so an ordinary start-up stays quiet) and when it ends, with how long it lasted.
//!
//! A link that sends nothing must say why: against a flight controller with HEARTBEAT and
//! LOCAL_POSITION_NED but no ATTITUDE the link once stayed silent forever, its counters never
//! logged. [`crate::session::Session::tick`] states each [`Wait`] every tick; [`Waits`] logs the
//! transitions only, and keeps the current ones as a short text for the `stats` topic.

use tracing::{info, warn};

/// One reason to wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// No HEARTBEAT from the flight controller: nothing is streamed.
    FcHeartbeat,
    /// The flight controller is heard but has sent no position: no setpoint (nothing to hold).
    VehiclePosition,
    /// Positions but no attitude: states are published with the attitude marked unknown.
    Attitude,
    /// The mode request waits for the setpoint stream to be established.
    SetpointStream,
    /// The mode request waits for the pilot to arm (PX4).
    Arming,
}

const N_WAITS: usize = 5;

impl Wait {
    fn index(self) -> usize {
        self as usize
    }

    /// Short name for the end-of-wait line.
    fn name(self) -> &'static str {
        match self {
            Self::FcHeartbeat => "flight controller HEARTBEAT",
            Self::VehiclePosition => "vehicle position",
            Self::Attitude => "vehicle attitude",
            Self::SetpointStream => "setpoint stream before the mode request",
            Self::Arming => "arming before the mode request",
        }
    }

    /// [ns] how long the reason must hold before it is reported: a flight controller is heard,
    /// and sends its first position and attitude, within this of an ordinary start.
    fn grace_ns(self) -> u64 {
        match self {
            Self::FcHeartbeat | Self::VehiclePosition | Self::Attitude => 2_000_000_000,
            Self::SetpointStream | Self::Arming => 0,
        }
    }

    /// A fault (warning) rather than a step of the normal sequence (info).
    fn is_fault(self) -> bool {
        matches!(
            self,
            Self::FcHeartbeat | Self::VehiclePosition | Self::Attitude
        )
    }
}

/// A reason that holds now.
#[derive(Debug, Clone)]
struct Active {
    since_ns: u64,
    /// The text, once reported (after the grace period).
    text: Option<String>,
}

/// A transition [`Waits::update`] logged.
#[derive(Debug, Clone, PartialEq)]
pub enum WaitChange {
    Started(String),
    Ended { after_s: f64 },
}

/// The current waits, one entry per [`Wait`].
#[derive(Debug, Clone, Default)]
pub struct Waits {
    active: [Option<Active>; N_WAITS],
}

impl Waits {
    pub fn new() -> Self {
        Self::default()
    }

    /// States whether `wait` holds at `now_ns`; `text` says why, and is asked for only when
    /// the wait is reported. Returns (and logs) the transition, if any.
    pub fn update(
        &mut self,
        now_ns: u64,
        wait: Wait,
        holds: bool,
        text: impl FnOnce() -> String,
    ) -> Option<WaitChange> {
        let slot = &mut self.active[wait.index()];
        match (slot.as_mut(), holds) {
            (None, true) => {
                *slot = Some(Active {
                    since_ns: now_ns,
                    text: None,
                });
                self.report(now_ns, wait, text)
            }
            (Some(_), true) => self.report(now_ns, wait, text),
            (Some(a), false) => {
                let reported = a.text.is_some();
                let after_s = now_ns.saturating_sub(a.since_ns) as f64 / 1e9;
                *slot = None;
                reported.then(|| {
                    info!("{} no longer awaited, after {after_s:.1} s", wait.name());
                    WaitChange::Ended { after_s }
                })
            }
            (None, false) => None,
        }
    }

    fn report(
        &mut self,
        now_ns: u64,
        wait: Wait,
        text: impl FnOnce() -> String,
    ) -> Option<WaitChange> {
        let a = self.active[wait.index()].as_mut()?;
        if a.text.is_some() || now_ns.saturating_sub(a.since_ns) < wait.grace_ns() {
            return None;
        }
        let t = text();
        if wait.is_fault() {
            warn!("{t}");
        } else {
            info!("{t}");
        }
        a.text = Some(t.clone());
        Some(WaitChange::Started(t))
    }

    /// The reported waits, `; `-separated; `None` when the link waits for nothing.
    pub fn summary(&self) -> Option<String> {
        let texts: Vec<&str> = self
            .active
            .iter()
            .filter_map(|a| a.as_ref()?.text.as_deref())
            .collect();
        (!texts.is_empty()).then(|| texts.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_wait_is_reported_once_while_it_lasts_and_again_when_it_returns() {
        let mut w = Waits::new();
        let mut changes = Vec::new();
        let mut texts_asked = 0;
        for (t_ms, holds) in [(0, true), (4000, false), (6000, true), (9000, false)] {
            // Ticks every 10 ms until the next phase.
            for k in 0..300u64 {
                let now = t_ms * 1_000_000 + k * 10_000_000;
                let c = w.update(now, Wait::Attitude, holds, || {
                    texts_asked += 1;
                    "waiting for ATTITUDE".into()
                });
                changes.extend(c.map(|c| (now / 1_000_000, c)));
            }
        }
        assert_eq!(texts_asked, 2);
        assert_eq!(
            changes,
            [
                (2000, WaitChange::Started("waiting for ATTITUDE".into())),
                (4000, WaitChange::Ended { after_s: 4.0 }),
                (8000, WaitChange::Started("waiting for ATTITUDE".into())),
                (9000, WaitChange::Ended { after_s: 3.0 }),
            ]
        );
    }

    #[test]
    fn a_wait_shorter_than_its_grace_is_never_said_and_the_summary_lists_the_rest() {
        let mut w = Waits::new();
        assert_eq!(w.update(0, Wait::FcHeartbeat, true, || "hb".into()), None);
        assert_eq!(w.update(S, Wait::FcHeartbeat, false, || "hb".into()), None);
        assert_eq!(w.summary(), None);
        let started = w.update(S, Wait::SetpointStream, true, || "stream".into());
        assert_eq!(started, Some(WaitChange::Started("stream".into())));
        w.update(S, Wait::Attitude, true, || "attitude".into());
        w.update(3 * S, Wait::Attitude, true, || "attitude".into());
        assert_eq!(w.summary().as_deref(), Some("attitude; stream"));
    }
}
