//! The planner's safety pass: how far a plan keeps from the map, and the reaction when it comes
//! too close (raising the obstacle weight of the points that do, see [`SafetyConfig`]).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::cost::point;
use crate::sdf::SignedDistanceMap;

/// The safety pass after the descent (see [`crate::Planner::plan`]).
///
/// CHOMP's penalty is linear inside an (inflated) obstacle, so `J_obs` pulls a point out with a
/// force bounded by `λ1 s_i / (n-1)` however deep it is; where `J_occ` (shortening a blocked
/// sight line) and `J_shot` push harder, the descent settles inside the drone's radius. That
/// penalty is an exact penalty of each point's constraint "clearance >= drone radius": beyond a
/// finite weight (the force the other terms exert there) its minimum is feasible. So while the
/// plan comes within `margin_m` of touching the map, the obstacle weight of the points that do
/// (both ends of each segment too close) is multiplied by `weight_factor` and the descent
/// resumed from the plan for at most `iterations` steps, up to `rounds` times. Only those
/// points' weights rise, so the rest of the plan keeps its trade-offs (raising `λ1` for the
/// whole plan pushed it away from every obstacle within `ε_obs` and lost visibility).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Clearance beyond the drone radius a plan must keep from the map, or it is re-optimised
    /// with a larger obstacle weight, m. The default covers the map's own error (half a voxel
    /// of the default 0.25 m grid, more between voxel centres).
    pub margin_m: f64,
    /// Times the weights are raised at most (0: no safety pass, only the report).
    pub rounds: usize,
    /// Factor on a too-close point's obstacle weight per round.
    pub weight_factor: f64,
    /// Descent iterations per round at most.
    pub iterations: usize,
    /// Rounds of the visibility pass at most (0: none). Where the best plan's sight line to the
    /// actor enters the map, the occlusion weight of those points is multiplied by
    /// `weight_factor` and the descent resumed for at most `iterations` steps; the result
    /// replaces the plan only if it is valid, keeps the clearance margin and hides the actor at
    /// fewer points.
    pub visibility_rounds: usize,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.25,
            rounds: 8,
            weight_factor: 4.0,
            iterations: 25,
            visibility_rounds: 3,
        }
    }
}

/// Smallest map distance along the piecewise-linear path through the points of `xi`, each
/// segment sampled at most half a voxel apart (the interpolated map is smooth within a voxel,
/// so a closer pass between samples is off by a small fraction of the voxel).
pub fn path_clearance(map: &SignedDistanceMap, xi: &[f64]) -> f64 {
    let start = map.distance(&point(xi, 0));
    (0..xi.len() / 3 - 1)
        .map(|i| segment_clearance(map, &point(xi, i), &point(xi, i + 1)))
        .fold(start, f64::min)
}

/// Smallest map distance on the segment `a`-`b` (excluding `a`), sampled at half a voxel.
fn segment_clearance(map: &SignedDistanceMap, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let step = 0.5 * map.grid().voxel_size;
    let length = (b - a).norm();
    if !length.is_finite() {
        return f64::NEG_INFINITY;
    }
    // A segment of a plan is a few metres; one of kilometres is checked more coarsely rather
    // than for ever.
    let samples = (length / step).ceil().clamp(1.0, MAX_SEGMENT_SAMPLES) as usize;
    (1..=samples)
        .map(|k| map.distance(&a.lerp(b, k as f64 / samples as f64)))
        .fold(f64::INFINITY, f64::min)
}

/// Most samples of one segment in [`segment_clearance`].
const MAX_SEGMENT_SAMPLES: f64 = 100_000.0;

/// Multiplies by `factor` the obstacle weight of both ends of every segment that comes closer
/// than `needed` to the map (the pinned start has no weight to raise).
pub fn raise_weights_near_the_map(
    map: &SignedDistanceMap,
    xi: &[f64],
    needed: f64,
    factor: f64,
    weights: &mut [f64],
) {
    let mut raised_last = false;
    for i in 0..weights.len() - 1 {
        if segment_clearance(map, &point(xi, i), &point(xi, i + 1)) < needed {
            if i > 0 && !raised_last {
                weights[i] *= factor;
            }
            weights[i + 1] *= factor;
            raised_last = true;
        } else {
            raised_last = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use world::geometry::{Primitive, Sphere};

    #[test]
    fn clearance_counts_a_sphere_cut_between_two_plan_points() {
        let grid = GridSpec::from_bounds(
            Vector3::new(-5.0, -5.0, -5.0),
            Vector3::new(5.0, 5.0, 5.0),
            0.25,
        )
        .unwrap();
        let sphere = Primitive::Sphere(Sphere {
            center: Vector3::zeros(),
            radius: 1.0,
        });
        let map = SignedDistanceMap::from_primitives(grid, &[sphere], 5.0).unwrap();
        // Both points are 2 m from the surface; the segment between them passes 0.2 m from it.
        let (a, b) = (Vector3::new(-2.7, 1.2, 0.0), Vector3::new(2.7, 1.2, 0.0));
        assert!(map.distance(&a) > 1.9 && map.distance(&b) > 1.9);
        let xi: Vec<f64> = [a, b].iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let clearance = path_clearance(&map, &xi);
        assert!((clearance - 0.2).abs() < 0.1, "clearance {clearance}");
    }
}
