//! A linear Kalman filter on a per-axis kinematic chain, in fixed-size nalgebra matrices.
//!
//! The state holds N = 3 * order values, derivative-major: `[p_e, p_n, p_u, v_e, v_n, v_u]` for
//! constant velocity (order 2) and `[.., a_e, a_n, a_u]` for constant acceleration (order 3).
//! The three axes share one 3D filter (rather than 2D horizontal plus a separate vertical
//! filter) so the outlier gate sees the whole 3D innovation with one chi-square test; the axes
//! stay independent through the models, with their own noise densities horizontally and
//! vertically. Everything is stack-allocated: no heap in predict or update.

use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};

/// State and covariance of a kinematic chain of `N / 3` derivatives per ENU axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct KinematicKf<const N: usize> {
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
}

/// An innovation and its covariance, kept between the gate and the update.
pub(crate) struct Innovation {
    y: Vector3<f64>,
    s: Cholesky<f64, nalgebra::U3>,
    r: Matrix3<f64>,
    /// Squared Mahalanobis distance y' S⁻¹ y.
    pub(crate) mahalanobis2: f64,
}

fn factorial(n: usize) -> f64 {
    (1..=n).map(|k| k as f64).product()
}

impl<const N: usize> KinematicKf<N> {
    const ORDER: usize = N / 3;

    /// At `pos` with the given per-axis std devs of position, velocity and acceleration.
    pub(crate) fn new(
        pos: &Vector3<f64>,
        pos_var: &Vector3<f64>,
        vel_std: f64,
        acc_std: f64,
    ) -> Self {
        debug_assert!(N == 6 || N == 9);
        let mut x = SVector::<f64, N>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(pos);
        let mut p = SMatrix::<f64, N, N>::zeros();
        for a in 0..3 {
            p[(a, a)] = pos_var[a];
            p[(3 + a, 3 + a)] = vel_std * vel_std;
            if Self::ORDER == 3 {
                p[(6 + a, 6 + a)] = acc_std * acc_std;
            }
        }
        Self { x, p }
    }

    /// State transition over `dt`: p' = p + v dt + a dt²/2, v' = v + a dt, a' = a.
    pub(crate) fn transition(dt: f64) -> SMatrix<f64, N, N> {
        let mut f = SMatrix::<f64, N, N>::zeros();
        for d in 0..Self::ORDER {
            for e in d..Self::ORDER {
                let coeff = dt.powi((e - d) as i32) / factorial(e - d);
                for a in 0..3 {
                    f[(3 * d + a, 3 * e + a)] = coeff;
                }
            }
        }
        f
    }

    /// Discretised process noise over `dt` for white noise of spectral density `psd[axis]` on
    /// the highest derivative: Q[d][e] = q dt^(2K-1-d-e) / ((2K-1-d-e) (K-1-d)! (K-1-e)!), which
    /// gives the familiar q [dt³/3, dt²/2; dt²/2, dt] for constant velocity.
    pub(crate) fn process_noise(dt: f64, psd: &Vector3<f64>) -> SMatrix<f64, N, N> {
        let k = Self::ORDER;
        let mut q = SMatrix::<f64, N, N>::zeros();
        for d in 0..k {
            for e in 0..k {
                let power = 2 * k - 1 - d - e;
                let coeff = dt.powi(power as i32)
                    / (power as f64 * factorial(k - 1 - d) * factorial(k - 1 - e));
                for a in 0..3 {
                    q[(3 * d + a, 3 * e + a)] = psd[a] * coeff;
                }
            }
        }
        q
    }

    pub(crate) fn predict_with(&mut self, f: &SMatrix<f64, N, N>, q: &SMatrix<f64, N, N>) {
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + q;
    }

    pub(crate) fn predict(&mut self, dt: f64, psd: &Vector3<f64>) {
        self.predict_with(&Self::transition(dt), &Self::process_noise(dt, psd));
    }

    /// Innovation of a position measurement `z` with covariance `r`; `None` if the innovation
    /// covariance is not positive definite (a broken state, never expected).
    pub(crate) fn innovation_full(&self, z: &Vector3<f64>, r: &Matrix3<f64>) -> Option<Innovation> {
        let y = z - self.position();
        let r = *r;
        let s = Cholesky::new(self.position_cov() + r)?;
        let mahalanobis2 = y.dot(&s.solve(&y));
        Some(Innovation {
            y,
            s,
            r,
            mahalanobis2,
        })
    }

