//! The plausibility gate on the actor's fixes: a jump no person or car can make is refused.
//!
//! Filtering by the actor's system id keeps other vehicles out, not a spoofer using that id: in
//! flight, a phantom actor 35 m away pulled the drone 33 m off the real one. So a fix must also
//! be reachable from the last accepted one: its distance over the time between them may not
//! exceed `max_actor_speed_m_s` by more than the two fixes' accuracy, and its own velocity may
//! not exceed that speed either. The time is the module's (`t_module_ms`), which measures
//! when the fixes were taken, unless it does not advance or claims more time than passed at
//! the receiver (a stamp pushed ahead to make a jump look slow); then it is the reception time.
//!
//! If the first fix was the wrong one (a phantom, or a module that jumped after a cold start),
//! every real fix would be refused forever. So refused fixes that are plausible after each
//! other are a rival track; after `reanchor_after` of them in a row, with no accepted fix in
//! between, the gate re-anchors on the rival. A live real track resets the run each time.

use mavlink_conventions::fields::boot_ms_after;
use shared_types::ActorFix;
use world::geodetic::{Geodetic, LocalFrame};

/// [m] a fix's accuracy when its module reports none (a consumer GPS, 1 sigma, doubled).
const UNKNOWN_ACCURACY_M: f64 = 5.0;
/// [m] claimed accuracies are capped here: a spoofer claiming 1 km cannot widen the gate.
const MAX_ACCURACY_M: f64 = 20.0;
/// [s] the module's time may run this much ahead of the reception time between two fixes
/// (network and module queueing).
const MODULE_TIME_SLACK_S: f64 = 1.0;

/// What the gate made of a fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateVerdict {
    /// Plausible after the last accepted fix (or the first).
    Accept,
    /// A jump no actor can make, or a speed above the limit: refused.
    Implausible,
    /// Refused fixes agreed with each other long enough: the gate follows them from this one.
    Reanchored,
}

/// The gate; one per link.
#[derive(Debug, Clone)]
pub struct ActorGate {
    max_speed_m_s: f64,
    reanchor_after: u32,
    last: Option<ActorFix>,
    /// The last refused fix of a consistent run, and the run's length.
    rival: Option<(ActorFix, u32)>,
}

impl ActorGate {
    pub fn new(max_speed_m_s: f64, reanchor_after: u32) -> Self {
        Self {
            max_speed_m_s,
            reanchor_after,
            last: None,
            rival: None,
        }
    }

    /// Judges a fix that passed its message validation; `fix.stamp.t_origin_ns` is its
    /// reception time.
    pub fn check(&mut self, fix: &ActorFix) -> GateVerdict {
        if self.too_fast(fix) {
            self.rival = None;
            return GateVerdict::Implausible;
        }
        let Some(last) = self.last else {
            self.last = Some(*fix);
            return GateVerdict::Accept;
        };
        if self.reachable(&last, fix) {
            self.last = Some(*fix);
            self.rival = None;
            return GateVerdict::Accept;
        }
        let run = match self.rival {
            Some((prev, n)) if self.reachable(&prev, fix) => n + 1,
            _ => 1,
        };
        if run >= self.reanchor_after {
            self.last = Some(*fix);
            self.rival = None;
            return GateVerdict::Reanchored;
        }
        self.rival = Some((*fix, run));
        GateVerdict::Implausible
    }

    /// Whether the fix's own velocity exceeds the limit.
    fn too_fast(&self, fix: &ActorFix) -> bool {
        let v2: f64 = fix
            .vel_enu_m_s
            .iter()
            .filter(|v| v.is_finite())
            .map(|v| v * v)
            .sum();
        v2.sqrt() > self.max_speed_m_s
    }

    /// Whether an actor at `from` can be at `to` by then.
    fn reachable(&self, from: &ActorFix, to: &ActorFix) -> bool {
        let geo = |f: &ActorFix| Geodetic {
            lat_deg: f.lat_deg,
            lon_deg: f.lon_deg,
            alt_m: f.alt_m,
        };
        let Ok(frame) = LocalFrame::new(geo(from)) else {
            return false;
        };
        let d = frame.to_enu(&geo(to));
        let dt_s = elapsed_s(from, to);
        let acc = |a: f64| {
            if a.is_finite() && a >= 0.0 {
                a.min(MAX_ACCURACY_M)
            } else {
                UNKNOWN_ACCURACY_M
            }
        };
        let reach_m = self.max_speed_m_s * dt_s;
        let h_ok = d.xy().norm() <= reach_m + acc(from.h_acc_m) + acc(to.h_acc_m);
        let v_ok = d.z.abs() <= reach_m + acc(from.v_acc_m) + acc(to.v_acc_m);
        h_ok && v_ok
    }
}

