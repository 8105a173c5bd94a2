//! Scores a flight from the simulator's ground truth, in exact geometry (not the planner's map):
//! collisions, clearance, the actor's visibility, the distance to the ideal shot, and the speed,
//! acceleration and jerk the drone flew with.

use nalgebra::Vector3;
use serde::Serialize;

use world::WorldMap;

/// One instant of the flight, from `sim_truth`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// [s] since the start of the flight.
    pub t_s: f64,
    pub drone_m: Vector3<f64>,
    pub drone_vel_m_s: Vector3<f64>,
    pub drone_acc_m_s2: Vector3<f64>,
    /// The actor's centre (its ground point raised by half its height).
    pub actor_centre_m: Vector3<f64>,
}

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

/// Mean, median, 90th percentile and maximum of a series.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Spread {
    pub mean: f64,
    pub median: f64,
    pub p90: f64,
    pub max: f64,
}

impl Spread {
    /// Of `values` (all zeros when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
        Self {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            median: q(0.5),
            p90: q(0.9),
            max: v[v.len() - 1],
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

/// Scores `samples` against `ideal` (the ideal shot position at each sample) in `world`.
pub fn score(
    world: &WorldMap,
    samples: &[TruthSample],
    ideal: &[Vector3<f64>],
    config: &ScoreConfig,
) -> FlightScore {
    assert_eq!(samples.len(), ideal.len(), "one ideal position per sample");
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
    for (i, (s, goal)) in samples.iter().zip(ideal).enumerate() {
        let clearance = world.obstacle_distance(&s.drone_m);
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
        if world.segment_is_clear(&s.drone_m, &s.actor_centre_m) {
            visible += 1;
        }
        let d = (s.drone_m - goal).norm();
        dist.push(d);
        if d <= config.on_shot_m {
            on_shot += 1;
        }
        let goal_free = world.obstacle_distance(goal) >= config.drone_radius_m
            && world.height_above_ground(goal) >= config.drone_radius_m
            && world.segment_is_clear(goal, &s.actor_centre_m);
        if goal_free {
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
    use super::*;
    use world::geometry::{Primitive, Sphere};

    fn world_with_sphere(center: [f64; 3], radius: f64) -> WorldMap {
        WorldMap {
            primitives: vec![Primitive::Sphere(Sphere {
                center: center.into(),
                radius,
            })],
            ..WorldMap::default()
        }
    }

    fn sample(t: f64, drone: [f64; 3], actor: [f64; 3]) -> TruthSample {
        TruthSample {
            t_s: t,
            drone_m: drone.into(),
            drone_vel_m_s: Vector3::new(1.0, 0.0, 0.0),
            drone_acc_m_s2: Vector3::zeros(),
            actor_centre_m: actor.into(),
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
        let ideal: Vec<_> = samples.iter().map(|s| s.drone_m).collect();
        let s = score(&world, &samples, &ideal, &ScoreConfig::default());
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
        let samples = vec![
            sample(0.0, [0.0, 6.0, 3.0], [0.0, 0.0, 0.9]),
            sample(1.0, [4.0, 6.0, 3.0], [4.0, 0.0, 0.9]),
        ];
        // The first ideal point is inside the sphere (forbidden), the second is free.
        let ideal = vec![Vector3::new(0.0, 10.0, 3.0), Vector3::new(4.0, 8.0, 3.0)];
        let s = score(&world, &samples, &ideal, &ScoreConfig::default());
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
        let ideal: Vec<_> = samples.iter().map(|s| s.drone_m).collect();
        let s = score(&world, &samples, &ideal, &ScoreConfig::default());
        assert!((s.jerk_m_s3.max - 2.0).abs() < 1e-9, "{:?}", s.jerk_m_s3);
        assert_eq!(s.min_clearance_m, None);
    }
}

/// A pinhole camera for scoring the framing: image size and vertical field of view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pinhole {
    pub width_px: f64,
    pub height_px: f64,
    pub vertical_fov_rad: f64,
}

impl Pinhole {
    /// [px] focal length (square pixels).
    pub fn focal_px(&self) -> f64 {
        0.5 * self.height_px / (0.5 * self.vertical_fov_rad).tan()
    }

    /// Pixel coordinates (origin top-left, x right, y down) of `p` (ENU) seen from a camera at
    /// `eye` with attitude `q` (camera FLU -> ENU: x along the optical axis, y left, z up), or
    /// None behind the camera.
    pub fn project(
        &self,
        eye: &Vector3<f64>,
        q: &nalgebra::UnitQuaternion<f64>,
        p: &Vector3<f64>,
    ) -> Option<(f64, f64)> {
        let c = q.inverse_transform_vector(&(p - eye));
        if c.x <= 1e-6 {
            return None;
        }
        let f = self.focal_px();
        Some((
            0.5 * self.width_px - f * c.y / c.x,
            0.5 * self.height_px - f * c.z / c.x,
        ))
    }
}

/// How well the camera framed the actor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FramingScore {
    pub frames: usize,
    /// Share of samples with the actor's centre inside the image.
    pub in_image: f64,
    /// Distance in pixels between the actor's projected centre and the desired screen position,
    /// as a fraction of the image width (samples with the actor in front of the camera).
    pub error_of_width: Spread,
}

/// Scores the framing: the actor's true centre projected with the camera's true pose against
/// the desired screen position `(sp_x, sp_y)` (fractions of width and height).
pub fn framing(
    camera: &Pinhole,
    samples: &[(Vector3<f64>, nalgebra::UnitQuaternion<f64>, Vector3<f64>)],
    desired: (f64, f64),
) -> FramingScore {
    let (mut inside, mut errors) = (0usize, Vec::with_capacity(samples.len()));
    let goal = (desired.0 * camera.width_px, desired.1 * camera.height_px);
    for (eye, q, actor) in samples {
        if let Some((u, v)) = camera.project(eye, q, actor) {
            if (0.0..camera.width_px).contains(&u) && (0.0..camera.height_px).contains(&v) {
                inside += 1;
            }
            errors.push(((u - goal.0).powi(2) + (v - goal.1).powi(2)).sqrt() / camera.width_px);
        }
    }
    FramingScore {
        frames: samples.len(),
        in_image: if samples.is_empty() {
            0.0
        } else {
            inside as f64 / samples.len() as f64
        },
        error_of_width: Spread::of(&errors),
    }
}

#[cfg(test)]
mod framing_tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    const CAM: Pinhole = Pinhole {
        width_px: 640.0,
        height_px: 480.0,
        vertical_fov_rad: std::f64::consts::FRAC_PI_3,
    };

    #[test]
    fn an_actor_straight_ahead_is_at_the_image_centre_and_one_to_the_left_is_left() {
        let eye = Vector3::new(0.0, 0.0, 2.0);
        let q = UnitQuaternion::identity(); // looking east
        let (u, v) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 0.0, 2.0))
            .unwrap();
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        let (u, _) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 1.0, 2.0))
            .unwrap();
        assert!(u < 320.0, "north of the axis is left in the image: {u}");
        let (_, v) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 0.0, 0.0))
            .unwrap();
        assert!(v > 240.0, "below the axis is down in the image: {v}");
        assert!(CAM
            .project(&eye, &q, &Vector3::new(-10.0, 0.0, 2.0))
            .is_none());
    }

    #[test]
    fn framing_error_is_a_fraction_of_the_width_and_out_of_image_frames_are_counted() {
        let eye = Vector3::new(0.0, 0.0, 2.0);
        let q = UnitQuaternion::identity();
        let f = CAM.focal_px();
        // 64 px right of the centre: 10 % of the width.
        let right = Vector3::new(10.0, -64.0 * 10.0 / f, 2.0);
        // Far outside the image.
        let outside = Vector3::new(10.0, -30.0, 2.0);
        let s = framing(&CAM, &[(eye, q, right), (eye, q, outside)], (0.5, 0.5));
        assert!((s.in_image - 0.5).abs() < 1e-9);
        assert!(
            s.error_of_width.max > 1.0,
            "the outside frame's error counts: {s:?}"
        );
        let s = framing(&CAM, &[(eye, q, right)], (0.5, 0.5));
        assert!((s.error_of_width.median - 0.1).abs() < 1e-9, "{s:?}");
    }
}
