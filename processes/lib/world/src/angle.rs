//! Angle wrapping, once for every process: the planner's shot geometry, the simulator's vehicle,
//! gimbal and actor models, and the autopilot link's frame conversions all wrap headings the same way.

use std::f64::consts::PI;

/// The angle `a` [rad] wrapped into (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_keeps_angles_in_half_open_range() {
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(0.1 + 20.0 * PI) - 0.1).abs() < 1e-9);
    }
}
