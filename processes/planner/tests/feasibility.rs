//! Dynamically feasible plans (issue 13): every plan the planner returns starts at the drone's
//! position and velocity and keeps within the speed, acceleration and jerk limits over its whole
//! horizon, or is a braking trajectory that does; and a plan returns within its time budget.

mod support;
#[path = "../benches/support/worlds.rs"]
mod worlds;

use std::sync::Arc;

use nalgebra::Vector3;
use planner::{
    DroneState, PlanRequest, PlanResult, Planner, PlannerConfig, SignedDistanceMap, StopReason,
};
use support::{drone_on_shot, side_shot, walking_actor, world_grid};
use world::geometry::{Primitive, Sphere};

/// Spheres scattered around the walking actor's shot, a few on the camera's side.
fn spheres() -> Arc<SignedDistanceMap> {
    let prims: Vec<Primitive> = (0..12)
        .map(|k| {
            let f = k as f64;
            Primitive::Sphere(Sphere {
                center: Vector3::new(2.0 + 2.1 * f, -6.0 + 3.0 * (f * 1.3).sin(), 1.0 + f % 3.0),
                radius: 0.6 + 0.1 * (k % 4) as f64,
            })
        })
        .collect();
    Arc::new(SignedDistanceMap::from_primitives(world_grid(0.25), &prims, 5.0).unwrap())
}

fn plan_from(config: PlannerConfig, velocity: Vector3<f64>) -> PlanResult {
    let (forecast, shot) = (walking_actor(), side_shot());
    let on_shot = drone_on_shot(&shot, &forecast, &config.framing);
    let drone = DroneState {
        velocity,
        ..on_shot
    };
    let mut planner = Planner::new(spheres(), config).unwrap();
    let request = support::request_at_start(drone, &forecast, &shot);
    planner.plan(&request, None).unwrap()
}

#[test]
fn a_plan_starting_fast_away_from_the_shot_keeps_within_the_limits_from_its_first_segment() {
    let config = PlannerConfig::default();
    let limits = config.limits;
    // The shot follows the actor east at 2 m/s; the drone flies west and up at 6.5 m/s.
    let v0 = Vector3::new(-6.0, 0.0, 2.5);
    let result = plan_from(config, v0);
    let tr = &result.trajectory;
    assert_eq!(
        tr.velocities[0], v0,
        "the plan starts at the drone's velocity"
    );
    assert!(result.limits.within_limits, "{:?}", result.limits);
    assert!(result.collision_free);
    // The first segment itself: its velocity differs from the drone's by at most a_max dt.
    let first = (tr.positions[1] - tr.positions[0]) / tr.dt;
    assert!(
        (first - v0).norm() <= limits.max_acceleration_m_s2 * tr.dt + 1e-9,
        "the first segment turns at {:.1} m/s²",
        (first - v0).norm() / tr.dt
    );
    // Recomputed here, not taken from the planner: speed, acceleration and jerk everywhere.
    let mut before = v0;
    let mut accel_before: Option<Vector3<f64>> = None;
    for w in tr.positions.windows(2) {
        let after = (w[1] - w[0]) / tr.dt;
        let accel = (after - before) / tr.dt;
        assert!(after.norm() <= limits.max_speed_m_s);
        assert!(accel.norm() <= limits.max_acceleration_m_s2);
        if let Some(a) = accel_before {
            assert!((accel - a).norm() / tr.dt <= limits.max_jerk_m_s3);
        }
        (before, accel_before) = (after, Some(accel));
    }
    assert!(result.braking.is_none(), "a flyable plan exists here");
    // It still turns back to film: the end is near the shot.
    let end = tr.positions.len() - 1;
    assert!((tr.positions[end] - result.ideal_path[end]).norm() < 3.0);
}

#[test]
fn a_plan_under_a_1_ms_budget_stops_on_the_budget_and_is_valid_or_braking() {
    let mut config = PlannerConfig {
        budget_ms: 1.0,
        ..PlannerConfig::default()
    };
    // A descent that would run for long: no convergence test stops it first.
    config.optimizer.min_cost_decrease = 0.0;
    config.optimizer.min_metric_gradient = 0.0;
    config.optimizer.min_relative_decrease = 0.0;
    config.optimizer.max_iterations = 100_000;
    let result = plan_from(config, Vector3::new(2.0, 0.0, 0.0));
    assert_eq!(result.stop, StopReason::Budget);
    assert!(
        result.compute_time_s < 0.02,
        "took {:.1} ms",
        result.compute_time_s * 1e3
    );
    assert!(result.limits.within_limits, "{:?}", result.limits);
    assert!(result.collision_free || result.braking.is_some());
    assert!(result
        .trajectory
        .positions
        .iter()
        .all(|p| p.iter().all(|x| x.is_finite())));
}

