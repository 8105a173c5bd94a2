//! The MAVLink parameter protocol for the PX4 parameters the simulator has (PARAM_REQUEST_LIST,
//! PARAM_REQUEST_READ, PARAM_SET, each answered with PARAM_VALUE): a set within the parameter's
//! range is honoured, anything else (out of range, not a REAL32, not a number) is refused by
//! answering with the value in force, as PX4 does. An unknown name gets no answer (PX4's
//! behaviour too; the client times out).
//!
//! The mission protocol's empty answers: no mission is simulated, so MISSION_REQUEST_LIST gets
//! MISSION_COUNT 0 and MISSION_CLEAR_ALL a MISSION_ACK, so a ground station's mission download
//! ends at once instead of timing out.

use mavlink::dialects::common::*;
use mavlink_conventions::ids::COMP_AUTOPILOT;

use mavlink::MavHeader;

use super::MavlinkServer;

/// A parameter of PX4's with the range PX4 gives it.
struct Param {
    name: &'static str,
    min: f64,
    max: f64,
}

/// The parameters the simulator has, in PARAM_VALUE index order.
const PARAMS: [Param; 4] = [
    Param {
        name: "MIS_TAKEOFF_ALT",
        min: 0.0,
        max: 80.0,
    },
    Param {
        name: "COM_OF_LOSS_T",
        min: 0.0,
        max: 60.0,
    },
    Param {
        name: "RTL_RETURN_ALT",
        min: 0.0,
        max: 150.0,
    },
    Param {
        name: "MPC_XY_VEL_MAX",
        min: 0.0,
        max: 20.0,
    },
];

/// A `param_id` field without its NUL padding.
fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

impl MavlinkServer {
    /// Answers a message of the parameter protocol; ignores any other.
    pub(super) fn param_protocol(&mut self, header: &MavHeader, msg: &MavMessage) {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.params().len() {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let id = param_name(&r.param_id);
                let index = if r.param_index >= 0 {
                    Some(r.param_index as usize)
                } else {
                    self.param_index(&id)
                };
                if let Some(i) = index.filter(|&i| i < self.params().len()) {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_SET(s) if self.for_us(s.target_system) => {
                let name = param_name(&s.param_id);
                if let Some(i) = self.param_index(&name) {
                    let real32 = s.param_type == MavParamType::MAV_PARAM_TYPE_REAL32;
                    if real32 && self.set_param(i, s.param_value as f64) {
                        tracing::info!(param = name, value = s.param_value, "parameter set");
                    } else {
                        tracing::warn!(
                            param = name,
                            value = s.param_value,
                            "parameter set refused"
                        );
                    }
                    self.send_param(i);
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r) if self.for_us(r.target_system) => {
                let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: 0,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    mission_type: r.mission_type,
                    ..Default::default()
                });
                self.peers
                    .send(self.config.system_id, COMP_AUTOPILOT, &count);
            }
            MavMessage::MISSION_CLEAR_ALL(r) if self.for_us(r.target_system) => {
                let ack = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
                    mission_type: r.mission_type,
                    ..Default::default()
                });
                self.peers.send(self.config.system_id, COMP_AUTOPILOT, &ack);
            }
            _ => {}
        }
    }

    /// The parameters a client may read and set, with the range a set must fall in.
    fn params(&self) -> Vec<(&'static str, f32)> {
        let modes = self.sim.modes().config();
        PARAMS
            .iter()
            .map(|p| {
                let v = match p.name {
                    "MIS_TAKEOFF_ALT" => modes.takeoff_altitude_m,
                    "COM_OF_LOSS_T" => modes.offboard_loss_timeout_s,
                    "RTL_RETURN_ALT" => modes.rtl_return_alt_m,
                    "MPC_XY_VEL_MAX" => self.sim.vehicle().config().max_speed_h_m_s,
                    _ => unreachable!("every row is read above"),
                };
                (p.name, v as f32)
            })
            .collect()
    }

    /// Sets parameter `index` to `v` when it is within the parameter's range.
    fn set_param(&mut self, index: usize, v: f64) -> bool {
        let p = &PARAMS[index];
        if !(v.is_finite() && (p.min..=p.max).contains(&v)) {
            return false;
        }
        let modes = self.sim.modes_mut().config_mut();
        match p.name {
            "MIS_TAKEOFF_ALT" => modes.takeoff_altitude_m = v,
            "COM_OF_LOSS_T" => modes.offboard_loss_timeout_s = v,
            "RTL_RETURN_ALT" => modes.rtl_return_alt_m = v,
            "MPC_XY_VEL_MAX" => self.sim.vehicle_mut().config_mut().max_speed_h_m_s = v,
            _ => unreachable!("every row is set above"),
        }
        true
    }

    fn param_index(&self, name: &str) -> Option<usize> {
        self.params().iter().position(|(n, _)| *n == name)
    }

    fn send_param(&mut self, index: usize) {
        let params = self.params();
        let (name, value) = params[index];
        let msg = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: params.len() as u16,
            param_index: index as u16,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        self.peers.send(self.config.system_id, COMP_AUTOPILOT, &msg);
    }
}
