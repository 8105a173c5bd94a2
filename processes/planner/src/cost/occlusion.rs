//! `J_occ`: the paper's occlusion cost (eq. 4), the obstacle penalty integrated over the surface
//! swept by the camera-to-actor segments:
//!
//! `J_occ = ∫_t ∫_τ c(p(τ)) |dp/dτ| dτ |q̇(t)| dt`, `p(τ) = (1 - τ) q + τ a`, `|dp/dτ| = |L|`,
//! `L = a - q`.
//!
//! Discretised as `1/(n-1) Σ_i s_i |L_i| (1/K) Σ_k c(d(p_ik))` with the midpoint rule at
//! `τ_k = (k + 1/2) / K` and `s_i` the floored speed ([`super::SpeedWeight`]); `c` is the
//! CHOMP penalty of the map's signed distance (no drone radius: the line of sight is thin).
//!
//! **The gradient is the exact derivative of this sum**, and it differs from the paper's
//! equation 5 in one place. Writing the integrand as `F(q, q̇) = |q̇| ∫ c(p) |L| dτ`, the
//! Euler–Lagrange gradient `∂F/∂q - d/dt ∂F/∂q̇` has the `∇c` term
//! `|L| |q̇| [(1 - τ) I - (q̂̇ + τ (ȧ/|q̇| - q̂̇)) q̂̇^T] ∇c` (row-vector convention, as the
//! paper): the identity is scaled by `∂p/∂q = (1 - τ)`, the lever that makes the camera end of
//! the segment move the sight line more than the actor end. The paper prints `I` without the
//! `(1 - τ)`; its `c` terms (`L̂`, `L̂^T L̇ q̂̇^T / |q̇|`, `|L| κ`) match. A test below checks that
//! this discrete gradient converges to the corrected formula and not to the printed one.

use nalgebra::Vector3;

use super::{add_point, chomp_penalty, chomp_penalty_select, point, SpeedWeight};
use crate::sdf::{LookupBatch, SignedDistanceMap, LOOKUP_BATCH};

#[derive(Debug, Clone, Copy)]
pub struct OcclusionCost<'a> {
    pub map: &'a SignedDistanceMap,
    /// Margin over which the penalty ramps to zero, m.
    pub epsilon: f64,
    /// Actor positions at the trajectory's times.
    pub actor: &'a [Vector3<f64>],
    /// Quadrature samples `K` along each camera-to-actor segment.
    pub samples: usize,
    pub speed: SpeedWeight,
    /// Multipliers of each point's term (length `n`), raised by the planner's visibility pass
    /// where the plan loses sight of the actor; `None`: all 1.
    pub point_weights: Option<&'a [f64]>,
}

