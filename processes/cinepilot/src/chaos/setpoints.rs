//! Did the vehicle ever follow an expired trajectory? Checked where it matters, at the
//! simulated flight controller: every setpoint it accepted (position, velocity, the sender's
//! `time_boot_ms`, its arrival time; from `sim_truth`) is matched against every trajectory the
//! planner published (recorded from the bus in full). The link samples a trajectory at its own
//! clock and stamps the setpoint with the same instant as `time_boot_ms`, so the instant is
//! recovered per link session (a restart starts a new one) from the smallest arrival minus
//! `time_boot_ms`, and a setpoint comes from a trajectory when the trajectory sampled there
//! (within a few ms) gives the same position and velocity. It was flown *expired* when at that
//! instant the trajectory was past its last point or older than the maximum age; a setpoint that
//! matches no trajectory is a hold (or the take-off), which is what an expired trajectory must
//! become.

use autopilot::setpoint::sample_trajectory;
use serde::Serialize;
use shared_types::{SetpointSeen, SimTruth, Trajectory};

/// [m] a setpoint within this of a trajectory's sample comes from it (f32 on the wire, a few
/// ms of timing at up to 7.5 m/s).
const MATCH_POS_M: f64 = 0.02;
/// [m/s]
const MATCH_VEL_M_S: f64 = 0.05;
/// [ns] half-width of the search around the recovered sample instant, and its step.
const SEARCH_NS: i64 = 10_000_000;
const STEP_NS: i64 = 500_000;
/// [ns] a trajectory older than the maximum age by less than this is not counted as expired
/// (the link's own clock reading and the recovered instant differ by about a millisecond).
const AGE_SLACK_NS: u64 = 20_000_000;

/// One setpoint flown from an expired trajectory.
#[derive(Debug, Clone, Serialize)]
pub struct Expired {
    /// [s] flight time it arrived.
    pub t_s: f64,
    /// [s] the trajectory's age (since its first point) at the sample instant.
    pub age_s: f64,
    /// [s] how far past its last point (negative: within its horizon).
    pub past_end_s: f64,
}

/// What the check found.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SetpointCheck {
    /// Setpoints the flight controller accepted, by its count.
    pub accepted: u64,
    /// Of those, the ones seen in the truth stream (it samples the latest at its own rate).
    pub checked: usize,
    /// From a trajectory within its horizon and age.
    pub from_fresh_trajectory: usize,
    /// Matching no trajectory: holds and the take-off.
    pub holds: usize,
    /// From an expired trajectory: each one is a defect.
    pub from_expired_trajectory: Vec<Expired>,
}

/// Checks the setpoints in `truth` against `trajectories` with the age limit `max_age_s`;
/// `t0_mono_s` is flight time 0 on the monotonic clock.
pub fn check(
    truth: &[(f64, SimTruth)],
    trajectories: &[Box<Trajectory>],
    max_age_s: f64,
    t0_mono_s: f64,
) -> SetpointCheck {
    let mut seen: Vec<SetpointSeen> = Vec::new();
    for (_, m) in truth {
        let s = m.setpoint;
        if s.count > 0 && seen.last().is_none_or(|l| l.count != s.count) {
            seen.push(s);
        }
    }
    let mut out = SetpointCheck {
        accepted: seen.last().map_or(0, |s| s.count),
        checked: seen.len(),
        ..SetpointCheck::default()
    };
    let max_age_ns = (max_age_s * 1e9) as u64 + AGE_SLACK_NS;
    for session in sessions(&seen) {
        // The link's clock origin: the smallest delay is the closest to none.
        let Some(boot_ns) = session
            .iter()
            .map(|s| s.rx_ns as i64 - s.time_boot_ms as i64 * 1_000_000)
            .min()
        else {
            continue;
        };
        for s in session {
            let sampled_ns = boot_ns + s.time_boot_ms as i64 * 1_000_000;
            match classify(s, sampled_ns, trajectories, max_age_ns) {
                Some(None) => out.from_fresh_trajectory += 1,
                Some(Some((age_ns, past_end_ns))) => out.from_expired_trajectory.push(Expired {
                    t_s: s.rx_ns as f64 * 1e-9 - t0_mono_s,
                    age_s: age_ns as f64 * 1e-9,
                    past_end_s: past_end_ns as f64 * 1e-9,
                }),
                None => out.holds += 1,
            }
        }
    }
    out
}

/// The setpoints split where the sender's clock went back (the link restarted).
fn sessions(seen: &[SetpointSeen]) -> Vec<&[SetpointSeen]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..seen.len() {
        if seen[i].time_boot_ms < seen[i - 1].time_boot_ms {
            out.push(&seen[start..i]);
            start = i;
        }
    }
    if start < seen.len() {
        out.push(&seen[start..]);
    }
    out
}

