//! Flight-loop topics: actor fixes and forecasts, vehicle state, shots, trajectories, sim truth.
//!
//! Frames: local ENU in metres (x east, y north, z up) about the configured origin; geodetic only
//! in [`ActorFix`], converted once by the forecaster. Times: CLOCK_MONOTONIC ns.

use crate::message;
use crate::validate::{
    count, finite, in_range, vec3, Invalid, Message, MAX_ACCEL_M_S2, MAX_LOCAL_M, MAX_SPEED_M_S,
};
use crate::{message_common, Stamp, MAX_HORIZON_POINTS};

message! {
    /// A GPS fix of the actor (from the actor's GPS module, via the autopilot link).
    /// `stamp.t_origin_ns` is the monotonic time the fix was received.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ActorFix (version = 1, layout = 0xea6c_aa2c_9037_4741) {
        pub stamp: Stamp => stamp,
        /// [deg] WGS-84 latitude.
        pub lat_deg: f64 => value,
        /// [deg] WGS-84 longitude.
        pub lon_deg: f64 => value,
        /// [m] altitude above the WGS-84 ellipsoid.
        pub alt_m: f64 => value,
        /// [m/s] velocity reported by the module, ENU; NaN when the module reports none.
        pub vel_enu_m_s: [f64; 3] => value,
        /// [m] 1-sigma horizontal accuracy as reported; NaN when unknown.
        pub h_acc_m: f64 => value,
        /// [m] 1-sigma vertical accuracy as reported; NaN when unknown.
        pub v_acc_m: f64 => value,
        /// [ms] the module's own time of the fix (MAVLink `time_boot_ms`), for ordering.
        pub t_module_ms: u32 => value,
        /// MAVLink system id of the module that sent it.
        pub source_system: u8 => value,
        pub _pad: [u8; 3] => pad,
    }
}

impl Message for ActorFix {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        in_range("lat_deg", self.lat_deg, -90.0, 90.0)?;
        in_range("lon_deg", self.lon_deg, -180.0, 180.0)?;
        in_range("alt_m", self.alt_m, -1_000.0, 20_000.0)?;
        for v in self.vel_enu_m_s {
            if !v.is_nan() {
                in_range("vel_enu_m_s", v, -MAX_SPEED_M_S, MAX_SPEED_M_S)?;
            }
        }
        for (field, acc) in [("h_acc_m", self.h_acc_m), ("v_acc_m", self.v_acc_m)] {
            if !acc.is_nan() {
                in_range(field, acc, 0.0, 10_000.0)?;
            }
        }
        Ok(())
    }
}

/// The kind of actor being filmed; selects speed limits, detector classes and sizes.
///
/// On the bus it travels as a `u8` (a foreign value in an enum field would be undefined
/// behaviour); [`ActorKind::from_u8`] is the checked way back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ActorKind {
    Person = 0,
    Car = 1,
    Bicycle = 2,
    Motorcycle = 3,
}

impl ActorKind {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Person,
            1 => Self::Car,
            2 => Self::Bicycle,
            3 => Self::Motorcycle,
            _ => return None,
        })
    }
}

/// [`ActorForecast::sources`]: the actor's GPS fixes.
pub const FORECAST_FROM_GPS: u8 = 1;
/// [`ActorForecast::sources`]: vision sightings.
pub const FORECAST_FROM_VISION: u8 = 2;

message! {
    /// The forecaster's prediction: `n` samples `dt_s` apart starting at `t0_ns`.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ActorForecast (version = 2, layout = 0x54fe_29bc_f98b_99a6) {
        pub stamp: Stamp => stamp,
        /// [ns, CLOCK_MONOTONIC] time of sample 0.
        pub t0_ns: u64 => value,
        /// [s] spacing of the samples.
        pub dt_s: f64 => value,
        /// Number of valid samples (<= MAX_HORIZON_POINTS).
        pub n: u32 => value,
        /// What the forecast rests on now: [`FORECAST_FROM_GPS`] | [`FORECAST_FROM_VISION`] (a
        /// source counts while it was accepted within the last second).
        pub sources: u8 => value,
        pub _pad: [u8; 3] => pad,
        /// [m] predicted actor position, ENU.
        pub pos_enu_m: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
        /// [m/s] predicted actor velocity, ENU.
        pub vel_enu_m_s: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
        /// [m^2] diagonal of the position covariance (E, N, U).
        pub pos_var_m2: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
    }
}

