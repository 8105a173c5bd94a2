//! Frames of reference at the MAVLink boundary: ENU <-> NED vectors, body FLU -> ENU <-> body
//! FRD -> NED attitudes, yaw angles and rates, headings.
//!
//! Both frame changes are 180° rotations (ENU <-> NED about (1, 1, 0)/sqrt(2), FLU <-> FRD about
//! x), so each conversion is its own inverse and one constant serves both directions.

use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, TAU};

use nalgebra::{Quaternion, UnitQuaternion};
use world::angle::wrap_pi;

/// ENU vector -> NED vector (positions, velocities, accelerations alike): `(y, x, -z)`, in the
/// wire's `f32`. Takes `[f64; 3]` or a `Vector3<f64>`.
pub fn enu_to_ned(v_enu: impl Into<[f64; 3]>) -> [f32; 3] {
    let v = v_enu.into();
    [v[1] as f32, v[0] as f32, -v[2] as f32]
}

/// NED vector from the wire -> ENU vector.
pub fn ned_to_enu(v_ned: [f32; 3]) -> [f64; 3] {
    [v_ned[1] as f64, v_ned[0] as f64, -(v_ned[2] as f64)]
}

/// ENU yaw (0 = east, counter-clockwise) -> NED yaw (0 = north, clockwise): `pi/2 - yaw`,
/// wrapped into (-pi, pi]. The same formula converts back ([`yaw_ned_to_enu`]). NaN stays NaN
/// (MAVLink's "not commanded").
pub fn yaw_enu_to_ned(yaw_enu_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_enu_rad)
}

/// NED yaw -> ENU yaw, wrapped into (-pi, pi].
pub fn yaw_ned_to_enu(yaw_ned_rad: f64) -> f64 {
    wrap_pi(FRAC_PI_2 - yaw_ned_rad)
}

/// A yaw rate, or a yaw angle relative to the vehicle (a gimbal's), between the two senses:
/// clockwise positive (NED, MAVLink) <-> counter-clockwise positive (ENU). Its own inverse.
pub fn flip_yaw_sense(yaw_rad: f64) -> f64 {
    -yaw_rad
}

/// A NED heading or course [rad] as GLOBAL_POSITION_INT `hdg` and GPS_RAW_INT `cog` carry it:
/// centidegrees clockwise from north in [0, 36000).
pub fn heading_cdeg(heading_ned_rad: f64) -> u16 {
    (heading_ned_rad.rem_euclid(TAU).to_degrees() * 100.0).round() as u16 % 36000
}

/// ENU <-> NED as a rotation: 180° about (1, 1, 0)/sqrt(2).
fn q_enu_ned() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0))
}

/// FLU <-> FRD as a rotation: 180° about x.
fn q_flu_frd() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

/// MAVLink attitude (body FRD -> NED) -> CinePilot attitude (body FLU -> ENU):
/// `q_enu_ned * q_ned_frd * q_frd_flu`.
pub fn q_ned_frd_to_enu_flu(q_ned_frd: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_enu_ned() * q_ned_frd * q_flu_frd()
}

/// CinePilot attitude (body FLU -> ENU) -> MAVLink attitude (body FRD -> NED); the inverse of
/// [`q_ned_frd_to_enu_flu`], with the same two rotations.
pub fn q_enu_flu_to_ned_frd(q_enu_flu: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_enu_ned() * q_enu_flu * q_flu_frd()
}

/// MAVLink's roll, pitch, yaw (NED, Tait-Bryan ZYX, as ATTITUDE carries them) as a body
/// FRD -> NED quaternion.
pub fn q_ned_frd_from_euler(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll_rad, pitch_rad, yaw_rad)
}

/// A quaternion in MAVLink's field order `[w, x, y, z]` (ATTITUDE_QUATERNION q1..q4, ODOMETRY
/// and GIMBAL_DEVICE_ATTITUDE_STATUS `q`); nalgebra stores `[x, y, z, w]`, hence this.
pub fn q_to_wire(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// A quaternion from MAVLink's `[w, x, y, z]`, not yet normalised: the caller decides what
/// norm it trusts.
pub fn q_from_wire(q: [f32; 4]) -> Quaternion<f64> {
    Quaternion::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use std::f64::consts::PI;

    #[test]
    fn enu_and_ned_vectors_swap_axes_flip_z_and_round_trip() {
        assert_eq!(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert_eq!(enu_to_ned(Vector3::new(1.0, 2.0, 3.0)), [2.0, 1.0, -3.0]);
        assert_eq!(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0]);
        let v = [0.25, -7.5, 12.0];
        assert_eq!(ned_to_enu(enu_to_ned(v)), v);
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
        assert_eq!(wrap_pi(-PI), PI, "half-open range");
        assert!(yaw_enu_to_ned(f64::NAN).is_nan(), "not commanded stays so");
    }

    #[test]
    fn yaw_rates_and_relative_yaws_change_sense() {
        assert_eq!(flip_yaw_sense(0.3), -0.3);
        assert_eq!(flip_yaw_sense(flip_yaw_sense(-1.2)), -1.2);
    }

    #[test]
    fn headings_are_centidegrees_clockwise_from_north() {
        assert_eq!(heading_cdeg(0.0), 0);
        assert_eq!(heading_cdeg(FRAC_PI_2), 9000, "east");
        assert_eq!(heading_cdeg(-FRAC_PI_2), 27000, "west");
        assert_eq!(
            heading_cdeg(TAU - 1e-9),
            0,
            "just below north wraps to 0, not 36000"
        );
    }

    #[test]
    fn level_vehicle_facing_north_in_ned_faces_north_in_enu() {
        let q = q_ned_frd_to_enu_flu(UnitQuaternion::identity());
        // The known quaternion: facing north in ENU is a +90° yaw about up.
        let north = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        assert!(q.angle_to(&north) < 1e-12, "{q:?}");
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
    fn attitudes_round_trip_and_go_out_as_frd_to_ned() {
        let q = UnitQuaternion::from_euler_angles(0.4, -0.1, 1.3);
        let back = q_ned_frd_to_enu_flu(q_enu_flu_to_ned_frd(q));
        assert!(back.angle_to(&q) < 1e-12);
        // Facing north in ENU (yaw +90°) is NED yaw 0; level stays level.
        let north = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let (r, p, y) = q_enu_flu_to_ned_frd(north).euler_angles();
        assert!(
            r.abs() < 1e-9 && p.abs() < 1e-9 && y.abs() < 1e-9,
            "{r} {p} {y}"
        );
        // Nose up in FLU (negative rotation about y-left) is positive NED pitch.
        let up = UnitQuaternion::from_euler_angles(0.0, -0.2, 0.0);
        assert!((q_enu_flu_to_ned_frd(up).euler_angles().1 - 0.2).abs() < 1e-9);
    }

    #[test]
    fn wire_quaternions_put_w_first() {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let wire = q_to_wire(&q);
        let h = FRAC_1_SQRT_2 as f32;
        assert_eq!(wire, [h, 0.0, 0.0, h]);
        let back = UnitQuaternion::from_quaternion(q_from_wire(wire));
        assert!(back.angle_to(&q) < 1e-6);
    }
}
