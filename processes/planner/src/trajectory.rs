//! The planner's output: timed drone positions with finite-difference velocities and
//! accelerations, and a check against the vehicle's limits.
//!
//! A plan starts at the drone's position *and velocity*: [`TimedTrajectory::from_start`] puts a
//! virtual point `q₋₁ = q₀ - v₀ dt` before the first (as `J_smooth` does), so the first
//! acceleration is the change from the drone's velocity to the first segment's, and the limit
//! check sees the turn a plan asks for at its start.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Speed, acceleration and jerk the vehicle can fly (the paper's field tests reached 7.5 m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicLimits {
    #[serde(alias = "max_speed_mps")]
    pub max_speed_m_s: f64,
    #[serde(alias = "max_acceleration_mps2")]
    pub max_acceleration_m_s2: f64,
    /// A camera drone's jerk limit: the rate its attitude (so its thrust direction) can change
    /// without a visible jolt in the footage. 25 m/s³ takes 0.4 s from full acceleration one
    /// way to full acceleration the other.
    pub max_jerk_m_s3: f64,
}

impl Default for DynamicLimits {
    fn default() -> Self {
        Self {
            max_speed_m_s: 7.5,
            max_acceleration_m_s2: 5.0,
            max_jerk_m_s3: 25.0,
        }
    }
}

impl DynamicLimits {
    /// Each limit must be a positive number; the error names the field (below `limits.`).
    pub fn validate(&self) -> Result<(), String> {
        for (field, v) in [
            ("limits.max_speed_m_s", self.max_speed_m_s),
            ("limits.max_acceleration_m_s2", self.max_acceleration_m_s2),
            ("limits.max_jerk_m_s3", self.max_jerk_m_s3),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{field}: must be a positive number"));
            }
        }
        Ok(())
    }

    /// These limits scaled by `factor` (the planner aims a little inside them).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            max_speed_m_s: self.max_speed_m_s * factor,
            max_acceleration_m_s2: self.max_acceleration_m_s2 * factor,
            max_jerk_m_s3: self.max_jerk_m_s3 * factor,
        }
    }
}

/// The largest speed, acceleration and jerk along a trajectory and whether they respect the
/// limits.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LimitCheck {
    #[serde(alias = "max_speed_mps")]
    pub max_speed_m_s: f64,
    #[serde(alias = "max_acceleration_mps2")]
    pub max_acceleration_m_s2: f64,
    /// Largest change of acceleration between neighbouring points per second (the drone's
    /// acceleration before the plan is not known, so the first point's is not compared with
    /// it).
    #[serde(default)]
    pub max_jerk_m_s3: f64,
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
    /// m/s: central differences inside, one-sided at the ends (the drone's own velocity at
    /// point 0 for [`Self::from_start`]).
    pub velocities: Vec<Vector3<f64>>,
    /// m/s^2: second differences, the end values repeated (at point 0 of
    /// [`Self::from_start`], the change from the drone's velocity to the first segment's).
    pub accelerations: Vec<Vector3<f64>>,
}

impl TimedTrajectory {
    /// Differentiates `positions` (at least 3 points), the first point as it comes: the
    /// velocity there is the first segment's (a hold, a path with no start state).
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

    /// Differentiates `positions` (at least 3 points) of a plan that starts with the drone
    /// moving at `start_velocity`: the velocity at point 0 is the drone's, and the
    /// accelerations are second differences with the virtual point `q₋₁ = q₀ - v₀ dt` before
    /// the first (so `a₀ = (u₀ - v₀)/dt` for the first segment's velocity `u₀`), the last
    /// repeated.
    pub fn from_start(
        t0: f64,
        dt: f64,
        start_velocity: Vector3<f64>,
        positions: Vec<Vector3<f64>>,
    ) -> Self {
        let n = positions.len();
        let mut tr = Self {
            t0,
            dt,
            positions,
            velocities: Vec::with_capacity(n),
            accelerations: Vec::with_capacity(n),
        };
        tr.differentiate_from(start_velocity);
        tr
    }

    /// [`Self::from_start`] in place, from the points of a flat `[x0, y0, z0, x1, ...]` plan,
    /// reusing this trajectory's memory (the planner checks candidates without allocating).
    pub fn set_from_start(&mut self, t0: f64, dt: f64, start_velocity: Vector3<f64>, xi: &[f64]) {
        (self.t0, self.dt) = (t0, dt);
        self.positions.clear();
        self.positions
            .extend(xi.chunks_exact(3).map(Vector3::from_column_slice));
        self.differentiate_from(start_velocity);
    }

    fn differentiate_from(&mut self, start_velocity: Vector3<f64>) {
        let (n, dt, p) = (self.positions.len(), self.dt, &self.positions);
        self.velocities.clear();
        self.accelerations.clear();
        let mut before = start_velocity;
        for i in 0..n - 1 {
            let after = (p[i + 1] - p[i]) / dt;
            self.velocities.push(if i == 0 {
                start_velocity
            } else {
                (before + after) * 0.5
            });
            self.accelerations.push((after - before) / dt);
            before = after;
        }
        self.velocities.push(before);
        self.accelerations.push(self.accelerations[n - 2]);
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

    /// The largest speed (of the points after the first, whose velocity is the drone's, and of
    /// every segment between points: the speed a setpoint interpolated between them implies),
    /// acceleration and jerk (differences of neighbouring accelerations) against `limits`.
    /// Anything not finite fails.
    pub fn check_limits(&self, limits: &DynamicLimits) -> LimitCheck {
        let max_norm = |v: &mut dyn Iterator<Item = Vector3<f64>>| {
            v.map(|x| x.norm()).fold(
                0.0,
                |m: f64, x| if x.is_nan() { f64::INFINITY } else { m.max(x) },
            )
        };
        let dt = self.dt;
        let p = &self.positions;
        let segments = max_norm(&mut p.windows(2).map(|w| (w[1] - w[0]) / dt));
        let speed = segments.max(max_norm(&mut self.velocities.iter().skip(1).copied()));
        let accel = max_norm(&mut self.accelerations.iter().copied());
        let jerk = max_norm(&mut self.accelerations.windows(2).map(|w| (w[1] - w[0]) / dt));
        LimitCheck {
            max_speed_m_s: speed,
            max_acceleration_m_s2: accel,
            max_jerk_m_s3: jerk,
            within_limits: speed <= limits.max_speed_m_s
                && accel <= limits.max_acceleration_m_s2
                && jerk <= limits.max_jerk_m_s3,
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
