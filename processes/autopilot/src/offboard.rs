//! Getting and keeping the flight controller in OFFBOARD (PX4) or GUIDED (ArduPilot).
//!
//! PX4 refuses OFFBOARD unless setpoints are already streaming, and leaves it (failsafe) when
//! they stop. So the link streams first, asks for the mode only after
//! `offboard_request_delay_s` of unbroken streaming, retries refused or unanswered requests with
//! a doubling backoff, watches HEARTBEAT.custom_mode to learn the mode actually flown, and when
//! the vehicle leaves the mode starts counting the stream again before asking anew — the same
//! sequence a restarted link goes through.
//!
//! Arming is the pilot's (or the simulator scenario's) decision: the link asks for the mode
//! only while the vehicle is armed (PX4; ArduPilot takes GUIDED before arming). The optional
//! [`TakeoffSequence`] arms and takes off by command for simulator scenarios.

use mavlink::dialects::ardupilotmega::MavResult;
use mavlink_conventions::modes::{
    ardupilot_set_mode_params, Px4Mode, ARDUPILOT_COPTER_GUIDED, PX4_MAIN_OFFBOARD,
};

use crate::params::AutopilotKind;

/// Whether a HEARTBEAT `custom_mode` is the mode the link flies in: PX4 main mode OFFBOARD
/// (any sub mode), ArduPilot Copter GUIDED.
pub fn is_offboard(kind: AutopilotKind, custom_mode: u32) -> bool {
    match kind {
        AutopilotKind::Px4 => Px4Mode::from_custom_mode(custom_mode).main == PX4_MAIN_OFFBOARD,
        AutopilotKind::Ardupilot => custom_mode == ARDUPILOT_COPTER_GUIDED,
    }
}

/// (param1, param2, param3) of MAV_CMD_DO_SET_MODE for the link's mode.
pub fn offboard_mode_params(kind: AutopilotKind) -> [f32; 3] {
    match kind {
        AutopilotKind::Px4 => Px4Mode::OFFBOARD.set_mode_params(),
        AutopilotKind::Ardupilot => ardupilot_set_mode_params(ARDUPILOT_COPTER_GUIDED),
    }
}

/// A setpoint gap longer than this breaks the stream (PX4's COM_OF_LOSS_T is 1 s).
const STREAM_GAP_NS: u64 = 500_000_000;
/// A mode request without an ACK for this long has failed.
const ACK_TIMEOUT_NS: u64 = 1_000_000_000;
/// An accepted request whose mode does not show in HEARTBEAT for this long has failed.
const MODE_CONFIRM_NS: u64 = 2_500_000_000;
/// The backoff doubles at most this many times.
const MAX_BACKOFF_DOUBLINGS: u32 = 3;

/// Where the mode machine stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModePhase {
    /// Streaming (or waiting for the stream to be long enough, or for arming).
    Streaming,
    /// DO_SET_MODE sent at `sent_ns`, no ACK yet.
    AwaitingAck { sent_ns: u64 },
    /// Accepted at `since_ns`; waiting for HEARTBEAT to show the mode.
    AwaitingMode { since_ns: u64 },
    /// Refused or unanswered: the next request waits until `until_ns`.
    Backoff { until_ns: u64 },
    /// The vehicle flies in the link's mode.
    Active,
    /// The vehicle left the mode and `reengage_offboard` is off: the link no longer asks.
    Released,
}

/// What the mode machine reports to the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModeEvent {
    /// HEARTBEAT shows the link's mode.
    Entered,
    /// HEARTBEAT shows the vehicle left it (failsafe or pilot).
    Lost,
    /// A request was refused (`result`) or went unanswered (`None`).
    RequestFailed { result: Option<MavResult> },
}

/// A DO_SET_MODE request to send now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModeRequest {
    /// Retransmission count (COMMAND_LONG `confirmation`).
    pub attempt: u8,
}

/// The OFFBOARD/GUIDED state machine, on an explicit clock (ns).
pub struct OffboardControl {
    kind: AutopilotKind,
    delay_ns: u64,
    retry_ns: u64,
    reengage: bool,
    stream_since: Option<u64>,
    last_setpoint_ns: Option<u64>,
    phase: ModePhase,
    failures: u32,
    attempt: u8,
}

