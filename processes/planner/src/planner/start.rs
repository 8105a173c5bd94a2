//! The third phase: the trajectory the descent starts from.

use nalgebra::Vector3;

use super::PlanRequest;
use crate::trajectory::TimedTrajectory;

/// Writes the descent's starting trajectory into `xi` (one point per `ideal` point, at the
/// request's times spaced as the ideal path is). Warm: the previous plan resampled at the new
/// times, continued along a straight segment at its final velocity for the times it does not
/// cover (snapping the tail to the ideal path instead would put a jump in it that the
/// smoothness cost then spends many iterations undoing). Cold: the ideal path, offset so it
/// starts at the drone and the offset fading out linearly over the horizon (also used when the
/// previous plan does not [`cover`](covers) `t0`). Either way point 0 is the drone's position.
pub(super) fn initial_trajectory(
    request: &PlanRequest,
    dt: f64,
    ideal: &[Vector3<f64>],
    warm_start: Option<&TimedTrajectory>,
    xi: &mut [f64],
) {
    let n = ideal.len();
    let start = request.drone.position;
    for i in 0..n {
        let t = request.t0 + i as f64 * dt;
        let p = match warm_start {
            Some(prev) if covers(prev, request.t0) => {
                if t <= prev.end_time() {
                    prev.position_at(t)
                } else {
                    let last = prev.positions.len() - 1;
                    prev.positions[last] + prev.velocities[last] * (t - prev.end_time())
                }
            }
            _ => {
                let fade = 1.0 - i as f64 / (n - 1) as f64;
                ideal[i] + (start - ideal[0]) * fade
            }
        };
        let p = if i == 0 { start } else { p };
        xi[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
    }
}

/// Whether `previous` can warm-start a plan at `t0`: it must have begun by then and not yet
/// ended (a stale plan extrapolated for seconds would start the descent far from anything).
fn covers(previous: &TimedTrajectory, t0: f64) -> bool {
    previous.positions.len() >= 3 && previous.t0 <= t0 && t0 < previous.end_time()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::point;
    use crate::planner::test_scene::Scene;

    const DT: f64 = 0.1;

    fn start(warm: Option<&TimedTrajectory>, t0: f64) -> (Vec<Vector3<f64>>, Vec<f64>) {
        let scene = Scene::open();
        let ideal: Vec<Vector3<f64>> = (0..11).map(|i| Vector3::new(i as f64, 5.0, 3.0)).collect();
        let mut xi = vec![f64::NAN; 3 * ideal.len()];
        let request = PlanRequest {
            t0,
            ..scene.request()
        };
        initial_trajectory(&request, DT, &ideal, warm, &mut xi);
        (ideal, xi)
    }

    /// A previous plan flying east at 1 m/s from (0, 2, 3) for 0.4 s.
    fn eastward_for_0_4_s() -> TimedTrajectory {
        let positions = (0..5).map(|i| Vector3::new(0.1 * i as f64, 2.0, 3.0));
        TimedTrajectory::from_positions(0.0, DT, positions.collect())
    }

    #[test]
    fn a_cold_start_begins_at_the_drone_and_ends_on_the_ideal_path() {
        let (ideal, xi) = start(None, 0.0);
        let drone = Scene::open().drone.position;
        assert_eq!(point(&xi, 0), drone);
        assert!((point(&xi, 10) - ideal[10]).norm() < 1e-12);
        // Halfway, half the offset is left.
        let half = ideal[5] + (drone - ideal[0]) * 0.5;
        assert!((point(&xi, 5) - half).norm() < 1e-12);
    }

    #[test]
    fn a_warm_start_follows_the_previous_plan_and_continues_it_past_its_end() {
        let previous = eastward_for_0_4_s();
        let (_, xi) = start(Some(&previous), 0.1);
        assert_eq!(point(&xi, 0), Scene::open().drone.position);
        assert!((point(&xi, 2) - Vector3::new(0.3, 2.0, 3.0)).norm() < 1e-9);
        // 0.6 s past its end at 0.4 s, 1 m/s further east.
        let tail = point(&xi, 9);
        assert!((tail - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-9, "{tail}");
    }

    #[test]
    fn a_previous_plan_that_ended_before_the_start_is_not_used() {
        let previous = eastward_for_0_4_s();
        assert_eq!(start(Some(&previous), 2.0).1, start(None, 2.0).1);
    }
}
