//! The score of a simulated flight (`cinepilot sim`'s report) from the simulator's ground truth,
//! in exact geometry (not the planner's map): collisions, clearance, the actor's visibility, the
//! distance to the ideal shot, and the speed, acceleration and jerk the drone flew with. Built
//! from the same per-sample measures as the Table-1 metrics.

use serde::Serialize;
use world::WorldMap;

use super::{actor_visible, clearance_m, shot_is_free, PathSample, Spread};

/// Scoring settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScoreConfig {
    /// [m] the drone's body radius: closer than this to an obstacle is a collision.
    pub drone_radius_m: f64,
    /// [m] within this of the ideal shot counts as "on the shot".
    pub on_shot_m: f64,
}

impl Default for ScoreConfig {
    fn default() -> Self {
        Self {
            drone_radius_m: 0.5,
            on_shot_m: 3.0,
        }
    }
}

/// The scores of one flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightScore {
    pub samples: usize,
    pub duration_s: f64,
    /// Separate entries into an obstacle's drone-radius shell (or below the ground).
    pub collisions: usize,
    /// [s] total time spent in collision.
    pub collision_time_s: f64,
    /// [s] flight times at which a collision began.
    pub collision_times_s: Vec<f64>,
    /// [m] smallest distance between the drone's centre and an obstacle surface (infinite in an
    /// empty world: then `null` in JSON).
    pub min_clearance_m: Option<f64>,
    /// [m] lowest height above the ground.
    pub min_height_above_ground_m: f64,
    /// Share of samples at which the segment from the drone to the actor's centre meets no
    /// obstacle and stays above the ground.
    pub visibility: f64,
    /// [m] distance from the drone to the ideal shot position.
    pub distance_to_shot_m: Spread,
    /// Share of samples within `on_shot_m` of the ideal shot.
    pub on_shot: f64,
    /// [m] the same over the samples where the ideal position itself is free (the drone fits
    /// there and sees the actor from it): where no obstacle forbids the shot.
    pub distance_to_free_shot_m: Spread,
    /// Share of samples at which the ideal position was free.
    pub shot_free: f64,
    pub speed_m_s: Spread,
    pub acceleration_m_s2: Spread,
    /// [m/s³] from differences of the true acceleration.
    pub jerk_m_s3: Spread,
}

