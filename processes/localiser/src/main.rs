//! cinepilot-localiser: `track`, `vehicle_state` and `gimbal_state` in, `actor_sighting` out
//! for every box the tracker is tracking (see the library for the geometry and the pose's
//! interpolation), and with `actor_forecast` read, `actor_in_view` for every frame: where the
//! forecast puts the actor in it. The stage's counters (on `stats` and in the harness's
//! `counters` line) say what was localised and what was not, and why.

use harness::counters::{Field, Mirror};
use harness::{Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError};
use localiser::{Counters, Localiser, LocaliserParams, Terrain};
use shared_types::{ActorForecast, ActorInView, ActorSighting, GimbalState, Track, VehicleState};

fn main() {
    harness::run::<LocaliserStage>("localiser");
}

struct LocaliserStage {
    localiser: Localiser,
    tracks: Input<Track>,
    states: Input<VehicleState>,
    gimbals: Input<GimbalState>,
    sightings: Publisher<ActorSighting>,
    forecasts: Option<Input<ActorForecast>>,
    in_view: Option<Publisher<ActorInView>>,
    counters: Mirror<Counters>,
}

/// The localiser's counters the stage publishes.
static COUNTERS: [Field<Counters>; 7] = [
    ("sightings", |c| c.sightings),
    ("size_only", |c| c.size_only),
    ("not_tracking", |c| c.not_tracking),
    ("box_too_small", |c| c.box_too_small),
    ("no_pose", |c| c.no_pose),
    ("not_localised", |c| c.not_localised),
    ("in_view", |c| c.in_view),
];

impl Stage for LocaliserStage {
    type Params = LocaliserParams;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: LocaliserParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let config = ctx.config();
        let (w, h) = (config.frames.width as f64, config.frames.height as f64);
        let terrain = match &params.height_map {
            Some(spec) => Terrain::Map(spec.load(config.dir()).map_err(StartError::startup)?),
            None => Terrain::flat(),
        };
        Ok(Self {
            localiser: Localiser::new(params, w, h, terrain),
            tracks: ctx.subscribe()?,
            states: ctx.subscribe()?,
            gimbals: ctx.subscribe()?,
            sightings: ctx.publish()?,
            forecasts: ctx.subscribe_optional()?,
            in_view: ctx.publish_optional()?,
            counters: ctx.mirror(&COUNTERS),
        })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        // Poses first, so that a frame finds the samples around its time.
        let l = &mut self.localiser;
        self.states.take_each(|s| l.on_vehicle_state(s));
        self.gimbals.take_each(|g| l.on_gimbal_state(g));
        if let Some(f) = self.forecasts.as_ref().and_then(|f| f.take_latest()) {
            l.on_forecast(&f);
        }
        if self.tracks.has_data(event) {
            let (mut out, mut views) = (Vec::new(), Vec::new());
            let cue = self.in_view.is_some();
            self.tracks.take_each(|t| {
                out.extend(l.on_track(t));
                if cue {
                    views.extend(l.in_view(t));
                }
            });
            for s in out {
                if let Err(e) = self.sightings.send(s, s.stamp.t_origin_ns) {
                    tracing::warn!("cannot publish the sighting: {e}");
                }
            }
            if let Some(p) = &self.in_view {
                for v in views {
                    if let Err(e) = p.send(v, v.stamp.t_origin_ns) {
                        tracing::warn!("cannot publish the actor in view: {e}");
                    }
                }
            }
        }
        self.counters.update(&self.localiser.counters);
        Control::Continue
    }
}
