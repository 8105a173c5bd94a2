//! Shared by the planner's behaviour tests and its benchmark (included there with `#[path]`): the
//! bounds of the small test worlds, and the scene both plan in — a side shot of an actor walking
//! east, with the drone starting on that shot — so the benchmark times what the tests check.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;
use planner::{
    actor, ActorSample, DroneState, Framing, GridSpec, PlanRequest, Shot, ShotParams, ShotScale,
};

/// [m/s] The walking actor's speed, eastward.
pub const ACTOR_SPEED_M_S: f64 = 2.0;

/// The test worlds' bounds, ENU (-10, -15, -2) to (40, 25, 20) m, in voxels of `voxel_m`.
pub fn world_grid(voxel_m: f64) -> GridSpec {
    GridSpec::from_bounds(
        Vector3::new(-10.0, -15.0, -2.0),
        Vector3::new(40.0, 25.0, 20.0),
        voxel_m,
    )
    .unwrap()
}

/// A side shot of an actor walking east along y = 0 at 1 m height.
pub fn side_shot() -> Shot {
    Shot::Static {
        params: ShotParams {
            scale: ShotScale::Fraction(0.2),
            phi_rel_rad: FRAC_PI_2,
            theta_rel_rad: 0.15,
            screen_x: 0.5,
            screen_y: 0.5,
        },
    }
}

/// The actor walking east from the origin at 1 m height for 12 s.
pub fn walking_actor() -> Vec<ActorSample> {
    actor::from_timed_positions(&[
        (0.0, Vector3::new(0.0, 0.0, 1.0)),
        (12.0, Vector3::new(12.0 * ACTOR_SPEED_M_S, 0.0, 1.0)),
    ])
}

/// The drone at `shot`'s camera position for the actor's first sample, already keeping pace
/// with the walking actor.
pub fn drone_on_shot(shot: &Shot, forecast: &[ActorSample], framing: &Framing) -> DroneState {
    DroneState {
        position: shot
            .geometry_at(0.0, framing)
            .camera_position(&forecast[0].position, 0.0),
        velocity: Vector3::new(ACTOR_SPEED_M_S, 0.0, 0.0),
    }
}

/// The plan request at t = 0 s from `drone`.
pub fn request_at_start<'a>(
    drone: DroneState,
    forecast: &'a [ActorSample],
    shot: &'a Shot,
) -> PlanRequest<'a> {
    PlanRequest {
        t0: 0.0,
        drone,
        actor_forecast: forecast,
        shot,
    }
}
