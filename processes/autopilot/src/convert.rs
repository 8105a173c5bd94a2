//! Frame, angle and time conversions at the MAVLink boundary, and the setpoint type masks.
//!
//! Inside CinePilot: ENU (x east, y north, z up), body FLU, yaw 0 = east counter-clockwise
//! positive. On the wire: NED (x north, y east, z down), body FRD, yaw 0 = north clockwise
//! positive. Both frame changes are 180° rotations, so each conversion is its own inverse.

use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};

use mavlink::dialects::ardupilotmega::PositionTargetTypemask as Mask;
use nalgebra::{Quaternion, UnitQuaternion};

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

/// ENU vector -> NED vector (positions, velocities, accelerations alike).
pub fn enu_to_ned(v: [f64; 3]) -> [f32; 3] {
    [v[1] as f32, v[0] as f32, -v[2] as f32]
}

/// NED vector -> ENU vector.
pub fn ned_to_enu(v: [f32; 3]) -> [f64; 3] {
    [v[1] as f64, v[0] as f64, -(v[2] as f64)]
}

/// ENU yaw -> NED yaw: `pi/2 - yaw`, wrapped. The same formula converts back.
pub fn yaw_enu_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_enu)
}

/// NED yaw -> ENU yaw.
pub fn yaw_ned_to_enu(yaw_ned: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_ned)
}

/// NED -> ENU as a rotation: 180° about (1, 1, 0)/sqrt(2).
fn q_enu_ned() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0))
}

/// FLU -> FRD as a rotation: 180° about x.
fn q_frd_flu() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

/// MAVLink attitude (body FRD -> NED) -> CinePilot attitude (body FLU -> ENU).
pub fn q_ned_frd_to_enu_flu(q_ned_frd: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_enu_ned() * q_ned_frd * q_frd_flu()
}

/// MAVLink's roll, pitch, yaw (NED, Tait-Bryan ZYX) as a body FRD -> NED quaternion.
pub fn q_ned_frd_from_euler(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// The type mask for trajectory setpoints: position, velocity, acceleration and yaw are used,
/// yaw rate is ignored.
///
/// PX4 offboard tracks all three with its position controller (velocity and acceleration as
/// feed-forward). ArduPilot Copter GUIDED (4.1 and later) accepts the same combination —
/// position + velocity + acceleration with yaw, mask 0x0800 = 2048 — and is given it too.
pub fn trajectory_mask() -> Mask {
    Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
}

/// The type mask for hold setpoints: position with a zero velocity and yaw; acceleration and
/// yaw rate ignored (0x09C0 = 2496, accepted by PX4 and ArduPilot GUIDED alike).
pub fn hold_mask() -> Mask {
    Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | Mask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | Mask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
}

/// MAVLink `time_boot_ms` of our own messages: milliseconds since the link started, wrapping
/// after 49.7 days as the 32-bit field does.
pub fn time_boot_ms(now_ns: u64, boot_ns: u64) -> u32 {
    (now_ns.saturating_sub(boot_ns) / 1_000_000) as u32
}

/// Whether `time_boot_ms` `b` is later than `a`, across the 32-bit wrap.
pub fn boot_ms_after(b: u32, a: u32) -> bool {
    let d = b.wrapping_sub(a);
    d != 0 && d < u32::MAX / 2
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn enu_and_ned_vectors_swap_axes_and_flip_z() {
        assert_eq!(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert_eq!(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn yaw_east_is_ned_ninety_degrees_and_converts_back() {
        assert!((yaw_enu_to_ned(0.0) - FRAC_PI_2).abs() < 1e-12, "east");
        assert!(yaw_enu_to_ned(FRAC_PI_2).abs() < 1e-12, "north");
        assert!((yaw_enu_to_ned(PI) + FRAC_PI_2).abs() < 1e-12, "west");
        assert!((yaw_enu_to_ned(-FRAC_PI_2) - PI).abs() < 1e-12, "south");
        for k in -20..20 {
            let y = k as f64 * 0.37;
            let back = yaw_ned_to_enu(yaw_enu_to_ned(y));
            assert!(wrap_pi(back - y).abs() < 1e-12);
            assert!(yaw_enu_to_ned(y) > -PI && yaw_enu_to_ned(y) <= PI);
        }
    }

    #[test]
    fn level_vehicle_facing_north_in_ned_faces_north_in_enu() {
        let q = q_ned_frd_to_enu_flu(UnitQuaternion::identity());
        let fwd = q * Vector3::x();
        let up = q * Vector3::z();
        let left = q * Vector3::y();
        assert!(
            (fwd - Vector3::y()).norm() < 1e-12,
            "forward = north: {fwd}"
        );
        assert!((up - Vector3::z()).norm() < 1e-12, "up = up: {up}");
        assert!((left + Vector3::x()).norm() < 1e-12, "left = west: {left}");
    }

    #[test]
    fn attitude_conversion_matches_vectors_mapped_one_by_one() {
        // Any attitude: a body vector mapped FLU -> FRD -> NED -> ENU by hand must agree with the
        // converted quaternion; yaw must agree with the yaw formula.
        let (roll, pitch, yaw) = (0.2, -0.3, 2.5);
        let q_ned = q_ned_frd_from_euler(roll, pitch, yaw);
        let q_enu = q_ned_frd_to_enu_flu(q_ned);
        for v_flu in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, -2.0, 0.5),
        ] {
            let v_frd = Vector3::new(v_flu.x, -v_flu.y, -v_flu.z);
            let n = q_ned * v_frd;
            let by_hand = Vector3::new(n.y, n.x, -n.z);
            assert!((q_enu * v_flu - by_hand).norm() < 1e-12);
        }
        let (_, _, yaw_enu) = q_enu.euler_angles();
        assert!((yaw_enu - yaw_ned_to_enu(yaw)).abs() < 1e-9);
        // Roll right (NED, positive) is a rotation about the forward axis that lowers the
        // right side: in FLU the left side goes up.
        let rolled = q_ned_frd_to_enu_flu(q_ned_frd_from_euler(0.3, 0.0, 0.0));
        assert!((rolled * Vector3::y()).z > 0.0);
        // Nose up (positive pitch) raises the forward axis.
        let pitched = q_ned_frd_to_enu_flu(q_ned_frd_from_euler(0.0, 0.3, 0.0));
        assert!((pitched * Vector3::x()).z > 0.0);
    }

    #[test]
    fn masks_use_position_velocity_acceleration_and_yaw() {
        assert_eq!(trajectory_mask().bits(), 0x0800);
        assert_eq!(hold_mask().bits(), 2496);
        assert!(!hold_mask().contains(Mask::POSITION_TARGET_TYPEMASK_VX_IGNORE));
        assert!(!hold_mask().contains(Mask::POSITION_TARGET_TYPEMASK_YAW_IGNORE));
    }

    #[test]
    fn boot_time_counts_milliseconds_and_orders_across_the_wrap() {
        assert_eq!(time_boot_ms(5_000_000_000, 1_000_000_000), 4_000);
        assert_eq!(time_boot_ms(0, 1_000_000_000), 0);
        assert!(boot_ms_after(10, 5));
        assert!(!boot_ms_after(5, 10));
        assert!(!boot_ms_after(5, 5));
        assert!(boot_ms_after(3, u32::MAX - 3), "across the wrap");
    }
}
