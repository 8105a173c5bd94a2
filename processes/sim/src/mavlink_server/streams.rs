//! The stream table: which messages the simulated PX4 sends unasked, at which default rate, and
//! how each is built; and the schedule that sends them (SET_MESSAGE_INTERVAL changes a rate,
//! REQUEST_MESSAGE makes one due now).
//!
//! The rows are the streams PX4 sends an onboard link. Due rows go out in message-id order, so
//! HEARTBEAT (id 0) leads.

use mavlink::dialects::common::*;
use mavlink::MessageData;
use tracing::debug;

use super::telemetry::{self as t, FromComponent, StreamSource};

/// One periodic message of the autopilot.
pub struct StreamRow {
    /// The message's name, for logs.
    pub name: &'static str,
    pub id: u32,
    /// Default rate [Hz], also what SET_MESSAGE_INTERVAL with interval 0 restores.
    pub rate_hz: f64,
    pub build: fn(&StreamSource) -> FromComponent,
}

/// A row for message `M`, its name and id taken from the dialect.
const fn row<M: MessageData>(rate_hz: f64, build: fn(&StreamSource) -> FromComponent) -> StreamRow {
    StreamRow {
        name: M::NAME,
        id: M::ID,
        rate_hz,
        build,
    }
}

/// The streams and their default rates.
pub const STREAMS: &[StreamRow] = &[
    row::<HEARTBEAT_DATA>(1.0, t::heartbeat),
    row::<SYS_STATUS_DATA>(1.0, t::sys_status),
    row::<ATTITUDE_DATA>(30.0, t::attitude),
    row::<ATTITUDE_QUATERNION_DATA>(30.0, t::attitude_quaternion),
    row::<LOCAL_POSITION_NED_DATA>(30.0, t::local_position_ned),
    row::<GLOBAL_POSITION_INT_DATA>(10.0, t::global_position_int),
    row::<HOME_POSITION_DATA>(0.5, t::home_position),
    row::<EXTENDED_SYS_STATE_DATA>(5.0, t::extended_sys_state),
    row::<GPS_RAW_INT_DATA>(5.0, t::gps_raw_int),
    row::<BATTERY_STATUS_DATA>(1.0, t::battery_status),
    row::<GIMBAL_MANAGER_STATUS_DATA>(1.0, t::gimbal_manager_status),
    // 30 Hz, as a serial gimbal reports (vision localisation interpolates between reports).
    row::<GIMBAL_DEVICE_ATTITUDE_STATUS_DATA>(30.0, t::gimbal_device_attitude_status),
];

/// When one row is next due.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// [s]; infinite = stopped.
    period_s: f64,
    next_s: f64,
}

/// The heartbeats of the gimbal device and the GPS module go out at this period [s].
const PEER_HEARTBEAT_PERIOD_S: f64 = 1.0;

/// The schedule of [`STREAMS`] on the sim clock, one slot per row, plus the heartbeats of the
/// other simulated components (not in the table: SET_MESSAGE_INTERVAL addresses the autopilot's
/// own streams only).
pub struct StreamSchedule {
    slots: Vec<Slot>,
    next_peer_heartbeat_s: f64,
}

impl Default for StreamSchedule {
    /// Every row at its default rate, all due at time 0.
    fn default() -> Self {
        Self {
            slots: STREAMS
                .iter()
                .map(|r| Slot {
                    period_s: 1.0 / r.rate_hz,
                    next_s: 0.0,
                })
                .collect(),
            next_peer_heartbeat_s: 0.0,
        }
    }
}

impl StreamSchedule {
    fn slot(&mut self, id: u32) -> Option<(&'static StreamRow, &mut Slot)> {
        let i = STREAMS.iter().position(|r| r.id == id)?;
        Some((&STREAMS[i], &mut self.slots[i]))
    }