impl Message for ActorForecast {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        count("n", self.n, MAX_HORIZON_POINTS)?;
        if self.n < 2 {
            return Err(Invalid {
                field: "n",
                reason: "a forecast needs at least 2 samples",
            });
        }
        in_range("dt_s", self.dt_s, 1e-3, 10.0)?;
        let n = self.n as usize;
        for i in 0..n {
            vec3("pos_enu_m", &self.pos_enu_m[i], MAX_LOCAL_M)?;
            vec3("vel_enu_m_s", &self.vel_enu_m_s[i], MAX_SPEED_M_S)?;
            for v in self.pos_var_m2[i] {
                in_range("pos_var_m2", v, 0.0, 1e8)?;
            }
        }
        Ok(())
    }
}

message! {
    /// The drone's state as reported by the flight controller, converted to ENU.
    ///
    /// A flight controller that sends positions but no attitude (no ATTITUDE, ATTITUDE_QUATERNION
    /// or ODOMETRY) still yields a state, so holds and plans keep working: `attitude_known` is then
    /// 0, `yaw_enu_rad` is the heading of the horizontal velocity when the vehicle moves (else the
    /// last yaw published, 0 at first) and `q_enu_flu` is the level rotation by that yaw, so the two
    /// agree. Neither is measured then: a consumer that needs the real attitude (a camera pose)
    /// must check the flag.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct VehicleState (version = 2, layout = 0x8997_5025_b358_0eef) {
        pub stamp: Stamp => stamp,
        /// [m] position, ENU.
        pub pos_enu_m: [f64; 3] => value,
        /// [m/s] velocity, ENU.
        pub vel_enu_m_s: [f64; 3] => value,
        /// Attitude quaternion body(FLU) -> ENU, [w, x, y, z].
        pub q_enu_flu: [f64; 4] => value,
        /// [rad] heading, ENU convention (0 = east, counter-clockwise positive).
        pub yaw_enu_rad: f64 => value,
        /// 1 when armed.
        pub armed: u8 => value,
        /// 1 when the flight controller is in OFFBOARD (PX4) / GUIDED (ArduPilot).
        pub offboard: u8 => value,
        /// 1 when the flight controller reports being landed.
        pub landed: u8 => value,
        /// 1 when `q_enu_flu` is the attitude the flight controller reported; 0 when it reported
        /// none (see the type's doc for what the attitude fields hold then).
        pub attitude_known: u8 => value,
        pub _pad: [u8; 4] => pad,
    }
}

impl Message for VehicleState {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        vec3("pos_enu_m", &self.pos_enu_m, MAX_LOCAL_M)?;
        vec3("vel_enu_m_s", &self.vel_enu_m_s, MAX_SPEED_M_S)?;
        let mut norm2 = 0.0;
        for c in self.q_enu_flu {
            finite("q_enu_flu", c)?;
            norm2 += c * c;
        }
        if (norm2 - 1.0).abs() > 0.05 {
            return Err(Invalid {
                field: "q_enu_flu",
                reason: "not a unit quaternion",
            });
        }
        in_range("yaw_enu_rad", self.yaw_enu_rad, -10.0, 10.0)?;
        if self.attitude_known > 1 {
            return Err(Invalid {
                field: "attitude_known",
                reason: "a flag is 0 or 1",
            });
        }
        Ok(())
    }
}

/// How the shot's parameters move over time.
/// Travels as a `u8`, like [`ActorKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ShotMotion {
    /// Constant parameters.
    Static = 0,
    /// phi_rel advances at `rate` [rad/s].
    Orbit = 1,
    /// distance changes at `rate` [m/s] (negative: dolly in).
    Dolly = 2,
    /// theta_rel advances at `rate` [rad/s].
    Crane = 3,
}

impl ShotMotion {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Static,
            1 => Self::Orbit,
            2 => Self::Dolly,
            3 => Self::Crane,
            _ => return None,
        })
    }
}

