//! The messages the simulated PX4 sends about itself, each built from the sim state: one
//! function per message of the stream table (`streams::STREAMS`), the heartbeats of
//! the gimbal device and the GPS module, and the actor's GPS fix.
//!
//! Conversions to the wire (NED, FRD, clockwise yaw, scaled integers, `time_boot_ms`) are the
//! shared `mavlink_conventions`; the sim clock is seconds since its boot.

use mavlink::dialects::common::*;
use mavlink_conventions::fields::{
    deg_to_e7, m_s_to_cm_s, m_to_mm, time_boot_ms_from_s, time_usec_from_s,
};
use mavlink_conventions::frames::{
    enu_to_ned, flip_yaw_sense, heading_cdeg, q_enu_flu_to_ned_frd, q_to_wire,
};
use mavlink_conventions::ids::{COMP_AUTOPILOT, COMP_GIMBAL};
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_2;

use crate::gps::GpsFix;
use crate::modes::FlightMode;
use crate::world::SimState;

/// What the stream messages are built from: the sim and the server's own state.
pub struct StreamSource<'a> {
    pub sim: &'a SimState,
    /// Where the vehicle stood at start: HOME_POSITION and `relative_alt`.
    pub home_enu_m: Vector3<f64>,
    /// Primary control of the gimbal manager (sysid, compid); (0, 0) = nobody.
    pub gimbal_primary: (u8, u8),
}

impl StreamSource<'_> {
    fn time_boot_ms(&self) -> u32 {
        time_boot_ms_from_s(self.sim.t_s())
    }
}

/// A stream message and the component of the vehicle's system that sends it.
pub type FromComponent = (u8, MavMessage);

/// A HEARTBEAT of any of the simulated components, active.
pub fn heartbeat_of(
    mavtype: MavType,
    autopilot: MavAutopilot,
    base_mode: MavModeFlag,
    custom_mode: u32,
) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype,
        autopilot,
        base_mode,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The HEARTBEAT of a component that is no autopilot (the gimbal device, the GPS module).
pub fn peer_heartbeat(mavtype: MavType) -> MavMessage {
    heartbeat_of(
        mavtype,
        MavAutopilot::MAV_AUTOPILOT_INVALID,
        MavModeFlag::empty(),
        0,
    )
}

/// The autopilot's HEARTBEAT: a PX4 quadrotor, its mode as PX4's `custom_mode`, standby until
/// armed.
pub fn heartbeat(src: &StreamSource) -> FromComponent {
    let modes = src.sim.modes();
    let armed = modes.armed();
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    let mut hb = heartbeat_of(
        MavType::MAV_TYPE_QUADROTOR,
        MavAutopilot::MAV_AUTOPILOT_PX4,
        base,
        modes.mode().px4_custom_mode(),
    );
    if let MavMessage::HEARTBEAT(h) = &mut hb {
        h.system_status = if armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
    }
    (COMP_AUTOPILOT, hb)
}

/// SYS_STATUS: every sensor present, enabled and healthy; a steady battery.
pub fn sys_status(_: &StreamSource) -> FromComponent {
    use MavSysStatusSensor as S;
    let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    let msg = MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: sensors,
        load: 300,
        voltage_battery: 16_000,
        current_battery: -1,
        battery_remaining: 80,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// ATTITUDE: roll, pitch, yaw of body FRD -> NED.
pub fn attitude(src: &StreamSource) -> FromComponent {
    let s = src.sim.vehicle().state();
    let (roll, pitch, yaw) = q_enu_flu_to_ned_frd(s.attitude).euler_angles();
    let msg = MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: src.time_boot_ms(),
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        yawspeed: flip_yaw_sense(s.yaw_rate_rad_s) as f32,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// ATTITUDE_QUATERNION: body FRD -> NED.
pub fn attitude_quaternion(src: &StreamSource) -> FromComponent {
    let s = src.sim.vehicle().state();
    let [q1, q2, q3, q4] = q_to_wire(&q_enu_flu_to_ned_frd(s.attitude));
    let msg = MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: src.time_boot_ms(),
        q1,
        q2,
        q3,
        q4,
        yawspeed: flip_yaw_sense(s.yaw_rate_rad_s) as f32,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// LOCAL_POSITION_NED: position and velocity in the local NED frame.
pub fn local_position_ned(src: &StreamSource) -> FromComponent {
    let s = src.sim.vehicle().state();
    let [x, y, z] = enu_to_ned(s.pos_enu_m);
    let [vx, vy, vz] = enu_to_ned(s.vel_enu_m_s);
    let msg = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: src.time_boot_ms(),
        x,
        y,
        z,
        vx,
        vy,
        vz,
    });
    (COMP_AUTOPILOT, msg)
}

/// GLOBAL_POSITION_INT: the vehicle's fused global position and heading.
pub fn global_position_int(src: &StreamSource) -> FromComponent {
    let s = src.sim.vehicle().state();
    let geo = src.sim.frame().to_geodetic(&s.pos_enu_m);
    let [vx, vy, vz] = enu_to_ned(s.vel_enu_m_s).map(m_s_to_cm_s);
    let msg = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: src.time_boot_ms(),
        lat: deg_to_e7(geo.lat_deg),
        lon: deg_to_e7(geo.lon_deg),
        alt: m_to_mm(geo.alt_m),
        relative_alt: m_to_mm(s.pos_enu_m.z - src.home_enu_m.z),
        vx,
        vy,
        vz,
        hdg: heading_cdeg(FRAC_PI_2 - s.yaw_rad),
    });
    (COMP_AUTOPILOT, msg)
}

