//! Angle wrapping for the link's setpoints (the yaw the trajectory is interpolated along).
//!
//! The MAVLink conventions (frames, yaws, type masks, time fields) are in `mav_conventions`.

use std::f64::consts::PI;

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}
