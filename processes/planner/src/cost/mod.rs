//! The four cost terms of the paper's objective `J = J_smooth + λ1 J_obs + λ2 J_occ + λ3 J_shot`,
//! and `λ_lim J_lim`, the penalty on the vehicle's limits.
//!
//! A trajectory is a flat `[x0, y0, z0, x1, ...]` slice of `n` points spaced `dt` apart; point 0
//! is the drone's current position and is not a variable, so every gradient leaves its three
//! entries untouched. Each term exposes `add_value_and_gradient(xi, weight, grad) -> value`: it
//! returns its own (unweighted) value and adds `weight x` its gradient into `grad`, so the
//! optimiser sums all terms into one buffer without allocating.
//!
//! All terms are time averages over the horizon (`1/t_f ∫ ... dt`, i.e. `1/(n-1) Σ` over the
//! free points), as the paper writes `J_shot`; this keeps the weights independent of `n`.

pub mod limits;
pub mod obstacle;
pub mod occlusion;
pub mod shot;
pub mod smooth;

use nalgebra::Vector3;

/// Point `i` of a flat trajectory.
#[inline]
pub fn point(xi: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(xi[3 * i], xi[3 * i + 1], xi[3 * i + 2])
}

/// Adds `v` to the gradient of point `i` unless it is the pinned first point.
#[inline]
pub fn add_point(grad: &mut [f64], i: usize, v: &Vector3<f64>) {
    if i > 0 {
        grad[3 * i] += v.x;
        grad[3 * i + 1] += v.y;
        grad[3 * i + 2] += v.z;
    }
}

/// CHOMP's obstacle penalty of a clearance `d` (Zucker et al. 2013, eq. 21), and its derivative:
/// linear inside obstacles, a quadratic ramp to zero over the margin `epsilon`, zero beyond.
/// It is C1, so costs built from it have continuous gradients.
#[inline]
pub fn chomp_penalty(d: f64, epsilon: f64) -> (f64, f64) {
    if d < 0.0 {
        (-d + 0.5 * epsilon, -1.0)
    } else if d <= epsilon {
        let e = d - epsilon;
        (e * e / (2.0 * epsilon), e / epsilon)
    } else {
        (0.0, 0.0)
    }
}

/// [`chomp_penalty`], the same values bit for bit, with both pieces computed and one selected:
/// for a batch of samples along sight lines, whose clearances cross `epsilon` back and forth
/// where no branch predictor follows them (a single lookup, mostly far from everything, is
/// faster with the branches).
#[inline(always)]
pub fn chomp_penalty_select(d: f64, epsilon: f64) -> (f64, f64) {
    let e = d - epsilon;
    let (ramp, ramp_slope) = (e * e / (2.0 * epsilon), e / epsilon);
    let inside = d < 0.0;
    let c = if inside { -d + 0.5 * epsilon } else { ramp };
    let dc = if inside { -1.0 } else { ramp_slope };
    let near = d <= epsilon;
    (if near { c } else { 0.0 }, if near { dc } else { 0.0 })
}

/// Speed weighting shared by the obstacle and occlusion costs: the speed at point `i` by central
/// differences (backward at the last point), softened to `sqrt(|v|^2 + floor^2)`.
///
/// CHOMP weights by `|v|` so the cost is an integral over arc length; the floor keeps a hovering
/// drone (or a still actor) from seeing obstacles and occlusion at zero cost and keeps the
/// weight differentiable at `v = 0`.
#[derive(Debug, Clone, Copy)]
pub struct SpeedWeight {
    pub dt: f64,
    pub floor: f64,
}

impl SpeedWeight {
    /// The neighbours that define the velocity at `i` and the divisor of their difference.
    #[inline]
    fn stencil(&self, i: usize, n: usize) -> (usize, usize, f64) {
        if i + 1 < n {
            (i - 1, i + 1, 2.0 * self.dt)
        } else {
            (i - 1, i, self.dt)
        }
    }

    /// Weight `s_i` and velocity `v_i` at point `i` (`1 <= i < n`).
    #[inline]
    pub fn at(&self, xi: &[f64], i: usize, n: usize) -> (f64, Vector3<f64>) {
        let (a, b, div) = self.stencil(i, n);
        let v = (point(xi, b) - point(xi, a)) / div;
        ((v.norm_squared() + self.floor * self.floor).sqrt(), v)
    }

