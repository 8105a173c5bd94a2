//! Success metrics of a flown or planned camera path, from exact geometry only: the one set of
//! measures that both the Table-1 evaluation and `cinepilot sim`'s flight report score with.
//!
//! Nothing here reads the planner's distance map or its costs: visibility and clearance come
//! from the world's true primitives and terrain ([`WorldMap`]), the shot distance from the true
//! actor's `ξ_shot`. So a planner that fooled itself (a map too coarse, a cost that
//! under-counts) shows up here.
//!
//! Per sample: [`actor_visible`], [`clearance_m`], [`shot_is_free`], [`distance_to_free_space`].
//! Summaries: [`PathMetrics`] (one Table-1 run, below), [`FlightScore`] (a simulated flight)
//! and [`FramingScore`] (the camera's framing), with [`Spread`] for a series.

mod flight_score;
mod framing;

pub use flight_score::{score_flight, FlightScore, ScoreConfig};
pub use framing::{framing, FramingScore, Pinhole};

use nalgebra::Vector3;
use serde::Serialize;
use world::geometry;
use world::WorldMap;

/// One instant of a camera path with the truth it is judged against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    /// [s] on the path's clock (Table 1: the plan's; a flight: since its start).
    pub t_s: f64,
    /// [m] drone (camera) position.
    pub drone_m: Vector3<f64>,
    pub drone_vel_m_s: Vector3<f64>,
    pub drone_acc_m_s2: Vector3<f64>,
    /// [m] the true actor's centre.
    pub actor_centre_m: Vector3<f64>,
    /// [m] `ξ_shot` for the true actor: where the shot wants the camera.
    pub ideal_m: Vector3<f64>,
}

impl PathSample {
    /// [m] from the drone to `ξ_shot`.
    pub fn shot_distance_m(&self) -> f64 {
        (self.drone_m - self.ideal_m).norm()
    }
}

/// Whether the actor is visible from `drone`: the closed segment from the camera to the actor's
/// centre meets no obstacle and stays above the ground. A segment that only grazes a surface
/// (touches it at one point) counts as occluded. Ending at the centre rather than at the actor's
/// surface makes no difference in the generated worlds, where no obstacle comes within the
/// actor's radius of its centre.
pub fn actor_visible(world: &WorldMap, drone: &Vector3<f64>, actor: &Vector3<f64>) -> bool {
    world.segment_is_clear(drone, actor)
}

/// [m] from `p` to the nearest obstacle surface (negative inside one; infinite in an empty
/// world). The ground is not an obstacle here: [`WorldMap::height_above_ground`] measures it.
pub fn clearance_m(world: &WorldMap, p: &Vector3<f64>) -> f64 {
    world.obstacle_distance(p)
}

/// [m] the smallest clearance anywhere on the piecewise-linear path through `points`: at the
/// points, and between them against the exact primitives (so a path cannot step over a thin
/// obstacle between two samples).
pub fn path_clearance_m(world: &WorldMap, points: impl Iterator<Item = Vector3<f64>>) -> f64 {
    let mut min = f64::INFINITY;
    let mut previous: Option<Vector3<f64>> = None;
    for p in points {
        min = min.min(clearance_m(world, &p));
        if let Some(a) = previous {
            min = min.min(geometry::segment_clearance(&world.primitives, &a, &p));
        }
        previous = Some(p);
    }
    min
}

/// Whether the ideal position `ideal` is free for a drone of `drone_radius_m`: its body fits
/// there (clear of obstacles and the ground) and it sees the actor from it. Where it is not, no
/// obstacle-respecting path can be on the shot.
pub fn shot_is_free(
    world: &WorldMap,
    ideal: &Vector3<f64>,
    actor: &Vector3<f64>,
    drone_radius_m: f64,
) -> bool {
    clearance_m(world, ideal) >= drone_radius_m
        && world.height_above_ground(ideal) >= drone_radius_m
        && actor_visible(world, ideal, actor)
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

/// The metrics of one Table-1 path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathMetrics {
    /// Share of samples from which the actor is visible, 0..1.
    pub visibility: f64,
    /// Mean distance from the drone to `ξ_shot`, m.
    pub mean_shot_distance_m: f64,
    /// Smallest distance from the drone's centre to an obstacle surface anywhere on the
    /// piecewise-linear path between samples, m (negative: inside).
    pub min_clearance_m: f64,
    /// Whether the drone's body (a ball of the drone radius) touched an obstacle.
    pub collision: bool,
    /// Mean over samples of the distance from `ξ_shot` to the nearest point where the drone's
    /// body fits ([`distance_to_free_space`]), m: the part of the shot distance that no
    /// collision-free path can avoid, however it is optimised.
    pub forced_shot_distance_m: f64,
}

/// Scores `samples` (at least one) in `world` for a drone of `drone_radius_m`.
pub fn score(world: &WorldMap, samples: &[PathSample], drone_radius_m: f64) -> PathMetrics {
    let n = samples.len() as f64;
    let visible = samples
        .iter()
        .filter(|s| actor_visible(world, &s.drone_m, &s.actor_centre_m))
        .count();
    let mean_shot_distance_m = samples.iter().map(PathSample::shot_distance_m).sum::<f64>() / n;
    let min_clearance_m = path_clearance_m(world, samples.iter().map(|s| s.drone_m));
    PathMetrics {
        visibility: visible as f64 / n,
        mean_shot_distance_m,
        min_clearance_m,
        collision: min_clearance_m < drone_radius_m,
        forced_shot_distance_m: samples
            .iter()
            .map(|s| distance_to_free_space(world, &s.ideal_m, drone_radius_m))
            .sum::<f64>()
            / n,
    }
}

