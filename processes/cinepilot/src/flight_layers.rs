//! The overlay a scenario lays over a flight's base configuration, as typed structs that mirror
//! the system configuration's schema: the actor, the drone's start, the shot, the map, and the
//! actor's class for every process that reads it (the flight's placement is an
//! `rt_config::Vehicle`). `rt_config` merges them, so no code here edits the configuration by
//! key path, and an error in what a scenario put there names the scenario file.

use serde::Serialize;

use crate::flight_scenario::{absolute_paths, Loaded};

/// A process section of which an overlay sets only `params`.
#[derive(Serialize)]
pub struct Section<P> {
    pub params: P,
}

/// What a scenario sets: its own tables (actor, shot, map, GPS) as written, placed where the
/// processes read them.
#[derive(Serialize)]
pub struct ScenarioLayer {
    sim: Section<SimScenario>,
    planner: Section<PlannerScenario>,
    director: Section<DirectorScenario>,
    forecaster: Section<toml::Table>,
    #[serde(skip_serializing_if = "Option::is_none")]
    camera: Option<Section<CameraScenario>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    localiser: Option<Section<LocaliserScenario>>,
    /// The tracker takes the class from the director's shot; this is what it looks for until
    /// the first shot arrives.
    #[serde(skip_serializing_if = "Option::is_none")]
    tracker: Option<Section<TrackerScenario>>,
}

#[derive(Serialize)]
struct TrackerScenario {
    actor_kind: &'static str,
}

#[derive(Serialize)]
struct SimScenario {
    world: World,
    #[serde(skip_serializing_if = "Option::is_none")]
    map: Option<toml::Table>,
}

#[derive(Serialize)]
struct World {
    actor: toml::Value,
    vehicle_start_enu_m: [f64; 2],
    vehicle_start_yaw_deg: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    gps: Option<toml::Value>,
}

#[derive(Serialize)]
struct PlannerScenario {
    /// The planner flies the scenario's shot until the director's arrives, so the first plans
    /// do not wait for the director.
    shot: toml::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    map: Option<toml::Table>,
    /// Overrides of `[planner.params.planner]`, key by key.
    #[serde(skip_serializing_if = "toml::Table::is_empty")]
    planner: toml::Table,
}

#[derive(Serialize)]
struct DirectorScenario {
    shot: toml::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    timeline: Option<toml::Value>,
    actor: &'static str,
    #[serde(skip_serializing_if = "Framing::is_empty")]
    framing: Framing,
}

/// The director turns the shot's scale into a distance with the planner's framing.
#[derive(Serialize, Default)]
struct Framing {
    #[serde(skip_serializing_if = "Option::is_none")]
    actor_height_m: Option<toml::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    vertical_fov_deg: Option<f64>,
}

impl Framing {
    fn is_empty(&self) -> bool {
        self.actor_height_m.is_none() && self.vertical_fov_deg.is_none()
    }
}

#[derive(Serialize)]
struct CameraScenario {
    source: CameraSource,
}

#[derive(Serialize)]
struct CameraSource {
    map: toml::Table,
}

#[derive(Serialize)]
struct LocaliserScenario {
    actor: &'static str,
    /// The localiser's ground is the terrain too.
    #[serde(skip_serializing_if = "Option::is_none")]
    height_map: Option<toml::Value>,
}

/// The actor's class, as the director, the localiser and the tracker name it, from the one place the
/// scenario declares what the actor is: its `[actor] kind`.
pub fn actor_class(kind: sim::actor::MotionKind) -> &'static str {
    use sim::actor::MotionKind::*;
    match kind {
        Walk | Run => "person",
        Bicycle => "bicycle",
        Car => "car",
    }
}

/// The scenario's overlay on `below` (the configuration it is laid over: which sections exist,
/// what the camera renders).
pub fn scenario_layer(below: &rt_config::Layered, loaded: &Loaded) -> ScenarioLayer {
    let raw = &loaded.raw;
    let s = &loaded.scenario;
    let table = |key: &str| raw.get(key).and_then(toml::Value::as_table).cloned();
    let planner = table("planner").unwrap_or_default();
    let framing = planner.get("framing").and_then(toml::Value::as_table);
    let map = table("map").map(|m| absolute_paths(&m, &loaded.base));
    let height_map = map.as_ref().and_then(|m| m.get("height_map")).cloned();
    // A ground actor's height comes from the terrain, not from its GPS altitude.
    let mut altitude = toml::Table::new();
    altitude.insert("source".into(), "ground".into());
    if let Some(hm) = &height_map {
        altitude.insert("height_map".into(), hm.clone());
    }
    let mut forecaster = table("forecaster").unwrap_or_default();
    forecaster.insert("altitude".into(), altitude.into());
    let class = actor_class(s.actor.kind);
    let renders_the_world = below
        .get("camera.params.source.kind")
        .and_then(toml::Value::as_str)
        == Some("sim");
    ScenarioLayer {
        sim: Section {
            params: SimScenario {
                world: World {
                    actor: raw["actor"].clone(),
                    vehicle_start_enu_m: s.drone.start_enu_m,
                    vehicle_start_yaw_deg: s.drone.start_yaw_deg,
                    gps: raw.get("gps").cloned(),
                },
                map: map.clone(),
            },
        },
        planner: Section {
            params: PlannerScenario {
                shot: raw["shot"].clone(),
                map: map.clone(),
                planner: planner.clone(),
            },
        },
        director: Section {
            params: DirectorScenario {
                shot: raw["shot"].clone(),
                timeline: raw.get("shots").cloned(),
                actor: class,
                framing: Framing {
                    actor_height_m: framing.and_then(|f| f.get("actor_height_m")).cloned(),
                    vertical_fov_deg: framing
                        .and_then(|f| f.get("vertical_fov_rad"))
                        .and_then(toml::Value::as_float)
                        .map(f64::to_degrees),
                },
            },
        },
        forecaster: Section { params: forecaster },
        camera: map.filter(|_| renders_the_world).map(|map| Section {
            params: CameraScenario {
                source: CameraSource { map },
            },
        }),
        tracker: below.get("tracker").map(|_| Section {
            params: TrackerScenario { actor_kind: class },
        }),
        localiser: below.get("localiser").map(|_| Section {
            params: LocaliserScenario {
                actor: class,
                height_map,
            },
        }),
    }
}

impl ScenarioLayer {
    /// The values that replace what lies below whole instead of merging into it: the
    /// scenario's own tables (a car's actor script keeps nothing of the walker's).
    pub fn replaced(&self) -> Vec<String> {
        let mut paths: Vec<String> = [
            "sim.params.world.actor",
            "planner.params.shot",
            "director.params.shot",
            "forecaster.params.altitude",
        ]
        .map(String::from)
        .to_vec();
        let w = &self.sim.params;
        let given = [
            ("sim.params.world.gps", w.world.gps.is_some()),
            ("sim.params.map", w.map.is_some()),
            ("planner.params.map", self.planner.params.map.is_some()),
            ("camera.params.source.map", self.camera.is_some()),
            (
                "localiser.params.height_map",
                self.localiser
                    .as_ref()
                    .is_some_and(|l| l.params.height_map.is_some()),
            ),
        ];
        paths.extend(
            given
                .iter()
                .filter(|(_, on)| *on)
                .map(|(p, _)| p.to_string()),
        );
        // A table among the planner's overrides replaces the table below, as a key does.
        paths.extend(
            self.planner
                .params
                .planner
                .iter()
                .filter(|(_, v)| v.is_table())
                .map(|(k, _)| format!("planner.params.planner.{k}")),
        );
        paths
    }
}
