//! Planner behaviour in small worlds built from exact primitives: the map the planner reads is
//! the voxel distance map, the checks use exact geometry.

mod support;

use std::sync::Arc;

use nalgebra::Vector3;
use planner::{
    actor, DroneState, PlanRequest, PlanResult, Planner, PlannerConfig, Rejected, Shot, ShotParams,
    ShotScale, SignedDistanceMap,
};
use rand::{rngs::StdRng, Rng, SeedableRng};
use support::{drone_on_shot, side_shot, walking_actor, world_grid, ACTOR_SPEED_M_S};
use world::geometry::{self, AxisAlignedBox, Primitive, Sphere};

fn map_of(primitives: &[Primitive]) -> Arc<SignedDistanceMap> {
    Arc::new(SignedDistanceMap::from_primitives(world_grid(0.25), primitives, 5.0).unwrap())
}

/// A planner on `map` and its first plan: the side shot of the walking actor, from the start
/// on the shot.
fn planner_and_first_plan(
    map: Arc<SignedDistanceMap>,
    config: PlannerConfig,
) -> (Planner, PlanResult) {
    let forecast = walking_actor();
    let shot = side_shot();
    let drone = drone_on_shot(&shot, &forecast, &config.framing);
    let mut planner = Planner::new(map, config).unwrap();
    let request = support::request_at_start(drone, &forecast, &shot);
    let result = planner.plan(&request, None).unwrap();
    (planner, result)
}

fn plan(map: Arc<SignedDistanceMap>, config: PlannerConfig) -> PlanResult {
    planner_and_first_plan(map, config).1
}

fn occluded_segments(result: &PlanResult, obstacles: &[Primitive]) -> usize {
    result
        .trajectory
        .positions
        .iter()
        .zip(&result.actor_path)
        .filter(|(q, a)| !geometry::segment_is_clear(obstacles, q, a))
        .count()
}

fn max_deviation(result: &PlanResult) -> f64 {
    result
        .trajectory
        .positions
        .iter()
        .zip(&result.ideal_path)
        .map(|(q, s)| (q - s).norm())
        .fold(0.0, f64::max)
}

#[test]
fn trajectory_starting_on_the_ideal_shot_without_obstacles_stays_on_it() {
    let result = plan(map_of(&[]), PlannerConfig::default());
    assert_eq!(result.final_costs.obstacle, 0.0);
    assert_eq!(result.final_costs.occlusion, 0.0);
    let dev = max_deviation(&result);
    assert!(dev < 0.05, "deviates {dev} m from the ideal shot");
    assert!(result.limits.within_limits, "{:?}", result.limits);
}

/// The paper's figure 5: a sphere between the camera path and the actor.
fn occluder() -> Vec<Primitive> {
    let cam_y = side_shot()
        .geometry_at(0.0, &PlannerConfig::default().framing)
        .camera_position(&Vector3::zeros(), 0.0)
        .y;
    vec![Primitive::Sphere(Sphere {
        center: Vector3::new(10.3, 0.45 * cam_y, 1.6),
        radius: 1.5,
    })]
}

#[test]
fn planned_path_clears_occluding_sphere_only_with_occlusion_cost() {
    let obstacles = occluder();
    let with = plan(map_of(&obstacles), PlannerConfig::default());
    let mut config = PlannerConfig::default();
    config.costs.occlusion = false;
    let without = plan(map_of(&obstacles), config);
    let (occluded_with, occluded_without) = (
        occluded_segments(&with, &obstacles),
        occluded_segments(&without, &obstacles),
    );
    eprintln!(
        "occluded with {occluded_with} without {occluded_without}; iterations {} {:?}; dev {}",
        with.iterations,
        with.stop,
        max_deviation(&with)
    );
    assert!(
        occluded_without >= 10,
        "the sphere should hide the actor from the ideal path ({occluded_without})"
    );
    assert_eq!(
        occluded_with, 0,
        "occlusion cost left {occluded_with} occluded views"
    );
    assert!(
        max_deviation(&without) < 0.05,
        "without J_occ the far sphere should not move the path"
    );
}