impl OcclusionCost<'_> {
    /// `(1/K) Σ_k c(p_k)` along the segment `q -> a` and its gradient with respect to `q`
    /// (holding `|L|` fixed).
    #[inline]
    fn segment_penalty(
        &self,
        q: &Vector3<f64>,
        a: &Vector3<f64>,
        batch: &mut LookupBatch,
    ) -> (f64, Vector3<f64>) {
        let map = self.map.sight();
        // A segment whose ends are inside the grid lies inside it: its samples need neither the
        // clamp nor the extension beyond the grid (the lookup is the same without them).
        if map.is_inside(q) && map.is_inside(a) {
            self.sum_samples_inside(map, q, a, batch)
        } else {
            self.sum_samples(q, a, |p| map.distance_and_gradient_below(p, self.epsilon))
        }
    }

    /// The samples' mean penalty and its gradient, with `lookup` the distance (and gradient) at
    /// a sample, `None` where it is certainly beyond `epsilon`.
    #[inline(always)]
    fn sum_samples(
        &self,
        q: &Vector3<f64>,
        a: &Vector3<f64>,
        lookup: impl Fn(&Vector3<f64>) -> Option<(f64, Vector3<f64>)>,
    ) -> (f64, Vector3<f64>) {
        let l = a - q;
        let inv_k = 1.0 / self.samples as f64;
        let (mut sum, mut grad) = (0.0, Vector3::zeros());
        for k in 0..self.samples {
            let tau = (k as f64 + 0.5) * inv_k;
            let p = q + l * tau;
            if let Some((d, grad_d)) = lookup(&p) {
                let (c, dc) = chomp_penalty(d, self.epsilon);
                sum += c;
                grad += grad_d * (dc * (1.0 - tau));
            }
        }
        (sum * inv_k, grad * inv_k)
    }

    /// [`Self::sum_samples`] for a segment inside the grid, the samples looked up a batch at a
    /// time ([`SignedDistanceMap::lookup_batch_below_inside`]) and their penalties computed
    /// for the whole batch before they are summed in order: the same sums bit for bit (a
    /// sample the batch keeps but which is beyond `epsilon` adds an exact zero, as one the
    /// per-sample lookup skips adds nothing), with loops the compiler vectorises and no branch
    /// on which samples are near an obstacle.
    #[inline(always)]
    fn sum_samples_inside(
        &self,
        map: &SignedDistanceMap,
        q: &Vector3<f64>,
        a: &Vector3<f64>,
        batch: &mut LookupBatch,
    ) -> (f64, Vector3<f64>) {
        let eps = self.epsilon;
        let l = a - q;
        let inv_k = 1.0 / self.samples as f64;
        let (mut sum, mut grad) = (0.0, Vector3::zeros());
        for first in (0..self.samples).step_by(LOOKUP_BATCH) {
            let len = (self.samples - first).min(LOOKUP_BATCH);
            for m in 0..len {
                let tau = ((first + m) as f64 + 0.5) * inv_k;
                batch.x[m] = q.x + l.x * tau;
                batch.y[m] = q.y + l.y * tau;
                batch.z[m] = q.z + l.z * tau;
            }
            batch.len = len;
            map.lookup_batch_below_inside(batch, eps);
            let near = batch.near;
            let [c_out, gx_out, gy_out, gz_out] = &mut batch.scratch;
            for n in 0..near {
                let tau = ((first + batch.which[n]) as f64 + 0.5) * inv_k;
                let (c, dc) = chomp_penalty_select(batch.distance[n], eps);
                let scale = dc * (1.0 - tau);
                c_out[n] = c;
                gx_out[n] = batch.gradient[0][n] * scale;
                gy_out[n] = batch.gradient[1][n] * scale;
                gz_out[n] = batch.gradient[2][n] * scale;
            }
            for n in 0..near {
                sum += c_out[n];
                grad += Vector3::new(gx_out[n], gy_out[n], gz_out[n]);
            }
        }
        (sum * inv_k, grad * inv_k)
    }

    pub fn add_value_and_gradient(&self, xi: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        let n = self.actor.len();
        let norm = 1.0 / (n - 1) as f64;
        let mut value = 0.0;
        let mut batch = LookupBatch::default();
        for i in 1..n {
            let q = point(xi, i);
            let l = self.actor[i] - q;
            let len = l.norm();
            let (mean_c, grad_mean) = self.segment_penalty(&q, &self.actor[i], &mut batch);
            if mean_c == 0.0 || len < 1e-9 {
                continue;
            }
            let (s, v) = self.speed.at(xi, i, n);
            let b = self.point_weights.map_or(1.0, |w| w[i]);
            let area = b * len * mean_c;
            value += norm * s * area;
            // d(|L| mean_c)/dq = |L| d(mean_c)/dq - L̂ mean_c.
            let grad_area = (grad_mean * len - l * (mean_c / len)) * b;
            add_point(grad, i, &(grad_area * (weight * norm * s)));
            self.speed
                .add_gradient(grad, i, n, s, &v, weight * norm * area);
        }
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::check::{check_gradient, cluttered_map, random_trajectory};
    use nalgebra::Matrix3;

    #[test]
    fn occlusion_gradient_matches_finite_differences_in_a_cluttered_map() {
        let map = cluttered_map();
        // Seeds 2 and 3 weight their points unevenly, as the planner's visibility pass does.
        let weights: Vec<f64> = (0..20).map(|i| 1.0 + (i % 5) as f64 * 3.0).collect();
        for seed in 0..4 {
            let (xi, actor) = random_trajectory(seed + 10, 20);
            let c = OcclusionCost {
                map: &map,
                epsilon: 2.0,
                actor: &actor,
                samples: 8,
                speed: SpeedWeight {
                    dt: 0.1,
                    floor: 0.5,
                },
                point_weights: (seed >= 2).then_some(&weights[..]),
            };
            let (value, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
            assert!(value > 0.0, "trajectory {seed} is never occluded");
            assert!(err < 1e-4, "seed {seed}: relative error {err}");
        }
    }

    /// The paper's equation 5 at time index `i`, with `lever` = true using the corrected
    /// `(1 - τ) I` and false the printed `I`. Derivatives by central differences; `τ` by the
    /// midpoint rule with many samples.
    fn functional_gradient(
        map: &SignedDistanceMap,
        eps: f64,
        q: &[Vector3<f64>],
        a: &[Vector3<f64>],
        dt: f64,
        i: usize,
        lever: bool,
    ) -> Vector3<f64> {
        let qd = (q[i + 1] - q[i - 1]) / (2.0 * dt);
        let qdd = (q[i + 1] - q[i] * 2.0 + q[i - 1]) / (dt * dt);
        let ad = (a[i + 1] - a[i - 1]) / (2.0 * dt);
        let speed = qd.norm();
        let qh = qd / speed;
        let l = a[i] - q[i];
        let ld = ad - qd;
        let lh = l / l.norm();
        let kappa = (Matrix3::identity() - qh * qh.transpose()) * qdd / (speed * speed);
        let samples = 400;
        let mut total = Vector3::zeros();
        for k in 0..samples {
            let tau = (k as f64 + 0.5) / samples as f64;
            let p = q[i] + l * tau;
            let (d, gd) = map.distance_and_gradient(&p);
            let (c, dc) = chomp_penalty(d, eps);
            let grad_c = gd * dc;
            let pdot = qh + (ad / speed - qh) * tau;
            let identity = if lever { 1.0 - tau } else { 1.0 };
            // Row vector ∇c^T [αI - ṗ q̂̇^T] written as a column vector.
            let term1 = (grad_c * identity - qh * pdot.dot(&grad_c)) * (l.norm() * speed);
            let term2 = (lh + qh * (lh.dot(&ld) / speed) + kappa * l.norm()) * (c * speed);
            total += (term1 - term2) / samples as f64;
        }
        total
    }

    #[test]
    fn discrete_gradient_converges_to_equation_5_with_the_lever_factor_not_as_printed() {
        let map = cluttered_map();
        let (n, dt) = (201, 0.01);
        // A smooth arc past obstacles, filming an actor walking below it.
        let q: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                Vector3::new(-6.0 + 6.0 * t, 5.0 * (0.8 * t).sin(), 4.0 + 0.5 * t)
            })
            .collect();
        let a: Vec<Vector3<f64>> = (0..n)
            .map(|i| Vector3::new(-5.0 + 5.0 * i as f64 * dt, -4.0, 1.0))
            .collect();
        let xi: Vec<f64> = q.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let cost = OcclusionCost {
            map: &map,
            epsilon: 2.0,
            actor: &a,
            samples: 400,
            speed: SpeedWeight { dt, floor: 0.0 },
            point_weights: None,
        };
        let mut g = vec![0.0; xi.len()];
        cost.add_value_and_gradient(&xi, 1.0, &mut g);
        let (mut err_fixed, mut err_printed, mut scale) = (0.0, 0.0, 0.0_f64);
        for i in (20..n - 20).step_by(10) {
            // The discrete gradient of the time average is the functional gradient times dt / t_f.
            let discrete = Vector3::new(g[3 * i], g[3 * i + 1], g[3 * i + 2]) * (n - 1) as f64;
            let fixed = functional_gradient(&map, 2.0, &q, &a, dt, i, true);
            let printed = functional_gradient(&map, 2.0, &q, &a, dt, i, false);
            err_fixed += (discrete - fixed).norm();
            err_printed += (discrete - printed).norm();
            scale += discrete.norm();
        }
        assert!(scale > 0.0);
        assert!(
            err_fixed < 0.05 * scale,
            "corrected formula off by {err_fixed} of {scale}"
        );
        assert!(
            err_printed > 3.0 * err_fixed,
            "printed {err_printed} vs corrected {err_fixed}"
        );
    }
}