/// Ray directions of [`distance_to_free_space`] (a Fibonacci sphere, about 0.11 rad apart).
const FREE_SPACE_RAYS: usize = 1000;

/// Distance from `p` to the nearest point at which a ball of `radius` touches no obstacle
/// (clearance >= `radius`), m; 0 if `p` is such a point. The least, over [`FREE_SPACE_RAYS`]
/// directions, of how far the ray from `p` runs before it first leaves the inflated obstacles:
/// so an upper bound, close to the exact value for rays this dense. Each ray steps by
/// `radius - d(x)`, which the 1-Lipschitz signed distance cannot make up in less, so it never
/// steps over the first exit.
pub fn distance_to_free_space(world: &WorldMap, p: &Vector3<f64>, radius: f64) -> f64 {
    let shortfall = |x: &Vector3<f64>| radius - clearance_m(world, x);
    if shortfall(p) <= 0.0 {
        return 0.0;
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut best = f64::INFINITY;
    for k in 0..FREE_SPACE_RAYS {
        let z = 1.0 - (2 * k + 1) as f64 / FREE_SPACE_RAYS as f64;
        let rho = (1.0 - z * z).sqrt();
        let phi = golden * k as f64;
        let dir = Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
        let mut t = 0.0;
        loop {
            let gap = shortfall(&(p + dir * t));
            if gap <= 1e-4 || t >= best {
                break;
            }
            t += gap;
        }
        best = best.min(t);
    }
    best
}

#[cfg(test)]
pub(crate) mod tests {
    use world::geometry::{Primitive, Sphere};

    use super::*;

    /// A world of spheres `(x, y, z, radius)` on flat ground.
    pub(crate) fn balls(spheres: &[(f64, f64, f64, f64)]) -> WorldMap {
        WorldMap {
            primitives: spheres
                .iter()
                .map(|&(x, y, z, radius)| {
                    Primitive::Sphere(Sphere {
                        center: Vector3::new(x, y, z),
                        radius,
                    })
                })
                .collect(),
            ..WorldMap::default()
        }
    }

    fn ball(x: f64, y: f64, z: f64, radius: f64) -> WorldMap {
        balls(&[(x, y, z, radius)])
    }

    #[test]
    fn actor_behind_a_sphere_is_invisible() {
        let world = ball(5.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(!actor_visible(
            &world,
            &drone,
            &Vector3::new(10.0, 0.0, 1.0)
        ));
    }

    #[test]
    fn actor_beside_a_sphere_is_visible() {
        let world = ball(5.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(actor_visible(&world, &drone, &Vector3::new(10.0, 3.0, 1.0)));
        assert!(actor_visible(&world, &drone, &Vector3::new(0.0, 10.0, 1.0)));
    }

    #[test]
    fn segment_grazing_a_sphere_counts_as_occluded() {
        // The segment y = 0 touches the unit sphere at (0, 1, 0) only at its closest point.
        let world = ball(0.0, 1.0, 0.0, 1.0);
        let (drone, actor) = (Vector3::new(-5.0, 0.0, 0.0), Vector3::new(5.0, 0.0, 0.0));
        assert!(!actor_visible(&world, &drone, &actor));
        let just_clear = Vector3::new(0.0, -1e-9, 0.0);
        assert!(actor_visible(
            &world,
            &(drone + just_clear),
            &(actor + just_clear)
        ));
    }

    #[test]
    fn sphere_beyond_the_actor_does_not_occlude() {
        let world = ball(12.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(actor_visible(&world, &drone, &Vector3::new(10.0, 0.0, 1.0)));
    }

    #[test]
    fn shot_inside_a_sphere_is_forced_out_to_its_inflated_surface() {
        let world = ball(0.0, 0.0, 0.0, 2.0);
        let at = |x: f64| distance_to_free_space(&world, &Vector3::new(x, 0.0, 0.0), 0.5);
        assert!((at(0.0) - 2.5).abs() < 1e-3, "{}", at(0.0));
        assert!((at(1.5) - 1.0).abs() < 1e-2, "{}", at(1.5));
        assert!((at(2.2) - 0.3).abs() < 1e-2, "{}", at(2.2));
        assert_eq!(at(2.6), 0.0);
    }

    #[test]
    fn free_space_between_two_overlapping_spheres_is_found_around_both() {
        // Two unit spheres 1 m apart along x; inflated by 0.5 they overlap. From the midpoint
        // the nearest place the drone fits is sideways, beyond the pinch (sqrt(1.5² - 0.5²)).
        let world = balls(&[(-0.5, 0.0, 0.0, 1.0), (0.5, 0.0, 0.0, 1.0)]);
        let d = distance_to_free_space(&world, &Vector3::zeros(), 0.5);
        let exact = (1.5f64.powi(2) - 0.25).sqrt();
        assert!(d >= exact - 1e-3 && d < exact + 0.02, "{d} vs {exact}");
    }

    #[test]
    fn path_through_a_sphere_between_samples_is_a_collision() {
        let world = ball(5.0, 0.0, 0.0, 1.0);
        let sample = |x: f64| PathSample {
            t_s: x,
            drone_m: Vector3::new(x, 0.0, 0.0),
            drone_vel_m_s: Vector3::zeros(),
            drone_acc_m_s2: Vector3::zeros(),
            actor_centre_m: Vector3::new(x, -20.0, 0.0),
            ideal_m: Vector3::new(x, 1.0, 0.0),
        };
        let m = score(&world, &[sample(0.0), sample(10.0)], 0.5);
        assert!(m.collision);
        assert!((m.min_clearance_m + 1.0).abs() < 1e-9);
        assert!((m.mean_shot_distance_m - 1.0).abs() < 1e-12);
        assert_eq!(m.visibility, 1.0);
    }
}
