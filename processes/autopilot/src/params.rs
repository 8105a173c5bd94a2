//! The link's process params (`[autopilot]` in the system config), checked once at start with
//! errors naming the key.

use mavlink_conventions::ids::{COMP_AUTOPILOT, COMP_ONBOARD_COMPUTER};
use serde::Deserialize;
use std::path::PathBuf;

/// Which flight stack is on the other end; selects the offboard mode and the type masks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    /// PX4: OFFBOARD mode (custom main mode 6).
    #[default]
    Px4,
    /// ArduPilot Copter: GUIDED mode (custom mode 4).
    Ardupilot,
}

/// Autopilot-link configuration; every key optional, unknown keys refused.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotParams {
    /// MAVLink connection: `udpin:ADDR:PORT` (listen; lock onto the address of the flight
    /// controller's first valid HEARTBEAT; PX4 SITL's offboard port 14540), `udpout:ADDR:PORT`
    /// (send to that address, accept only from it), `tcpout:ADDR:PORT` (ArduPilot SITL's
    /// 5760), `serial:DEVICE:BAUD` (a companion computer's UART, `serial:/dev/ttyTHS1:921600`).
    pub connection: String,
    /// A ground station beside CinePilot (QGroundControl on its 14550): `udpout:HOST:PORT`.
    /// Every message of the flight controller's that passes the link's checks is forwarded
    /// there (MAVLink 2, unsigned), as mavlink-router does, so the GCS sees the vehicle.
    /// Nothing from the GCS is forwarded to the flight controller: commands from an
    /// unauthenticated endpoint would bypass the link's signing.
    pub gcs: Option<String>,
    /// Take the actor's position from the ground station's Follow Me (QGroundControl sends
    /// FOLLOW_TARGET back to where the forwarded stream comes from): FOLLOW_TARGET from system
    /// `actor_gps_system_id` (QGroundControl's is 255) arriving on the `gcs` socket is an actor
    /// fix, under `actor_signing` and the actor gate's checks like the module's. Nothing else
    /// from the GCS is read.
    pub gcs_follow_me: bool,
    /// Our MAVLink system id (an onboard computer shares its vehicle's system id).
    pub system_id: u8,
    /// Our component id: 191 = MAV_COMP_ID_ONBOARD_COMPUTER.
    pub component_id: u8,
    /// The flight controller's system id.
    pub target_system: u8,
    /// The flight controller's component id (1 = MAV_COMP_ID_AUTOPILOT1); also the gimbal
    /// manager's, as PX4 and ArduPilot run the manager in the autopilot.
    pub target_component: u8,
    pub autopilot: AutopilotKind,
    /// [Hz] SET_POSITION_TARGET_LOCAL_NED stream rate; PX4 needs >= 2 Hz, the design >= 20.
    pub setpoint_rate_hz: f64,
    /// [s] how long the setpoint stream must run before OFFBOARD/GUIDED is requested (> 1 s:
    /// PX4 refuses offboard without an established stream). Kept short so that a restarted
    /// link has control back within 2 s (`cinepilot chaos` checks it).
    pub offboard_request_delay_s: f64,
    /// [s] first retry delay after a refused or unanswered mode request; doubles per failure
    /// up to 8x.
    pub mode_retry_s: f64,
    /// Ask for OFFBOARD/GUIDED again after the flight controller left it (failsafe). Turn off
    /// when a pilot's mode switch must win for good.
    pub reengage_offboard: bool,
    /// The actor's GPS module's system id: GLOBAL_POSITION_INT from it becomes `actor_fix`;
    /// from any other system it is counted and dropped.
    pub actor_gps_system_id: u8,
    /// MAVLink 2 signing of the flight-controller link (`[autopilot.signing]`).
    pub signing: SigningParams,
    /// MAVLink 2 signing of the actor's GPS module (`[autopilot.actor_signing]`); its fixes
    /// are only received, so `sign_outgoing` does not apply.
    pub actor_signing: SigningParams,
    /// [s] on `udpin`, how long the locked flight controller must be silent before a valid
    /// HEARTBEAT from another address takes its place (a reboot on a new port). A signed
    /// HEARTBEAT moves the lock at once.
    pub peer_silence_s: f64,
    /// Drive the gimbal through the gimbal protocol v2 manager.
    pub gimbal_manager: bool,
    /// Gimbal device id in gimbal-manager messages (0 = all gimbals).
    pub gimbal_device_id: u8,
    /// [s] a `gimbal_cmd` older than this is replaced by zero rates (the gimbal holds).
    pub max_gimbal_cmd_age_s: f64,
    /// [s] a trajectory whose first point is older than this is not flown (the planner is
    /// gone): the link holds position.
    pub max_trajectory_age_s: f64,
    /// [s] without a HEARTBEAT from the flight controller for this long, the link counts it
    /// lost and re-establishes the stream before asking for the mode again.
    pub heartbeat_timeout_s: f64,
    /// Simulator scenarios only: arm and take off by command, then ask for offboard. A real
    /// flight is armed by the pilot.
    pub arm_and_takeoff: bool,
    /// [m] takeoff altitude above ground for `arm_and_takeoff` (ArduPilot's NAV_TAKEOFF
    /// param7; PX4 uses its own MIS_TAKEOFF_ALT).
    pub takeoff_altitude_m: f64,
    // issue 11: telemetry and actor gates
    /// [s] a position stamped further ahead of the flight controller's stream than this (by
    /// its `time_boot_ms` against our reception clock) is refused; also how far back a
    /// reordered datagram may be before it counts as a clock restart.
    pub telemetry_time_tolerance_s: f64,
    /// [m/s] the fastest the actor can move (40 = a car): a fix implying more, beyond the
    /// fixes' accuracy, or claiming more, is refused.
    pub max_actor_speed_m_s: f64,
    /// Refused actor fixes consistent with each other, in a row, after which the gate follows
    /// them (the first fix was the wrong one).
    pub actor_reanchor_fixes: u32,
    // issue 13: feed-forward limits
    /// [m/s] the vehicle's speed limit, as the planner's `limits.max_speed_m_s`: a setpoint's
    /// velocity feed-forward beyond it is clamped (and counted as a planner defect).
    pub max_speed_m_s: f64,
    /// [m/s²] the vehicle's acceleration limit, as the planner's
    /// `limits.max_acceleration_m_s2`: a setpoint's acceleration feed-forward beyond it is
    /// clamped (and counted).
    pub max_acceleration_m_s2: f64,
}

