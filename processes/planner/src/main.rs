//! cinepilot-planner: re-plans the drone's trajectory every 200 ms (5 Hz) over the horizon from
//! the latest actor forecast, vehicle state and shot; publishes `trajectory`. With no fresh
//! forecast or state it publishes a hold-position trajectory; when no plan is collision-free
//! and within the vehicle's limits, the planner's braking trajectory (flagged `hold`); either
//! way it says why, once (the decision is `planner::hold`).

use harness::{
    Control, Counter, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError, Throttle,
};
use planner::hold::{decide, HoldChange, HoldLog, MaxAges, PlanOutcome};
use planner::params::{
    fill_hold, fill_message, forecast_samples, shot_from_message, transition, PlannerParams,
};
use planner::{ActorSample, DroneState, PlanRequest, Planner, PlannerConfig, Rejected, Shot};
use shared_types::{monotonic_ns, ActorForecast, MapUpdate, Trajectory, VehicleState};
use std::sync::Arc;
use std::time::Duration;

fn main() {
    harness::run::<PlannerStage>("planner");
}

struct PlannerStage {
    planner: Planner,
    cfg: PlannerConfig,
    forecasts: Input<ActorForecast>,
    states: Input<VehicleState>,
    shots: Option<Input<shared_types::Shot>>,
    map_updates: Option<Input<MapUpdate>>,
    map_log: MapUpdateLog,
    trajectories: Publisher<Trajectory>,
    samples: Vec<ActorSample>,
    max_age: MaxAges,
    forecast: Option<ActorForecast>,
    state: Option<VehicleState>,
    shot: Shot,
    previous: Option<planner::TimedTrajectory>,
    holding: HoldLog,
    /// `shot` messages refused as unusable (NaN, a distance of zero, a screen position off
    /// the frame).
    shots_refused: Counter,
}