impl OffboardControl {
    pub fn new(kind: AutopilotKind, request_delay_s: f64, retry_s: f64, reengage: bool) -> Self {
        Self {
            kind,
            delay_ns: (request_delay_s * 1e9) as u64,
            retry_ns: (retry_s * 1e9) as u64,
            reengage,
            stream_since: None,
            last_setpoint_ns: None,
            phase: ModePhase::Streaming,
            failures: 0,
            attempt: 0,
        }
    }

    pub fn phase(&self) -> ModePhase {
        self.phase
    }

    /// [ns] since when the setpoint stream has been unbroken, if it runs.
    pub fn stream_since(&self) -> Option<u64> {
        self.stream_since
    }

    /// Records that a setpoint went out at `now_ns`.
    pub fn setpoint_sent(&mut self, now_ns: u64) {
        let broken = self
            .last_setpoint_ns
            .is_none_or(|last| now_ns.saturating_sub(last) > STREAM_GAP_NS);
        if broken {
            self.stream_since = Some(now_ns);
        }
        self.last_setpoint_ns = Some(now_ns);
    }

    /// The flight controller's HEARTBEAT `custom_mode`.
    pub fn heartbeat(&mut self, now_ns: u64, custom_mode: u32) -> Option<ModeEvent> {
        let in_mode = is_offboard(self.kind, custom_mode);
        match (self.phase, in_mode) {
            (ModePhase::Active, true) | (ModePhase::Released, false) => None,
            (ModePhase::Active, false) => {
                self.phase = if self.reengage {
                    // Count the stream from now: the next request waits a full delay.
                    self.stream_since = Some(now_ns);
                    ModePhase::Streaming
                } else {
                    ModePhase::Released
                };
                Some(ModeEvent::Lost)
            }
            (_, true) => {
                self.phase = ModePhase::Active;
                self.failures = 0;
                self.attempt = 0;
                Some(ModeEvent::Entered)
            }
            (_, false) => None,
        }
    }

    /// The flight controller's heartbeat timed out: whatever it flies, the link starts over.
    pub fn vehicle_lost(&mut self) {
        if self.phase != ModePhase::Released {
            self.phase = ModePhase::Streaming;
        }
        // Whatever was sent since is not known to have arrived: count the stream afresh.
        self.stream_since = None;
        self.last_setpoint_ns = None;
        self.failures = 0;
        self.attempt = 0;
    }

    /// A COMMAND_ACK for MAV_CMD_DO_SET_MODE.
    pub fn ack(&mut self, now_ns: u64, result: MavResult) -> Option<ModeEvent> {
        let ModePhase::AwaitingAck { .. } = self.phase else {
            return None;
        };
        match result {
            MavResult::MAV_RESULT_ACCEPTED => {
                self.phase = ModePhase::AwaitingMode { since_ns: now_ns };
                None
            }
            MavResult::MAV_RESULT_IN_PROGRESS => None,
            other => Some(self.fail(now_ns, Some(other))),
        }
    }

    /// Whether to send DO_SET_MODE now. `ready`: the vehicle may be put in the mode (armed for
    /// PX4, and airborne if the link took off itself).
    pub fn poll(&mut self, now_ns: u64, ready: bool) -> (Option<ModeRequest>, Option<ModeEvent>) {
        match self.phase {
            ModePhase::AwaitingAck { sent_ns }
                if now_ns.saturating_sub(sent_ns) > ACK_TIMEOUT_NS =>
            {
                return (None, Some(self.fail(now_ns, None)));
            }
            ModePhase::AwaitingMode { since_ns }
                if now_ns.saturating_sub(since_ns) > MODE_CONFIRM_NS =>
            {
                return (None, Some(self.fail(now_ns, None)));
            }
            ModePhase::Backoff { until_ns } if now_ns >= until_ns => {
                self.phase = ModePhase::Streaming;
            }
            _ => {}
        }
        let streaming_long_enough = self
            .stream_since
            .is_some_and(|since| now_ns.saturating_sub(since) > self.delay_ns)
            && self
                .last_setpoint_ns
                .is_some_and(|last| now_ns.saturating_sub(last) <= STREAM_GAP_NS);
        if self.phase == ModePhase::Streaming && streaming_long_enough && ready {
            self.phase = ModePhase::AwaitingAck { sent_ns: now_ns };
            let req = ModeRequest {
                attempt: self.attempt,
            };
            self.attempt = self.attempt.saturating_add(1);
            return (Some(req), None);
        }
        (None, None)
    }