    /// The rows due at `t_s`, in message-id order; each is rescheduled one period on (from
    /// now if it fell more than a period behind, so that a stall does not burst).
    pub fn due(&mut self, t_s: f64) -> Vec<&'static StreamRow> {
        let mut due = Vec::new();
        for (row, s) in STREAMS.iter().zip(&mut self.slots) {
            if t_s >= s.next_s && s.period_s.is_finite() {
                s.next_s = if t_s - s.next_s > s.period_s {
                    t_s + s.period_s
                } else {
                    s.next_s + s.period_s
                };
                due.push(row);
            }
        }
        due.sort_unstable_by_key(|r| r.id);
        due
    }

    /// Whether the gimbal's and the GPS module's heartbeats are due at `t_s` (then they are
    /// rescheduled).
    pub fn peer_heartbeats_due(&mut self, t_s: f64) -> bool {
        let due = t_s >= self.next_peer_heartbeat_s;
        if due {
            self.next_peer_heartbeat_s = t_s + PEER_HEARTBEAT_PERIOD_S;
        }
        due
    }

    /// REQUEST_MESSAGE for a stream: due at the next send. False if `id` is no stream.
    pub fn request_now(&mut self, id: u32) -> bool {
        match self.slot(id) {
            Some((_, s)) => {
                s.next_s = 0.0;
                true
            }
            None => false,
        }
    }

    /// GET_MESSAGE_INTERVAL: the stream's period in µs, -1 when it is stopped; None if `id` is
    /// no stream (MESSAGE_INTERVAL says 0 then: not available).
    pub fn interval_us(&mut self, id: u32) -> Option<i32> {
        let (_, s) = self.slot(id)?;
        Some(if s.period_s.is_finite() {
            (s.period_s * 1e6).round() as i32
        } else {
            -1
        })
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` < 0 stops the stream, 0 restores its default rate,
    /// anything else is the period, no shorter than `min_period_s` (the physics step). The
    /// stream restarts from `now_s`. False if `id` is no stream.
    pub fn set_interval(
        &mut self,
        id: u32,
        interval_us: f32,
        now_s: f64,
        min_period_s: f64,
    ) -> bool {
        let Some((row, s)) = self.slot(id) else {
            return false;
        };
        s.period_s = match interval_us {
            v if v < 0.0 => f64::INFINITY,
            0.0 => 1.0 / row.rate_hz,
            v => (v as f64 * 1e-6).max(min_period_s),
        };
        s.next_s = now_s;
        debug!(
            stream = row.name,
            period_s = s.period_s,
            "message interval set"
        );
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_named_for_their_messages_with_unique_ids() {
        assert_eq!(STREAMS[0].name, "HEARTBEAT");
        assert_eq!(STREAMS.len(), 12);
        let mut ids: Vec<u32> = STREAMS.iter().map(|r| r.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), STREAMS.len());
    }

    #[test]
    fn streams_go_out_at_their_rates_heartbeat_first() {
        let mut s = StreamSchedule::default();
        let mut counts = vec![0usize; STREAMS.len()];
        for k in 0..1000 {
            let due = s.due(k as f64 * 0.01);
            if let Some(first) = due.first() {
                assert!(due.iter().all(|r| r.id >= first.id));
            }
            for r in due {
                counts[STREAMS.iter().position(|x| x.id == r.id).unwrap()] += 1;
            }
        }
        for (row, n) in STREAMS.iter().zip(counts) {
            let want = row.rate_hz * 10.0;
            assert!((n as f64 - want).abs() <= 1.0, "{}: {n} in 10 s", row.name);
        }
    }

    #[test]
    fn set_interval_stops_restores_and_is_bounded_by_the_physics_step() {
        let mut s = StreamSchedule::default();
        s.due(0.0);
        assert!(s.set_interval(ATTITUDE_DATA::ID, -1.0, 0.0, 0.01));
        assert!((0..100).all(|k| !s
            .due(k as f64 * 0.01)
            .iter()
            .any(|r| r.id == ATTITUDE_DATA::ID)));
        assert!(s.set_interval(ATTITUDE_DATA::ID, 1.0, 1.0, 0.01));
        let n = (100..200)
            .filter(|k| {
                s.due(*k as f64 * 0.01)
                    .iter()
                    .any(|r| r.id == ATTITUDE_DATA::ID)
            })
            .count();
        // 1 us asks for more than the physics rate: 100 Hz (one step lost to rounding at most).
        assert!((99..=100).contains(&n), "{n} in 1 s");
        assert!(
            !s.set_interval(PARAM_VALUE_DATA::ID, 0.0, 2.0, 0.01),
            "not a stream"
        );
        assert!(!s.request_now(PARAM_VALUE_DATA::ID));
        assert!(s.request_now(HOME_POSITION_DATA::ID));
    }
}
