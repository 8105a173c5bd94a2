//! The benchmark's scene and random sphere worlds, shared by `benches/planner.rs` and
//! `examples/replan_timing.rs` (included with `#[path]`, beside `tests/support` as `support`),
//! so that the timing example plans exactly what the benchmark times.

use std::sync::Arc;

use nalgebra::Vector3;
use planner::actor::ActorSample;
use planner::{DroneState, PlannerConfig, Shot, SignedDistanceMap};
use rand::{rngs::StdRng, Rng, SeedableRng};
use world::geometry::{Primitive, Sphere};

use crate::support::{drone_on_shot, side_shot, walking_actor, world_grid};

/// The behaviour tests' side shot of the walking actor, the drone starting on it.
pub fn scene() -> (Vec<ActorSample>, Shot, DroneState) {
    let (forecast, shot) = (walking_actor(), side_shot());
    let drone = drone_on_shot(&shot, &forecast, &PlannerConfig::default().framing);
    (forecast, shot, drone)
}

/// `count` random spheres around the scene from `seed`, none within 2 m of `start` (a world
/// the drone starts inside, or too close to stop before, times the braking fallback, not a
/// plan).
pub fn sphere_world(count: usize, seed: u64, start: Vector3<f64>) -> Arc<SignedDistanceMap> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut spheres = Vec::with_capacity(count);
    while spheres.len() < count {
        let center = Vector3::new(
            rng.random_range(0.0..26.0),
            rng.random_range(-3.0..14.0),
            rng.random_range(0.0..6.0),
        );
        let radius = rng.random_range(0.5..2.0);
        if (center - start).norm() > radius + 2.0 {
            spheres.push(Primitive::Sphere(Sphere { center, radius }));
        }
    }
    Arc::new(SignedDistanceMap::from_primitives(world_grid(0.25), &spheres, 5.0).unwrap())
}