impl Stage for PlannerStage {
    type Params = PlannerParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(200));

    fn new(params: PlannerParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let t0 = std::time::Instant::now();
        let map = params
            .build_map(&ctx.config().source)
            .map_err(StartError::startup)?;
        tracing::info!(build_s = t0.elapsed().as_secs_f64(), "map ready");
        let cfg = params.planner;
        let planner = Planner::new(Arc::new(map), cfg)
            .map_err(|e| StartError::Config(format!("planner: {e}")))?;
        Ok(Self {
            planner,
            cfg,
            forecasts: ctx.subscribe()?,
            states: ctx.subscribe()?,
            shots: ctx.subscribe_optional()?,
            map_updates: ctx.subscribe_optional()?,
            map_log: MapUpdateLog {
                blocks: ctx.counter("map_blocks"),
                refused: ctx.counter("map_blocks_refused"),
                refused_log: Throttle::default(),
            },
            trajectories: ctx.publish()?,
            samples: Vec::with_capacity(cfg.points * 2),
            max_age: MaxAges::from_ms(params.max_state_age_ms, params.max_forecast_age_ms),
            forecast: None,
            state: None,
            shot: params.shot,
            previous: None,
            holding: HoldLog::default(),
            shots_refused: ctx.counter("shots_refused"),
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if self.forecasts.has_data(event) {
            self.forecast = self.forecasts.take_latest().or(self.forecast);
        } else if self.states.has_data(event) {
            self.state = self.states.take_latest().or(self.state);
        } else if self.shots.as_ref().is_some_and(|s| s.has_data(event)) {
            self.take_shot();
        } else if self.map_updates.as_ref().is_some_and(|s| s.has_data(event)) {
            self.take_map_updates(cycle);
        } else if event == Event::Tick {
            self.tick(cycle);
        }
        Control::Continue
    }
}

/// What became of the mapper's blocks.
struct MapUpdateLog {
    /// Blocks written into the map.
    blocks: Counter,
    /// Blocks dropped: for another grid, or refused by the map.
    refused: Counter,
    refused_log: Throttle,
}

impl PlannerStage {
    /// Writes the mapper's blocks into the map; an update for another grid, or a block the map
    /// refuses, is counted and dropped (the map keeps what it had, which errs toward unknown).
    fn take_map_updates(&mut self, cycle: &mut Cycle<'_>) {
        let Some(updates) = self.map_updates.as_ref() else {
            return;
        };
        let started = std::time::Instant::now();
        let (planner, log) = (&mut self.planner, &mut self.map_log);
        let rec = &mut *cycle.recorder;
        updates.take_each(|u| {
            let one = std::time::Instant::now();
            let map = planner.map_mut();
            let g = *map.grid();
            let same_grid = (0..3).all(|k| (u.grid_origin_m[k] - g.origin[k]).abs() < 1e-6)
                && (u.voxel_size_m - g.voxel_size).abs() < 1e-9
                && (0..3).all(|k| u.grid_dims[k] as usize == g.dims[k])
                && (u.truncation_m as f64 - map.truncation()).abs() < 1e-4;
            if !same_grid {
                log.refused.add(u.n as u64);
                if let Some(since_last) = log.refused_log.hits(u.n as u64) {
                    tracing::warn!(
                        refused = log.refused.get(),
                        since_last,
                        "map_update for another grid ({:?} of {} m at {:?}) than the planner's ({:?} of {} m at {:?}): dropped",
                        u.grid_dims, u.voxel_size_m, u.grid_origin_m, g.dims, g.voxel_size, g.origin
                    );
                }
                return;
            }
            for i in 0..u.n as usize {
                match map.apply_block(u.blocks[i], &u.collision_m[i], Some(&u.sight_m[i])) {
                    Ok(()) => log.blocks.incr(),
                    Err(e) => {
                        log.refused.incr();
                        if let Some(since_last) = log.refused_log.hit() {
                            let refused = log.refused.get();
                            tracing::warn!(refused, since_last, "map block dropped: {e}");
                        }
                    }
                }
            }
            // One update (up to 32 blocks) ...
            rec.series("map_update")
                .record_ns(one.elapsed().as_nanos() as u64);
        });
        // ... and all those queued since the last wake-up.
        rec.series("map_update_batch")
            .record_ns(started.elapsed().as_nanos() as u64);
    }

    fn take_shot(&mut self) {
        let Some(m) = self.shots.as_ref().and_then(|s| s.take_latest()) else {
            return;
        };
        let next = shot_from_message(&m, &self.cfg.framing);
        let refused = match next.validate("shot") {
            Err(e) => Some(e.to_string()),
            Ok(()) if !(0.0..=600.0).contains(&m.transition_s) => Some(format!(
                "shot.transition_s: {} is not in 0..600 s",
                m.transition_s
            )),
            Ok(()) => None,
        };
        if let Some(why) = refused {
            self.shots_refused.incr();
            tracing::warn!(
                refused = self.shots_refused.get(),
                "shot message refused, keeping the current shot: {why}"
            );
            return;
        }
        self.shot = transition(
            self.shot.clone(),
            next,
            monotonic_ns() as f64 * 1e-9,
            m.transition_s,
        );
        tracing::info!(distance_m = m.distance_m, phi = m.phi_rel_rad, "new shot");
    }

    /// One planning cycle: plan from fresh inputs and publish, or publish a hold.
    fn tick(&mut self, cycle: &mut Cycle<'_>) {
        let now = cycle.now_ns;
        let mut braking_sent = false;
        let Self {
            planner,
            samples,
            state,
            forecast,
            shot,
            previous,
            trajectories,
            ..
        } = self;
        let why = decide(
            now,
            state.as_ref().map(|s| s.stamp.t_origin_ns),
            forecast.as_ref().map(|f| f.t0_ns),
            self.max_age,
            || {
                let (s, f) = (
                    state.as_ref().expect("decide checked it"),
                    forecast.as_ref().expect("decide checked it"),
                );
                forecast_samples(f, samples);
                let request = PlanRequest {
                    t0: now as f64 * 1e-9,
                    drone: DroneState {
                        position: s.pos_enu_m.into(),
                        velocity: s.vel_enu_m_s.into(),
                    },
                    actor_forecast: samples,
                    shot,
                };
                match planner.plan(&request, previous.as_ref()) {
                    Ok(plan) => {
                        cycle
                            .recorder
                            .series("plan")
                            .record_ns((plan.compute_time_s * 1e9) as u64);
                        // A refused plan's trajectory is the planner's braking trajectory:
                        // published as a hold, never kept as the next warm start.
                        let outcome = match plan.braking.as_deref() {
                            None => PlanOutcome::Flyable,
                            Some(r) => {
                                tracing::debug!(
                                    reason = ?r.reason,
                                    clearance_m = r.min_clearance_m,
                                    limits = ?r.limits,
                                    "plan refused: braking"
                                );
                                match r.reason {
                                    Rejected::Collides => PlanOutcome::Collides,
                                    Rejected::ExceedsLimits => PlanOutcome::ExceedsLimits,
                                }
                            }
                        };
                        let sent = trajectories.send_with(
                            f.stamp.t_origin_ns.min(s.stamp.t_origin_ns),
                            |m| {
                                fill_message(&plan.trajectory, &plan.actor_path, m);
                                m.hold = u8::from(outcome != PlanOutcome::Flyable);
                            },
                        );
                        match sent {
                            Ok(_) => braking_sent = outcome != PlanOutcome::Flyable,
                            Err(e) => tracing::warn!("cannot publish the trajectory: {e}"),
                        }
                        if outcome == PlanOutcome::Flyable {
                            *previous = Some(plan.trajectory);
                        }
                        outcome
                    }
                    Err(e) => {
                        tracing::warn!("plan failed: {e}");
                        PlanOutcome::Failed
                    }
                }
            },
        );
        match self.holding.update(why) {
            Some(HoldChange::Holding(reason)) => tracing::warn!(?reason, "holding position"),
            Some(HoldChange::Planning) => tracing::info!("planning again"),
            None => {}
        }
        if why.is_some() {
            self.previous = None;
        }
        if why.is_some() && !braking_sent {
            if let Some(s) = &self.state {
                let (points, dt_s) = (self.cfg.points, self.cfg.dt_s);
                let sent = self.trajectories.send_with(s.stamp.t_origin_ns, |m| {
                    fill_hold(s.pos_enu_m, s.yaw_enu_rad, now, points, dt_s, m)
                });
                if let Err(e) = sent {
                    tracing::warn!("cannot publish the hold trajectory: {e}");
                }
            }
        }
    }
}
