//! Randomized sphere worlds like the paper's figure 6: an actor walking or cycling along a
//! straight or curved path, a fixed-distance side shot following it, and spheres scattered
//! over the region the actor and the ideal camera sweep.
//!
//! Every configuration has its own ChaCha8 stream keyed by (seed, sphere count, index), so a
//! world does not depend on how many others were drawn before it or on thread scheduling.
//! The rules are written out in the crate's README; they are not tuned to the results.

use std::f64::consts::PI;

use nalgebra::Vector3;
use planner::{
    ActorSample, DynamicLimits, Framing, GridSpec, Shot, ShotParams, ShotScale, SignedDistanceMap,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use world::geometry::{Primitive, Sphere};

use crate::error::EvalError;

/// The generator's fixed rules (see the README for the reasoning behind each number).
pub mod rules {
    /// Height of the actor's centre above the ground plane z = 0, m.
    pub const ACTOR_HEIGHT_M: f64 = 1.0;
    /// Actor speed range, m/s: a brisk walk to an easy bicycle ride.
    pub const SPEED_M_S: (f64, f64) = (1.5, 5.0);
    /// Share of configurations whose actor turns at a constant rate.
    pub const CURVED_SHARE: f64 = 0.5;
    /// Turn-rate magnitude range of a curved path, rad/s.
    pub const TURN_RATE_RAD_S: (f64, f64) = (0.05, 0.15);
    /// Sphere radius range, m.
    pub const SPHERE_RADIUS_M: (f64, f64) = (0.5, 2.5);
    /// Range of sphere centre heights, m.
    pub const SPHERE_HEIGHT_M: (f64, f64) = (0.0, 5.0);
    /// Horizontal padding of the sphere region around the actor and shot paths, m.
    pub const REGION_PADDING_M: f64 = 3.0;
    /// Required gap between a sphere and the actor's body (a ball of the planner's actor
    /// radius around its centre path), m.
    pub const ACTOR_GAP_M: f64 = 0.5;
    /// Required gap between a sphere and the drone's body at its start, m.
    pub const DRONE_START_GAP_M: f64 = 1.0;
    /// Radius of the actor's body the spheres keep clear of, m (the planner's default).
    pub const ACTOR_RADIUS_M: f64 = 1.0;
    /// Radius of the drone's body at the start, m (the planner's default).
    pub const DRONE_RADIUS_M: f64 = 0.5;
    /// Rejection-sampling attempts per sphere before the world is declared infeasible.
    pub const MAX_ATTEMPTS: usize = 100_000;
    /// Spacing of the path samples the sphere rules are checked against, s.
    pub const CHECK_DT_S: f64 = 0.05;
    /// The shot: line of action on the actor's left (rad), slight tilt from above (rad),
    /// the actor filling 20 % of the frame height (7.8 m with the default framing).
    pub const SHOT_PHI_REL_RAD: f64 = std::f64::consts::FRAC_PI_2;
    pub const SHOT_THETA_REL_RAD: f64 = 0.2;
    pub const SHOT_SCALE_FRACTION: f64 = 0.2;
}

/// The actor's true motion: constant speed on a constant-curvature arc (a line when the turn
/// rate is zero) in the horizontal plane at [`rules::ACTOR_HEIGHT_M`], through `start` at t = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActorMotion {
    pub start: Vector3<f64>,
    /// Heading at t = 0, rad (ENU yaw).
    pub heading_rad: f64,
    pub speed_m_s: f64,
    /// Turn rate, rad/s, positive counter-clockwise.
    pub turn_rate_rad_s: f64,
}

impl ActorMotion {
    /// Heading at `t`, rad.
    pub fn heading_at(&self, t: f64) -> f64 {
        self.heading_rad + self.turn_rate_rad_s * t
    }

