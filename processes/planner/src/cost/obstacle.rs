//! `J_obs`: CHOMP's obstacle cost (Zucker et al. 2013, eq. 12) on the map's signed distance less
//! the drone radius, plus the actor as a moving sphere.
//!
//! `J = 1/(n-1) Σ_i s_i (c(d(q_i) - r) + c(|q_i - a_i| - r_a - r))`, with `c` the CHOMP penalty
//! and `s_i` the (floored) speed at point `i` ([`super::SpeedWeight`]). The planner's safety
//! pass may scale single points' terms by `b_i >= 1` ([`ObstacleCost::point_weights`]): each
//! point's clearance is its own constraint, with its own penalty weight.
//!
//! The gradient is the exact derivative of this sum. Differentiating the speed weight moves
//! `c_{i±1} v̂_{i±1} / (2 dt)` onto point `i`, the discrete form of `-d/dt (c v̂)`; together with
//! `s_i ∇c` that is CHOMP's functional gradient `|q̇| [(I - v̂ v̂^T) ∇c - c κ]` with the
//! workspace curvature `κ = (I - v̂ v̂^T) q̈ / |q̇|^2`, to which it converges as `dt -> 0`.

use nalgebra::Vector3;

use super::{add_point, chomp_penalty, point, SpeedWeight};
use crate::sdf::SignedDistanceMap;

#[derive(Debug, Clone, Copy)]
pub struct ObstacleCost<'a> {
    pub map: &'a SignedDistanceMap,
    /// Margin over which the penalty ramps to zero, m.
    pub epsilon: f64,
    pub drone_radius: f64,
    /// Actor positions at the trajectory's times.
    pub actor: &'a [Vector3<f64>],
    pub actor_radius: f64,
    pub speed: SpeedWeight,
    /// Multipliers `b_i` of each point's term (length `n`), raised by the safety pass where the
    /// plan is too close to the map; `None`: all 1.
    pub point_weights: Option<&'a [f64]>,
}

impl ObstacleCost<'_> {
    /// Penalty at `q` for point `i` and its gradient with respect to `q`.
    #[inline]
    fn penalty(&self, q: &Vector3<f64>, i: usize) -> (f64, Vector3<f64>) {
        let (c, mut grad) = match self
            .map
            .distance_and_gradient_below(q, self.epsilon + self.drone_radius)
        {
            Some((d, grad_d)) => {
                let (c, dc) = chomp_penalty(d - self.drone_radius, self.epsilon);
                (c, grad_d * dc)
            }
            None => (0.0, Vector3::zeros()),
        };
        let offset = q - self.actor[i];
        let dist = offset.norm();
        let (ca, dca) = chomp_penalty(dist - self.actor_radius - self.drone_radius, self.epsilon);
        if dca != 0.0 && dist > 1e-9 {
            grad += offset * (dca / dist);
        }
        (c + ca, grad)
    }

    pub fn add_value_and_gradient(&self, xi: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        let n = self.actor.len();
        let norm = 1.0 / (n - 1) as f64;
        let mut value = 0.0;
        for i in 1..n {
            let (c, grad_c) = self.penalty(&point(xi, i), i);
            if c == 0.0 {
                continue;
            }
            let (s, v) = self.speed.at(xi, i, n);
            let b = self.point_weights.map_or(1.0, |w| w[i]);
            value += norm * b * s * c;
            add_point(grad, i, &(grad_c * (weight * norm * b * s)));
            self.speed
                .add_gradient(grad, i, n, s, &v, weight * norm * b * c);
        }
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::check::{check_gradient, cluttered_map, random_trajectory};
    use crate::sdf::SignedDistanceMap;

    /// The obstacle term the tests check: 1.5 m margin, 0.4 m drone, 1 m actor sphere.
    fn test_cost<'a>(map: &'a SignedDistanceMap, actor: &'a [Vector3<f64>]) -> ObstacleCost<'a> {
        ObstacleCost {
            map,
            epsilon: 1.5,
            drone_radius: 0.4,
            actor,
            actor_radius: 1.0,
            speed: SpeedWeight {
                dt: 0.1,
                floor: 0.5,
            },
            point_weights: None,
        }
    }

    #[test]
    fn obstacle_gradient_matches_finite_differences_in_a_cluttered_map() {
        let map = cluttered_map();
        for seed in 0..4 {
            let (xi, actor) = random_trajectory(seed, 25);
            let c = test_cost(&map, &actor);
            let (value, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
            assert!(value > 0.0, "trajectory {seed} misses every obstacle");
            assert!(err < 1e-4, "seed {seed}: relative error {err}");
        }
    }

    #[test]
    fn actor_sphere_gradient_matches_finite_differences() {
        let map = cluttered_map();
        let (xi, _) = random_trajectory(7, 25);
        // The actor walks right beside the drone, inside the penalty margin of its sphere.
        let actor: Vec<Vector3<f64>> = (0..25)
            .map(|i| point(&xi, i) + Vector3::new(1.1, 0.6, -0.4 + 0.05 * i as f64))
            .collect();
        let c = test_cost(&map, &actor);
        let (_, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
        assert!(err < 1e-4, "relative error {err}");
    }

    #[test]
    fn gradient_with_per_point_weights_matches_finite_differences() {
        let map = cluttered_map();
        let (xi, actor) = random_trajectory(3, 25);
        let weights: Vec<f64> = (0..25).map(|i| 1.0 + (i % 4) as f64 * 3.0).collect();
        let c = ObstacleCost {
            point_weights: Some(&weights),
            ..test_cost(&map, &actor)
        };
        let (value, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
        let plain = test_cost(&map, &actor);
        assert!(value > plain.add_value_and_gradient(&xi, 1.0, &mut vec![0.0; xi.len()]));
        assert!(err < 1e-4, "relative error {err}");
    }
}