#[test]
fn planned_path_goes_around_a_wall_across_the_ideal_path() {
    let cam_y = side_shot()
        .geometry_at(0.0, &PlannerConfig::default().framing)
        .camera_position(&Vector3::zeros(), 0.0)
        .y;
    let wall = vec![Primitive::Box(AxisAlignedBox {
        center: Vector3::new(10.0, cam_y + 6.0, 5.0),
        half_extents: Vector3::new(1.0, 7.5, 6.0),
    })];
    let result = plan(map_of(&wall), PlannerConfig::default());
    let ideal_blocked = result.ideal_path.iter().any(|p| wall[0].contains(p));
    assert!(
        ideal_blocked,
        "test setup: the wall must cross the ideal path"
    );
    let p = &result.trajectory.positions;
    let worst = p
        .windows(2)
        .map(|w| geometry::segment_clearance(&wall, &w[0], &w[1]))
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "wall clearance {worst}, iterations {} {:?}",
        result.iterations, result.stop
    );
    assert!(worst > 0.0, "the path enters the wall ({worst} m)");
}

#[test]
fn warm_started_replan_continues_the_previous_plan_in_fewer_iterations() {
    let obstacles = occluder();
    let (mut planner, first) = planner_and_first_plan(map_of(&obstacles), PlannerConfig::default());
    let forecast = walking_actor();
    let shot = side_shot();
    let prev = &first.trajectory;
    let request = PlanRequest {
        t0: 0.2,
        drone: DroneState {
            position: prev.positions[2],
            velocity: prev.velocities[2],
        },
        actor_forecast: &forecast,
        shot: &shot,
    };
    let warm = planner.plan(&request, Some(prev)).unwrap();
    let cold = planner.plan(&request, None).unwrap();
    eprintln!(
        "iterations: first {}, warm {}, cold {}",
        first.iterations, warm.iterations, cold.iterations
    );
    assert!(
        warm.iterations < cold.iterations,
        "warm {} vs cold {}",
        warm.iterations,
        cold.iterations
    );
    assert_eq!(occluded_segments(&warm, &obstacles), 0);
    let drift = (0..90)
        .map(|i| (warm.trajectory.positions[i] - prev.positions[i + 2]).norm())
        .fold(0.0, f64::max);
    assert!(
        drift < 0.5,
        "replan drifted {drift} m from the previous plan"
    );
    assert_eq!(warm.trajectory.t0, 0.2);
}

#[test]
fn orbit_shot_in_free_space_is_followed_closely() {
    let shot = Shot::Dynamic {
        params: ShotParams {
            scale: ShotScale::Long,
            phi_rel_rad: 0.0,
            theta_rel_rad: 0.3,
            screen_x: 0.5,
            screen_y: 0.5,
        },
        t_start: 0.0,
        orbit_rate_rad_s: 0.3,
        dolly_rate_m_s: 0.0,
        tilt_rate_rad_s: 0.0,
    };
    let config = PlannerConfig::default();
    let forecast = actor::from_timed_positions(&[
        (0.0, Vector3::new(0.0, 0.0, 1.0)),
        (10.0, Vector3::new(5.0, 0.0, 1.0)),
    ]);
    let geometry = shot.geometry_at(0.0, &config.framing);
    let mut planner = Planner::new(map_of(&[]), config).unwrap();
    let start = geometry.camera_position(&forecast[0].position, 0.0);
    let orbit_speed = geometry.distance_m * 0.3 * geometry.theta_rel_rad.cos();
    let request = PlanRequest {
        t0: 0.0,
        drone: DroneState {
            position: start,
            velocity: Vector3::new(0.5, orbit_speed, 0.0),
        },
        actor_forecast: &forecast,
        shot: &shot,
    };
    let result = planner.plan(&request, None).unwrap();
    // The free end of the horizon may cut the curve; the part flown before the next replans
    // must not.
    let dev = (0..90)
        .map(|i| (result.trajectory.positions[i] - result.ideal_path[i]).norm())
        .fold(0.0, f64::max);
    assert!(dev < 0.3, "orbit deviates {dev} m");
    assert!(max_deviation(&result) < 1.0);
    let radius = (result.trajectory.positions[60] - result.actor_path[60]).norm();
    assert!((radius - geometry.distance_m).abs() < 0.3);
}

