//! Filming scenarios for `cinepilot sim`: a TOML file with the world (the planner's map format),
//! the actor's script, the shot, the drone's start and the flight's length; and the system
//! configuration a scenario becomes (the sim profile with the scenario injected into the
//! simulator, the forecaster and the planner, in a domain and on ports of its own).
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

/// Reads and checks a scenario file (`None`: the built-in default).
/// The system configuration a scenario is injected into: the file, or the embedded sim profile.
pub fn base_config(path: Option<&Path>) -> Result<String, String> {
    match path {
        Some(p) => {
            std::fs::read_to_string(p).map_err(|e| format!("--config '{}': {e}", p.display()))
        }
        None => Ok(rt_config::profile("sim").expect("embedded").to_string()),
    }
}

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
    /// What the forecaster follows the actor by.
    pub sources: ActorSources,
}

/// What the forecaster follows the actor by: its GPS module, the camera, or both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActorSources {
    /// The actor wears its GPS module (off: the simulator's module sends nothing).
    pub gps: bool,
    /// The localiser's sightings reach the forecaster.
    pub vision: bool,
}

impl Default for ActorSources {
    /// The paper's system: GPS only (the localiser runs and is scored, unread).
    fn default() -> Self {
        Self {
            gps: true,
            vision: false,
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

/// The system configuration of a flight: `base` (a system TOML) with the scenario injected.
pub fn system_config(
    base: &str,
    loaded: &Loaded,
    at: &Placement<'_>,
) -> Result<toml::Table, String> {
    let mut cfg: toml::Table =
        toml::from_str(base).map_err(|e| format!("base configuration: {e}"))?;
    let raw = &loaded.raw;
    let s = &loaded.scenario;
    set(&mut cfg, &["system", "domain"], at.domain.into());
    set(
        &mut cfg,
        &["system", "stats_dir"],
        at.out_dir.join("stats").display().to_string().into(),
    );
    set(
        &mut cfg,
        &["sim", "params", "bind"],
        format!("127.0.0.1:{}", at.sim_port).into(),
    );
    set(
        &mut cfg,
        &["sim", "params", "udpout"],
        format!("127.0.0.1:{}", at.link_port).into(),
    );
    set(
        &mut cfg,
        &["autopilot", "params", "connection"],
        format!("udpin:127.0.0.1:{}", at.link_port).into(),
    );
    if let Some(k) = at.keys {
        let path = |p: &Path| toml::Value::from(p.display().to_string());
        for (link, key) in [("signing", &k.fc), ("actor_signing", &k.actor)] {
            set(
                &mut cfg,
                &["autopilot", "params", link, "key_file"],
                path(key),
            );
            set(
                &mut cfg,
                &["autopilot", "params", link, "require"],
                true.into(),
            );
        }
        set(
            &mut cfg,
            &["sim", "params", "signing", "key_file"],
            path(&k.fc),
        );
        set(
            &mut cfg,
            &["sim", "params", "signing", "actor_key_file"],
            path(&k.actor),
        );
        set(
            &mut cfg,
            &["sim", "params", "signing", "require"],
            true.into(),
        );
    }
    let world = ["sim", "params", "world"];
    set(
        &mut cfg,
        &[&world[..], &["actor"]].concat(),
        raw["actor"].clone(),
    );
    set(
        &mut cfg,
        &[&world[..], &["vehicle_start_enu_m"]].concat(),
        toml::Value::try_from(s.drone.start_enu_m).expect("numbers"),
    );
    set(
        &mut cfg,
        &[&world[..], &["vehicle_start_yaw_deg"]].concat(),
        s.drone.start_yaw_deg.into(),
    );
    if let Some(gps) = raw.get("gps") {
        set(&mut cfg, &[&world[..], &["gps"]].concat(), gps.clone());
    }
    // The director publishes the scenario's shot; the planner flies the same shot until it
    // arrives, so the first plans do not wait for the director.
    set(
        &mut cfg,
        &["planner", "params", "shot"],
        raw["shot"].clone(),
    );
    set(
        &mut cfg,
        &["director", "params", "shot"],
        raw["shot"].clone(),
    );
    if let Some(shots) = raw.get("shots") {
        set(&mut cfg, &["director", "params", "timeline"], shots.clone());
    }
    if let Some(p) = raw.get("planner").and_then(toml::Value::as_table) {
        for (k, v) in p {
            set(&mut cfg, &["planner", "params", "planner", k], v.clone());
        }
        // The director turns the shot's scale into a distance with the planner's framing.
        if let Some(framing) = p.get("framing").and_then(toml::Value::as_table) {
            if let Some(h) = framing.get("actor_height_m") {
                set(
                    &mut cfg,
                    &["director", "params", "framing", "actor_height_m"],
                    h.clone(),
                );
            }
            if let Some(fov) = framing
                .get("vertical_fov_rad")
                .and_then(toml::Value::as_float)
            {
                set(
                    &mut cfg,
                    &["director", "params", "framing", "vertical_fov_deg"],
                    fov.to_degrees().into(),
                );
            }
        }
    }
    if let Some(f) = raw.get("forecaster").and_then(toml::Value::as_table) {
        merge(&mut cfg, &["forecaster", "params"], f);
    }
    let mut altitude = toml::Table::new();
    altitude.insert("source".into(), "ground".into());
    if let Some(map) = raw.get("map").and_then(toml::Value::as_table) {
        let map = absolute_paths(map, &loaded.base);
        set(&mut cfg, &["sim", "params", "map"], map.clone().into());
        set(&mut cfg, &["planner", "params", "map"], map.clone().into());
        if cfg
            .get("camera")
            .and_then(|c| c.get("params"))
            .and_then(|p| p.get("source"))
            .and_then(|s| s.get("kind"))
            .and_then(toml::Value::as_str)
            == Some("sim")
        {
            set(
                &mut cfg,
                &["camera", "params", "source", "map"],
                map.clone().into(),
            );
        }
        if let Some(hm) = map.get("height_map") {
            altitude.insert("height_map".into(), hm.clone());
        }
    }
    if let Some(hm) = altitude.get("height_map") {
        // The localiser's ground is the terrain too.
        if cfg.contains_key("localiser") {
            set(&mut cfg, &["localiser", "params", "height_map"], hm.clone());
        }
    }
    // A ground actor's height comes from the terrain, not from its GPS altitude.
    set(
        &mut cfg,
        &["forecaster", "params", "altitude"],
        altitude.into(),
    );
    sources(&mut cfg, at.sources)?;
    Ok(cfg)
}

/// The actor's GPS module on or off, and the forecaster's inputs to match.
fn sources(cfg: &mut toml::Table, sources: ActorSources) -> Result<(), String> {
    if !sources.gps && !sources.vision {
        return Err("the forecaster needs the actor's GPS or vision, or both".into());
    }
    if sources.vision && !cfg.contains_key("localiser") {
        return Err("vision needs the localiser: the base configuration has no [localiser]".into());
    }
    if !sources.gps {
        set(
            cfg,
            &["sim", "params", "world", "gps", "enabled"],
            false.into(),
        );
    }
    let inputs = cfg
        .get_mut("forecaster")
        .and_then(toml::Value::as_table_mut)
        .ok_or("the base configuration has no [forecaster]")?
        .entry("inputs")
        .or_insert_with(|| toml::Table::new().into())
        .as_table_mut()
        .ok_or("forecaster.inputs is not a table")?;
    if !sources.gps {
        inputs.remove("actor_fix");
    }
    if sources.vision {
        let mut sighting = toml::Table::new();
        sighting.insert("deadline_ms".into(), 1000.0.into());
        sighting.insert("queue".into(), 8.into());
        inputs.insert("actor_sighting".into(), sighting.into());
    }
    Ok(())
}

/// The map table with every file path made absolute (the config is written elsewhere).
fn absolute_paths(map: &toml::Table, base: &Path) -> toml::Table {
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

/// Merges `from` into the table at `path`, key by key and table by table.
pub fn merge(cfg: &mut toml::Table, path: &[&str], from: &toml::Table) {
    for (k, v) in from {
        match v.as_table() {
            Some(t) => {
                let mut p = path.to_vec();
                p.push(k);
                merge(cfg, &p, t);
            }
            None => {
                let mut p = path.to_vec();
                p.push(k);
                set(cfg, &p, v.clone());
            }
        }
    }
}

/// Sets `value` at the dotted `path`, creating tables on the way.
pub fn set(table: &mut toml::Table, path: &[&str], value: toml::Value) {
    let (last, parents) = path.split_last().expect("a non-empty path");
    let mut t = table;
    for key in parents {
        let entry = t
            .entry(key.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        t = entry.as_table_mut().expect("just made a table");
    }
    t.insert(last.to_string(), value);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flight's placement in `domain` on fixed ports, writing into `out`.
    fn placement<'a>(domain: &'a str, out: &'a Path, sources: ActorSources) -> Placement<'a> {
        Placement {
            domain,
            out_dir: out,
            sim_port: 15000,
            link_port: 15001,
            keys: None,
            sources,
        }
    }

    #[test]
    fn the_built_in_scenario_loads_and_becomes_a_valid_system_configuration() {
        let loaded = load(None).unwrap();
        assert!(loaded.scenario.map.is_some());
        let dir = tempfile::tempdir().unwrap();
        let cfg = system_config(
            rt_config::profile("sim").unwrap(),
            &loaded,
            &placement("t_sim", dir.path(), ActorSources::default()),
        )
        .unwrap();
        let text = toml::to_string(&cfg).unwrap();
        let path = dir.path().join("config.toml");
        std::fs::write(&path, &text).unwrap();
        let sys = rt_config::load(&path).unwrap();
        assert_eq!(sys.system.domain, "t_sim");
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
        let cfg = system_config(
            &base_config(None).unwrap(),
            &loaded,
            &placement("t_shots", dir.path(), ActorSources::default()),
        )
        .unwrap();
        let timeline = cfg["director"]["params"]["timeline"].as_array().unwrap();
        assert_eq!(timeline.len(), 2);
    }

    #[test]
    fn without_the_actor_s_gps_the_module_is_off_and_the_forecaster_reads_the_localiser() {
        let dir = tempfile::tempdir().unwrap();
        let loaded = load(None).unwrap();
        let config = |sources| {
            system_config(
                &base_config(None).unwrap(),
                &loaded,
                &placement("t_sources", dir.path(), sources),
            )
        };
        let inputs = |cfg: &toml::Table| cfg["forecaster"]["inputs"].as_table().unwrap().clone();
        let gps_only = config(ActorSources::default()).unwrap();
        assert!(inputs(&gps_only).contains_key("actor_fix"));
        assert!(!inputs(&gps_only).contains_key("actor_sighting"));
        let vision_only = config(ActorSources {
            gps: false,
            vision: true,
        })
        .unwrap();
        assert!(!inputs(&vision_only).contains_key("actor_fix"));
        assert!(inputs(&vision_only).contains_key("actor_sighting"));
        assert_eq!(
            vision_only["sim"]["params"]["world"]["gps"]["enabled"].as_bool(),
            Some(false)
        );
        // It is a valid configuration with every input produced.
        let path = dir.path().join("config.toml");
        std::fs::write(&path, toml::to_string(&vision_only).unwrap()).unwrap();
        let sys = rt_config::load(&path).unwrap();
        crate::params::check(&sys).unwrap();
        sys.graph().check().unwrap();
        assert!(config(ActorSources {
            gps: false,
            vision: false
        })
        .is_err());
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
