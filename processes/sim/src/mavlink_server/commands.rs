//! Commands to the simulated PX4 (COMMAND_LONG and COMMAND_INT alike) and their COMMAND_ACK:
//! arming, takeoff, landing, return to launch, DO_REPOSITION, DO_SET_MODE with PX4 custom modes,
//! gimbal-manager primary control, REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL and
//! REQUEST_PROTOCOL_VERSION. The flight rules themselves are
//! [`crate::modes::FlightModes`]'; this maps MAVLink onto them.

use mavlink::dialects::common::*;
use mavlink::{MavHeader, MessageData};
use mavlink_conventions::ids::{COMP_AUTOPILOT, COMP_GIMBAL, FORCE_DISARM_MAGIC};
use mavlink_conventions::modes::Px4Mode;
use tracing::info;

use super::{MavlinkServer, DT};
use crate::modes::{Command, CommandResult, FlightMode};

/// PX4 1.15.0 release, as AUTOPILOT_VERSION encodes it (major.minor.patch.type).
const PX4_VERSION: u32 = (1 << 24) | (15 << 16) | 255;

impl MavlinkServer {
    /// Executes one command (params 1..7; COMMAND_INT's x and y as floats) and acknowledges
    /// it to its sender.
    pub(super) fn command(&mut self, header: &MavHeader, command: MavCmd, p: [f32; 7]) {
        self.counters.commands += 1;
        let result = match command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let cmd = if p[0] >= 0.5 {
                    Command::Arm
                } else {
                    Command::Disarm {
                        force: p[1] == FORCE_DISARM_MAGIC,
                    }
                };
                self.sim.command(cmd).mav_result()
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                // param7 is AMSL for PX4; NaN or an implausible value takes MIS_TAKEOFF_ALT.
                let home_amsl = self.sim.frame().origin().alt_m + self.home_enu_m.z;
                let above = p[6] as f64 - home_amsl;
                let altitude_m = if (0.5..500.0).contains(&above) {
                    above
                } else {
                    f64::NAN
                };
                self.sim
                    .command(Command::Takeoff { altitude_m })
                    .mav_result()
            }
            MavCmd::MAV_CMD_NAV_LAND => self.sim.command(Command::Land).mav_result(),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => self
                .sim
                .command(Command::SetMode(FlightMode::ReturnToLaunch))
                .mav_result(),
            // COMMAND_LONG's form (degrees as floats); COMMAND_INT's goes through `reposition`.
            MavCmd::MAV_CMD_DO_REPOSITION => {
                self.reposition(p[0], p[3], p[4] as f64, p[5] as f64, p[6] as f64)
            }
            // Superseded by REQUEST_MESSAGE(MESSAGE_INTERVAL) and by the HEARTBEAT's version,
            // still sent by ground stations and MAVSDK.
            #[allow(deprecated)]
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => self.message_interval(p[0] as u32),
            #[allow(deprecated)]
            MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => self.protocol_version(),
            MavCmd::MAV_CMD_DO_SET_MODE => self.set_mode([p[0], p[1], p[2]]),
            MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE => {
                self.configure_gimbal(header, p[0], p[1])
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => self.request_message(p[0] as u32),
            // Superseded by REQUEST_MESSAGE, still sent by older ground stations.
            #[allow(deprecated)]
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.request_message(AUTOPILOT_VERSION_DATA::ID)
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let t_s = self.sim.t_s();
                if self.streams.set_interval(p[0] as u32, p[1], t_s, DT) {
                    CommandResult::Accepted.mav_result()
                } else {
                    CommandResult::Unsupported.mav_result()
                }
            }
            _ => CommandResult::Unsupported.mav_result(),
        };
        self.ack(header, command, result);
    }

    /// COMMAND_ACK of `command` to its sender.
    pub(super) fn ack(&mut self, header: &MavHeader, command: MavCmd, result: u8) {
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result: mav_result(result),
            target_system: header.system_id as u8,
            target_component: header.component_id,
            ..Default::default()
        });
        self.peers.send(self.config.system_id, COMP_AUTOPILOT, &ack);
    }

    /// MESSAGE_INTERVAL for stream `id`: its period, -1 when stopped, 0 when it is no stream.
    fn message_interval(&mut self, id: u32) -> u8 {
        let interval_us = self.streams.interval_us(id).unwrap_or(0);
        let msg = MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us,
            message_id: id as u16,
        });
        self.peers.send(self.config.system_id, COMP_AUTOPILOT, &msg);
        CommandResult::Accepted.mav_result()
    }

    /// PROTOCOL_VERSION: MAVLink 2 only.
    #[allow(deprecated)]
    fn protocol_version(&mut self) -> u8 {
        let msg = MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
            version: 200,
            min_version: 200,
            max_version: 200,
            spec_version_hash: [0; 8],
            library_version_hash: [0; 8],
        });
        self.peers.send(self.config.system_id, COMP_AUTOPILOT, &msg);
        CommandResult::Accepted.mav_result()
    }

    /// DO_REPOSITION to `lat_deg`, `lon_deg` at `alt_amsl_m` (NaN keeps that coordinate, as PX4
    /// reads it), `yaw_rad` (NaN keeps the heading): PX4 holds there (AUTO.LOITER). A ground
    /// speed in param 1 is not simulated (the vehicle's own speed limit applies).
    pub(super) fn reposition(
        &mut self,
        _ground_speed_m_s: f32,
        yaw_rad: f32,
        lat_deg: f64,
        lon_deg: f64,
        alt_amsl_m: f64,
    ) -> u8 {
        let frame = self.sim.frame();
        let here = frame.to_geodetic(&self.sim.vehicle().state().pos_enu_m);
        let pick = |v: f64, current: f64| if v.is_nan() { current } else { v };
        let (lat, lon, alt) = (
            pick(lat_deg, here.lat_deg),
            pick(lon_deg, here.lon_deg),
            pick(alt_amsl_m, here.alt_m),
        );
        if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) && alt.is_finite()) {
            return CommandResult::Denied.mav_result();
        }
        let target = world::geodetic::Geodetic {
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
        };
        let pos_enu_m = frame.to_enu(&target);
        // Further than this is no reposition but a flight across the map: PX4 refuses it too
        // (its geofence and the mission's first-waypoint distance).
        if (pos_enu_m - self.sim.vehicle().state().pos_enu_m).norm() > 10_000.0 {
            return CommandResult::Denied.mav_result();
        }
        let yaw_rad = if yaw_rad.is_nan() {
            f64::NAN
        } else {
            mavlink_conventions::frames::yaw_ned_to_enu(yaw_rad as f64)
        };
        self.sim
            .command(Command::Reposition { pos_enu_m, yaw_rad })
            .mav_result()
    }

    /// DO_SET_MODE with a PX4 custom mode; Takeoff and Land act as their own commands.
    fn set_mode(&mut self, p: [f32; 3]) -> u8 {
        let mode = Px4Mode::from_set_mode_params(p).map(FlightMode::from_px4_mode);
        match mode {
            Some(Some(FlightMode::Takeoff)) => self
                .sim
                .command(Command::Takeoff {
                    altitude_m: f64::NAN,
                })
                .mav_result(),
            Some(Some(FlightMode::Land)) => self.sim.command(Command::Land).mav_result(),
            Some(Some(mode)) => self.sim.command(Command::SetMode(mode)).mav_result(),
            Some(None) | None => CommandResult::Unsupported.mav_result(),
        }
    }

    /// DO_GIMBAL_MANAGER_CONFIGURE: params 1 and 2 claim primary control for (sysid, compid);
    /// -2 is "myself" (the sender), -1 leaves control unchanged.
    fn configure_gimbal(&mut self, header: &MavHeader, sysid: f32, compid: f32) -> u8 {
        let claim = |v: f32, own: u8| match v {
            -2.0 => own,
            v if v >= 0.0 => v as u8,
            _ => 255,
        };
        let sys = claim(sysid, header.system_id as u8);
        let comp = claim(compid, header.component_id);
        if sys != 255 && comp != 255 {
            self.gimbal_primary = (sys, comp);
            info!(sys, comp, "gimbal primary control");
        }
        CommandResult::Accepted.mav_result()
    }

    /// REQUEST_MESSAGE: the autopilot's and the gimbal manager's information at once, a
    /// stream at its next send.
    fn request_message(&mut self, id: u32) -> u8 {
        let msg = match id {
            AUTOPILOT_VERSION_DATA::ID => autopilot_version(self.config.system_id),
            GIMBAL_MANAGER_INFORMATION_DATA::ID => self.gimbal_manager_information(),
            id => {
                return if self.streams.request_now(id) {
                    CommandResult::Accepted.mav_result()
                } else {
                    CommandResult::Unsupported.mav_result()
                };
            }
        };
        self.peers.send(self.config.system_id, COMP_AUTOPILOT, &msg);
        CommandResult::Accepted.mav_result()
    }

    fn gimbal_manager_information(&self) -> MavMessage {
        use GimbalManagerCapFlags as C;
        let [pitch_min, pitch_max, yaw_min, yaw_max] = self.gimbal_limits_rad;
        MavMessage::GIMBAL_MANAGER_INFORMATION(GIMBAL_MANAGER_INFORMATION_DATA {
            time_boot_ms: mavlink_conventions::fields::time_boot_ms_from_s(self.sim.t_s()),
            cap_flags: C::GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_AXIS
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_LOCK
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK,
            roll_min: 0.0,
            roll_max: 0.0,
            pitch_min,
            pitch_max,
            yaw_min,
            yaw_max,
            gimbal_device_id: COMP_GIMBAL,
        })
    }
}

/// AUTOPILOT_VERSION: PX4 1.15 with the capabilities the server implements.
fn autopilot_version(system_id: u8) -> MavMessage {
    use MavProtocolCapability as C;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            // The mission protocol answers with an empty mission (see param_protocol.rs).
            | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | C::MAV_PROTOCOL_CAPABILITY_COMPONENT_IMPLEMENTS_GIMBAL_MANAGER,
        uid: 0xC1AE_0000_0000_0000 | system_id as u64,
        flight_sw_version: PX4_VERSION,
        ..Default::default()
    })
}

/// `CommandResult::mav_result()`'s number as the enum.
fn mav_result(code: u8) -> MavResult {
    match code {
        0 => MavResult::MAV_RESULT_ACCEPTED,
        1 => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        2 => MavResult::MAV_RESULT_DENIED,
        3 => MavResult::MAV_RESULT_UNSUPPORTED,
        _ => MavResult::MAV_RESULT_FAILED,
    }
}
