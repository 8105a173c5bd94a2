//! Filming scenarios for `cinepilot sim`: a TOML file with the world (the planner's map format),
//! the actor's script, the shot, the drone's start and the flight's length; and the system
//! configuration a scenario becomes: the sim profile with the flight's placement (a domain and
//! ports of its own, an `rt_config::Vehicle`) and the scenario laid over it as `rt_config`
//! overlays, then the variants (`--variant`, `--no-actor-gps`, ...).
//!
//! Schema (every table refuses unknown keys; errors name the file and the key):
//!
//! ```toml
//! name = "walker, side shot"          # required
//! description = "..."                 # optional
//! duration_s = 60.0                   # flight length (`--duration` overrides)
//! settle_s = 10.0                     # scoring starts this long after the first plan
//! [drone]                             # where the drone stands at start
//! start_enu_m = [0.0, 0.0]
//! start_yaw_deg = 90.0
//! [actor]                             # the simulator's actor script (kind, start, pattern, ...)
//! [shot]                              # the planner's shot (static, dynamic or transition)
//! [[shots]]                           # optional, repeatable: later shots, in time order
//! at_s = 20.0                         #   flight time the director asks for it
//! transition_s = 3.0                  #   blend from the shot before (default 3; 0 cuts)
//! [shots.shot]                        #   the shot, as `[shot]`
//! [map]                               # the planner's map: bounds, voxel size, primitives, height map
//! [gps]                               # optional: the actor's GPS noise model
//! [planner]                           # optional: overrides of `[planner.params.planner]`
//! [forecaster]                        # optional: overrides of `[forecaster.params]` (e.g.
//!                                     #   `filter.accel_psd_h` for an agile actor)
//! ```

use std::path::{Path, PathBuf};

use planner::{PlannerConfig, Shot};
use rt_config::{Layered, Overlay};

use crate::flight_layers::scenario_layer;
use serde::Deserialize;
use sim::actor::ActorScript;
use sim::gps::GpsConfig;
use world::MapSpec;

/// The scenario `cinepilot sim` flies without `--scenario`.
pub const DEFAULT_SCENARIO: &str = include_str!("../../sim/examples/walker_side_shot.toml");
/// Its name in messages and reports.
pub const DEFAULT_SCENARIO_NAME: &str = "processes/sim/examples/walker_side_shot.toml (built in)";

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneStart {
    #[serde(default)]
    pub start_enu_m: [f64; 2],
    #[serde(default)]
    pub start_yaw_deg: f64,
}

/// A scenario, typed (for checking and for the report); the config is built from the raw tables,
/// so the actor, shot and GPS sections are parsed here only to refuse a bad one early.
#[derive(Debug, Clone, Deserialize)]
#[allow(dead_code)]
#[serde(deny_unknown_fields)]
pub struct FlightScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    #[serde(default)]
    pub drone: DroneStart,
    pub actor: ActorScript,
    pub shot: Shot,
    /// Later shots: the director's timeline.
    #[serde(default)]
    pub shots: Vec<director::TimedShot>,
    #[serde(default)]
    pub map: Option<MapSpec>,
    #[serde(default)]
    pub gps: Option<GpsConfig>,
    #[serde(default)]
    pub planner: Option<toml::Table>,
    #[serde(default)]
    pub forecaster: Option<forecaster::ForecasterConfig>,
}

fn default_duration() -> f64 {
    60.0
}
fn default_settle() -> f64 {
    10.0
}

/// A loaded scenario: typed, raw, and where relative paths start from.
pub struct Loaded {
    pub scenario: FlightScenario,
    pub raw: toml::Table,
    /// For messages: the file, or the built-in default's name.
    pub name: String,
    /// Relative map paths are resolved against this directory.
    pub base: PathBuf,
}

/// The system configuration a scenario is laid over: the file (with what it includes), or the
/// embedded sim profile.
pub fn base_config(path: Option<&Path>) -> Result<Layered, String> {
    match path {
        Some(p) => Layered::from_file(p),
        None => Layered::profile("sim"),
    }
    .map_err(|e| e.to_string())
}