/// `None`: from no trajectory; `Some(None)`: from a fresh one; `Some(Some((age, past_end)))`:
/// only from expired ones (the freshest of them).
fn classify(
    s: &SetpointSeen,
    sampled_ns: i64,
    trajectories: &[Box<Trajectory>],
    max_age_ns: u64,
) -> Option<Option<(i64, i64)>> {
    let mut expired: Option<(i64, i64)> = None;
    // Only trajectories published before the setpoint arrived can be its source.
    for t in trajectories
        .iter()
        .rev()
        .filter(|t| t.stamp.t_publish_ns <= s.rx_ns && t.hold == 0)
    {
        let start = t.t_start_ns as i64;
        if sampled_ns + SEARCH_NS < start || sampled_ns - start > 30_000_000_000 {
            continue;
        }
        let mut at = sampled_ns - SEARCH_NS;
        while at <= sampled_ns + SEARCH_NS {
            if at >= 0 && matches(s, t, at as u64) {
                let age = at - start;
                let past_end = at - t.t_end_ns() as i64;
                if past_end <= AGE_SLACK_NS as i64 && age <= max_age_ns as i64 {
                    return Some(None);
                }
                if expired.is_none_or(|(a, _)| age < a) {
                    expired = Some((age, past_end));
                }
                break;
            }
            at += STEP_NS;
        }
    }
    expired.map(Some)
}

fn matches(s: &SetpointSeen, t: &Trajectory, at_ns: u64) -> bool {
    let sp = sample_trajectory(t, at_ns);
    let close = |a: &[f64; 3], b: &[f64; 3], tol: f64| {
        a.iter()
            .zip(b)
            .all(|(x, y)| x.is_finite() && (x - y).abs() <= tol)
    };
    close(&s.pos_enu_m, &sp.pos_enu_m, MATCH_POS_M)
        && close(&s.vel_enu_m_s, &sp.vel_enu_m_s, MATCH_VEL_M_S)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight trajectory at 2 m/s east from `start_ns`, 10 s long.
    fn line(start_ns: u64, published_ns: u64) -> Box<Trajectory> {
        let mut t: Box<Trajectory> = Box::new(bytes_zeroed());
        t.t_start_ns = start_ns;
        t.dt_s = 0.1;
        t.n = 101;
        t.stamp.t_publish_ns = published_ns;
        for i in 0..101 {
            t.pos_enu_m[i] = [2.0 * i as f64 * 0.1, 0.0, 5.0];
            t.vel_enu_m_s[i] = [2.0, 0.0, 0.0];
        }
        t
    }

    fn bytes_zeroed() -> Trajectory {
        // SAFETY: Trajectory is repr(C) plain old data (integers and floats), all-zero valid.
        unsafe { std::mem::zeroed() }
    }

    /// The setpoint a link booted at `boot_ns` sends at `at_ns` from `t`, arriving 2 ms later.
    fn sent(t: &Trajectory, boot_ns: u64, at_ns: u64, count: u64) -> SimTruth {
        let sp = sample_trajectory(t, at_ns);
        // SAFETY: SimTruth is repr(C) plain old data (integers and floats), all-zero valid.
        let mut m: SimTruth = unsafe { std::mem::zeroed() };
        m.setpoint = SetpointSeen {
            count,
            rx_ns: at_ns + 2_000_000,
            time_boot_ms: ((at_ns - boot_ns) / 1_000_000) as u32,
            _pad: 0,
            pos_enu_m: sp.pos_enu_m,
            vel_enu_m_s: sp.vel_enu_m_s,
        };
        m
    }

    #[test]
    fn setpoints_from_a_fresh_trajectory_pass_and_from_a_stale_one_are_caught() {
        let s = 1_000_000_000u64;
        let boot = 50 * s;
        let t = line(100 * s, 100 * s);
        let mut truth = Vec::new();
        // 0.5 s of fresh setpoints at 30 Hz, then 1.5 s more that a broken link kept flying.
        for k in 0..60u64 {
            let at = 100 * s + k * 33_333_333;
            truth.push((0.0, sent(&t, boot, at, k + 1)));
        }
        let c = check(&truth, &[t], 1.0, 0.0);
        assert_eq!(c.checked, 60);
        assert_eq!(c.holds, 0);
        // 0..=30 are within 1 s (+ slack), the rest are not.
        assert_eq!(c.from_fresh_trajectory, 31, "{c:?}");
        assert_eq!(c.from_expired_trajectory.len(), 29, "{c:?}");
        assert!(c.from_expired_trajectory.iter().all(|e| e.age_s > 1.0));
    }

    #[test]
    fn a_hold_matches_no_trajectory_and_a_restart_starts_a_new_clock() {
        let s = 1_000_000_000u64;
        let t = line(100 * s, 100 * s);
        let mut truth = vec![(0.0, sent(&t, 50 * s, 100 * s + s / 2, 1))];
        // The link restarted at 100.6 s: its clock starts again; it holds somewhere else.
        let mut hold = sent(&t, 100 * s + 600_000_000, 100 * s + 700_000_000, 2);
        hold.setpoint.pos_enu_m = [0.3, 4.0, 5.0];
        hold.setpoint.vel_enu_m_s = [0.0; 3];
        truth.push((0.0, hold));
        truth.push((
            0.0,
            sent(&t, 100 * s + 600_000_000, 100 * s + 800_000_000, 3),
        ));
        let c = check(&truth, &[t], 1.0, 0.0);
        assert_eq!((c.from_fresh_trajectory, c.holds), (2, 1), "{c:?}");
        assert!(c.from_expired_trajectory.is_empty());
    }

    #[test]
    fn a_trajectory_published_after_the_setpoint_is_not_its_source() {
        let s = 1_000_000_000u64;
        // Published at 103 s with a first point at 100 s: it cannot explain a setpoint at 101 s.
        let late = line(100 * s, 103 * s);
        let truth = vec![(0.0, sent(&late, 50 * s, 101 * s, 1))];
        let c = check(&truth, &[late], 1.0, 0.0);
        assert_eq!(c.holds, 1, "{c:?}");
    }
}