    /// Position at `t` (any `t`, also before 0), m.
    pub fn position_at(&self, t: f64) -> Vector3<f64> {
        let (h0, w, v) = (self.heading_rad, self.turn_rate_rad_s, self.speed_m_s);
        let offset = if w.abs() < 1e-12 {
            Vector3::new(h0.cos(), h0.sin(), 0.0) * (v * t)
        } else {
            let h = h0 + w * t;
            Vector3::new(h.sin() - h0.sin(), h0.cos() - h.cos(), 0.0) * (v / w)
        };
        self.start + offset
    }

    /// Velocity at `t`, m/s.
    pub fn velocity_at(&self, t: f64) -> Vector3<f64> {
        let h = self.heading_at(t);
        Vector3::new(h.cos(), h.sin(), 0.0) * self.speed_m_s
    }

    /// True samples `dt` apart from `t0` to `t1` inclusive: the perfect forecast.
    pub fn samples(&self, t0: f64, t1: f64, dt: f64) -> Vec<ActorSample> {
        let n = ((t1 - t0) / dt).round() as usize;
        (0..=n)
            .map(|i| {
                let t = t0 + i as f64 * dt;
                ActorSample {
                    t,
                    position: self.position_at(t),
                    velocity: self.velocity_at(t),
                }
            })
            .collect()
    }
}

/// The shot every configuration films: a static side shot at a fixed distance.
pub fn table1_shot() -> Shot {
    Shot::Static {
        params: ShotParams {
            scale: ShotScale::Fraction(rules::SHOT_SCALE_FRACTION),
            phi_rel_rad: rules::SHOT_PHI_REL_RAD,
            theta_rel_rad: rules::SHOT_THETA_REL_RAD,
            screen_x: 0.5,
            screen_y: 0.5,
        },
    }
}

/// One randomized configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct World {
    pub spheres: usize,
    pub index: usize,
    pub actor: ActorMotion,
    /// The actor's path runs over `[0, duration_s]`.
    pub duration_s: f64,
    /// Sphere centres and radii, m.
    pub obstacles: Vec<SphereSpec>,
    /// Where the drone starts (on the ideal shot path at t = 0), m.
    pub drone_start: Vector3<f64>,
    /// Corners of the region the sphere centres were drawn in, m.
    pub region_min: Vector3<f64>,
    pub region_max: Vector3<f64>,
}

/// A sphere as written to the JSON output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SphereSpec {
    pub center: Vector3<f64>,
    pub radius: f64,
}

impl World {
    /// The planner's distance map of the spheres, covering every sphere with a margin; the
    /// planner treats space beyond the grid as free, which it is.
    pub fn distance_map(
        &self,
        voxel_size_m: f64,
        truncation_m: f64,
    ) -> Result<SignedDistanceMap, EvalError> {
        let margin = Vector3::repeat(rules::SPHERE_RADIUS_M.1 + 1.0);
        let map_error = |source| EvalError::Map {
            spheres: self.spheres,
            index: self.index,
            source,
        };
        let grid = GridSpec::from_bounds(
            self.region_min - margin,
            self.region_max + margin,
            voxel_size_m,
        )
        .map_err(map_error)?;
        SignedDistanceMap::from_primitives(grid, &self.primitives(), truncation_m)
            .map_err(map_error)
    }

    /// The obstacles as exact primitives (for the map and the metrics).
    pub fn primitives(&self) -> Vec<Primitive> {
        self.obstacles
            .iter()
            .map(|s| {
                Primitive::Sphere(Sphere {
                    center: s.center,
                    radius: s.radius,
                })
            })
            .collect()
    }
}

/// `ξ_shot` at `t` for the true actor: the shot's geometry (the planner's definition) placed
/// around the true position and heading, not around a forecast.
pub fn ideal_camera(actor: &ActorMotion, shot: &Shot, framing: &Framing, t: f64) -> Vector3<f64> {
    shot.geometry_at(t, framing)
        .camera_position(&actor.position_at(t), actor.heading_at(t))
}