#[test]
fn limit_and_budget_settings_that_cannot_work_are_refused_naming_the_field() {
    let refused = |edit: fn(&mut PlannerConfig)| {
        let mut c = PlannerConfig::default();
        edit(&mut c);
        c.validate().unwrap_err().to_string()
    };
    assert!(refused(|c| c.limits.max_jerk_m_s3 = 0.0).contains("limits.max_jerk_m_s3"));
    assert!(refused(|c| c.limits.max_speed_m_s = f64::NAN).contains("limits.max_speed_m_s"));
    assert!(refused(|c| c.budget_ms = -1.0).contains("budget_ms"));
    assert!(refused(|c| c.budget_ms = f64::INFINITY).contains("budget_ms"));
}

#[test]
fn relative_stopping_settings_that_cannot_work_are_refused_naming_the_key() {
    let refused = |edit: fn(&mut PlannerConfig)| {
        let mut c = PlannerConfig::default();
        edit(&mut c);
        c.validate().unwrap_err().to_string()
    };
    let key = "optimizer.min_relative_decrease";
    assert!(refused(|c| c.optimizer.min_relative_decrease = -1e-3).contains(key));
    assert!(refused(|c| c.optimizer.min_relative_decrease = 1.0).contains(key));
    assert!(refused(|c| c.optimizer.min_relative_decrease = f64::NAN).contains(key));
    let key = "optimizer.relative_window";
    assert!(refused(|c| c.optimizer.relative_window = 0).contains(key));
    assert!(refused(|c| c.optimizer.relative_window = 5000).contains(key));
    let mut on = PlannerConfig::default();
    assert_eq!(
        on.optimizer.min_relative_decrease, 3e-3,
        "the rule is on by default"
    );
    on.optimizer.min_relative_decrease = 1e-3;
    assert!(on.validate().is_ok());
    on.optimizer.min_relative_decrease = 0.0;
    assert!(on.validate().is_ok(), "0 turns the rule off");
}

/// A cold plan and a warm replan 0.2 s on from it in the benchmark's 40-sphere world, with the
/// relative stopping rule at `relative` (0: off).
fn cold_and_warm(relative: f64) -> (PlanResult, PlanResult) {
    let (forecast, shot, drone) = worlds::scene();
    let mut config = PlannerConfig::default();
    config.optimizer.min_relative_decrease = relative;
    let map = worlds::sphere_world(40, 40, drone.position);
    let mut planner = Planner::new(map, config).unwrap();
    let request = support::request_at_start(drone, &forecast, &shot);
    let previous = planner.plan(&request, None).unwrap();
    let next = PlanRequest {
        t0: 0.2,
        drone: DroneState {
            position: previous.trajectory.positions[2],
            velocity: previous.trajectory.velocities[2],
        },
        ..request
    };
    let warm = planner.plan(&next, Some(&previous.trajectory)).unwrap();
    (previous, warm)
}

fn warm_replan(relative: f64) -> PlanResult {
    cold_and_warm(relative).1
}

#[test]
fn a_relative_stop_whose_plan_needs_the_safety_pass_plans_as_without_the_rule() {
    // Without the rule the benchmark world's cold plan needs the safety pass. With it the main
    // descent stops early, its plan fails the check, and the descent is resumed where it
    // stopped: the plan is the one without the rule (stopping early had cost a fourth round).
    let (full, _) = cold_and_warm(0.0);
    let (early, _) = cold_and_warm(3e-3);
    assert!(full.safety_rounds > 0, "{full:?}");
    assert_eq!(
        (early.iterations, early.safety_rounds),
        (full.iterations, full.safety_rounds)
    );
    assert_eq!(early.trajectory.positions, full.trajectory.positions);
    assert!(early.collision_free && early.limits.within_limits);
}

#[test]
fn the_relative_rule_ends_a_warm_replan_sooner_at_nearly_the_same_cost() {
    let full = warm_replan(0.0);
    let early = warm_replan(3e-3);
    assert_eq!(early.stop, StopReason::RelativeCostConverged, "{early:?}");
    assert!(
        early.iterations < full.iterations,
        "{} vs {}",
        early.iterations,
        full.iterations
    );
    let (a, b) = (early.final_costs.total, full.final_costs.total);
    assert!(a <= b * 1.05, "cost {a} vs {b} without the rule");
    assert!(early.collision_free && early.limits.within_limits);
}