/// [s] between two fixes: the module's time when usable, else the reception time.
fn elapsed_s(from: &ActorFix, to: &ActorFix) -> f64 {
    let rx_s = to.stamp.t_origin_ns.saturating_sub(from.stamp.t_origin_ns) as f64 * 1e-9;
    if boot_ms_after(to.t_module_ms, from.t_module_ms) {
        let module_s = to.t_module_ms.wrapping_sub(from.t_module_ms) as f64 * 1e-3;
        if module_s <= rx_s + MODULE_TIME_SLACK_S {
            return module_s;
        }
    }
    rx_s
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use shared_types::Stamp;

    /// [deg] of latitude per metre north (near enough for test geometry).
    const DEG_PER_M: f64 = 1.0 / 111_195.0;

    /// A fix `north_m` north of a fixed point, received at `t_ms`, module time `t_module_ms`.
    pub(crate) fn fix_at(north_m: f64, t_ms: u64, t_module_ms: u32) -> ActorFix {
        ActorFix {
            stamp: Stamp {
                seq: 0,
                t_origin_ns: t_ms * 1_000_000,
                t_publish_ns: 0,
            },
            lat_deg: 47.397742 + north_m * DEG_PER_M,
            lon_deg: 8.545594,
            alt_m: 488.0,
            vel_enu_m_s: [f64::NAN; 3],
            h_acc_m: f64::NAN,
            v_acc_m: f64::NAN,
            t_module_ms,
            source_system: 42,
            _pad: [0; 3],
        }
    }

    #[test]
    fn a_phantom_35_m_away_0_2_s_after_a_real_fix_is_refused() {
        let mut g = ActorGate::new(40.0, 5);
        assert_eq!(g.check(&fix_at(0.0, 1000, 5000)), GateVerdict::Accept);
        assert_eq!(g.check(&fix_at(35.0, 1200, 5200)), GateVerdict::Implausible);
        // Stamping the phantom 10 s later in module time does not make it slow: the
        // reception time says 0.2 s.
        assert_eq!(
            g.check(&fix_at(35.0, 1200, 15_200)),
            GateVerdict::Implausible
        );
        // The real actor walking on is accepted.
        assert_eq!(g.check(&fix_at(1.0, 1400, 5400)), GateVerdict::Accept);
    }

    #[test]
    fn a_car_at_its_speed_passes_and_its_claimed_velocity_counts() {
        let mut g = ActorGate::new(40.0, 5);
        for i in 0..20u64 {
            // 30 m/s north, fixes at 10 Hz.
            let v = g.check(&fix_at(3.0 * i as f64, 100 * i, 100 * i as u32));
            assert_eq!(v, GateVerdict::Accept, "fix {i}");
        }
        let mut fast = fix_at(60.0, 2000, 2000);
        fast.vel_enu_m_s = [0.0, 80.0, 0.0];
        assert_eq!(g.check(&fast), GateVerdict::Implausible);
    }

    #[test]
    fn a_wrong_first_fix_is_left_after_consistent_refusals() {
        let mut g = ActorGate::new(40.0, 5);
        assert_eq!(g.check(&fix_at(500.0, 0, 0)), GateVerdict::Accept);
        let v: Vec<GateVerdict> = (1..=6u64)
            .map(|i| g.check(&fix_at(i as f64, 100 * i, 100 * i as u32)))
            .collect();
        assert_eq!(&v[..4], [GateVerdict::Implausible; 4]);
        assert_eq!(v[4], GateVerdict::Reanchored, "{v:?}");
        assert_eq!(v[5], GateVerdict::Accept);
    }

    #[test]
    fn phantoms_between_real_fixes_never_reanchor() {
        let mut g = ActorGate::new(40.0, 5);
        for i in 0..50u64 {
            let t = 100 * i;
            assert_eq!(
                g.check(&fix_at(0.5 * i as f64, t, t as u32)),
                GateVerdict::Accept
            );
            let phantom = g.check(&fix_at(35.0 + 0.5 * i as f64, t + 50, (t + 50) as u32));
            assert_eq!(phantom, GateVerdict::Implausible, "phantom {i}");
        }
    }
}
