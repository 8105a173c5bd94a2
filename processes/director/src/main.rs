//! cinepilot-director: publishes the configured shot on `shot` at start. The topic keeps its
//! last sample for late subscribers (history 1); once a second the director hands that history
//! to any planner or tracker that started or restarted since (iceoryx2 delivers history only
//! when the publisher sends or updates its connections).

use cinepilot_director::DirectorParams;
use harness::{Control, Cycle, Event, Publisher, Schedule, Setup, Stage, StartError};
use shared_types::{monotonic_ns, Shot};
use std::time::Duration;

fn main() {
    harness::run::<Director>("director");
}

struct Director {
    message: Shot,
    shots: Publisher<Shot>,
}

impl Stage for Director {
    type Params = DirectorParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_secs(1));

    fn new(params: DirectorParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        Ok(Self {
            message: params.message()?,
            shots: ctx.publish()?,
        })
    }

    fn start(&mut self) -> Result<(), StartError> {
        let m = self.message;
        self.shots.send(m, monotonic_ns())?;
        tracing::info!(
            distance_m = m.distance_m,
            phi_rel_rad = m.phi_rel_rad,
            theta_rel_rad = m.theta_rel_rad,
            "shot published"
        );
        Ok(())
    }

    fn process(&mut self, _: Event, _: &mut Cycle<'_>) -> Control {
        if let Err(e) = self.shots.offer_history() {
            tracing::warn!("cannot offer the shot to new subscribers: {e}");
        }
        Control::Continue
    }
}
