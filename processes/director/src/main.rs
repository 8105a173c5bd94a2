//! cinepilot-director: publishes the configured shot on `shot` at start, the timeline's shots as
//! their times come, and the operator's requests (`shot_request`) once checked. The topic keeps
//! its last sample for late subscribers (history 1); once a second the director hands that
//! history to any planner or tracker that started or restarted since (iceoryx2 delivers history
//! only when the publisher sends or updates its connections).
//!
//! The timeline runs on the run's clock: the launcher's start (`CINEPILOT_RUN_START_NS`, set for
//! every child), so a director restarted mid-flight picks up the timeline where it stands.
//! Without a launcher (systemd), the director's own start.

use director::{Direction, DirectorParams};
use harness::{Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError};
use shared_types::{monotonic_ns, Shot, ShotRequest, ShotSource};
use std::time::Duration;

/// Set by the launcher for its children: CLOCK_MONOTONIC ns of the run's start.
const RUN_START_ENV: &str = "CINEPILOT_RUN_START_NS";

fn main() {
    harness::run::<Director>("director");
}

struct Director {
    direction: Direction,
    run_start_ns: u64,
    shots: Publisher<Shot>,
    requests: Option<Input<ShotRequest>>,
    refused: u64,
    next_offer_ns: u64,
}

impl Director {
    fn run_s(&self, now_ns: u64) -> f64 {
        now_ns.saturating_sub(self.run_start_ns) as f64 * 1e-9
    }

    fn publish(&mut self, m: Shot, why: &str) {
        match self.shots.send(m, monotonic_ns()) {
            Ok(_) => tracing::info!(
                distance_m = m.distance_m,
                phi_rel_rad = m.phi_rel_rad,
                theta_rel_rad = m.theta_rel_rad,
                motion = m.motion,
                rate = m.rate,
                transition_s = m.transition_s,
                "shot published ({why})"
            ),
            Err(e) => tracing::warn!("cannot publish the shot ({why}): {e}"),
        }
    }
}

impl Stage for Director {
    type Params = DirectorParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(200));

    fn new(params: DirectorParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let now = monotonic_ns();
        let run_start_ns = match std::env::var(RUN_START_ENV).ok().map(|v| v.parse::<u64>()) {
            Some(Ok(t)) if t <= now => t,
            Some(_) => {
                tracing::warn!(
                    "{RUN_START_ENV} is not a past monotonic time; the timeline starts now"
                );
                now
            }
            None => now,
        };
        Ok(Self {
            direction: Direction::new(&params)?,
            run_start_ns,
            shots: ctx.publish()?,
            requests: ctx.subscribe_optional()?,
            refused: 0,
            next_offer_ns: 0,
        })
    }

    fn start(&mut self) -> Result<(), StartError> {
        let m = self.direction.start(self.run_s(monotonic_ns()));
        self.shots.send(m, monotonic_ns())?;
        tracing::info!(
            distance_m = m.distance_m,
            phi_rel_rad = m.phi_rel_rad,
            theta_rel_rad = m.theta_rel_rad,
            "shot published (start)"
        );
        Ok(())
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if let Some(requests) = self.requests.as_ref().filter(|r| r.has_data(event)) {
            let mut got = Vec::new();
            requests.take_each(|r| got.push(*r));
            for r in got {
                let source = ShotSource::from_u8(r.source);
                match self.direction.request(&r) {
                    Ok(_) => {
                        tracing::info!(request_id = r.request_id, ?source, "shot request accepted")
                    }
                    Err(why) => {
                        self.refused += 1;
                        tracing::warn!(
                            request_id = r.request_id,
                            refused = self.refused,
                            "shot request refused: {}",
                            why.0
                        );
                    }
                }
            }
        }
        if let Some(m) = self.direction.due(self.run_s(cycle.now_ns)) {
            self.publish(m, "timeline or request");
        }
        if cycle.now_ns >= self.next_offer_ns {
            self.next_offer_ns = cycle.now_ns + 1_000_000_000;
            if let Err(e) = self.shots.offer_history() {
                tracing::warn!("cannot offer the shot to new subscribers: {e}");
            }
        }
        Control::Continue
    }
}
