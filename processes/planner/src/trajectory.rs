//! The planner's output: timed drone positions with finite-difference velocities and
//! accelerations, and a check against the vehicle's limits.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Speed and acceleration the vehicle can fly (the paper's field tests reached 7.5 m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicLimits {
    #[serde(alias = "max_speed_mps")]
    pub max_speed_m_s: f64,
    #[serde(alias = "max_acceleration_mps2")]
    pub max_acceleration_m_s2: f64,
}

impl Default for DynamicLimits {
    fn default() -> Self {
        Self {
            max_speed_m_s: 7.5,
            max_acceleration_m_s2: 5.0,
        }
    }
}

/// The largest speed and acceleration along a trajectory and whether they respect the limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitCheck {
    #[serde(alias = "max_speed_mps")]
    pub max_speed_m_s: f64,
    #[serde(alias = "max_acceleration_mps2")]
    pub max_acceleration_m_s2: f64,
    pub within_limits: bool,
}

/// Drone states at `t0 + i dt` (the bus message built from it is `shared_types::Trajectory`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimedTrajectory {
    /// Time of the first point, s (the plan's clock).
    pub t0: f64,
    /// Spacing of the points, s.
    pub dt: f64,
    /// m (ENU).
    pub positions: Vec<Vector3<f64>>,
    /// m/s: central differences inside, one-sided at the ends.
    pub velocities: Vec<Vector3<f64>>,
    /// m/s^2: second differences, the end values repeated.
    pub accelerations: Vec<Vector3<f64>>,
}

impl TimedTrajectory {
    /// Differentiates `positions` (at least 3 points).
    pub fn from_positions(t0: f64, dt: f64, positions: Vec<Vector3<f64>>) -> Self {
        let n = positions.len();
        let p = &positions;
        let velocities = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                (p[b] - p[a]) / ((b - a) as f64 * dt)
            })
            .collect();
        let accelerations = (0..n)
            .map(|i| {
                let c = i.clamp(1, n - 2);
                (p[c + 1] - p[c] * 2.0 + p[c - 1]) / (dt * dt)
            })
            .collect();
        Self {
            t0,
            dt,
            positions,
            velocities,
            accelerations,
        }
    }

    /// Time of the last point, s.
    pub fn end_time(&self) -> f64 {
        self.t0 + (self.positions.len() - 1) as f64 * self.dt
    }

    /// Position at `t` by linear interpolation, held at the ends.
    pub fn position_at(&self, t: f64) -> Vector3<f64> {
        let u = ((t - self.t0) / self.dt).clamp(0.0, (self.positions.len() - 1) as f64);
        let i = (u.floor() as usize).min(self.positions.len() - 2);
        self.positions[i].lerp(&self.positions[i + 1], u - i as f64)
    }

    pub fn check_limits(&self, limits: &DynamicLimits) -> LimitCheck {
        let max_norm = |v: &[Vector3<f64>]| v.iter().map(|x| x.norm()).fold(0.0, f64::max);
        let (speed, accel) = (max_norm(&self.velocities), max_norm(&self.accelerations));
        LimitCheck {
            max_speed_m_s: speed,
            max_acceleration_m_s2: accel,
            within_limits: speed <= limits.max_speed_m_s && accel <= limits.max_acceleration_m_s2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_acceleration_is_differentiated_exactly() {
        let a = Vector3::new(0.0, 1.0, -0.5);
        let v0 = Vector3::new(2.0, 0.0, 0.0);
        let pos = (0..11).map(|i| {
            let t = i as f64 * 0.1;
            v0 * t + a * (0.5 * t * t)
        });
        let tr = TimedTrajectory::from_positions(3.0, 0.1, pos.collect());
        assert!((tr.velocities[5] - (v0 + a * 0.5)).norm() < 1e-12);
        assert!(tr.accelerations.iter().all(|x| (x - a).norm() < 1e-9));
        assert!((tr.position_at(3.05) - (v0 * 0.05 + a * 0.00125)).norm() < 3e-3);
        let check = tr.check_limits(&DynamicLimits::default());
        assert!(check.within_limits && check.max_speed_m_s > 2.0);
    }
}