impl Default for AutopilotParams {
    fn default() -> Self {
        Self {
            connection: "udpin:127.0.0.1:14540".into(),
            gcs: None,
            gcs_follow_me: false,
            system_id: 1,
            component_id: COMP_ONBOARD_COMPUTER,
            target_system: 1,
            target_component: COMP_AUTOPILOT,
            autopilot: AutopilotKind::Px4,
            setpoint_rate_hz: 30.0,
            offboard_request_delay_s: 1.2,
            mode_retry_s: 0.5,
            reengage_offboard: true,
            actor_gps_system_id: 42,
            signing: SigningParams::default(),
            actor_signing: SigningParams::default(),
            peer_silence_s: 5.0,
            gimbal_manager: true,
            gimbal_device_id: 0,
            max_gimbal_cmd_age_s: 0.3,
            max_trajectory_age_s: 1.0,
            heartbeat_timeout_s: 3.0,
            arm_and_takeoff: false,
            takeoff_altitude_m: 5.0,
            // issue 11: telemetry and actor gates
            telemetry_time_tolerance_s: 0.5,
            max_actor_speed_m_s: 40.0,
            actor_reanchor_fixes: 5,
            // issue 13: feed-forward limits (the planner's defaults)
            max_speed_m_s: 7.5,
            max_acceleration_m_s2: 5.0,
        }
    }
}

/// MAVLink 2 signing of one link. Without `key_file` the link neither signs nor checks.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SigningParams {
    /// The 32-byte secret (64 hex digits, mode 0600): `cinepilot keys new --out FILE`.
    pub key_file: Option<PathBuf>,
    /// Refuse unsigned frames (and every MAVLink 1 frame); signed frames with a bad
    /// signature, a replayed or a stale timestamp are refused whatever this says.
    pub require: bool,
    /// Sign what we send.
    pub sign_outgoing: bool,
    /// The link id in our signatures (one per channel of a system).
    pub link_id: u8,
    /// Where the last signing timestamp is kept across restarts (default: the key file's
    /// path with `.timestamp` appended; its folder must be writable).
    pub timestamp_file: Option<PathBuf>,
}

impl Default for SigningParams {
    fn default() -> Self {
        Self {
            key_file: None,
            require: false,
            sign_outgoing: true,
            link_id: 0,
            timestamp_file: None,
        }
    }
}

/// A param value that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("autopilot config: `{key}`: {reason}")]
pub struct ParamsError {
    pub key: &'static str,
    pub reason: String,
}

fn check(ok: bool, key: &'static str, reason: impl Into<String>) -> Result<(), ParamsError> {
    if ok {
        Ok(())
    } else {
        Err(ParamsError {
            key,
            reason: reason.into(),
        })
    }
}