#[test]
fn planner_rejects_unusable_requests_with_clear_errors() {
    let mut planner = Planner::new(map_of(&[]), PlannerConfig::default()).unwrap();
    let shot = side_shot();
    let forecast = walking_actor();
    let mut request = PlanRequest {
        t0: 0.0,
        drone: DroneState {
            position: Vector3::new(f64::NAN, 0.0, 0.0),
            velocity: Vector3::zeros(),
        },
        actor_forecast: &forecast,
        shot: &shot,
    };
    assert_eq!(
        planner.plan(&request, None).unwrap_err().to_string(),
        "drone state is not finite"
    );
    request.drone.position = Vector3::zeros();
    request.actor_forecast = &[];
    assert_eq!(
        planner.plan(&request, None).unwrap_err().to_string(),
        "actor forecast is empty"
    );
    let config = PlannerConfig {
        dt_s: 0.0,
        ..PlannerConfig::default()
    };
    let msg = Planner::new(map_of(&[]), config).unwrap_err().to_string();
    assert!(msg.contains("dt_s"), "{msg}");
}

#[test]
fn ideal_shot_path_never_goes_below_the_minimum_altitude() {
    // An actor whose (GPS) altitude reads 4 m below ground: the side shot's tilt alone would put
    // the ideal camera position near the ground.
    let forecast = actor::from_timed_positions(&[
        (0.0, Vector3::new(0.0, 0.0, -4.0)),
        (12.0, Vector3::new(12.0 * ACTOR_SPEED_M_S, 0.0, -4.0)),
    ]);
    let shot = side_shot();
    let config = PlannerConfig {
        min_altitude_m: Some(3.0),
        ..PlannerConfig::default()
    };
    let mut planner = Planner::new(map_of(&[]), config).unwrap();
    let request = PlanRequest {
        t0: 0.0,
        drone: DroneState {
            position: Vector3::new(0.0, -10.0, 3.0),
            velocity: Vector3::zeros(),
        },
        actor_forecast: &forecast,
        shot: &shot,
    };
    let result = planner.plan(&request, None).unwrap();
    assert!(
        result.ideal_path.iter().all(|p| p.z >= 3.0),
        "ideal path respects the floor"
    );
    let lowest = result
        .trajectory
        .positions
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest > 2.5,
        "the planned path follows it: lowest point {lowest:.2} m"
    );
}

/// A sphere sitting on the ideal camera path at t = 5 s, with a shot weight that outweighs the
/// obstacle weight: CHOMP's penalty pulls out of an obstacle with a bounded force, so the shot
/// term holds the descent's plan inside the drone's radius.
fn sphere_on_the_ideal_path() -> (Vec<Primitive>, PlannerConfig) {
    let framing = PlannerConfig::default().framing;
    let actor_at_5s = Vector3::new(5.0 * ACTOR_SPEED_M_S, 0.0, 1.0);
    let center = side_shot()
        .geometry_at(5.0, &framing)
        .camera_position(&actor_at_5s, 0.0);
    let mut config = PlannerConfig::default();
    config.weights.obstacle = 1.0;
    config.weights.shot = 50.0;
    let sphere = Primitive::Sphere(Sphere {
        center,
        radius: 1.5,
    });
    (vec![sphere], config)
}

/// Exact clearance of a piecewise-linear path from `obstacles`, m.
fn exact_clearance_of(path: &[Vector3<f64>], obstacles: &[Primitive]) -> f64 {
    path.windows(2)
        .map(|w| geometry::segment_clearance(obstacles, &w[0], &w[1]))
        .fold(f64::INFINITY, f64::min)
}

/// Exact clearance of the plan's piecewise-linear path from `obstacles`, m.
fn exact_clearance(result: &PlanResult, obstacles: &[Primitive]) -> f64 {
    exact_clearance_of(&result.trajectory.positions, obstacles)
}

