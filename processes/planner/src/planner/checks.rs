//! The first phase: a request no plan can be made from is refused before anything is written.

use super::PlanRequest;
use crate::actor;
use crate::error::PlanError;

/// Refuses a request whose forecast is invalid ([`actor::validate`]), whose drone state or start
/// time is not finite, or whose position, speed or start time is beyond any the planner serves.
/// A request it passes has finite, bounded numbers everywhere the later phases read.
pub(super) fn check_request(request: &PlanRequest) -> Result<(), PlanError> {
    actor::validate(request.actor_forecast)?;
    let finite = |v: &nalgebra::Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !(request.t0.is_finite()
        && finite(&request.drone.position)
        && finite(&request.drone.velocity))
    {
        return Err(PlanError::NotFinite {
            what: "drone state",
        });
    }
    for (what, value, max) in [
        (
            "drone position",
            request.drone.position.norm(),
            crate::map::MAX_COORDINATE_M,
        ),
        (
            "drone speed",
            request.drone.velocity.norm(),
            actor::MAX_SPEED_M_S,
        ),
        ("plan start time", request.t0.abs(), 1e12),
    ] {
        if value > max {
            return Err(PlanError::OutOfRange { what, value });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::planner::test_scene::Scene;
    use crate::planner::DroneState;

    fn checked(drone: DroneState, t0: f64) -> Result<(), PlanError> {
        let scene = Scene::open();
        check_request(&PlanRequest {
            t0,
            drone,
            ..scene.request()
        })
    }

    #[test]
    fn a_request_from_a_drone_in_the_scene_passes() {
        assert_eq!(checked(Scene::open().drone, 0.0), Ok(()));
    }

    #[test]
    fn a_drone_state_with_a_nan_is_refused_as_not_finite() {
        let mut drone = Scene::open().drone;
        drone.velocity.y = f64::NAN;
        assert_eq!(
            checked(drone, 0.0),
            Err(PlanError::NotFinite {
                what: "drone state"
            })
        );
        assert!(checked(Scene::open().drone, f64::INFINITY).is_err());
    }

    #[test]
    fn a_drone_faster_than_any_actor_or_far_off_the_map_is_refused_as_out_of_range() {
        let mut fast = Scene::open().drone;
        fast.velocity = Vector3::new(2.0 * actor::MAX_SPEED_M_S, 0.0, 0.0);
        assert!(matches!(
            checked(fast, 0.0),
            Err(PlanError::OutOfRange {
                what: "drone speed",
                ..
            })
        ));
        let mut far = Scene::open().drone;
        far.position.x = 2.0 * crate::map::MAX_COORDINATE_M;
        assert!(matches!(
            checked(far, 0.0),
            Err(PlanError::OutOfRange {
                what: "drone position",
                ..
            })
        ));
    }

    #[test]
    fn an_unordered_forecast_is_refused_before_the_drone_is_looked_at() {
        let scene = Scene::open();
        let mut forecast = scene.forecast.clone();
        forecast.swap(0, 1);
        let request = PlanRequest {
            actor_forecast: &forecast,
            ..scene.request()
        };
        assert!(matches!(
            check_request(&request),
            Err(PlanError::UnorderedForecast { .. })
        ));
    }
}