/// Scores `samples` (truth with the ideal shot position at each) in `world`.
pub fn score_flight(world: &WorldMap, samples: &[PathSample], config: &ScoreConfig) -> FlightScore {
    let n = samples.len();
    let mut collisions = Vec::new();
    let mut collision_time = 0.0;
    let mut in_collision = false;
    let mut min_clearance = f64::INFINITY;
    let mut min_height = f64::INFINITY;
    let (mut visible, mut on_shot, mut free) = (0usize, 0usize, 0usize);
    let mut dist = Vec::with_capacity(n);
    let mut dist_free = Vec::new();
    let mut speed = Vec::with_capacity(n);
    let mut acc = Vec::with_capacity(n);
    let mut jerk = Vec::with_capacity(n);
    for (i, s) in samples.iter().enumerate() {
        let clearance = clearance_m(world, &s.drone_m);
        let height = world.height_above_ground(&s.drone_m);
        min_clearance = min_clearance.min(clearance);
        min_height = min_height.min(height);
        let colliding = clearance < config.drone_radius_m || height < -0.05;
        if colliding && !in_collision {
            collisions.push(s.t_s);
        }
        if colliding && i > 0 {
            collision_time += s.t_s - samples[i - 1].t_s;
        }
        in_collision = colliding;
        if actor_visible(world, &s.drone_m, &s.actor_centre_m) {
            visible += 1;
        }
        let d = s.shot_distance_m();
        dist.push(d);
        if d <= config.on_shot_m {
            on_shot += 1;
        }
        if shot_is_free(world, &s.ideal_m, &s.actor_centre_m, config.drone_radius_m) {
            free += 1;
            dist_free.push(d);
        }
        speed.push(s.drone_vel_m_s.norm());
        acc.push(s.drone_acc_m_s2.norm());
        if i > 0 {
            let dt = s.t_s - samples[i - 1].t_s;
            if dt > 1e-6 {
                jerk.push((s.drone_acc_m_s2 - samples[i - 1].drone_acc_m_s2).norm() / dt);
            }
        }
    }
    let share = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    FlightScore {
        samples: n,
        duration_s: match (samples.first(), samples.last()) {
            (Some(a), Some(b)) => b.t_s - a.t_s,
            _ => 0.0,
        },
        collisions: collisions.len(),
        collision_time_s: collision_time,
        collision_times_s: collisions,
        min_clearance_m: min_clearance.is_finite().then_some(min_clearance),
        min_height_above_ground_m: if n == 0 { 0.0 } else { min_height },
        visibility: share(visible),
        distance_to_shot_m: Spread::of(&dist),
        on_shot: share(on_shot),
        distance_to_free_shot_m: Spread::of(&dist_free),
        shot_free: share(free),
        speed_m_s: Spread::of(&speed),
        acceleration_m_s2: Spread::of(&acc),
        jerk_m_s3: Spread::of(&jerk),
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::metrics::tests::balls;

    fn world_with_sphere(c: [f64; 3], radius: f64) -> WorldMap {
        balls(&[(c[0], c[1], c[2], radius)])
    }

    /// A sample whose ideal position is the drone's own.
    fn sample(t: f64, drone: [f64; 3], actor: [f64; 3]) -> PathSample {
        PathSample {
            t_s: t,
            drone_m: drone.into(),
            drone_vel_m_s: Vector3::new(1.0, 0.0, 0.0),
            drone_acc_m_s2: Vector3::zeros(),
            actor_centre_m: actor.into(),
            ideal_m: drone.into(),
        }
    }

    #[test]
    fn a_pass_through_a_tree_is_one_collision_and_hides_the_actor_meanwhile() {
        let world = world_with_sphere([5.0, 0.0, 5.0], 1.0);
        // The drone flies along x at 5 m height through the sphere; the actor is below it.
        let samples: Vec<_> = (0..=100)
            .map(|i| {
                let x = i as f64 * 0.1;
                sample(x, [x, 0.0, 5.0], [x, 0.0, 0.9])
            })
            .collect();
        let s = score_flight(&world, &samples, &ScoreConfig::default());
        assert_eq!(s.collisions, 1, "{s:?}");
        assert!((s.collision_times_s[0] - 3.5).abs() < 0.11);
        assert!((s.collision_time_s - 3.0).abs() < 0.15, "{s:?}");
        assert!(s.min_clearance_m.unwrap() < -0.99);
        // Hidden while the drone is above the sphere's equator-crossing chord: x in [4, 6].
        assert!(s.visibility < 0.85 && s.visibility > 0.7, "{s:?}");
        assert_eq!(s.distance_to_shot_m.max, 0.0);
        assert!(
            s.shot_free < 1.0,
            "the ideal point inside the sphere is not free"
        );
    }

    #[test]
    fn distance_to_the_shot_is_measured_and_split_where_the_shot_is_forbidden() {
        let world = world_with_sphere([0.0, 10.0, 3.0], 2.0);
        let mut samples = vec![
            sample(0.0, [0.0, 6.0, 3.0], [0.0, 0.0, 0.9]),
            sample(1.0, [4.0, 6.0, 3.0], [4.0, 0.0, 0.9]),
        ];
        // The first ideal point is inside the sphere (forbidden), the second is free.
        samples[0].ideal_m = Vector3::new(0.0, 10.0, 3.0);
        samples[1].ideal_m = Vector3::new(4.0, 8.0, 3.0);
        let s = score_flight(&world, &samples, &ScoreConfig::default());
        assert_eq!(s.collisions, 0);
        assert!((s.distance_to_shot_m.mean - 3.0).abs() < 1e-9);
        assert!((s.distance_to_free_shot_m.mean - 2.0).abs() < 1e-9);
        assert!((s.shot_free - 0.5).abs() < 1e-9);
        assert!(
            (s.on_shot - 0.5).abs() < 1e-9,
            "4 m is off the shot, 2 m on it"
        );
        assert_eq!(s.visibility, 1.0);
    }

    #[test]
    fn jerk_is_the_rate_of_change_of_acceleration() {
        let world = WorldMap::default();
        let mut samples: Vec<_> = (0..3)
            .map(|i| sample(i as f64 * 0.5, [0.0, 0.0, 5.0], [10.0, 0.0, 0.9]))
            .collect();
        samples[1].drone_acc_m_s2 = Vector3::new(1.0, 0.0, 0.0);
        samples[2].drone_acc_m_s2 = Vector3::new(1.0, 0.0, 0.0);
        let s = score_flight(&world, &samples, &ScoreConfig::default());
        assert!((s.jerk_m_s3.max - 2.0).abs() < 1e-9, "{:?}", s.jerk_m_s3);
        assert_eq!(s.min_clearance_m, None);
    }
}