/// The key of one configuration's random streams; `purpose` separates the world's draws from
/// the GPS noise of the receding-horizon mode.
fn stream_key(seed: u64, spheres: usize, index: usize, purpose: u8) -> [u8; 32] {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(spheres as u64).to_le_bytes());
    key[16..24].copy_from_slice(&(index as u64).to_le_bytes());
    key[24] = purpose;
    key
}

/// The per-configuration world stream: independent of every other configuration.
fn stream(seed: u64, spheres: usize, index: usize) -> ChaCha8Rng {
    ChaCha8Rng::from_seed(stream_key(seed, spheres, index, 0))
}

/// The seed of the GPS noise of configuration `index` (shared by both cost settings).
pub fn noise_seed(seed: u64, spheres: usize, index: usize) -> [u8; 32] {
    stream_key(seed, spheres, index, 1)
}

/// Draws configuration `index` with `spheres` spheres, the actor moving for `duration_s`
/// filmed with `shot` (which decides where the drone starts and the region spheres fill).
pub fn generate(
    seed: u64,
    spheres: usize,
    index: usize,
    duration_s: f64,
    shot: &Shot,
    framing: &Framing,
) -> Result<World, EvalError> {
    let mut rng = stream(seed, spheres, index);
    let speed = rng.random_range(rules::SPEED_M_S.0..=rules::SPEED_M_S.1);
    let heading = rng.random_range(-PI..PI);
    let curved = rng.random_bool(rules::CURVED_SHARE);
    let rate = rng.random_range(rules::TURN_RATE_RAD_S.0..=rules::TURN_RATE_RAD_S.1);
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let actor = ActorMotion {
        start: Vector3::new(0.0, 0.0, rules::ACTOR_HEIGHT_M),
        heading_rad: heading,
        speed_m_s: speed,
        turn_rate_rad_s: if curved { sign * rate } else { 0.0 },
    };

    let steps = (duration_s / rules::CHECK_DT_S).round() as usize;
    let times: Vec<f64> = (0..=steps).map(|i| i as f64 * rules::CHECK_DT_S).collect();
    let actor_path: Vec<Vector3<f64>> = times.iter().map(|&t| actor.position_at(t)).collect();
    let shot_path: Vec<Vector3<f64>> = times
        .iter()
        .map(|&t| ideal_camera(&actor, shot, framing, t))
        .collect();
    let drone_start = shot_path[0];
    // Where the drone, starting on the shot at the shot's speed, would come to rest braking at
    // the vehicle's acceleration limit: no sphere may stand in that path either.
    let start_velocity = (shot_path[1] - shot_path[0]) / rules::CHECK_DT_S;
    let stopping_m =
        start_velocity.norm_squared() / (2.0 * DynamicLimits::default().max_acceleration_m_s2);
    let drone_stop = start_velocity
        .try_normalize(1e-9)
        .map_or(drone_start, |d| drone_start + d * stopping_m);

    let (mut lo, mut hi) = (actor_path[0], actor_path[0]);
    for p in actor_path.iter().chain(&shot_path) {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let pad = rules::REGION_PADDING_M;
    let region_min = Vector3::new(lo.x - pad, lo.y - pad, rules::SPHERE_HEIGHT_M.0);
    let region_max = Vector3::new(hi.x + pad, hi.y + pad, rules::SPHERE_HEIGHT_M.1);

    let mut obstacles = Vec::with_capacity(spheres);
    for _ in 0..spheres {
        let mut placed = None;
        for _ in 0..rules::MAX_ATTEMPTS {
            let center = Vector3::new(
                rng.random_range(region_min.x..=region_max.x),
                rng.random_range(region_min.y..=region_max.y),
                rng.random_range(region_min.z..=region_max.z),
            );
            let radius = rng.random_range(rules::SPHERE_RADIUS_M.0..=rules::SPHERE_RADIUS_M.1);
            if sphere_allowed(&center, radius, &actor_path, &drone_start, &drone_stop) {
                placed = Some(SphereSpec { center, radius });
                break;
            }
        }
        obstacles.push(placed.ok_or(EvalError::InfeasibleWorld {
            spheres,
            index,
            placed: obstacles.len(),
        })?);
    }
    Ok(World {
        spheres,
        index,
        actor,
        duration_s,
        obstacles,
        drone_start,
        region_min,
        region_max,
    })
}

/// The feasibility rule: a sphere keeps [`rules::ACTOR_GAP_M`] from the actor's body along the
/// whole path and [`rules::DRONE_START_GAP_M`] from the drone's body along its braking path at
/// the start (`drone_start` to `drone_stop`): a drone that starts too fast to stop before a
/// sphere at the vehicle's limits tests no planner.
fn sphere_allowed(
    center: &Vector3<f64>,
    radius: f64,
    actor_path: &[Vector3<f64>],
    drone_start: &Vector3<f64>,
    drone_stop: &Vector3<f64>,
) -> bool {
    let actor_keep = radius + rules::ACTOR_RADIUS_M + rules::ACTOR_GAP_M;
    let drone_keep = radius + rules::DRONE_RADIUS_M + rules::DRONE_START_GAP_M;
    point_segment_distance(center, drone_start, drone_stop) >= drone_keep
        && actor_path
            .windows(2)
            .all(|w| point_segment_distance(center, &w[0], &w[1]) >= actor_keep)
}

fn point_segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = b - a;
    let t = if d.norm_squared() > 0.0 {
        ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(seed: u64, spheres: usize, index: usize) -> World {
        generate(
            seed,
            spheres,
            index,
            10.0,
            &table1_shot(),
            &Framing::default(),
        )
        .unwrap()
    }

    #[test]
    fn same_seed_gives_the_same_world_and_another_seed_a_different_one() {
        let a = draw(7, 20, 3);
        let b = draw(7, 20, 3);
        let c = draw(8, 20, 3);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn a_sphere_in_the_drones_braking_path_at_the_start_is_not_allowed() {
        let far_actor = [Vector3::new(0.0, 50.0, 1.0), Vector3::new(1.0, 50.0, 1.0)];
        let (start, stop) = (Vector3::zeros(), Vector3::new(3.1, 0.0, 0.0));
        // 2.5 m ahead of the start, 0.6 m off the path: clear of the start's 2 m bubble, in the
        // way of the stop.
        let ahead = Vector3::new(2.5, 0.6, 0.0);
        assert!((ahead - start).norm() - 0.5 >= 0.5 + rules::DRONE_START_GAP_M);
        assert!(!sphere_allowed(&ahead, 0.5, &far_actor, &start, &stop));
        assert!(sphere_allowed(
            &Vector3::new(-3.0, 0.0, 0.0),
            0.5,
            &far_actor,
            &start,
            &stop
        ));
    }

    #[test]
    fn spheres_keep_clear_of_the_actor_path_and_the_drone_start() {
        for index in 0..10 {
            let w = draw(1, 40, index);
            assert_eq!(w.obstacles.len(), 40);
            for s in &w.obstacles {
                assert!((s.center - w.drone_start).norm() > s.radius + rules::DRONE_RADIUS_M);
                for i in 0..=100 {
                    let a = w.actor.position_at(i as f64 * 0.1);
                    assert!((s.center - a).norm() > s.radius + rules::ACTOR_RADIUS_M);
                }
            }
        }
    }

    #[test]
    fn actor_velocity_is_the_derivative_of_its_position_on_a_curve() {
        let m = ActorMotion {
            start: Vector3::new(0.0, 0.0, 1.0),
            heading_rad: 0.3,
            speed_m_s: 3.0,
            turn_rate_rad_s: 0.1,
        };
        let h = 1e-5;
        let fd = (m.position_at(4.0 + h) - m.position_at(4.0 - h)) / (2.0 * h);
        assert!((fd - m.velocity_at(4.0)).norm() < 1e-6);
    }
}
