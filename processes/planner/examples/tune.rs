use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;
use cinepilot_planner::geometry::{self, Primitive, Sphere};
use cinepilot_planner::*;
use nalgebra::Vector3;
const ACTOR_SPEED: f64 = 2.0;
include!("/tmp/helpers.rs");
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let mut config = PlannerConfig::default();
    config.weights.occlusion = args[0];
    config.optimizer.eta = args[1];
    config.optimizer.min_cost_decrease = args[2];
    config.occlusion_epsilon_m = args[3];
    config.optimizer.max_iterations = args[4] as usize;
    let cam_y = side_shot().geometry_at(0.0, &config.framing).camera_position(&Vector3::zeros(), 0.0).y;
    let obstacles = vec![Primitive::Sphere(Sphere { center: Vector3::new(10.3, 0.45 * cam_y, 1.6), radius: 1.5 })];
    let map = map_of(&obstacles);
    let forecast = walking_actor();
    let shot = side_shot();
    let start = shot.geometry_at(0.0, &config.framing).camera_position(&forecast[0].position, 0.0);
    let mut planner = Planner::new(map, config).unwrap();
    let request = PlanRequest { t0: 0.0, drone: DroneState { position: start, velocity: Vector3::new(ACTOR_SPEED, 0.0, 0.0) }, actor_forecast: &forecast, shot: &shot };
    let r = planner.plan(&request, None).unwrap();
    println!("occluded {} dev {:.2} it {} {:?} init {:?}\n final {:?} t {:.2}ms lim {:?}", occluded_segments(&r, &obstacles), max_deviation(&r), r.iterations, r.stop, r.initial_costs, r.final_costs, r.compute_time_s*1e3, r.limits);
}