message! {
    /// The shot to film, in the paper's parameters (Fig. 2).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Shot (version = 1, layout = 0x65d5_9ec4_5d72_0391) {
        pub stamp: Stamp => stamp,
        /// [m] camera–actor distance (from the shot scale, the camera's field of view and the actor's size).
        pub distance_m: f64 => value,
        /// [rad] line-of-action angle relative to the actor's heading (0 = in front, pi/2 = left side).
        pub phi_rel_rad: f64 => value,
        /// [rad] tilt angle above the actor's horizon.
        pub theta_rel_rad: f64 => value,
        /// [0..1] desired horizontal screen position of the actor (0 = left edge).
        pub sp_x: f64 => value,
        /// [0..1] desired vertical screen position of the actor (0 = top edge).
        pub sp_y: f64 => value,
        /// Rate of the dynamic parameter (see `motion`), unit by motion.
        pub rate: f64 => value,
        /// [s] blend time from the previous shot to this one.
        pub transition_s: f64 => value,
        /// A [`ShotMotion`] as u8.
        pub motion: u8 => value,
        /// An [`ActorKind`] as u8.
        pub actor_kind: u8 => value,
        pub _pad: [u8; 6] => pad,
    }
}

impl Message for Shot {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        in_range("distance_m", self.distance_m, 0.5, 500.0)?;
        in_range("phi_rel_rad", self.phi_rel_rad, -10.0, 10.0)?;
        in_range(
            "theta_rel_rad",
            self.theta_rel_rad,
            -core::f64::consts::PI,
            core::f64::consts::PI,
        )?;
        in_range("sp_x", self.sp_x, 0.0, 1.0)?;
        in_range("sp_y", self.sp_y, 0.0, 1.0)?;
        in_range("rate", self.rate, -100.0, 100.0)?;
        in_range("transition_s", self.transition_s, 0.0, 600.0)?;
        if ShotMotion::from_u8(self.motion).is_none() {
            return Err(Invalid {
                field: "motion",
                reason: "unknown shot motion",
            });
        }
        if ActorKind::from_u8(self.actor_kind).is_none() {
            return Err(Invalid {
                field: "actor_kind",
                reason: "unknown actor kind",
            });
        }
        Ok(())
    }
}

/// Who asked for a shot on `shot_request`. Travels as a `u8`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ShotSource {
    /// `cinepilot shot` on the command line.
    Command = 0,
    /// The Foxglove bridge (an operator's publish panel).
    Bridge = 1,
    /// `cinepilot replay` re-sending a recorded request.
    Replay = 2,
}

impl ShotSource {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Command,
            1 => Self::Bridge,
            2 => Self::Replay,
            _ => return None,
        })
    }
}

message! {
    /// An operator's request to film another shot. The director checks it against its own limits
    /// and, when it takes it, publishes it on `shot` (which keeps it for restarted subscribers); a
    /// request is never flown without the director.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ShotRequest (version = 1, layout = 0xf283_2b4d_3af2_b7c5) {
        pub stamp: Stamp => stamp,
        /// The shot asked for; its own stamp is not read.
        pub shot: Shot => value,
        /// Chosen by the requester so that it can recognise the director's answer in its logs.
        pub request_id: u64 => value,
        /// A [`ShotSource`] as u8.
        pub source: u8 => value,
        pub _pad: [u8; 7] => pad,
    }
}

impl Message for ShotRequest {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        if ShotSource::from_u8(self.source).is_none() {
            return Err(Invalid {
                field: "source",
                reason: "unknown shot source",
            });
        }
        self.shot.validate()
    }
}

message! {
    /// The planner's trajectory: `n` drone states `dt_s` apart, starting at `t_start_ns`.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Trajectory (version = 1, layout = 0xc0fb_803f_2a1a_7202) {
        pub stamp: Stamp => stamp,
        /// [ns, CLOCK_MONOTONIC] time of point 0.
        pub t_start_ns: u64 => value,
        /// [s] spacing of the points.
        pub dt_s: f64 => value,
        pub n: u32 => value,
        /// 1 when this is a hold-position trajectory (no fresh forecast or state).
        pub hold: u8 => value,
        pub _pad: [u8; 3] => pad,
        /// [m] position, ENU.
        pub pos_enu_m: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
        /// [m/s] velocity, ENU.
        pub vel_enu_m_s: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
        /// [m/s^2] acceleration, ENU.
        pub acc_enu_m_s2: [[f64; 3]; MAX_HORIZON_POINTS] => rows(n),
        /// [rad] yaw facing the actor, ENU convention.
        pub yaw_enu_rad: [f64; MAX_HORIZON_POINTS] => rows(n),
    }
}