#[test]
fn plan_keeps_the_drone_body_out_of_a_sphere_the_shot_pulls_it_into() {
    let (obstacles, config) = sphere_on_the_ideal_path();
    let result = plan(map_of(&obstacles), config);
    let clearance = exact_clearance(&result, &obstacles);
    eprintln!(
        "clearance {clearance:.3} m (map {:.3}), safety rounds {}, iterations {}",
        result.min_clearance_m, result.safety_rounds, result.iterations
    );
    assert!(
        clearance >= config.drone_radius_m,
        "the plan passes {clearance:.3} m from the sphere's surface"
    );
    assert!(result.collision_free);
    assert!(
        result.safety_rounds > 0,
        "the weak weight alone kept it clear"
    );
}

/// Without the safety pass the descent's plan touches the sphere: the planner says so and
/// returns a braking trajectory instead, which keeps clear.
#[test]
fn plan_that_cuts_into_a_sphere_is_reported_as_not_collision_free() {
    let (obstacles, mut config) = sphere_on_the_ideal_path();
    config.safety.rounds = 0;
    let result = plan(map_of(&obstacles), config);
    let rejection = result.braking.as_ref().expect("the plan is refused");
    assert_eq!(rejection.reason, Rejected::Collides);
    let clearance = exact_clearance_of(&rejection.plan.positions, &obstacles);
    assert!(
        clearance < config.drone_radius_m,
        "without the safety pass the plan should touch the sphere, clearance {clearance:.3} m"
    );
    assert!(rejection.min_clearance_m < config.drone_radius_m);
    assert!(
        (rejection.min_clearance_m - clearance).abs() < 0.1,
        "the planner reports {:.3} m, the exact clearance is {clearance:.3} m",
        rejection.min_clearance_m
    );
    // What it returns instead is the braking trajectory: clear of the sphere, within limits.
    assert!(result.collision_free && result.limits.within_limits);
    assert!(exact_clearance(&result, &obstacles) >= config.drone_radius_m);
    assert!(result.trajectory.velocities.last().unwrap().norm() < 1e-9);
}

#[test]
fn a_drone_taking_off_from_the_ground_gets_a_flyable_plan_that_climbs_away() {
    // The ground as an obstacle (a slab below z = 0), the drone standing on it below the ideal
    // shot: its start is inside its own radius of the map, which no plan can change.
    let ground = vec![Primitive::Box(AxisAlignedBox {
        center: Vector3::new(15.0, 5.0, -1.0),
        half_extents: Vector3::new(30.0, 25.0, 1.0),
    })];
    let forecast = walking_actor();
    let shot = side_shot();
    let config = PlannerConfig::default();
    let ideal = shot
        .geometry_at(0.0, &config.framing)
        .camera_position(&forecast[0].position, 0.0);
    let mut planner = Planner::new(map_of(&ground), config).unwrap();
    let request = PlanRequest {
        t0: 0.0,
        drone: DroneState {
            position: Vector3::new(ideal.x, ideal.y, 0.05),
            velocity: Vector3::zeros(),
        },
        actor_forecast: &forecast,
        shot: &shot,
    };
    let result = planner.plan(&request, None).unwrap();
    assert!(
        result.min_clearance_m < config.drone_radius_m,
        "the start is within the radius: {:.2} m",
        result.min_clearance_m
    );
    assert!(
        result.collision_free,
        "a plan that goes no deeper than its start is flyable (clearance {:.2} m)",
        result.min_clearance_m
    );
    let end = result.trajectory.positions.last().unwrap();
    assert!(
        end.z > 1.0,
        "the plan climbs away from the ground: ends at {:.2} m",
        end.z
    );
}

/// A forecast from `p` at `t0` with velocity `v` (a Kalman filter's prediction).
fn forecast_from(t0: f64, p: Vector3<f64>, v: Vector3<f64>) -> Vec<actor::ActorSample> {
    (0..=100)
        .map(|i| {
            let t = t0 + 0.1 * i as f64;
            actor::ActorSample {
                t,
                position: p + v * (t - t0),
                velocity: v,
            }
        })
        .collect()
}

