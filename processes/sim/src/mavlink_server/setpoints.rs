//! What the simulated PX4 is told to fly and point: SET_POSITION_TARGET_LOCAL_NED becomes the
//! vehicle's ENU [`Setpoint`], GIMBAL_MANAGER_SET_PITCHYAW the gimbal's [`GimbalSetpoint`].
//! The frame and yaw conventions are the shared `mavlink_conventions`.

use mavlink::dialects::common::*;
use mavlink_conventions::frames::{flip_yaw_sense, ned_to_enu, yaw_ned_to_enu};
use nalgebra::Vector3;

use crate::gimbal::{GimbalSetpoint, YawFrame};
use crate::vehicle::Setpoint;

/// SET_POSITION_TARGET_LOCAL_NED in the local NED frame -> an ENU setpoint, NaN where the type
/// mask says "ignore". Other frames, force setpoints and nothing usable: `None`.
pub fn setpoint_from_local_ned(sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Option<Setpoint> {
    use PositionTargetTypemask as M;
    if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED
        || sp.type_mask.contains(M::POSITION_TARGET_TYPEMASK_FORCE_SET)
    {
        return None;
    }
    let m = sp.type_mask;
    let pick = |v: f32, ignore: M| if m.contains(ignore) { f32::NAN } else { v };
    // Each NED axis with its own ignore bit, then NED -> ENU.
    let enu = |n: (f32, M), e: (f32, M), d: (f32, M)| {
        Vector3::from(ned_to_enu([pick(n.0, n.1), pick(e.0, e.1), pick(d.0, d.1)]))
    };
    let setpoint = Setpoint {
        pos_enu_m: enu(
            (sp.x, M::POSITION_TARGET_TYPEMASK_X_IGNORE),
            (sp.y, M::POSITION_TARGET_TYPEMASK_Y_IGNORE),
            (sp.z, M::POSITION_TARGET_TYPEMASK_Z_IGNORE),
        ),
        vel_enu_m_s: enu(
            (sp.vx, M::POSITION_TARGET_TYPEMASK_VX_IGNORE),
            (sp.vy, M::POSITION_TARGET_TYPEMASK_VY_IGNORE),
            (sp.vz, M::POSITION_TARGET_TYPEMASK_VZ_IGNORE),
        ),
        acc_enu_m_s2: enu(
            (sp.afx, M::POSITION_TARGET_TYPEMASK_AX_IGNORE),
            (sp.afy, M::POSITION_TARGET_TYPEMASK_AY_IGNORE),
            (sp.afz, M::POSITION_TARGET_TYPEMASK_AZ_IGNORE),
        ),
        yaw_rad: yaw_ned_to_enu(pick(sp.yaw, M::POSITION_TARGET_TYPEMASK_YAW_IGNORE) as f64),
        yaw_rate_rad_s: flip_yaw_sense(pick(
            sp.yaw_rate,
            M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        ) as f64),
    };
    setpoint.is_valid().then_some(setpoint)
}

/// GIMBAL_MANAGER_SET_PITCHYAW -> the sim gimbal's setpoint. MAVLink yaw is clockwise
/// positive, relative to the vehicle or (YAW_LOCK / YAW_IN_EARTH_FRAME) to north; the sim's is
/// counter-clockwise, relative to the vehicle or to east.
pub fn gimbal_setpoint(g: &GIMBAL_MANAGER_SET_PITCHYAW_DATA) -> GimbalSetpoint {
    let earth = g.flags.intersects(
        GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_LOCK
            | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME,
    );
    let yaw = g.yaw as f64;
    GimbalSetpoint {
        pitch_rad: g.pitch as f64,
        yaw_rad: if earth {
            yaw_ned_to_enu(yaw)
        } else {
            flip_yaw_sense(yaw)
        },
        pitch_rate_rad_s: g.pitch_rate as f64,
        yaw_rate_rad_s: flip_yaw_sense(g.yaw_rate as f64),
        yaw_frame: if earth {
            YawFrame::Earth
        } else {
            YawFrame::Vehicle
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn local_ned_setpoints_become_enu_honouring_the_type_mask() {
        use PositionTargetTypemask as M;
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            vy: f32::NAN,
            yaw: 0.0,
            type_mask: M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        let s = setpoint_from_local_ned(&sp).unwrap();
        assert_eq!(s.pos_enu_m, Vector3::new(2.0, 1.0, 3.0));
        assert_eq!(s.vel_enu_m_s.y, 0.5, "NED vx is ENU north");
        assert!(s.vel_enu_m_s.x.is_nan() && s.vel_enu_m_s.z.is_nan());
        assert!(s.acc_enu_m_s2.iter().all(|a| a.is_nan()));
        assert!((s.yaw_rad - FRAC_PI_2).abs() < 1e-12, "NED yaw 0 = north");
        assert!(s.yaw_rate_rad_s.is_nan());
        let body = SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_BODY_FRD,
            ..sp
        };
        assert!(
            setpoint_from_local_ned(&body).is_none(),
            "other frames are refused"
        );
    }

    #[test]
    fn gimbal_yaw_turns_from_clockwise_to_counter_clockwise() {
        let g = GIMBAL_MANAGER_SET_PITCHYAW_DATA {
            pitch: f32::NAN,
            yaw: f32::NAN,
            pitch_rate: 0.1,
            yaw_rate: 0.3,
            ..Default::default()
        };
        let s = gimbal_setpoint(&g);
        assert_eq!(s.yaw_frame, YawFrame::Vehicle);
        assert!(
            (s.yaw_rate_rad_s + 0.3).abs() < 1e-6,
            "right = clockwise = negative ENU"
        );
        assert!((s.pitch_rate_rad_s - 0.1).abs() < 1e-6);
        assert!(s.pitch_rad.is_nan() && s.yaw_rad.is_nan());
    }
}
