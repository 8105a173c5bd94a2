//! The simulator process's params in the system TOML (`[sim.params]`): where its MAVLink
//! server listens and whom it sends to, its system ids, how often it publishes ground truth,
//! the simulated world and the LiDAR on the drone.

use rt_config::ParamError;
use serde::Deserialize;
use std::net::SocketAddr;

use crate::lidar::LidarConfig;
use crate::mavlink_server::{ServerConfig, ServerSigning};
use crate::SimConfig;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// UDP address the simulated flight controller binds.
    #[serde(default = "default_bind")]
    pub bind: String,
    /// Address it sends to before anyone has sent to it: the autopilot link listening
    /// (`udpin`) on its port, as a companion computer listens for PX4.
    #[serde(default = "default_udpout")]
    pub udpout: Option<String>,
    #[serde(default = "one")]
    pub system_id: u8,
    /// System id of the actor's GPS module (the autopilot link accepts fixes from it only).
    #[serde(default = "default_actor_id")]
    pub actor_gps_system_id: u8,
    /// [Hz] ground truth on `sim_truth` (the simulated camera renders from it).
    #[serde(default = "default_truth_rate")]
    pub truth_rate_hz: f64,
    /// The vehicle, its modes, the gimbal, the actor's GPS and the actor's script. Its origin is
    /// replaced by `system.origin`, the system's one local frame.
    #[serde(default)]
    pub world: SimConfig,
    /// The obstacles and terrain (the planner's map format; relative paths from the config
    /// file). The ground follows its height map; the simulator warns and counts when the drone
    /// comes within `drone_radius_m` of an obstacle. Absent: flat ground, no obstacle.
    #[serde(default)]
    pub map: Option<world::MapSpec>,
    /// [m] the drone's body radius for the collision watch.
    #[serde(default = "default_radius")]
    pub drone_radius_m: f64,
    /// MAVLink 2 signing, as a flight controller and a GPS module provisioned with keys do.
    #[serde(default)]
    pub signing: SimSigning,
    /// The LiDAR on the drone (`point_scan`); off unless `enabled`.
    #[serde(default)]
    pub lidar: LidarConfig,
}

/// `[sim.params.signing]`: the keys of the simulated flight controller and of the actor's GPS
/// module (the same files the autopilot link's `signing.key_file` and
/// `actor_signing.key_file` name).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSigning {
    /// The flight controller's key: its messages are signed with it, and the link's are
    /// checked against it.
    pub key_file: Option<std::path::PathBuf>,
    /// The actor's GPS module's key: its fixes are signed with it.
    pub actor_key_file: Option<std::path::PathBuf>,
    /// Refuse what the link sends unsigned (as PX4 does once a key is provisioned).
    #[serde(default)]
    pub require: bool,
}

fn default_radius() -> f64 {
    0.5
}

fn default_bind() -> String {
    "127.0.0.1:14580".into()
}
fn default_udpout() -> Option<String> {
    Some("127.0.0.1:14540".into())
}
fn one() -> u8 {
    1
}
fn default_actor_id() -> u8 {
    42
}
fn default_truth_rate() -> f64 {
    30.0
}

impl SimParams {
    /// The server configuration, or the key below `sim.params` that is wrong and why.
    pub fn server_config(&self) -> Result<ServerConfig, ParamError> {
        let addr = |key: &str, v: &str| -> Result<SocketAddr, ParamError> {
            v.parse()
                .map_err(|e| ParamError::new(key, format!("'{v}' is not an address:port: {e}")))
        };
        self.lidar.validate()?;
        if !(self.truth_rate_hz.is_finite()
            && self.truth_rate_hz > 0.0
            && self.truth_rate_hz <= 1000.0)
        {
            return Err(ParamError::new(
                "truth_rate_hz",
                format!("{} is outside (0, 1000]", self.truth_rate_hz),
            ));
        }
        if !(self.drone_radius_m.is_finite() && self.drone_radius_m > 0.0) {
            return Err(ParamError::new(
                "drone_radius_m",
                format!(
                    "must be a positive number of metres, got {}",
                    self.drone_radius_m
                ),
            ));
        }
        let [x, y] = self.world.vehicle_start_enu_m;
        if !(x.is_finite() && y.is_finite() && x.abs() <= 1e5 && y.abs() <= 1e5) {
            return Err(ParamError::new(
                "world.vehicle_start_enu_m",
                format!("[{x}, {y}] must be finite east, north metres within 100 km of the origin"),
            ));
        }
        if !self.world.vehicle_start_yaw_deg.is_finite() {
            return Err(ParamError::new(
                "world.vehicle_start_yaw_deg",
                format!(
                    "{} is not a number of degrees",
                    self.world.vehicle_start_yaw_deg
                ),
            ));
        }
        if self.system_id == self.actor_gps_system_id {
            return Err(ParamError::new(
                "actor_gps_system_id",
                "must differ from system_id",
            ));
        }
        let key = |key: &str, file: &Option<std::path::PathBuf>| {
            file.as_deref()
                .map(mavlink_conventions::keyfile::load_key)
                .transpose()
                .map_err(|e| ParamError::new(key, e.to_string()))
        };
        let signing = ServerSigning {
            vehicle: key("signing.key_file", &self.signing.key_file)?,
            actor: key("signing.actor_key_file", &self.signing.actor_key_file)?,
            require: self.signing.require,
        };
        if signing.require && signing.vehicle.is_none() {
            return Err(ParamError::new(
                "signing.require",
                "signed traffic is required but no `key_file` is given",
            ));
        }
        Ok(ServerConfig {
            signing,
            bind: addr("bind", &self.bind)?,
            udpout: self
                .udpout
                .as_deref()
                .map(|u| addr("udpout", u))
                .transpose()?,
            system_id: self.system_id,
            actor_gps_system_id: self.actor_gps_system_id,
        })
    }
}

/// The simulator's params are valid when they make a server configuration.
impl rt_config::Params for SimParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.server_config().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_params_make_a_server_that_talks_to_the_default_link_port() {
        let p: SimParams = toml::from_str("").unwrap();
        let s = p.server_config().unwrap();
        assert_eq!(s.udpout, Some("127.0.0.1:14540".parse().unwrap()));
    }

    #[test]
    fn bad_addresses_and_ids_are_named() {
        let p: SimParams = toml::from_str("bind = \"nowhere\"").unwrap();
        assert_eq!(p.server_config().unwrap_err().key, "bind");
        let p: SimParams = toml::from_str("actor_gps_system_id = 1").unwrap();
        assert_eq!(p.server_config().unwrap_err().key, "actor_gps_system_id");
        let p: SimParams = toml::from_str("[lidar]\nmax_range_m = -1").unwrap();
        assert_eq!(p.server_config().unwrap_err().key, "lidar.max_range_m");
    }
}
