//! Success metrics of a flown or planned camera path, from exact geometry only.
//!
//! Nothing here reads the planner's distance map or its costs: visibility and clearance come
//! from [`world::geometry`] against the true primitives, the shot distance from the
//! true actor's `ξ_shot`. So a planner that fooled itself (a map too coarse, a cost that
//! under-counts) shows up here.

use nalgebra::Vector3;
use serde::Serialize;
use world::geometry::{self, Primitive};

/// One time sample of a camera path with the truth it is judged against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    pub t: f64,
    /// Drone (camera) position, m.
    pub drone: Vector3<f64>,
    /// True actor centre, m.
    pub actor: Vector3<f64>,
    /// `ξ_shot` for the true actor, m.
    pub ideal: Vector3<f64>,
}

/// The metrics of one path.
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

/// Whether the actor is visible from `drone`: the closed segment from the camera to the actor's
/// centre meets no obstacle. A segment that only grazes a surface (touches it at one point)
/// counts as occluded. Ending at the centre rather than at the actor's surface makes no
/// difference in the generated worlds, where no obstacle comes within the actor's radius of
/// its centre.
pub fn actor_visible(obstacles: &[Primitive], drone: &Vector3<f64>, actor: &Vector3<f64>) -> bool {
    geometry::segment_is_clear(obstacles, drone, actor)
}

/// Scores `samples` (at least one) against `obstacles` for a drone of `drone_radius_m`.
pub fn score(obstacles: &[Primitive], samples: &[PathSample], drone_radius_m: f64) -> PathMetrics {
    let n = samples.len() as f64;
    let visible = samples
        .iter()
        .filter(|s| actor_visible(obstacles, &s.drone, &s.actor))
        .count();
    let mean_shot_distance_m = samples
        .iter()
        .map(|s| (s.drone - s.ideal).norm())
        .sum::<f64>()
        / n;
    let endpoints = samples
        .iter()
        .map(|s| geometry::signed_distance(obstacles, &s.drone));
    let between = samples
        .windows(2)
        .map(|w| geometry::segment_clearance(obstacles, &w[0].drone, &w[1].drone));
    let min_clearance_m = endpoints.chain(between).fold(f64::INFINITY, f64::min);
    PathMetrics {
        visibility: visible as f64 / n,
        mean_shot_distance_m,
        min_clearance_m,
        collision: min_clearance_m < drone_radius_m,
        forced_shot_distance_m: samples
            .iter()
            .map(|s| distance_to_free_space(obstacles, &s.ideal, drone_radius_m))
            .sum::<f64>()
            / n,
    }
}

/// Ray directions of [`distance_to_free_space`] (a Fibonacci sphere, about 0.11 rad apart).
const FREE_SPACE_RAYS: usize = 1000;

/// Distance from `p` to the nearest point at which a ball of `radius` touches no obstacle
/// (signed distance >= `radius`), m; 0 if `p` is such a point. The least, over
/// [`FREE_SPACE_RAYS`] directions, of how far the ray from `p` runs before it first leaves the
/// inflated obstacles: so an upper bound, close to the exact value for rays this dense. Each
/// ray steps by `radius - d(x)`, which the 1-Lipschitz signed distance cannot make up in less,
/// so it never steps over the first exit.
pub fn distance_to_free_space(obstacles: &[Primitive], p: &Vector3<f64>, radius: f64) -> f64 {
    let shortfall = |x: &Vector3<f64>| radius - geometry::signed_distance(obstacles, x);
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
mod tests {
    use world::geometry::Sphere;

    use super::*;

    fn ball(x: f64, y: f64, z: f64, radius: f64) -> Vec<Primitive> {
        vec![Primitive::Sphere(Sphere {
            center: Vector3::new(x, y, z),
            radius,
        })]
    }

    #[test]
    fn actor_behind_a_sphere_is_invisible() {
        let obstacles = ball(5.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(!actor_visible(
            &obstacles,
            &drone,
            &Vector3::new(10.0, 0.0, 1.0)
        ));
    }

    #[test]
    fn actor_beside_a_sphere_is_visible() {
        let obstacles = ball(5.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(actor_visible(
            &obstacles,
            &drone,
            &Vector3::new(10.0, 3.0, 1.0)
        ));
        assert!(actor_visible(
            &obstacles,
            &drone,
            &Vector3::new(0.0, 10.0, 1.0)
        ));
    }

    #[test]
    fn segment_grazing_a_sphere_counts_as_occluded() {
        // The segment y = 0 touches the unit sphere at (0, 1, 0) only at its closest point.
        let obstacles = ball(0.0, 1.0, 0.0, 1.0);
        let (drone, actor) = (Vector3::new(-5.0, 0.0, 0.0), Vector3::new(5.0, 0.0, 0.0));
        assert!(!actor_visible(&obstacles, &drone, &actor));
        let just_clear = Vector3::new(0.0, -1e-9, 0.0);
        assert!(actor_visible(
            &obstacles,
            &(drone + just_clear),
            &(actor + just_clear)
        ));
    }

    #[test]
    fn sphere_beyond_the_actor_does_not_occlude() {
        let obstacles = ball(12.0, 0.0, 1.0, 1.0);
        let drone = Vector3::new(0.0, 0.0, 1.0);
        assert!(actor_visible(
            &obstacles,
            &drone,
            &Vector3::new(10.0, 0.0, 1.0)
        ));
    }

    #[test]
    fn shot_inside_a_sphere_is_forced_out_to_its_inflated_surface() {
        let obstacles = ball(0.0, 0.0, 0.0, 2.0);
        let at = |x: f64| distance_to_free_space(&obstacles, &Vector3::new(x, 0.0, 0.0), 0.5);
        assert!((at(0.0) - 2.5).abs() < 1e-3, "{}", at(0.0));
        assert!((at(1.5) - 1.0).abs() < 1e-2, "{}", at(1.5));
        assert!((at(2.2) - 0.3).abs() < 1e-2, "{}", at(2.2));
        assert_eq!(at(2.6), 0.0);
    }

    #[test]
    fn free_space_between_two_overlapping_spheres_is_found_around_both() {
        // Two unit spheres 1 m apart along x; inflated by 0.5 they overlap. From the midpoint
        // the nearest place the drone fits is sideways, beyond the pinch (sqrt(1.5² - 0.5²)).
        let mut obstacles = ball(-0.5, 0.0, 0.0, 1.0);
        obstacles.extend(ball(0.5, 0.0, 0.0, 1.0));
        let d = distance_to_free_space(&obstacles, &Vector3::zeros(), 0.5);
        let exact = (1.5f64.powi(2) - 0.25).sqrt();
        assert!(d >= exact - 1e-3 && d < exact + 0.02, "{d} vs {exact}");
    }

    #[test]
    fn path_through_a_sphere_between_samples_is_a_collision() {
        let obstacles = ball(5.0, 0.0, 0.0, 1.0);
        let sample = |x: f64| PathSample {
            t: x,
            drone: Vector3::new(x, 0.0, 0.0),
            actor: Vector3::new(x, -20.0, 0.0),
            ideal: Vector3::new(x, 1.0, 0.0),
        };
        let m = score(&obstacles, &[sample(0.0), sample(10.0)], 0.5);
        assert!(m.collision);
        assert!((m.min_clearance_m + 1.0).abs() < 1e-9);
        assert!((m.mean_shot_distance_m - 1.0).abs() < 1e-12);
        assert_eq!(m.visibility, 1.0);
    }
}
