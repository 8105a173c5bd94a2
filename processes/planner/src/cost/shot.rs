//! `J_shot`: the paper's quadratic distance to the ideal camera path `ξ_shot`,
//! `J = 1/(2(n-1)) Σ |q_i - s_i|^2 = 1/(2(n-1)) Tr(ξ^T A ξ + 2 ξ^T b + c)` with `A_shot = I`,
//! `b_shot = -ξ_shot`, `c_shot = ξ_shot^T ξ_shot`; gradient `1/(n-1) (A_shot ξ + b_shot)`.

use super::{add_point, point};
use crate::banded::BandedSymmetric;
use nalgebra::Vector3;

/// [`ShotCost`] against an ideal path sampled at the trajectory's times.
#[derive(Debug, Clone, Copy)]
pub struct ShotCost<'a> {
    pub ideal: &'a [Vector3<f64>],
}

impl ShotCost<'_> {
    pub fn add_value_and_gradient(&self, xi: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
        let n = self.ideal.len();
        let norm = 1.0 / (n - 1) as f64;
        let mut value = 0.0;
        for (i, s) in self.ideal.iter().enumerate().skip(1) {
            let e = point(xi, i) - s;
            value += 0.5 * norm * e.norm_squared();
            add_point(grad, i, &(e * (weight * norm)));
        }
        value
    }

    /// `A_shot / (n-1)` over the free points: the (diagonal) Hessian of this cost.
    pub fn hessian(n: usize) -> BandedSymmetric {
        let mut a = BandedSymmetric::zeros(n - 1, 2);
        for i in 0..n - 1 {
            a.add(i, i, 1.0 / (n - 1) as f64);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::check::check_gradient;

    #[test]
    fn shot_gradient_matches_finite_differences() {
        let ideal: Vec<Vector3<f64>> = (0..9)
            .map(|i| Vector3::new(i as f64, (i as f64).cos(), 2.0))
            .collect();
        let xi: Vec<f64> = (0..27).map(|k| (k as f64 * 1.3).sin() * 3.0).collect();
        let c = ShotCost { ideal: &ideal };
        let (_, err) = check_gradient(&|x, w, g| c.add_value_and_gradient(x, w, g), &xi);
        assert!(err < 1e-8, "relative error {err}");
    }
}
