//! The actor's forecast as the planner sees it: positions and headings at the plan's times.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::PlanError;

/// One predicted actor state (the forecaster's Kalman filter output).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorSample {
    /// Time, s (the plan's clock).
    pub t: f64,
    /// Position of the actor's centre, m (ENU).
    pub position: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
}

/// Checks that a forecast is usable: non-empty, finite, times strictly increasing.
/// Faster than anything filmed or flown, m/s.
pub const MAX_SPEED_M_S: f64 = 1000.0;

/// Refuses an empty forecast, one with a non-finite, unordered or out-of-range sample.
pub fn validate(forecast: &[ActorSample]) -> Result<(), PlanError> {
    if forecast.is_empty() {
        return Err(PlanError::EmptyForecast);
    }
    for (index, s) in forecast.iter().enumerate() {
        if !(s.t.is_finite()
            && s.position.iter().all(|v| v.is_finite())
            && s.velocity.iter().all(|v| v.is_finite()))
        {
            return Err(PlanError::NotFinite {
                what: "actor forecast",
            });
        }
        let (at, speed) = (s.position.norm(), s.velocity.norm());
        if at > crate::map::MAX_COORDINATE_M {
            return Err(PlanError::OutOfRange {
                what: "actor forecast position",
                value: at,
            });
        }
        if speed > MAX_SPEED_M_S {
            return Err(PlanError::OutOfRange {
                what: "actor forecast speed",
                value: speed,
            });
        }
        if index > 0 && s.t <= forecast[index - 1].t {
            return Err(PlanError::UnorderedForecast { index, t: s.t });
        }
    }
    Ok(())
}

/// Linear interpolation of the forecast at `t`; before the first or after the last sample the
/// end sample is held (position and velocity).
pub fn interpolate(forecast: &[ActorSample], t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let after = forecast.partition_point(|s| s.t <= t);
    if after == 0 {
        let s = &forecast[0];
        return (s.position, s.velocity);
    }
    if after == forecast.len() {
        let s = &forecast[after - 1];
        return (s.position, s.velocity);
    }
    let (a, b) = (&forecast[after - 1], &forecast[after]);
    let w = (t - a.t) / (b.t - a.t);
    (
        a.position.lerp(&b.position, w),
        a.velocity.lerp(&b.velocity, w),
    )
}

/// Samples from timed positions alone, velocities by finite differences (central inside,
/// one-sided at the ends): how a scenario's actor path becomes a forecast.
pub fn from_timed_positions(path: &[(f64, Vector3<f64>)]) -> Vec<ActorSample> {
    let n = path.len();
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let velocity = if hi > lo {
                (path[hi].1 - path[lo].1) / (path[hi].0 - path[lo].0)
            } else {
                Vector3::zeros()
            };
            ActorSample {
                t: path[i].0,
                position: path[i].1,
                velocity,
            }
        })
        .collect()
}

/// Headings (yaw, rad, ENU: 0 = east, counter-clockwise) from velocities. Below `hold_speed`
/// (m/s, horizontal) the heading is held: the last moving heading, or for a forecast that
/// starts still the first moving one ahead, or `fallback` if the actor never moves.
pub fn headings(velocities: &[Vector3<f64>], hold_speed: f64, fallback: f64, out: &mut [f64]) {
    let moving = |v: &Vector3<f64>| v.xy().norm() > hold_speed;
    let mut last = velocities
        .iter()
        .find(|v| moving(v))
        .map_or(fallback, |v| v.y.atan2(v.x));
    for (v, h) in velocities.iter().zip(out.iter_mut()) {
        if moving(v) {
            last = v.y.atan2(v.x);
        }
        *h = last;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_is_held_while_the_actor_stops() {
        let v = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ];
        let mut h = [0.0; 4];
        headings(&v, 0.3, 1.0, &mut h);
        let q = std::f64::consts::FRAC_PI_2;
        assert_eq!(h, [q, q, q, std::f64::consts::PI]);
        headings(&[Vector3::zeros(); 4], 0.3, 1.0, &mut h);
        assert_eq!(h, [1.0; 4]);
    }

    #[test]
    fn forecast_is_interpolated_linearly_and_held_at_the_ends() {
        let f =
            from_timed_positions(&[(0.0, Vector3::zeros()), (2.0, Vector3::new(4.0, 0.0, 0.0))]);
        assert_eq!(interpolate(&f, 1.0).0, Vector3::new(2.0, 0.0, 0.0));
        assert_eq!(interpolate(&f, 1.0).1, Vector3::new(2.0, 0.0, 0.0));
        assert_eq!(interpolate(&f, 9.0).0, Vector3::new(4.0, 0.0, 0.0));
        assert_eq!(interpolate(&f, -1.0).0, Vector3::zeros());
    }

    #[test]
    fn bad_forecasts_are_rejected() {
        assert_eq!(validate(&[]), Err(PlanError::EmptyForecast));
        let mut f = from_timed_positions(&[(0.0, Vector3::zeros()), (1.0, Vector3::x())]);
        f[1].t = 0.0;
        assert!(matches!(
            validate(&f),
            Err(PlanError::UnorderedForecast { index: 1, .. })
        ));
        f[1].t = 1.0;
        f[1].position.x = f64::NAN;
        assert!(matches!(validate(&f), Err(PlanError::NotFinite { .. })));
    }
}