impl Trajectory {
    /// [ns] time of the last point: a trajectory is never flown past this.
    pub fn t_end_ns(&self) -> u64 {
        self.t_start_ns + ((self.n.saturating_sub(1)) as f64 * self.dt_s * 1e9) as u64
    }
}

impl Message for Trajectory {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        count("n", self.n, MAX_HORIZON_POINTS)?;
        if self.n < 1 {
            return Err(Invalid {
                field: "n",
                reason: "empty trajectory",
            });
        }
        in_range("dt_s", self.dt_s, 1e-3, 10.0)?;
        for i in 0..self.n as usize {
            vec3("pos_enu_m", &self.pos_enu_m[i], MAX_LOCAL_M)?;
            vec3("vel_enu_m_s", &self.vel_enu_m_s[i], MAX_SPEED_M_S)?;
            vec3("acc_enu_m_s2", &self.acc_enu_m_s2[i], MAX_ACCEL_M_S2)?;
            in_range("yaw_enu_rad", self.yaw_enu_rad[i], -10.0, 10.0)?;
        }
        Ok(())
    }
}

message! {
    /// The simulator's ground truth at one physics step.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct SimTruth (version = 3, layout = 0x4be0_79be_9c9b_4493) {
        pub stamp: Stamp => stamp,
        /// [s] simulated time since the start of the scenario.
        pub t_sim_s: f64 => value,
        /// [m] drone position, ENU.
        pub drone_pos_enu_m: [f64; 3] => value,
        /// [m/s] drone velocity, ENU.
        pub drone_vel_enu_m_s: [f64; 3] => value,
        /// [m/s²] drone acceleration, ENU.
        pub drone_acc_enu_m_s2: [f64; 3] => value,
        /// Drone attitude body(FLU) -> ENU, [w, x, y, z].
        pub drone_q_enu_flu: [f64; 4] => value,
        /// Camera attitude camera(FLU) -> ENU, [w, x, y, z] (gimbal included).
        pub camera_q_enu_flu: [f64; 4] => value,
        /// [m] actor reference point (on the ground, centre of its footprint), ENU.
        pub actor_pos_enu_m: [f64; 3] => value,
        /// [rad] actor heading, ENU convention.
        pub actor_yaw_enu_rad: f64 => value,
        /// [m] actor height (a person ~1.8 m).
        pub actor_height_m: f64 => value,
        /// An [`ActorKind`] as u8.
        pub actor_kind: u8 => value,
        /// 1 while the vehicle is armed and in OFFBOARD: the link is in control.
        pub offboard: u8 => value,
        pub _pad: [u8; 6] => pad,
        /// The last position setpoint the flight controller accepted.
        pub setpoint: SetpointSeen => value,
    }
}

message! {
    /// A setpoint as the simulated flight controller received it, so that what the vehicle was
    /// told can be checked against the trajectories it may have come from (`cinepilot chaos`).
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct SetpointSeen (version = 1, layout = 0xaf87_0cf3_2c9b_a2a1) {
        /// Setpoints accepted so far (0: none yet; the fields below are then zero).
        pub count: u64 => value,
        /// [ns, CLOCK_MONOTONIC] when it arrived.
        pub rx_ns: u64 => value,
        /// The sender's `time_boot_ms`.
        pub time_boot_ms: u32 => value,
        pub _pad: u32 => pad,
        /// [m] ENU (NaN where the setpoint left the axis free).
        pub pos_enu_m: [f64; 3] => value,
        /// [m/s] ENU (NaN where free).
        pub vel_enu_m_s: [f64; 3] => value,
    }
}

impl Message for SimTruth {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        finite("t_sim_s", self.t_sim_s)?;
        vec3("drone_pos_enu_m", &self.drone_pos_enu_m, MAX_LOCAL_M)?;
        vec3("drone_vel_enu_m_s", &self.drone_vel_enu_m_s, MAX_SPEED_M_S)?;
        vec3(
            "drone_acc_enu_m_s2",
            &self.drone_acc_enu_m_s2,
            MAX_ACCEL_M_S2,
        )?;
        vec3("actor_pos_enu_m", &self.actor_pos_enu_m, MAX_LOCAL_M)?;
        for c in self
            .drone_q_enu_flu
            .iter()
            .chain(self.camera_q_enu_flu.iter())
        {
            finite("q", *c)?;
        }
        in_range("actor_height_m", self.actor_height_m, 0.0, 20.0)?;
        if ActorKind::from_u8(self.actor_kind).is_none() {
            return Err(Invalid {
                field: "actor_kind",
                reason: "unknown actor kind",
            });
        }
        finite("actor_yaw_enu_rad", self.actor_yaw_enu_rad)
    }
}