    /// Measurement update with the Joseph form, which keeps P symmetric positive definite.
    pub(crate) fn update(&mut self, inn: &Innovation) {
        // K = P H' S⁻¹, with H' S⁻¹ = first three columns of P times S⁻¹ (S symmetric).
        let pht = self.p.fixed_columns::<3>(0).into_owned();
        let k: SMatrix<f64, N, 3> = inn.s.solve(&pht.transpose()).transpose();
        self.x += k * inn.y;
        let mut i_kh = SMatrix::<f64, N, N>::identity();
        let mut kh = i_kh.fixed_columns_mut::<3>(0);
        kh -= &k;
        self.p = i_kh * self.p * i_kh.transpose() + k * inn.r * k.transpose();
    }

    pub(crate) fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    pub(crate) fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    pub(crate) fn set_velocity(&mut self, v: &Vector3<f64>) {
        self.x.fixed_rows_mut::<3>(3).copy_from(v);
    }

    /// Acceleration estimate; zero for the constant-velocity model.
    pub(crate) fn acceleration(&self) -> Vector3<f64> {
        if Self::ORDER == 3 {
            self.x.fixed_rows::<3>(6).into_owned()
        } else {
            Vector3::zeros()
        }
    }

    pub(crate) fn zero_acceleration(&mut self) {
        if Self::ORDER == 3 {
            self.x.fixed_rows_mut::<3>(6).fill(0.0);
        }
    }

    pub(crate) fn position_cov(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    pub(crate) fn velocity_cov(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(3, 3).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_noise_matches_textbook_form() {
        let q = KinematicKf::<6>::process_noise(0.5, &Vector3::new(2.0, 2.0, 1.0));
        assert!((q[(0, 0)] - 2.0 * 0.125 / 3.0).abs() < 1e-12);
        assert!((q[(0, 3)] - 2.0 * 0.25 / 2.0).abs() < 1e-12);
        assert!((q[(3, 3)] - 2.0 * 0.5).abs() < 1e-12);
        assert!((q[(5, 5)] - 0.5).abs() < 1e-12);
        assert_eq!(q[(0, 1)], 0.0);
    }

    #[test]
    fn constant_acceleration_noise_matches_textbook_form() {
        let dt: f64 = 0.2;
        let q = KinematicKf::<9>::process_noise(dt, &Vector3::repeat(1.0));
        assert!((q[(0, 0)] - dt.powi(5) / 20.0).abs() < 1e-15);
        assert!((q[(0, 3)] - dt.powi(4) / 8.0).abs() < 1e-15);
        assert!((q[(0, 6)] - dt.powi(3) / 6.0).abs() < 1e-15);
        assert!((q[(3, 3)] - dt.powi(3) / 3.0).abs() < 1e-15);
        assert!((q[(6, 6)] - dt).abs() < 1e-15);
    }

    #[test]
    fn transition_integrates_acceleration() {
        let f = KinematicKf::<9>::transition(2.0);
        let mut x = SVector::<f64, 9>::zeros();
        x[3] = 1.0; // v_e
        x[6] = 0.5; // a_e
        let x2 = f * x;
        assert!((x2[0] - (2.0 + 0.5 * 0.5 * 4.0)).abs() < 1e-12);
        assert!((x2[3] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn update_pulls_state_toward_measurement_and_shrinks_covariance() {
        let mut kf = KinematicKf::<6>::new(&Vector3::zeros(), &Vector3::repeat(4.0), 1.0, 0.0);
        let inn = kf
            .innovation_full(
                &Vector3::new(2.0, 0.0, 0.0),
                &Matrix3::from_diagonal_element(4.0),
            )
            .unwrap();
        assert!((inn.mahalanobis2 - 0.5).abs() < 1e-12);
        kf.update(&inn);
        assert!((kf.position().x - 1.0).abs() < 1e-12);
        assert!((kf.position_cov()[(0, 0)] - 2.0).abs() < 1e-12);
    }
}