    fn fail(&mut self, now_ns: u64, result: Option<MavResult>) -> ModeEvent {
        let wait = self.retry_ns << self.failures.min(MAX_BACKOFF_DOUBLINGS);
        self.failures += 1;
        self.phase = ModePhase::Backoff {
            until_ns: now_ns + wait,
        };
        ModeEvent::RequestFailed { result }
    }
}

/// A command the take-off sequence wants sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TakeoffStep {
    /// MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1.
    Arm,
    /// MAV_CMD_NAV_TAKEOFF; `altitude_m` in param7: NaN for PX4 (its MIS_TAKEOFF_ALT is used,
    /// param7 would be AMSL), metres above home for ArduPilot.
    Takeoff { altitude_m: f32 },
}

/// Simulator scenarios: arm, take off, then hand over to offboard.
pub struct TakeoffSequence {
    kind: AutopilotKind,
    altitude_m: f64,
    next_try_ns: u64,
    done: bool,
    /// When the take-off command went out, and whether PX4 has reported AUTO.TAKEOFF since:
    /// the mode comes with the 1 Hz HEARTBEAT, so the vehicle is off the ground before the
    /// link learns it is taking off, and handing over then would hold it at 20 cm.
    takeoff_sent_ns: Option<u64>,
    seen_taking_off: bool,
}

/// Commands of the sequence are repeated no faster than this until they take effect.
const TAKEOFF_RETRY_NS: u64 = 2_000_000_000;
/// [ns] after the take-off command, an airborne vehicle that never reported AUTO.TAKEOFF is
/// handed over anyway (a flight controller that skips the mode).
const TAKEOFF_MODE_WAIT_NS: u64 = 3_000_000_000;

impl TakeoffSequence {
    pub fn new(kind: AutopilotKind, altitude_m: f64) -> Self {
        Self {
            kind,
            altitude_m,
            next_try_ns: 0,
            done: false,
            takeoff_sent_ns: None,
            seen_taking_off: false,
        }
    }

    /// Airborne and out of the take-off mode: offboard may take over.
    pub fn done(&self) -> bool {
        self.done
    }