/// Reads and checks a scenario file (`None`: the built-in default).
pub fn load(path: Option<&Path>) -> Result<Loaded, String> {
    let (text, name, base) = match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| format!("scenario file '{}': {e}", p.display()))?,
            p.display().to_string(),
            p.parent()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from(".")),
        ),
        None => (
            DEFAULT_SCENARIO.to_string(),
            DEFAULT_SCENARIO_NAME.to_string(),
            PathBuf::from("."),
        ),
    };
    let raw: toml::Table =
        toml::from_str(&text).map_err(|e| format!("scenario file '{name}': {e}"))?;
    let scenario: FlightScenario =
        serde_path_to_error::deserialize(toml::Value::Table(raw.clone())).map_err(|e| {
            let key = e.path().to_string();
            format!(
                "scenario file '{name}': key '{key}': {}",
                e.inner().to_string().trim()
            )
        })?;
    let bad = |key: &str, why: String| Err(format!("scenario file '{name}': key '{key}': {why}"));
    if !(scenario.duration_s.is_finite() && scenario.duration_s > 0.0) {
        return bad(
            "duration_s",
            format!("must be positive, got {}", scenario.duration_s),
        );
    }
    if !(scenario.settle_s.is_finite() && scenario.settle_s >= 0.0) {
        return bad(
            "settle_s",
            format!("must be >= 0, got {}", scenario.settle_s),
        );
    }
    if !scenario.shots.is_empty() {
        // The director's own check, with its keys renamed to the scenario's.
        let director = director::DirectorParams {
            shot: scenario.shot.clone(),
            actor: director::ActorName::Person,
            framing: Default::default(),
            transition_s: 0.0,
            timeline: scenario.shots.clone(),
            min_request_interval_s: 1.0,
        };
        if let Err(e) = director.timeline() {
            return bad(&e.key.replacen("timeline", "shots", 1), e.why);
        }
        if let Some((i, late)) = scenario
            .shots
            .iter()
            .enumerate()
            .find(|(_, t)| t.at_s >= scenario.duration_s)
        {
            return bad(
                &format!("shots[{i}].at_s"),
                format!(
                    "{} s is not before the flight's end (duration_s = {})",
                    late.at_s, scenario.duration_s
                ),
            );
        }
    }
    if let Some(f) = &scenario.forecaster {
        if let Err(e) = f.validate() {
            return bad(&format!("forecaster.{}", e.key), e.to_string());
        }
    }
    if let Some(p) = &scenario.planner {
        let merged: PlannerConfig = serde_path_to_error::deserialize(toml::Value::Table(p.clone()))
            .map_err(|e| {
                format!(
                    "scenario file '{name}': key 'planner.{}': {}",
                    e.path(),
                    e.inner().to_string().trim()
                )
            })?;
        if let Err(e) = merged.validate() {
            return bad("planner", e.to_string());
        }
    }
    Ok(Loaded {
        scenario,
        raw,
        name,
        base,
    })
}

/// Ports and places of one simulated flight.
pub struct Placement<'a> {
    pub domain: &'a str,
    pub out_dir: &'a Path,
    pub sim_port: u16,
    pub link_port: u16,
    /// The flight's signing keys; `None` flies an unsigned link.
    pub keys: Option<&'a FlightKeys>,
}

impl Placement<'_> {
    /// The flight as one vehicle: its domain, ports, statistics and keys.
    pub fn vehicle(&self) -> rt_config::Vehicle {
        rt_config::Vehicle {
            fc_port: Some(self.sim_port),
            link_port: Some(self.link_port),
            stats_dir: Some(self.out_dir.join("stats")),
            keys: self.keys.map(|k| rt_config::VehicleKeys {
                flight_controller: k.fc.clone(),
                actor_gps: k.actor.clone(),
            }),
            ..rt_config::Vehicle::in_domain(self.domain)
        }
    }
}