    /// Adds `scale * d s_i / d xi` into `grad`.
    #[inline]
    pub fn add_gradient(
        &self,
        grad: &mut [f64],
        i: usize,
        n: usize,
        s: f64,
        v: &Vector3<f64>,
        scale: f64,
    ) {
        let (a, b, div) = self.stencil(i, n);
        let g = v * (scale / (s * div));
        add_point(grad, b, &g);
        add_point(grad, a, &(-g));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_selecting_penalty_is_the_branching_one_bit_for_bit() {
        let bits = |(c, dc): (f64, f64)| (c.to_bits(), dc.to_bits());
        for k in -4000..4000 {
            let d = k as f64 * 1.37e-3 + 1e-9;
            for eps in [0.3, 1.5, 2.0] {
                assert_eq!(
                    bits(chomp_penalty_select(d, eps)),
                    bits(chomp_penalty(d, eps)),
                    "d {d} eps {eps}"
                );
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod check {
    //! Central finite-difference check and test worlds shared by the cost tests.

    use nalgebra::Vector3;

    use crate::grid::GridSpec;
    use crate::sdf::SignedDistanceMap;
    use world::geometry::{AxisAlignedBox, Primitive, Sphere};

    /// A 0.25 m map of twelve spheres and three boxes in a 20 x 20 x 10 m box.
    pub fn cluttered_map() -> SignedDistanceMap {
        let mut prims = Vec::new();
        for k in 0..12 {
            let f = k as f64;
            prims.push(Primitive::Sphere(Sphere {
                center: Vector3::new(
                    (f * 2.3).sin() * 7.0,
                    (f * 1.7).cos() * 7.0,
                    1.0 + (f * 0.9).sin().abs() * 6.0,
                ),
                radius: 0.8 + (f * 0.61).sin().abs() * 1.5,
            }));
        }
        for k in 0..3 {
            let f = k as f64;
            prims.push(Primitive::Box(AxisAlignedBox {
                center: Vector3::new(-5.0 + 5.0 * f, 2.0 - 2.0 * f, 3.0),
                half_extents: Vector3::new(1.0 + 0.3 * f, 0.7, 2.0),
            }));
        }
        let grid = GridSpec::from_bounds(
            Vector3::new(-10.0, -10.0, -1.0),
            Vector3::new(10.0, 10.0, 9.0),
            0.25,
        )
        .unwrap();
        SignedDistanceMap::from_primitives(grid, &prims, 4.0).unwrap()
    }

    /// A wiggly random trajectory of `n` points through the cluttered map and a walking actor.
    pub fn random_trajectory(seed: u64, n: usize) -> (Vec<f64>, Vec<Vector3<f64>>) {
        let mut state = seed.wrapping_mul(0x9e3779b97f4a7c15).wrapping_add(1);
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let start = Vector3::new(next() * 10.0, next() * 10.0, 3.0 + next() * 4.0);
        let heading = Vector3::new(next(), next(), 0.1 * next()).normalize() * 1.0;
        let actor_start = start + Vector3::new(next() * 8.0, next() * 8.0, -2.0);
        let mut xi = Vec::with_capacity(3 * n);
        let mut actor = Vec::with_capacity(n);
        for i in 0..n {
            let t = i as f64;
            let p = start + heading * t + Vector3::new(next(), next(), next()) * 0.6;
            xi.extend_from_slice(p.as_slice());
            actor.push(actor_start + Vector3::new(0.3 * t, -0.2 * t, 0.0));
        }
        (xi, actor)
    }

    /// A cost term's `add_value_and_gradient(xi, weight, grad) -> value`.
    pub type AddValueAndGradient<'a> = dyn Fn(&[f64], f64, &mut [f64]) -> f64 + 'a;

    /// A cost term's value at `xi` (weight 1) and the relative error of its analytic gradient
    /// against central differences (see [`gradient_error`]); `cost` is the term's
    /// `add_value_and_gradient`.
    pub fn check_gradient(cost: &AddValueAndGradient, xi: &[f64]) -> (f64, f64) {
        let mut g = vec![0.0; xi.len()];
        let value = cost(xi, 1.0, &mut g);
        let err = gradient_error(&mut |x| cost(x, 0.0, &mut vec![0.0; x.len()]), xi, &g);
        (value, err)
    }

    /// Largest relative error between `analytic` and central differences of `f` over the free
    /// entries (index >= 3), relative to the gradient's infinity norm.
    pub fn gradient_error(f: &mut dyn FnMut(&[f64]) -> f64, xi: &[f64], analytic: &[f64]) -> f64 {
        let h = 1e-6;
        let mut x = xi.to_vec();
        let scale = analytic[3..]
            .iter()
            .fold(0.0_f64, |m, g| m.max(g.abs()))
            .max(1e-12);
        let mut worst = 0.0_f64;
        for k in 3..x.len() {
            let orig = x[k];
            x[k] = orig + h;
            let fp = f(&x);
            x[k] = orig - h;
            let fm = f(&x);
            x[k] = orig;
            let fd = (fp - fm) / (2.0 * h);
            worst = worst.max((fd - analytic[k]).abs() / scale);
        }
        assert!(
            analytic[..3].iter().all(|&g| g == 0.0),
            "pinned point has a gradient"
        );
        worst
    }
}