/// The actor's heading the planner filmed at `result`'s first point, from the side shot's
/// ideal camera position (90 degrees left of the heading).
fn filmed_heading(result: &PlanResult, actor: &Vector3<f64>) -> f64 {
    let d = result.ideal_path[0] - actor;
    (d.y.atan2(d.x) - std::f64::consts::FRAC_PI_2 + std::f64::consts::PI)
        .rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI
}

/// Plans every 0.2 s for a person who stands for 6 s (its filtered velocity, after the first
/// forecast, now and then jumping past the hold speed, in a random direction, as a GPS's
/// wandering bias makes it),
/// then walks north; returns the filmed headings while it stands and at the end.
fn headings_of_a_standing_then_walking_actor(hold_distance_m: f64) -> (Vec<f64>, f64) {
    let config = PlannerConfig {
        heading_hold_speed_m_s: 0.5,
        heading_hold_distance_m: hold_distance_m,
        ..PlannerConfig::default()
    };
    let shot = side_shot();
    let mut planner = Planner::new(map_of(&[]), config).unwrap();
    let mut drone = drone_on_shot(
        &shot,
        &forecast_from(0.0, Vector3::new(0.0, 0.0, 1.0), Vector3::zeros()),
        &config.framing,
    );
    drone.velocity = Vector3::zeros();
    let mut standing = Vec::new();
    let mut last = 0.0;
    let mut rng = StdRng::seed_from_u64(7);
    let mut rand = || rng.random::<f64>();
    for k in 0..45 {
        let t0 = 0.2 * k as f64;
        let (p, v) = if t0 < 6.0 {
            let jitter = Vector3::new(rand() - 0.5, rand() - 0.5, 0.0) * 0.6;
            // The first forecast is still: before it has seen the actor stand, the planner
            // has no place to hold the heading at, and follows any velocity past the hold speed.
            let v = if k > 0 && rand() < 0.3 {
                let a = rand() * std::f64::consts::TAU;
                Vector3::new(a.cos(), a.sin(), 0.0) * 0.9
            } else {
                Vector3::new(rand() - 0.5, rand() - 0.5, 0.0) * 0.4
            };
            (Vector3::new(0.0, 0.0, 1.0) + jitter, v)
        } else {
            let walked = 1.4 * (t0 - 6.0);
            (Vector3::new(0.0, walked, 1.0), Vector3::new(0.0, 1.4, 0.0))
        };
        let forecast = forecast_from(t0, p, v);
        let request = PlanRequest {
            t0,
            drone,
            actor_forecast: &forecast,
            shot: &shot,
        };
        let result = planner.plan(&request, None).unwrap();
        last = filmed_heading(&result, &p);
        if t0 < 6.0 {
            standing.push(last);
        }
        drone = DroneState {
            position: result.trajectory.positions[2],
            velocity: result.trajectory.velocities[2],
        };
    }
    (standing, last)
}

#[test]
fn a_standing_actor_s_wandering_velocity_does_not_turn_the_shot_but_walking_away_does() {
    let (standing, walking) = headings_of_a_standing_then_walking_actor(2.0);
    let worst = standing.iter().fold(0.0f64, |m, h| m.max(h.abs()));
    eprintln!("held: worst heading while standing {worst:.2} rad, walking {walking:.2} rad");
    assert!(
        worst < 1e-6,
        "the heading turned to {worst} rad while the actor stood"
    );
    assert!(
        (walking - std::f64::consts::FRAC_PI_2).abs() < 0.05,
        "walking north, filmed as heading {walking} rad"
    );
    // The speed alone (the old rule): the same jitter turns the shot.
    let (standing, _) = headings_of_a_standing_then_walking_actor(0.0);
    let worst = standing.iter().fold(0.0f64, |m, h| m.max(h.abs()));
    eprintln!("speed alone: worst heading while standing {worst:.2} rad");
    assert!(
        worst > 0.5,
        "the test's jitter should turn an unheld heading ({worst})"
    );
}
