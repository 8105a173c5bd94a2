//! cinepilot-planner: re-plans the drone's trajectory every 200 ms (5 Hz) over the horizon from
//! the latest actor forecast, vehicle state and shot; publishes `trajectory`. With no fresh
//! forecast or state, or when the plan would collide with the map, it publishes a hold-position
//! trajectory and says why, once.

use cinepilot_planner::process::{
    fill_hold, fill_message, forecast_samples, shot_from_message, transition, PlannerParams,
};
use cinepilot_planner::{ActorSample, DroneState, PlanRequest, Planner, Shot};
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::{monotonic_ns, ActorForecast, Trajectory, VehicleState};
use std::sync::Arc;
use std::time::Duration;

/// Why the planner is holding instead of planning (logged once per change).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Hold {
    NoState,
    StaleState,
    NoForecast,
    StaleForecast,
    PlanFailed,
    /// The plan comes closer to the map than the drone's radius (after the planner's safety
    /// pass); flying it would collide, holding does not.
    PlanCollides,
}

fn main() {
    let ctx = ProcessContext::init("planner");
    let source = ctx.config.source.clone();
    let params: PlannerParams = ctx.params(&ctx.config.planner.params);
    if let Err((key, why)) = params.validate() {
        ctx.bad_param(&key, why);
    }
    let t0 = std::time::Instant::now();
    let map = params.build_map(&source).unwrap_or_else(|e| fail(e));
    tracing::info!(build_s = t0.elapsed().as_secs_f64(), "map ready");
    let cfg = params.planner;
    let mut planner = Planner::new(Arc::new(map), cfg).unwrap_or_else(|e| {
        tracing::error!("planner: {e}");
        std::process::exit(rt_config::EXIT_CONFIG)
    });
    let bus = &ctx.bus;
    let forecasts = bus
        .subscriber::<ActorForecast>(1)
        .unwrap_or_else(|e| fail(e));
    let states = bus
        .subscriber::<VehicleState>(1)
        .unwrap_or_else(|e| fail(e));
    let shots = bus
        .subscriber::<shared_types::Shot>(1)
        .unwrap_or_else(|e| fail(e));
    let trajectories = bus.publisher::<Trajectory>().unwrap_or_else(|e| fail(e));
    let mut samples: Vec<ActorSample> = Vec::with_capacity(cfg.points * 2);
    ctx.apply_rt();

    let max_forecast_age = (params.max_forecast_age_ms * 1e6) as u64;
    let max_state_age = (params.max_state_age_ms * 1e6) as u64;
    let mut forecast: Option<ActorForecast> = None;
    let mut state: Option<VehicleState> = None;
    let mut shot: Shot = params.shot.clone();
    let mut previous: Option<cinepilot_planner::Trajectory> = None;
    let mut holding: Option<Hold> = None;
    let inputs = [
        LoopInput {
            source: &forecasts,
            deadline: ctx.input_deadline("actor_forecast"),
        },
        LoopInput {
            source: &states,
            deadline: ctx.input_deadline("vehicle_state"),
        },
        LoopInput {
            source: &shots,
            deadline: None,
        },
    ];
    let interval = ctx.interval().unwrap_or(Duration::from_millis(200));
    let mut lp = ctx.new_loop();
    let result = lp.run(&inputs, Some(interval), |wake, rec| {
        match wake {
            Wake::Data(0) => forecast = forecasts.take_latest().or(forecast),
            Wake::Data(1) => state = states.take_latest().or(state),
            Wake::Data(2) => {
                if let Some(m) = shots.take_latest() {
                    let next = shot_from_message(&m, &cfg.framing);
                    shot = transition(
                        shot.clone(),
                        next,
                        monotonic_ns() as f64 * 1e-9,
                        m.transition_s,
                    );
                    tracing::info!(distance_m = m.distance_m, phi = m.phi_rel_rad, "new shot");
                }
            }
            Wake::Tick => {
                let now = monotonic_ns();
                let why = match (&state, &forecast) {
                    (None, _) => Some(Hold::NoState),
                    (Some(s), _) if now.saturating_sub(s.stamp.t_origin_ns) > max_state_age => {
                        Some(Hold::StaleState)
                    }
                    (_, None) => Some(Hold::NoForecast),
                    (_, Some(f)) if now.saturating_sub(f.t0_ns) > max_forecast_age => {
                        Some(Hold::StaleForecast)
                    }
                    _ => None,
                };
                let mut why = why;
                if why.is_none() {
                    let (s, f) = (
                        state.as_ref().expect("checked"),
                        forecast.as_ref().expect("checked"),
                    );
                    forecast_samples(f, &mut samples);
                    let request = PlanRequest {
                        t0: now as f64 * 1e-9,
                        drone: DroneState {
                            position: s.pos_enu_m.into(),
                            velocity: s.vel_enu_m_s.into(),
                        },
                        actor_forecast: &samples,
                        shot: &shot,
                    };
                    match planner.plan(&request, previous.as_ref()) {
                        Ok(plan) if !plan.collision_free => {
                            rec.series("plan")
                                .record_ns((plan.compute_time_s * 1e9) as u64);
                            tracing::debug!(
                                clearance_m = plan.min_clearance_m,
                                "plan refused: it collides with the map"
                            );
                            why = Some(Hold::PlanCollides);
                        }
                        Ok(plan) => {
                            rec.series("plan")
                                .record_ns((plan.compute_time_s * 1e9) as u64);
                            let sent = trajectories
                                .send_with(f.stamp.t_origin_ns.min(s.stamp.t_origin_ns), |m| {
                                    fill_message(&plan.trajectory, &plan.actor_path, m)
                                });
                            if let Err(e) = sent {
                                tracing::warn!("cannot publish the trajectory: {e}");
                            }
                            if !plan.limits.within_limits {
                                tracing::debug!(?plan.limits, "plan exceeds the vehicle limits");
                            }
                            previous = Some(plan.trajectory);
                        }
                        Err(e) => {
                            tracing::warn!("plan failed: {e}");
                            why = Some(Hold::PlanFailed);
                        }
                    }
                }
                if let Some(why) = why {
                    if holding != Some(why) {
                        tracing::warn!(reason = ?why, "holding position");
                    }
                    previous = None;
                    if let Some(s) = &state {
                        let sent = trajectories.send_with(s.stamp.t_origin_ns, |m| {
                            fill_hold(s.pos_enu_m, s.yaw_enu_rad, now, cfg.points, cfg.dt_s, m)
                        });
                        if let Err(e) = sent {
                            tracing::warn!("cannot publish the hold trajectory: {e}");
                        }
                    }
                } else if holding.is_some() {
                    tracing::info!("planning again");
                }
                holding = why;
            }
            _ => {}
        }
        Control::Continue
    });
    if let Err(e) = result {
        fail(e)
    }
}