/// Signing keys made for one flight: the flight controller's and the actor module's.
pub struct FlightKeys {
    pub fc: std::path::PathBuf,
    pub actor: std::path::PathBuf,
}

impl FlightKeys {
    /// Fresh keys in `<out>/keys/` (old ones from an earlier flight in the same folder are
    /// replaced: a key is only good for the flight it was made for).
    pub fn make(out_dir: &Path) -> Result<Self, String> {
        let dir = out_dir.join("keys");
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let keys = Self {
            fc: dir.join("flight_controller.key"),
            actor: dir.join("actor_gps.key"),
        };
        for k in [&keys.fc, &keys.actor] {
            for old in [
                k.clone(),
                mavlink_conventions::keyfile::TimestampFile::beside(k)
                    .path()
                    .to_path_buf(),
            ] {
                match std::fs::remove_file(&old) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => return Err(format!("{}: {e}", old.display())),
                }
            }
            mavlink_conventions::keyfile::write_new_key(k).map_err(|e| e.to_string())?;
        }
        Ok(keys)
    }
}

/// The system configuration of a flight: `base` with, in order, the flight's placement, the
/// scenario (its overlay named by the scenario file), the `variants` (`vision-only`,
/// `online-map`, ...) and, on an online-map flight, the scenario's grid for the mapper.
pub fn system_config(
    base: &Layered,
    loaded: &Loaded,
    at: &Placement<'_>,
    variants: &[String],
) -> Result<Layered, String> {
    let mut cfg = base.clone();
    let origin = PathBuf::from(&loaded.name);
    let layer = |o: Result<Overlay, rt_config::ConfigError>| o.map_err(|e| e.to_string());
    cfg.apply(&layer(
        at.vehicle()
            .overlay(format!("<flight placement, domain {}>", at.domain)),
    )?)
    .map_err(|e| e.to_string())?;
    let scenario = scenario_layer(&cfg, loaded);
    let mut overlay = layer(Overlay::from_serialize(&origin, &scenario))?;
    overlay.replace = scenario.replaced();
    cfg.apply(&overlay).map_err(|e| e.to_string())?;
    for v in variants {
        cfg.add_variant(v).map_err(|e| e.to_string())?;
    }
    if let Some(grid) = crate::fly::online_map::overlay(&cfg, at.out_dir, &origin)? {
        cfg.apply(&grid).map_err(|e| e.to_string())?;
    }
    Ok(cfg)
}

/// The variants `--variant` names, after the ones the shorthand flags stand for.
pub fn variants(
    no_actor_gps: bool,
    fuse_vision: bool,
    unknown_map: bool,
    named: &[String],
) -> Vec<String> {
    let flags = [
        (no_actor_gps, "vision-only"),
        (fuse_vision && !no_actor_gps, "fused"),
        (unknown_map, "online-map"),
    ];
    let mut out: Vec<String> = flags
        .iter()
        .filter(|(on, _)| *on)
        .map(|(_, name)| name.to_string())
        .collect();
    out.extend(named.iter().cloned());
    out
}