    /// The next command, from the vehicle's reported state. ArduPilot takes off only in GUIDED,
    /// so there the sequence waits for the mode (`in_offboard`).
    pub fn poll(
        &mut self,
        now_ns: u64,
        armed: bool,
        landed: bool,
        custom_mode: u32,
        in_offboard: bool,
    ) -> Option<TakeoffStep> {
        if self.done {
            return None;
        }
        let taking_off = self.kind == AutopilotKind::Px4
            && Px4Mode::from_custom_mode(custom_mode) == Px4Mode::AUTO_TAKEOFF;
        self.seen_taking_off |= taking_off;
        // After our own take-off command, PX4's take-off has ended only once it was seen:
        // AUTO.TAKEOFF, then another mode (Hold at the take-off altitude).
        let climbed = match (self.kind, self.takeoff_sent_ns) {
            (AutopilotKind::Px4, Some(sent)) => {
                self.seen_taking_off || now_ns.saturating_sub(sent) > TAKEOFF_MODE_WAIT_NS
            }
            _ => true,
        };
        if armed && !landed && !taking_off && climbed {
            self.done = true;
            return None;
        }
        if now_ns < self.next_try_ns
            || taking_off
            || (self.kind == AutopilotKind::Ardupilot && !in_offboard)
        {
            return None;
        }
        self.next_try_ns = now_ns + TAKEOFF_RETRY_NS;
        if !armed {
            Some(TakeoffStep::Arm)
        } else if landed {
            let altitude_m = match self.kind {
                AutopilotKind::Px4 => f32::NAN,
                AutopilotKind::Ardupilot => self.altitude_m as f32,
            };
            self.takeoff_sent_ns = Some(now_ns);
            Some(TakeoffStep::Takeoff { altitude_m })
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const PX4_OFFBOARD: u32 = 6 << 16;
    const PX4_POSCTL: u32 = 3 << 16;
    const PX4_LOITER: u32 = (4 << 16) | (3 << 24);

    fn px4() -> OffboardControl {
        OffboardControl::new(AutopilotKind::Px4, 1.5, 0.5, true)
    }

    /// Streams setpoints every 33 ms over [from, to) ms and polls after each; returns the
    /// times of the requests made.
    fn stream(c: &mut OffboardControl, from_ms: u64, to_ms: u64, ready: bool) -> Vec<u64> {
        let mut reqs = Vec::new();
        let mut t = from_ms;
        while t < to_ms {
            c.setpoint_sent(t * MS);
            if c.poll(t * MS, ready).0.is_some() {
                reqs.push(t);
            }
            t += 33;
        }
        reqs
    }

    /// Streams from `from_ms` until the first request; its time.
    fn until_request(c: &mut OffboardControl, from_ms: u64) -> u64 {
        let mut t = from_ms;
        loop {
            c.setpoint_sent(t * MS);
            if c.poll(t * MS, true).0.is_some() {
                return t;
            }
            t += 33;
            assert!(t < from_ms + 60_000, "no request");
        }
    }

    #[test]
    fn custom_modes_name_offboard_and_guided() {
        assert!(is_offboard(AutopilotKind::Px4, PX4_OFFBOARD));
        assert!(!is_offboard(AutopilotKind::Px4, PX4_LOITER));
        assert!(is_offboard(AutopilotKind::Ardupilot, 4));
        assert!(!is_offboard(AutopilotKind::Ardupilot, 5));
        assert_eq!(offboard_mode_params(AutopilotKind::Px4), [1.0, 6.0, 0.0]);
        assert_eq!(
            offboard_mode_params(AutopilotKind::Ardupilot),
            [1.0, 4.0, 0.0]
        );
        assert_eq!(
            Px4Mode::from_custom_mode(PX4_LOITER),
            Px4Mode { main: 4, sub: 3 }
        );
    }

    #[test]
    fn offboard_is_requested_only_after_the_stream_ran_for_the_delay() {
        let mut c = px4();
        let reqs = stream(&mut c, 1000, 3000, true);
        assert_eq!(reqs.len(), 1);
        let first = reqs[0];
        assert!(
            first - 1000 > 1500,
            "requested {} ms after the first setpoint",
            first - 1000
        );
        assert!(first - 1000 < 1600);
        assert!(matches!(c.phase(), ModePhase::AwaitingAck { .. }));
    }

    #[test]
    fn offboard_is_not_requested_while_disarmed() {
        let mut c = px4();
        assert!(stream(&mut c, 0, 5000, false).is_empty());
        // Arming with an established stream: requested at once.
        assert_eq!(stream(&mut c, 5000, 5040, true), vec![5000]);
    }

    #[test]
    fn a_broken_stream_restarts_the_delay() {
        let mut c = px4();
        stream(&mut c, 0, 1000, true);
        // 0.6 s gap, then streaming again: the delay counts from the restart.
        let reqs = stream(&mut c, 1600, 4000, true);
        assert!(reqs[0] > 1600 + 1500, "{reqs:?}");
    }

    #[test]
    fn accepted_request_becomes_active_when_heartbeat_shows_offboard() {
        let mut c = px4();
        let t = stream(&mut c, 0, 1600, true)[0];
        assert_eq!(c.ack((t + 20) * MS, MavResult::MAV_RESULT_ACCEPTED), None);
        assert!(matches!(c.phase(), ModePhase::AwaitingMode { .. }));
        assert_eq!(
            c.heartbeat((t + 500) * MS, PX4_OFFBOARD),
            Some(ModeEvent::Entered)
        );
        assert_eq!(c.phase(), ModePhase::Active);
        assert!(
            stream(&mut c, 1600, 5000, true).is_empty(),
            "no requests while active"
        );
    }

    #[test]
    fn rejected_requests_are_retried_with_a_doubling_backoff() {
        let mut c = px4();
        let mut t = until_request(&mut c, 0);
        let mut gaps = Vec::new();
        for _ in 0..5 {
            let ev = c.ack(t * MS, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
            assert_eq!(
                ev,
                Some(ModeEvent::RequestFailed {
                    result: Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
                })
            );
            let next = until_request(&mut c, t + 1);
            gaps.push(next - t);
            t = next;
        }
        // 0.5, 1, 2, 4, 4 s (within one 33 ms setpoint period).
        for (gap, want) in gaps.iter().zip([500, 1000, 2000, 4000, 4000]) {
            assert!(*gap >= want && *gap < want + 40, "{gaps:?}");
        }
    }

    #[test]
    fn unanswered_request_times_out_and_is_retried() {
        let mut c = px4();
        let t = stream(&mut c, 0, 1600, true)[0];
        let reqs = stream(&mut c, 1600, 4000, true);
        // Timeout after 1 s, then a 0.5 s backoff.
        assert!(reqs[0] >= t + 1500 && reqs[0] < t + 1600, "{t} {reqs:?}");
    }

    #[test]
    fn leaving_offboard_is_detected_and_offboard_requested_again_after_streaming() {
        let mut c = px4();
        let t = stream(&mut c, 0, 1600, true)[0];
        c.ack(t * MS, MavResult::MAV_RESULT_ACCEPTED);
        c.heartbeat((t + 100) * MS, PX4_OFFBOARD);
        stream(&mut c, 1600, 3000, true);
        assert_eq!(c.heartbeat(3000 * MS, PX4_LOITER), Some(ModeEvent::Lost));
        assert_eq!(c.heartbeat(3100 * MS, PX4_LOITER), None, "reported once");
        let reqs = stream(&mut c, 3000, 6000, true);
        assert!(reqs[0] > 3000 + 1500 && reqs[0] < 3000 + 1600, "{reqs:?}");
    }

    #[test]
    fn leaving_offboard_is_final_when_reengaging_is_off() {
        let mut c = OffboardControl::new(AutopilotKind::Px4, 1.5, 0.5, false);
        c.heartbeat(0, PX4_OFFBOARD);
        assert_eq!(c.heartbeat(MS, PX4_POSCTL), Some(ModeEvent::Lost));
        assert!(stream(&mut c, 0, 6000, true).is_empty());
        assert_eq!(c.phase(), ModePhase::Released);
    }

    #[test]
    fn takeoff_sequence_arms_then_takes_off_then_hands_over() {
        let mut s = TakeoffSequence::new(AutopilotKind::Px4, 5.0);
        assert_eq!(
            s.poll(0, false, true, PX4_POSCTL, false),
            Some(TakeoffStep::Arm)
        );
        assert_eq!(
            s.poll(MS, false, true, PX4_POSCTL, false),
            None,
            "rate limited"
        );
        let step = s.poll(2_100 * MS, true, true, PX4_POSCTL, false).unwrap();
        assert!(matches!(step, TakeoffStep::Takeoff { altitude_m } if altitude_m.is_nan()));
        // Off the ground before the HEARTBEAT says AUTO.TAKEOFF: not handed over at 20 cm.
        assert_eq!(s.poll(2_300 * MS, true, false, PX4_POSCTL, false), None);
        assert!(!s.done(), "the take-off mode not seen yet");
        let takeoff_mode = (4 << 16) | (2 << 24);
        assert_eq!(s.poll(5_000 * MS, true, false, takeoff_mode, false), None);
        assert!(!s.done(), "still climbing");
        assert_eq!(s.poll(6_000 * MS, true, false, PX4_LOITER, false), None);
        assert!(s.done());
    }

    #[test]
    fn an_airborne_vehicle_that_never_reports_the_take_off_mode_is_handed_over_after_a_wait() {
        let mut s = TakeoffSequence::new(AutopilotKind::Px4, 5.0);
        s.poll(0, false, true, PX4_POSCTL, false);
        s.poll(2_100 * MS, true, true, PX4_POSCTL, false);
        s.poll(2_500 * MS, true, false, PX4_POSCTL, false);
        assert!(!s.done());
        s.poll(5_200 * MS, true, false, PX4_POSCTL, false);
        assert!(s.done());
        // A link that starts with the vehicle already flying hands over at once.
        let mut restarted = TakeoffSequence::new(AutopilotKind::Px4, 5.0);
        restarted.poll(0, true, false, PX4_OFFBOARD, true);
        assert!(restarted.done());
    }

    #[test]
    fn ardupilot_takeoff_waits_for_guided_and_gives_the_altitude() {
        let mut s = TakeoffSequence::new(AutopilotKind::Ardupilot, 7.0);
        assert_eq!(s.poll(0, false, true, 5, false), None);
        assert_eq!(s.poll(0, false, true, 4, true), Some(TakeoffStep::Arm));
        assert_eq!(
            s.poll(3_000 * MS, true, true, 4, true),
            Some(TakeoffStep::Takeoff { altitude_m: 7.0 })
        );
    }
}
