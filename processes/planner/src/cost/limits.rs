//! `J_lim`: a penalty on speed, acceleration and jerk above the vehicle's limits, so the descent
//! itself steers toward plans the drone can fly (the projection in [`crate::feasible`] then only
//! has to remove what is left).
//!
//! `J = 1/(n-1) Σ_r h(|r|/L_r)` over the residuals `r` the limit check measures (each segment's
//! velocity, each point's acceleration with the virtual point `q₋₁ = q₀ - v₀ dt`, so the turn
//! away from the drone's velocity counts, and each difference of neighbouring accelerations),
//! with `h(x) = max(0, x - 1)²`: zero within the limit, so the term changes nothing in a plan
//! that keeps to it (it must not cost visibility), C1 at the limit, and dimensionless, so one
//! weight serves all three.

use nalgebra::Vector3;

use super::{add_point, point};
use crate::trajectory::DynamicLimits;

/// Parameters of [`LimitCost`].
#[derive(Debug, Clone, Copy)]
pub struct LimitCost {
    pub n: usize,
    pub dt: f64,
    /// Drone velocity at point 0, m/s.
    pub start_velocity: Vector3<f64>,
    /// The limits the penalty starts at (the planner aims inside the vehicle's).
    pub limits: DynamicLimits,
}

/// Finite-difference stencils: first point offset, coefficients.
const VELOCITY: (isize, &[f64]) = (0, &[-1.0, 1.0]);
const ACCELERATION: (isize, &[f64]) = (-1, &[1.0, -2.0, 1.0]);
const JERK: (isize, &[f64]) = (-1, &[-1.0, 3.0, -3.0, 1.0]);

impl LimitCost {
    fn point_or_virtual(&self, xi: &[f64], i: isize) -> Vector3<f64> {
        if i < 0 {
            point(xi, 0) - self.start_velocity * self.dt
        } else {
            point(xi, i as usize)
        }
    }

    /// `1/dt^k` of a stencil of `k + 1` coefficients.
    fn scale(&self, (_, coeffs): (isize, &[f64])) -> f64 {
        self.dt.powi(-(coeffs.len() as i32 - 1))
    }

    /// One residual's penalty: the stencil at point `i`, scaled by `scale` (its
    /// [`Self::scale`]), against `limit`; adds `weight` times its gradient into `grad`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn penalty(
        &self,
        xi: &[f64],
        (offset, coeffs): (isize, &[f64]),
        scale: f64,
        i: usize,
        limit: f64,
        weight: f64,
        grad: &mut [f64],
    ) -> f64 {
        let first = i as isize + offset;
        let r = coeffs
            .iter()
            .enumerate()
            .fold(Vector3::zeros(), |acc, (k, c)| {
                acc + self.point_or_virtual(xi, first + k as isize) * *c
            })
            * scale;
        // Most residuals are well within their limit: decide that on the square, without the
        // square root.
        let squared = r.norm_squared();
        if squared <= limit * limit {
            return 0.0;
        }
        let norm = squared.sqrt();
        let excess = norm / limit - 1.0;
        if excess <= 0.0 {
            return 0.0;
        }
        let g = r * (weight * 2.0 * excess * scale / (limit * norm));
        for (k, c) in coeffs.iter().enumerate() {
            let j = first + k as isize;
            if j >= 0 {
                add_point(grad, j as usize, &(g * *c));
            }
        }
        excess * excess
    }

    pub fn add_value_and_gradient(&self, xi: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        let norm = 1.0 / (self.n - 1) as f64;
        let w = weight * norm;
        let l = &self.limits;
        let (sv, sa, sj) = (
            self.scale(VELOCITY),
            self.scale(ACCELERATION),
            self.scale(JERK),
        );
        let mut value = 0.0;
        for i in 0..self.n - 1 {
            value += self.penalty(xi, VELOCITY, sv, i, l.max_speed_m_s, w, grad);
            value += self.penalty(xi, ACCELERATION, sa, i, l.max_acceleration_m_s2, w, grad);
            if i + 2 < self.n {
                value += self.penalty(xi, JERK, sj, i, l.max_jerk_m_s3, w, grad);
            }
        }
        value * norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::check::check_gradient;
    use crate::trajectory::TimedTrajectory;

    fn cost(n: usize) -> LimitCost {
        LimitCost {
            n,
            dt: 0.1,
            start_velocity: Vector3::new(3.0, -1.0, 0.5),
            limits: DynamicLimits {
                max_speed_m_s: 2.0,
                max_acceleration_m_s2: 3.0,
                max_jerk_m_s3: 20.0,
            },
        }
    }

    #[test]
    fn limit_gradient_matches_finite_differences() {
        let c = cost(15);
        let xi: Vec<f64> = (0..3 * c.n)
            .map(|k| (k as f64 * 0.37).sin() * 0.4 + k as f64 * 0.06)
            .collect();
        let (value, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
        assert!(value > 0.0, "the test trajectory must break the limits");
        assert!(err < 1e-6, "relative error {err}");
    }

    #[test]
    fn a_plan_within_the_limits_costs_nothing() {
        let c = LimitCost {
            limits: DynamicLimits::default(),
            start_velocity: Vector3::new(1.0, 0.0, 0.0),
            ..cost(20)
        };
        let positions: Vec<Vector3<f64>> = (0..c.n)
            .map(|i| {
                let t = i as f64 * c.dt;
                Vector3::new(t, 0.5 * t * t, 0.0)
            })
            .collect();
        let tr = TimedTrajectory::from_start(0.0, c.dt, c.start_velocity, positions.clone());
        assert!(tr.check_limits(&c.limits).within_limits);
        let xi: Vec<f64> = positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let mut g = vec![0.0; xi.len()];
        assert_eq!(c.add_value_and_gradient(&xi, 1.0, &mut g), 0.0);
        assert!(g.iter().all(|&x| x == 0.0));
    }
}