/// The map table with every file path made absolute (the config is written elsewhere).
pub fn absolute_paths(map: &toml::Table, base: &Path) -> toml::Table {
    let base = std::fs::canonicalize(base).unwrap_or_else(|_| base.to_path_buf());
    let abs = |v: &toml::Value| match v.as_str() {
        Some(p) => toml::Value::String(base.join(p).display().to_string()),
        None => v.clone(),
    };
    let mut out = map.clone();
    if let Some(toml::Value::Array(clouds)) = out.get_mut("point_clouds") {
        for c in clouds.iter_mut() {
            match c {
                toml::Value::Table(t) => {
                    if let Some(f) = t.get("file").map(abs) {
                        t.insert("file".into(), f);
                    }
                }
                other => *other = abs(other),
            }
        }
    }
    if let Some(toml::Value::Table(hm)) = out.get_mut("height_map") {
        if let Some(f) = hm.get("file").map(abs) {
            hm.insert("file".into(), f);
        }
    }
    if let Some(c) = out.get("cache").map(abs) {
        out.insert("cache".into(), c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flight's placement in `domain` on fixed ports, writing into `out`.
    fn placement<'a>(domain: &'a str, out: &'a Path) -> Placement<'a> {
        Placement {
            domain,
            out_dir: out,
            sim_port: 15000,
            link_port: 15001,
            keys: None,
        }
    }

    /// The flight configuration of `loaded` over the sim profile with `variants`.
    fn flight(loaded: &Loaded, out: &Path, variants: &[&str]) -> Result<Layered, String> {
        let variants: Vec<String> = variants.iter().map(|v| v.to_string()).collect();
        system_config(
            &base_config(None).unwrap(),
            loaded,
            &placement("t_flight", out),
            &variants,
        )
    }

    #[test]
    fn the_built_in_scenario_loads_and_becomes_a_valid_system_configuration() {
        let loaded = load(None).unwrap();
        assert!(loaded.scenario.map.is_some());
        let dir = tempfile::tempdir().unwrap();
        let cfg = flight(&loaded, dir.path(), &[]).unwrap();
        let text = toml::to_string(cfg.table()).unwrap();
        let path = dir.path().join("config.toml");
        std::fs::write(&path, &text).unwrap();
        let sys = rt_config::load(&path).unwrap();
        assert_eq!(sys.system.domain, "t_flight");
        crate::params::check(&sys).unwrap();
        assert!(text.contains("udpin:127.0.0.1:15001"), "{text}");
    }

    #[test]
    fn a_typo_in_a_scenario_names_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        let text = DEFAULT_SCENARIO.replace("settle_s", "setle_s");
        std::fs::write(&path, text).unwrap();
        let e = load(Some(&path)).err().unwrap();
        assert!(e.contains("bad.toml") && e.contains("setle_s"), "{e}");
        let text = DEFAULT_SCENARIO.replace("phi_rel_rad", "phi_rel");
        std::fs::write(&path, text).unwrap();
        let e = load(Some(&path)).err().unwrap();
        assert!(e.contains("shot"), "{e}");
    }

    #[test]
    fn a_shot_timeline_out_of_order_or_past_the_end_is_refused_naming_the_entry() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("shots.toml");
        let timeline = include_str!("../../sim/examples/three_shot_timeline.toml");
        for (from, to, key) in [
            ("at_s = 40.0", "at_s = 10.0", "shots[1].at_s"),
            ("at_s = 40.0", "at_s = 75.0", "shots[1].at_s"),
            (
                "orbit_rate_rad_s = 0.15",
                "orbit_rate_rad_s = 0.15\ndolly_rate_m_s = 1.0",
                "shots[0].shot",
            ),
            (
                "transition_s = 4.0",
                "transition_s = -1.0",
                "shots[0].transition_s",
            ),
        ] {
            std::fs::write(&path, timeline.replacen(from, to, 1)).unwrap();
            let e = load(Some(&path)).err().unwrap();
            assert!(e.contains(&format!("key '{key}'")), "{key}: {e}");
        }
        // The timeline reaches the director's configuration.
        std::fs::write(&path, timeline).unwrap();
        let loaded = load(Some(&path)).unwrap();
        let cfg = flight(&loaded, dir.path(), &[]).unwrap();
        let timeline = cfg
            .get("director.params.timeline")
            .unwrap()
            .as_array()
            .unwrap();
        assert_eq!(timeline.len(), 2);
    }

    #[test]
    fn without_the_actor_s_gps_the_module_is_off_and_the_forecaster_reads_the_localiser() {
        let dir = tempfile::tempdir().unwrap();
        let loaded = load(None).unwrap();
        let inputs = |cfg: &Layered| {
            cfg.get("forecaster.inputs")
                .unwrap()
                .as_table()
                .unwrap()
                .clone()
        };
        let gps_only = flight(&loaded, dir.path(), &[]).unwrap();
        assert!(inputs(&gps_only).contains_key("actor_fix"));
        assert!(!inputs(&gps_only).contains_key("actor_sighting"));
        let shorthand = variants(true, false, false, &[]);
        assert_eq!(shorthand, ["vision-only"]);
        let vision_only = flight(&loaded, dir.path(), &["vision-only"]).unwrap();
        assert!(!inputs(&vision_only).contains_key("actor_fix"));
        assert!(inputs(&vision_only).contains_key("actor_sighting"));
        assert_eq!(
            vision_only
                .get("sim.params.world.gps.enabled")
                .and_then(toml::Value::as_bool),
            Some(false)
        );
        let fused = flight(&loaded, dir.path(), &["fused"]).unwrap();
        assert!(inputs(&fused).contains_key("actor_fix"));
        assert!(inputs(&fused).contains_key("actor_sighting"));
        // It is a valid configuration with every input produced.
        let path = dir.path().join("config.toml");
        std::fs::write(&path, toml::to_string(vision_only.table()).unwrap()).unwrap();
        let sys = rt_config::load(&path).unwrap();
        crate::params::check(&sys).unwrap();
        sys.graph().check().unwrap();
    }

    #[test]
    fn the_car_scenario_gives_its_class_to_every_process_that_reads_it() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim/examples/car_by_a_hill.toml");
        let loaded = load(Some(&path)).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cfg = flight(&loaded, dir.path(), &[]).unwrap();
        for key in [
            "director.params.actor",
            "localiser.params.actor",
            "tracker.params.actor_kind",
        ] {
            let class = cfg.get(key).and_then(toml::Value::as_str);
            assert_eq!(class, Some("car"), "{key}");
        }
        let sys = cfg.config().unwrap();
        let director: director::DirectorParams = sys.checked_params("director").unwrap();
        assert_eq!(director.actor, director::ActorName::Car);
        let localiser: localiser::LocaliserParams = sys.checked_params("localiser").unwrap();
        assert_eq!(localiser.actor, localiser::ActorClass::Car);
    }

    #[test]
    fn what_the_scenario_and_the_variants_put_in_the_configuration_names_their_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("low.toml");
        let text =
            DEFAULT_SCENARIO.replace("[drone]", "[planner]\nmin_altitudee_m = 3.0\n\n[drone]");
        std::fs::write(&path, text).unwrap();
        // The scenario's own check refuses it first, naming the file.
        let e = load(Some(&path)).err().unwrap();
        assert!(
            e.contains("low.toml") && e.contains("min_altitudee_m"),
            "{e}"
        );
        // A variant's error names the variant.
        let loaded = load(None).unwrap();
        let e = flight(&loaded, dir.path(), &["no-such-variant"]).unwrap_err();
        assert!(
            e.contains("no such variant") && e.contains("online-map"),
            "{e}"
        );
        let sys = flight(&loaded, dir.path(), &["fused"])
            .unwrap()
            .config()
            .unwrap();
        let at = sys.origins.of("director.params.shot.type").unwrap();
        assert_eq!(at.file, Path::new(DEFAULT_SCENARIO_NAME));
        let at = sys.origins.of("forecaster.inputs.actor_sighting").unwrap();
        assert!(at.file.ends_with("variants/fused.toml"), "{at:?}");
        assert_eq!(at.line, Some(4));
    }

    #[test]
    fn relative_map_files_are_found_from_the_scenario_directory() {
        let mut map = toml::Table::new();
        let mut hm = toml::Table::new();
        hm.insert("file".into(), "hill.csv".into());
        map.insert("height_map".into(), hm.into());
        let out = absolute_paths(&map, Path::new("/srv/scenarios"));
        assert_eq!(
            out["height_map"]["file"].as_str(),
            Some("/srv/scenarios/hill.csv")
        );
    }
}
