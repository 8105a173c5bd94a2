//! One vehicle's place: what differs between two vehicles flying the same configuration (its
//! iceoryx2 domain, its MAVLink system id, its ports, where its statistics go, its signing
//! keys), as data. [`Vehicle::overlay`] lays it over a configuration; `cinepilot sim` flies
//! each simulated flight as one such vehicle, and a fleet is a list of them.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::{ConfigError, Overlay};

/// A vehicle's placement (a `[vehicle]` table, or built by a program).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Vehicle {
    /// The iceoryx2 domain of this vehicle's processes.
    pub domain: String,
    /// The MAVLink system id of the vehicle (its flight controller, and the companion computer
    /// that shares it); absent keeps the configuration's.
    #[serde(default)]
    pub system_id: Option<u8>,
    /// The host the vehicle's MAVLink sockets are on.
    #[serde(default = "localhost")]
    pub host: String,
    /// The (simulated) flight controller's MAVLink port; absent keeps the configuration's.
    #[serde(default)]
    pub fc_port: Option<u16>,
    /// The port the autopilot link listens on; absent keeps the configuration's.
    #[serde(default)]
    pub link_port: Option<u16>,
    /// Where the vehicle's processes write their latency histograms.
    #[serde(default)]
    pub stats_dir: Option<PathBuf>,
    /// Both MAVLink links signed and unsigned traffic refused, with these keys.
    #[serde(default)]
    pub keys: Option<VehicleKeys>,
}

/// The signing keys of one vehicle's links.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleKeys {
    /// The flight controller's link.
    pub flight_controller: PathBuf,
    /// The actor's GPS module's link.
    pub actor_gps: PathBuf,
}

fn localhost() -> String {
    "127.0.0.1".into()
}

/// The configuration keys a vehicle sets, mirroring the schema.
#[derive(Serialize)]
struct Layer {
    system: SystemPlace,
    /// Absent when the vehicle sets none of its keys: a section would start the process.
    #[serde(skip_serializing_if = "Option::is_none")]
    sim: Option<Section<SimPlace>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    autopilot: Option<Section<AutopilotPlace>>,
}

#[derive(Serialize)]
struct Section<P> {
    params: P,
}

#[derive(Serialize)]
struct SystemPlace {
    domain: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    stats_dir: Option<String>,
}

#[derive(Serialize)]
struct SimPlace {
    #[serde(skip_serializing_if = "Option::is_none")]
    bind: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    udpout: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    system_id: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    signing: Option<SimSigning>,
}

#[derive(Serialize)]
struct SimSigning {
    key_file: String,
    actor_key_file: String,
    require: bool,
}

#[derive(Serialize)]
struct AutopilotPlace {
    #[serde(skip_serializing_if = "Option::is_none")]
    connection: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    system_id: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    target_system: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    signing: Option<Signing>,
    #[serde(skip_serializing_if = "Option::is_none")]
    actor_signing: Option<Signing>,
}

#[derive(Serialize)]
struct Signing {
    key_file: String,
    require: bool,
}

fn text(p: &Path) -> String {
    p.display().to_string()
}

impl Vehicle {
    /// A vehicle in `domain` that keeps everything else of the configuration.
    pub fn in_domain(domain: impl Into<String>) -> Self {
        Self {
            domain: domain.into(),
            system_id: None,
            host: localhost(),
            fc_port: None,
            link_port: None,
            stats_dir: None,
            keys: None,
        }
    }

    /// The layer that places a configuration on this vehicle; errors name `origin`.
    pub fn overlay(&self, origin: impl Into<PathBuf>) -> Result<Overlay, ConfigError> {
        let at = |port: Option<u16>| port.map(|p| format!("{}:{p}", self.host));
        let signing = |key: &Path| Signing {
            key_file: text(key),
            require: true,
        };
        let keys = self.keys.as_ref();
        let layer = Layer {
            system: SystemPlace {
                domain: self.domain.clone(),
                stats_dir: self.stats_dir.as_deref().map(text),
            },
            sim: Some(Section {
                params: SimPlace {
                    bind: at(self.fc_port),
                    udpout: at(self.link_port),
                    system_id: self.system_id,
                    signing: keys.map(|k| SimSigning {
                        key_file: text(&k.flight_controller),
                        actor_key_file: text(&k.actor_gps),
                        require: true,
                    }),
                },
            })
            .filter(|_| {
                self.fc_port.is_some()
                    || self.link_port.is_some()
                    || self.system_id.is_some()
                    || keys.is_some()
            }),
            autopilot: Some(Section {
                params: AutopilotPlace {
                    connection: at(self.link_port).map(|a| format!("udpin:{a}")),
                    system_id: self.system_id,
                    target_system: self.system_id,
                    signing: keys.map(|k| signing(&k.flight_controller)),
                    actor_signing: keys.map(|k| signing(&k.actor_gps)),
                },
            })
            .filter(|_| self.link_port.is_some() || self.system_id.is_some() || keys.is_some()),
        };
        Overlay::from_serialize(origin, &layer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Layered;

    #[test]
    fn a_vehicle_moves_the_sim_profile_to_its_domain_ports_and_system_id() {
        let v: Vehicle = toml::from_str(
            "domain = \"fleet_2\"\nsystem_id = 2\nfc_port = 14581\nlink_port = 14541\n",
        )
        .unwrap();
        let mut cfg = Layered::profile("sim").unwrap();
        cfg.apply(&v.overlay("fleet.toml").unwrap()).unwrap();
        let sys = cfg.config().unwrap();
        assert_eq!(sys.system.domain, "fleet_2");
        let s = |k: &str| cfg.get(k).cloned();
        assert_eq!(s("sim.params.bind"), Some("127.0.0.1:14581".into()));
        assert_eq!(
            s("autopilot.params.connection"),
            Some("udpin:127.0.0.1:14541".into())
        );
        assert_eq!(s("autopilot.params.target_system"), Some(2.into()));
        assert_eq!(
            s("autopilot.params.setpoint_rate_hz"),
            Some(30.0.into()),
            "kept"
        );
        let at = sys.origins.of("sim.params.system_id").unwrap();
        assert_eq!(at.file, Path::new("fleet.toml"));
    }

    #[test]
    fn a_vehicle_with_only_a_domain_changes_nothing_else() {
        let mut cfg = Layered::profile("sim").unwrap();
        let before = cfg.table().clone();
        cfg.apply(&Vehicle::in_domain("other").overlay("v").unwrap())
            .unwrap();
        let mut after = cfg.table().clone();
        after["system"]
            .as_table_mut()
            .unwrap()
            .insert("domain".into(), before["system"]["domain"].clone());
        assert_eq!(after, before);
    }
}
