//! The planner process's decision each cycle: plan, or hold position and say why. It is a plain
//! function of the inputs' ages and the plan's outcome, so unit tests reach it; the process's
//! `main.rs` only feeds it and publishes what it decides.

/// Why the planner is holding instead of planning (logged once per change).
///
/// For the plan's own outcomes ([`Hold::PlanCollides`], [`Hold::PlanExceedsLimits`]) the
/// planner publishes its braking trajectory ([`crate::PlanResult::braking`]), which stops the
/// drone within the limits; for the others a hold at the vehicle's position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    NoState,
    StaleState,
    NoForecast,
    StaleForecast,
    PlanFailed,
    /// The plan comes closer to the map than the drone's radius (after the planner's safety
    /// pass); flying it would collide. The planner's braking trajectory is published instead.
    PlanCollides,
    /// The plan breaks the vehicle's speed, acceleration or jerk limit even after the
    /// planner's projection; the planner's braking trajectory is published instead.
    PlanExceedsLimits,
}

/// How a plan came out, as far as the hold decision cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanOutcome {
    Flyable,
    Collides,
    ExceedsLimits,
    Failed,
}

/// [ns] how old each input may be before the planner holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaxAges {
    pub state_ns: u64,
    pub forecast_ns: u64,
}

impl MaxAges {
    /// From the params' milliseconds.
    pub fn from_ms(state_ms: f64, forecast_ms: f64) -> Self {
        Self {
            state_ns: (state_ms * 1e6) as u64,
            forecast_ns: (forecast_ms * 1e6) as u64,
        }
    }
}

/// Whether to hold at `now_ns`, given the origin time of the latest vehicle state and the
/// first-sample time of the latest forecast (`None`: none yet). `plan` runs only when both are
/// fresh, and its outcome decides then. `None`: fly the plan.
pub fn decide(
    now_ns: u64,
    state_ns: Option<u64>,
    forecast_t0_ns: Option<u64>,
    max_age: MaxAges,
    plan: impl FnOnce() -> PlanOutcome,
) -> Option<Hold> {
    let age = |t: u64| now_ns.saturating_sub(t);
    match (state_ns, forecast_t0_ns) {
        (None, _) => Some(Hold::NoState),
        (Some(s), _) if age(s) > max_age.state_ns => Some(Hold::StaleState),
        (_, None) => Some(Hold::NoForecast),
        (_, Some(f)) if age(f) > max_age.forecast_ns => Some(Hold::StaleForecast),
        _ => match plan() {
            PlanOutcome::Flyable => None,
            PlanOutcome::Collides => Some(Hold::PlanCollides),
            PlanOutcome::ExceedsLimits => Some(Hold::PlanExceedsLimits),
            PlanOutcome::Failed => Some(Hold::PlanFailed),
        },
    }
}

/// What changed since the last decision, to be logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldChange {
    /// Holding now, for this reason (a new reason or the first).
    Holding(Hold),
    /// Planning again after a hold.
    Planning,
}

/// Remembers the current hold reason so each change is reported once.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HoldLog {
    holding: Option<Hold>,
}

impl HoldLog {
    /// Records this cycle's decision; returns the change to report, if any.
    pub fn update(&mut self, why: Option<Hold>) -> Option<HoldChange> {
        let change = match why {
            Some(w) if self.holding != Some(w) => Some(HoldChange::Holding(w)),
            None if self.holding.is_some() => Some(HoldChange::Planning),
            _ => None,
        };
        self.holding = why;
        change
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const AGES: MaxAges = MaxAges {
        state_ns: 500 * MS,
        forecast_ns: 1000 * MS,
    };

    fn must_not_plan() -> PlanOutcome {
        panic!("planned with inputs that should hold")
    }

    #[test]
    fn missing_or_stale_state_holds_without_planning() {
        let now = 10_000 * MS;
        assert_eq!(
            decide(now, None, Some(now), AGES, must_not_plan),
            Some(Hold::NoState)
        );
        assert_eq!(
            decide(now, Some(now - 501 * MS), Some(now), AGES, must_not_plan),
            Some(Hold::StaleState)
        );
    }

    #[test]
    fn missing_or_stale_forecast_holds_without_planning() {
        let now = 10_000 * MS;
        assert_eq!(
            decide(now, Some(now), None, AGES, must_not_plan),
            Some(Hold::NoForecast)
        );
        assert_eq!(
            decide(now, Some(now), Some(now - 1001 * MS), AGES, must_not_plan),
            Some(Hold::StaleForecast)
        );
    }

    #[test]
    fn a_colliding_or_failed_plan_holds() {
        let now = 10_000 * MS;
        let fresh = |outcome| decide(now, Some(now), Some(now - 10 * MS), AGES, || outcome);
        assert_eq!(fresh(PlanOutcome::Collides), Some(Hold::PlanCollides));
        assert_eq!(
            fresh(PlanOutcome::ExceedsLimits),
            Some(Hold::PlanExceedsLimits)
        );
        assert_eq!(fresh(PlanOutcome::Failed), Some(Hold::PlanFailed));
    }

    #[test]
    fn a_fresh_pair_plans() {
        let now = 10_000 * MS;
        let mut planned = false;
        let why = decide(
            now,
            Some(now - 499 * MS),
            Some(now - 999 * MS),
            AGES,
            || {
                planned = true;
                PlanOutcome::Flyable
            },
        );
        assert_eq!(why, None);
        assert!(planned);
        // A state stamped after `now` (clock skew between processes) is fresh, not stale.
        assert_eq!(
            decide(now, Some(now + MS), Some(now), AGES, || {
                PlanOutcome::Flyable
            }),
            None
        );
    }

    #[test]
    fn the_reason_is_reported_once_per_change() {
        let mut log = HoldLog::default();
        assert_eq!(log.update(None), None);
        assert_eq!(
            log.update(Some(Hold::NoState)),
            Some(HoldChange::Holding(Hold::NoState))
        );
        assert_eq!(log.update(Some(Hold::NoState)), None);
        assert_eq!(
            log.update(Some(Hold::StaleForecast)),
            Some(HoldChange::Holding(Hold::StaleForecast))
        );
        assert_eq!(log.update(None), Some(HoldChange::Planning));
        assert_eq!(log.update(None), None);
    }
}
