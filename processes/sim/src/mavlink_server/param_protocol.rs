//! The MAVLink parameter protocol, read-only: the few PX4 parameters a client may ask about
//! (PARAM_REQUEST_LIST, PARAM_REQUEST_READ), each answered with PARAM_VALUE; PARAM_SET is
//! refused by answering with the value in force, as PX4 does for a refused set.

use mav_conventions::ids::COMP_AUTOPILOT;
use mavlink::dialects::common::*;

use super::MavlinkServer;

/// A `param_id` field without its NUL padding.
fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

impl MavlinkServer {
    /// Answers a message of the parameter protocol; ignores any other.
    pub(super) fn param_protocol(&mut self, msg: &MavMessage) {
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
            MavMessage::PARAM_SET(s) => {
                if let Some(i) = self.param_index(&param_name(&s.param_id)) {
                    self.send_param(i);
                }
            }
            _ => {}
        }
    }

    /// The parameters a client may read: a small, read-only set.
    fn params(&self) -> Vec<(&'static str, f32)> {
        vec![
            ("MIS_TAKEOFF_ALT", self.takeoff_altitude_m as f32),
            ("COM_OF_LOSS_T", 1.0),
            (
                "MPC_XY_VEL_MAX",
                self.sim.vehicle().config().max_speed_h_m_s as f32,
            ),
        ]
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