impl AutopilotParams {
    /// Refuses values the link cannot work with.
    pub fn validate(&self) -> Result<(), ParamsError> {
        crate::transport::Endpoint::parse(&self.connection).map_err(|reason| ParamsError {
            key: "connection",
            reason,
        })?;
        if let Some(gcs) = &self.gcs {
            crate::gcs::gcs_address(gcs).map_err(|reason| ParamsError { key: "gcs", reason })?;
        }
        check(
            !self.gcs_follow_me || self.gcs.is_some(),
            "gcs_follow_me",
            "Follow Me comes from the ground station: give `gcs` too",
        )?;
        check(
            !self.gcs_follow_me || self.actor_gps_system_id != self.target_system,
            "gcs_follow_me",
            "the actor's system id (`actor_gps_system_id`) must not be the flight controller's",
        )?;
        for (key, s) in [
            ("signing.require", &self.signing),
            ("actor_signing.require", &self.actor_signing),
        ] {
            check(
                !s.require || s.key_file.is_some(),
                key,
                "signed traffic is required but no `key_file` is given",
            )?;
        }
        for (key, id) in [
            ("system_id", self.system_id),
            ("component_id", self.component_id),
            ("target_system", self.target_system),
            ("target_component", self.target_component),
            ("actor_gps_system_id", self.actor_gps_system_id),
        ] {
            check(id != 0, key, "0 is the broadcast id, not an address")?;
        }
        check(
            self.actor_gps_system_id != self.target_system,
            "actor_gps_system_id",
            "must differ from target_system (the drone's own GPS is not the actor)",
        )?;
        check(
            (20.0..=200.0).contains(&self.setpoint_rate_hz),
            "setpoint_rate_hz",
            format!("{} is outside 20..=200 Hz", self.setpoint_rate_hz),
        )?;
        check(
            self.offboard_request_delay_s > 1.0 && self.offboard_request_delay_s <= 30.0,
            "offboard_request_delay_s",
            "must be over 1 s (PX4 needs an established stream) and at most 30 s",
        )?;
        let positive = [
            ("mode_retry_s", self.mode_retry_s),
            ("max_gimbal_cmd_age_s", self.max_gimbal_cmd_age_s),
            ("max_trajectory_age_s", self.max_trajectory_age_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
            ("peer_silence_s", self.peer_silence_s),
            ("takeoff_altitude_m", self.takeoff_altitude_m),
            ("max_speed_m_s", self.max_speed_m_s),
            ("max_acceleration_m_s2", self.max_acceleration_m_s2),
        ];
        for (key, v) in positive {
            check(
                v.is_finite() && v > 0.0,
                key,
                format!("{v} must be positive"),
            )?;
        }
        // issue 11: telemetry and actor gates
        check(
            (0.05..=10.0).contains(&self.telemetry_time_tolerance_s),
            "telemetry_time_tolerance_s",
            format!("{} is outside 0.05..=10 s", self.telemetry_time_tolerance_s),
        )?;
        check(
            (1.0..=150.0).contains(&self.max_actor_speed_m_s),
            "max_actor_speed_m_s",
            format!("{} is outside 1..=150 m/s", self.max_actor_speed_m_s),
        )?;
        check(
            (2..=100).contains(&self.actor_reanchor_fixes),
            "actor_reanchor_fixes",
            format!("{} is outside 2..=100", self.actor_reanchor_fixes),
        )?;
        Ok(())
    }

    /// [ns] setpoint period.
    pub fn setpoint_period_ns(&self) -> u64 {
        (1e9 / self.setpoint_rate_hz) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_target_px4_sitl() {
        let p = AutopilotParams::default();
        p.validate().unwrap();
        assert_eq!(p.connection, "udpin:127.0.0.1:14540");
        assert_eq!((p.system_id, p.component_id), (1, 191));
        assert_eq!(p.setpoint_rate_hz, 30.0);
        assert!(!p.arm_and_takeoff);
    }

    #[test]
    fn config_parses_from_toml_and_refuses_unknown_keys() {
        let p: AutopilotParams = toml::from_str(
            "connection = \"serial:/dev/ttyACM0:921600\"\nautopilot = \"ardupilot\"\n\
             setpoint_rate_hz = 50.0\n",
        )
        .unwrap();
        assert_eq!(p.autopilot, AutopilotKind::Ardupilot);
        assert_eq!(p.setpoint_rate_hz, 50.0);
        p.validate().unwrap();
        assert!(toml::from_str::<AutopilotParams>("rate = 30\n").is_err());
        assert!(toml::from_str::<AutopilotParams>("autopilot = \"inav\"\n").is_err());
    }

    #[test]
    fn bad_values_are_refused_naming_the_key() {
        let slow = AutopilotParams {
            setpoint_rate_hz: 10.0,
            ..Default::default()
        };
        assert_eq!(slow.validate().unwrap_err().key, "setpoint_rate_hz");
        let hasty = AutopilotParams {
            offboard_request_delay_s: 0.5,
            ..Default::default()
        };
        assert_eq!(
            hasty.validate().unwrap_err().key,
            "offboard_request_delay_s"
        );
        let bad_url = AutopilotParams {
            connection: "udp://:14540".into(),
            ..Default::default()
        };
        let e = bad_url.validate().unwrap_err();
        assert_eq!(e.key, "connection");
        assert!(e.to_string().contains("udp://:14540"), "{e}");
        let same = AutopilotParams {
            actor_gps_system_id: 1,
            ..Default::default()
        };
        assert_eq!(same.validate().unwrap_err().key, "actor_gps_system_id");
        let unlimited = AutopilotParams {
            max_acceleration_m_s2: f64::INFINITY,
            ..Default::default()
        };
        assert_eq!(
            unlimited.validate().unwrap_err().key,
            "max_acceleration_m_s2"
        );
    }
}
