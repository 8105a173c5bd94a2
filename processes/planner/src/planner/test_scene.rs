//! The unit tests' scene: a side shot from above of an actor walking east at 2 m/s (as in the
//! behaviour tests, `tests/support`), the drone starting on that shot, in a 0.5 m map of a few
//! spheres.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use nalgebra::Vector3;
use world::geometry::{Primitive, Sphere};

use super::{DroneState, PlanRequest, Planner, PlannerConfig};
use crate::actor::{self, ActorSample};
use crate::grid::GridSpec;
use crate::sdf::SignedDistanceMap;
use crate::shot::{Shot, ShotParams, ShotScale};

pub(super) struct Scene {
    pub forecast: Vec<ActorSample>,
    pub shot: Shot,
    pub drone: DroneState,
    pub map: Arc<SignedDistanceMap>,
}

impl Scene {
    /// The scene with no obstacle.
    pub fn open() -> Self {
        Self::with_spheres(&[])
    }

    /// The scene with spheres `(centre, radius)`.
    pub fn with_spheres(spheres: &[([f64; 3], f64)]) -> Self {
        let forecast = actor::from_timed_positions(&[
            (0.0, Vector3::new(0.0, 0.0, 1.0)),
            (12.0, Vector3::new(24.0, 0.0, 1.0)),
        ]);
        let shot = Shot::Static {
            params: ShotParams {
                scale: ShotScale::Fraction(0.25),
                phi_rel_rad: FRAC_PI_2,
                theta_rel_rad: 0.3,
                screen_x: 0.5,
                screen_y: 0.5,
            },
        };
        let framing = PlannerConfig::default().framing;
        let drone = DroneState {
            position: shot
                .geometry_at(0.0, &framing)
                .camera_position(&forecast[0].position, 0.0),
            velocity: Vector3::new(2.0, 0.0, 0.0),
        };
        let grid = GridSpec::from_bounds(
            Vector3::new(-10.0, -15.0, -2.0),
            Vector3::new(40.0, 25.0, 20.0),
            0.5,
        )
        .unwrap();
        let primitives: Vec<Primitive> = spheres
            .iter()
            .map(|&(c, radius)| {
                Primitive::Sphere(Sphere {
                    center: Vector3::from(c),
                    radius,
                })
            })
            .collect();
        let map = Arc::new(SignedDistanceMap::from_primitives(grid, &primitives, 5.0).unwrap());
        Self {
            forecast,
            shot,
            drone,
            map,
        }
    }

    pub fn request(&self) -> PlanRequest<'_> {
        PlanRequest {
            t0: 0.0,
            drone: self.drone,
            actor_forecast: &self.forecast,
            shot: &self.shot,
        }
    }

    pub fn planner(&self, config: PlannerConfig) -> Planner {
        Planner::new(self.map.clone(), config).unwrap()
    }
}
