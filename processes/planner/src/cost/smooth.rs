//! `J_smooth`: CHOMP's quadratic smoothness cost (Zucker et al. 2013, section 3) on finite
//! differences of the trajectory.
//!
//! `J = 1/(2(n-1)) Σ (w_v |Δq/dt|^2 + w_a |Δ²q/dt²|^2)`, the time average of weighted squared
//! velocity and acceleration. With `K` the finite-difference matrix over the free points, this is
//! `1/2 ξ^T A ξ + ξ^T b + c` with `A = K^T K` (scaled) and boundary terms `b, c` from the pinned
//! first point. The first acceleration residual uses a virtual point `q_{-1} = q_0 - v_0 dt`, so
//! the plan also starts with the drone's current velocity.

use nalgebra::Vector3;

use super::{add_point, point};
use crate::banded::BandedSymmetric;

/// Parameters of [`SmoothCost`].
#[derive(Debug, Clone, Copy)]
pub struct SmoothCost {
    pub n: usize,
    pub dt: f64,
    /// Weight of squared velocity, 1/(m/s)^2 units of cost.
    pub velocity_weight: f64,
    /// Weight of squared acceleration.
    pub acceleration_weight: f64,
    /// Drone velocity at point 0, m/s.
    pub start_velocity: Vector3<f64>,
}

impl SmoothCost {
    /// Each residual as `(first index, coefficients, weight)`; index -1 is the virtual point.
    fn residuals(&self) -> impl Iterator<Item = (isize, &'static [f64], f64)> + '_ {
        let (inv_dt, n) = (1.0 / self.dt, self.n as isize);
        let wv = self.velocity_weight * inv_dt * inv_dt;
        let wa = self.acceleration_weight * inv_dt.powi(4);
        let vel = (0..n - 1).map(move |i| (i, &[-1.0, 1.0][..], wv));
        let acc = (-1..n - 2).map(move |i| (i, &[1.0, -2.0, 1.0][..], wa));
        vel.chain(acc)
    }

    fn point_or_virtual(&self, xi: &[f64], i: isize) -> Vector3<f64> {
        if i < 0 {
            point(xi, 0) - self.start_velocity * self.dt
        } else {
            point(xi, i as usize)
        }
    }

    pub fn add_value_and_gradient(&self, xi: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        // The same residuals as `residuals()`, unrolled: this runs every iteration.
        let norm = 1.0 / (self.n - 1) as f64;
        let inv_dt = 1.0 / self.dt;
        let wv = norm * self.velocity_weight * inv_dt * inv_dt;
        let wa = norm * self.acceleration_weight * inv_dt.powi(4);
        let mut value = 0.0;
        if wv != 0.0 {
            for i in 0..self.n - 1 {
                let r = point(xi, i + 1) - point(xi, i);
                value += 0.5 * wv * r.norm_squared();
                let g = r * (weight * wv);
                add_point(grad, i + 1, &g);
                add_point(grad, i, &(-g));
            }
        }
        if wa != 0.0 {
            let mut prev = self.point_or_virtual(xi, -1);
            let mut here = point(xi, 0);
            for i in 0..self.n - 1 {
                let next = point(xi, i + 1);
                let r = next - here * 2.0 + prev;
                value += 0.5 * wa * r.norm_squared();
                let g = r * (weight * wa);
                add_point(grad, i + 1, &g);
                add_point(grad, i, &(g * -2.0));
                if i >= 1 {
                    add_point(grad, i - 1, &g);
                }
                (prev, here) = (here, next);
            }
        }
        value
    }

    /// `A_smooth` over the free points `1..n` (bandwidth 2): the Hessian of this cost.
    pub fn hessian(&self) -> BandedSymmetric {
        let norm = 1.0 / (self.n - 1) as f64;
        let mut a = BandedSymmetric::zeros(self.n - 1, 2);
        for (first, coeffs, w) in self.residuals() {
            for (j, cj) in coeffs.iter().enumerate() {
                for (k, ck) in coeffs.iter().enumerate().take(j + 1) {
                    let (pj, pk) = (first + j as isize, first + k as isize);
                    if pj > 0 && pk > 0 {
                        a.add(pj as usize - 1, pk as usize - 1, norm * w * cj * ck);
                    }
                }
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::check::check_gradient;

    fn cost() -> SmoothCost {
        SmoothCost {
            n: 12,
            dt: 0.1,
            velocity_weight: 1.0,
            acceleration_weight: 0.05,
            start_velocity: Vector3::new(1.0, -0.5, 0.2),
        }
    }

    fn trajectory(n: usize) -> Vec<f64> {
        (0..3 * n)
            .map(|k| (k as f64 * 0.37).sin() * 2.0 + k as f64 * 0.05)
            .collect()
    }

    #[test]
    fn smooth_gradient_matches_finite_differences() {
        let c = cost();
        let xi = trajectory(c.n);
        let (_, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
        assert!(err < 1e-6, "relative error {err}");
    }

    #[test]
    fn smooth_hessian_is_the_change_of_gradient_per_unit_step() {
        let c = cost();
        let xi = trajectory(c.n);
        let step: Vec<f64> = (0..xi.len())
            .map(|k| {
                if k < 3 {
                    0.0
                } else {
                    ((k * 7) % 5) as f64 - 2.0
                }
            })
            .collect();
        let moved: Vec<f64> = xi.iter().zip(&step).map(|(a, b)| a + b).collect();
        let (mut g0, mut g1) = (vec![0.0; xi.len()], vec![0.0; xi.len()]);
        c.add_value_and_gradient(&xi, 1.0, &mut g0);
        c.add_value_and_gradient(&moved, 1.0, &mut g1);
        let a = c.hessian();
        let mut predicted = vec![0.0; xi.len()];
        for axis in 0..3 {
            a.mul_strided(&step[3 + axis..], &mut predicted[3 + axis..], 3);
        }
        for k in 3..xi.len() {
            assert!((g1[k] - g0[k] - predicted[k]).abs() < 1e-8 * (1.0 + predicted[k].abs()));
        }
    }

    #[test]
    fn straight_line_at_the_start_velocity_costs_only_its_speed() {
        let c = SmoothCost {
            acceleration_weight: 1.0,
            ..cost()
        };
        let xi: Vec<f64> = (0..c.n)
            .flat_map(|i| (c.start_velocity * (i as f64 * c.dt)).data.0[0])
            .collect();
        let mut g = vec![0.0; xi.len()];
        let v = c.add_value_and_gradient(&xi, 1.0, &mut g);
        assert!((v - 0.5 * c.start_velocity.norm_squared()).abs() < 1e-12);
    }
}