message! {
    /// The camera's attitude as the gimbal reports it (GIMBAL_DEVICE_ATTITUDE_STATUS), turned into
    /// the earth frame: what vision localisation needs besides the drone's position.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct GimbalState (version = 1, layout = 0x6c48_780d_524b_c87b) {
        /// `t_origin_ns`: the gimbal's sample time on our clock.
        pub stamp: Stamp => stamp,
        /// Camera attitude, camera FLU (x along the optical axis, y left, z up) -> ENU, [w, x, y, z].
        pub q_enu_flu: [f64; 4] => value,
    }
}

impl Message for GimbalState {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        unit_quaternion("q_enu_flu", &self.q_enu_flu)
    }
}

/// `Err` unless `q` is finite and of unit norm (to 1e-3).
fn unit_quaternion(field: &'static str, q: &[f64; 4]) -> Result<(), Invalid> {
    for c in q {
        finite(field, *c)?;
    }
    let n2: f64 = q.iter().map(|c| c * c).sum();
    if (n2 - 1.0).abs() > 2e-3 {
        return Err(Invalid {
            field,
            reason: "not a unit quaternion",
        });
    }
    Ok(())
}

/// How a sighting was localised. Travels as a `u8`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum SightingMethod {
    /// The foot ray met the ground and the box's size gave a depth: both combined.
    FootAndSize = 0,
    /// The box's size only (the foot ray missed the ground).
    SizeOnly = 1,
}

impl SightingMethod {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::FootAndSize,
            1 => Self::SizeOnly,
            _ => return None,
        })
    }
}

message! {
    /// The actor located from the camera alone: where its feet are, with a covariance.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ActorSighting (version = 1, layout = 0x03e1_fe31_9a4d_7476) {
        /// `t_origin_ns`: the frame's capture time (so the forecaster can place it against GPS).
        pub stamp: Stamp => stamp,
        /// The frame the box is from.
        pub frame_seq: u64 => value,
        /// [m] the actor's ground point, ENU.
        pub pos_enu_m: [f64; 3] => value,
        /// [m²] its covariance, row-major.
        pub cov_m2: [[f64; 3]; 3] => value,
        /// [m] camera to actor.
        pub range_m: f64 => value,
        /// A [`SightingMethod`] as u8.
        pub method: u8 => value,
        pub _pad: [u8; 7] => pad,
    }
}

impl Message for ActorSighting {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        vec3("pos_enu_m", &self.pos_enu_m, MAX_LOCAL_M)?;
        for i in 0..3 {
            in_range("cov_m2", self.cov_m2[i][i], 0.0, 1e8)?;
            for j in 0..3 {
                finite("cov_m2", self.cov_m2[i][j])?;
                let (a, b) = (self.cov_m2[i][j], self.cov_m2[j][i]);
                if (a - b).abs() > 1e-6 * a.abs().max(b.abs()).max(1e-9) {
                    return Err(Invalid {
                        field: "cov_m2",
                        reason: "not symmetric",
                    });
                }
            }
        }
        in_range("range_m", self.range_m, 0.0, 100_000.0)?;
        if SightingMethod::from_u8(self.method).is_none() {
            return Err(Invalid {
                field: "method",
                reason: "unknown sighting method",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level_state() -> VehicleState {
        let mut s = VehicleState::zeroed();
        s.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
        s
    }

    #[test]
    fn vehicle_state_keeps_its_layout_with_the_attitude_flag() {
        assert_eq!(core::mem::size_of::<VehicleState>(), 24 + 8 * 11 + 8);
        assert_eq!(core::mem::align_of::<VehicleState>(), 8);
        let mut s = level_state();
        s.validate().unwrap();
        s.attitude_known = 1;
        s.validate().unwrap();
        s.attitude_known = 2;
        assert_eq!(s.validate().unwrap_err().field, "attitude_known");
    }
}