/// HOME_POSITION: where the vehicle stood at start, level.
pub fn home_position(src: &StreamSource) -> FromComponent {
    let home = src.sim.frame().to_geodetic(&src.home_enu_m);
    let [x, y, z] = enu_to_ned(src.home_enu_m);
    let msg = MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: deg_to_e7(home.lat_deg),
        longitude: deg_to_e7(home.lon_deg),
        altitude: m_to_mm(home.alt_m),
        x,
        y,
        z,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// EXTENDED_SYS_STATE: the landed state, from the vehicle and the mode.
pub fn extended_sys_state(src: &StreamSource) -> FromComponent {
    let landed_state = match (src.sim.vehicle().state().landed, src.sim.modes().mode()) {
        (true, _) => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        (false, FlightMode::Takeoff) => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
        (false, FlightMode::Land) => MavLandedState::MAV_LANDED_STATE_LANDING,
        (false, _) => MavLandedState::MAV_LANDED_STATE_IN_AIR,
    };
    let msg = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state,
    });
    (COMP_AUTOPILOT, msg)
}

/// GPS_RAW_INT: the vehicle's own receiver, a good 3D fix at the true position.
pub fn gps_raw_int(src: &StreamSource) -> FromComponent {
    let s = src.sim.vehicle().state();
    let geo = src.sim.frame().to_geodetic(&s.pos_enu_m);
    let speed = s.vel_enu_m_s.xy().norm();
    // Course over ground: the velocity's NED heading, atan2(east, north).
    let cog = s.vel_enu_m_s.x.atan2(s.vel_enu_m_s.y);
    let msg = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: time_usec_from_s(src.sim.t_s()),
        lat: deg_to_e7(geo.lat_deg),
        lon: deg_to_e7(geo.lon_deg),
        alt: m_to_mm(geo.alt_m),
        eph: 80,
        epv: 120,
        vel: (speed * 100.0).round() as u16,
        cog: heading_cdeg(cog),
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 14,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// BATTERY_STATUS: a 4S LiPo at 80 %.
pub fn battery_status(_: &StreamSource) -> FromComponent {
    let mut voltages = [u16::MAX; 10];
    voltages[..4].fill(4_000);
    let msg = MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: 80,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// GIMBAL_MANAGER_STATUS: who has primary control of the gimbal manager.
pub fn gimbal_manager_status(src: &StreamSource) -> FromComponent {
    let msg = MavMessage::GIMBAL_MANAGER_STATUS(GIMBAL_MANAGER_STATUS_DATA {
        time_boot_ms: src.time_boot_ms(),
        flags: GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_ROLL_LOCK
            | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_PITCH_LOCK,
        gimbal_device_id: COMP_GIMBAL,
        primary_control_sysid: src.gimbal_primary.0,
        primary_control_compid: src.gimbal_primary.1,
        ..Default::default()
    });
    (COMP_AUTOPILOT, msg)
}

/// GIMBAL_DEVICE_ATTITUDE_STATUS, from the gimbal device: the camera's attitude (FRD -> NED,
/// yaw in the earth frame) and its yaw relative to the vehicle.
pub fn gimbal_device_attitude_status(src: &StreamSource) -> FromComponent {
    let gimbal = src.sim.gimbal();
    let q = q_enu_flu_to_ned_frd(gimbal.camera_attitude(src.sim.vehicle().state().yaw_rad));
    let msg = MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
        time_boot_ms: src.time_boot_ms(),
        q: q_to_wire(&q),
        angular_velocity_x: f32::NAN,
        angular_velocity_y: f32::NAN,
        angular_velocity_z: f32::NAN,
        flags: GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_ROLL_LOCK
            | GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_PITCH_LOCK
            | GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
        delta_yaw: flip_yaw_sense(gimbal.yaw_relative_rad()) as f32,
        delta_yaw_velocity: f32::NAN,
        ..Default::default()
    });
    (COMP_GIMBAL, msg)
}

/// The actor's GPS module's GLOBAL_POSITION_INT for one noisy fix; no heading.
pub fn actor_fix(fix: &GpsFix) -> MavMessage {
    let [vx, vy, vz] = enu_to_ned(fix.vel_enu_m_s).map(m_s_to_cm_s);
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_boot_ms_from_s(fix.t_s),
        lat: deg_to_e7(fix.geodetic.lat_deg),
        lon: deg_to_e7(fix.geodetic.lon_deg),
        alt: m_to_mm(fix.geodetic.alt_m),
        relative_alt: 0,
        vx,
        vy,
        vz,
        hdg: u16::MAX,
    })
}
