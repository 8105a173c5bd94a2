//! The system configuration a load test flies: the sim profile (the simulator stands in for the
//! flight controller) with the vision loop of `processes/tracker/bench/vision_latency.toml`
//! merged in (the file camera on real footage, the probe timing capture -> gimbal command), and
//! for the drone profile every process's `[<process>.rt]` section and `system.rt_required` taken
//! from `rt_config/profiles/drone.toml`, its CPU numbers folded onto the cores this machine has.
//! Building it from those files rather than restating their settings keeps the test honest when
//! they change.

use std::path::Path;

use crate::flight_scenario::{merge, set};

/// The vision loop on real footage, as the tracker's latency bench runs it.
const VISION_LATENCY: &str = include_str!("../../../tracker/bench/vision_latency.toml");

/// Which real-time settings the processes run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Normal scheduling, no pinning, no locked memory (the sim profile has no RT settings).
    Sim,
    /// The drone profile's SCHED_FIFO priorities, pinned CPUs and mlockall.
    Drone,
}

impl Profile {
    pub fn name(self) -> &'static str {
        match self {
            Profile::Sim => "sim",
            Profile::Drone => "drone",
        }
    }
}

/// The base configuration (TOML text) the scenario is injected into, for `profile` on a machine
/// with `cores` CPUs; `rt_from` is the configuration the drone profile's real-time settings come
/// from (None: the embedded drone profile).
pub fn base(profile: Profile, cores: usize, rt_from: Option<&str>) -> Result<String, String> {
    let parse = |name: &str, text: &str| {
        toml::from_str::<toml::Table>(text).map_err(|e| format!("{name}: {e}"))
    };
    let mut cfg = parse("sim profile", rt_config::SIM_PROFILE)?;
    let vision = parse("vision_latency.toml", VISION_LATENCY)?;
    for (section, value) in &vision {
        // The bench's own domain and stats directory are replaced by the flight's.
        if section == "system" {
            continue;
        }
        if let Some(v) = value.as_table() {
            // The real-time settings are the profile's (the drone's below, none for sim), not
            // the bench's.
            let mut v = v.clone();
            v.remove("rt");
            merge(&mut cfg, &[section.as_str()], &v);
        }
    }
    // The camera's source is replaced, not merged: the sim view's keys mean nothing to the
    // file source, and the file camera does not read the simulator's truth.
    set(
        &mut cfg,
        &["camera", "params", "source"],
        vision["camera"]["params"]["source"].clone(),
    );
    if let Some(inputs) = cfg
        .get_mut("camera")
        .and_then(|c| c.get_mut("inputs"))
        .and_then(toml::Value::as_table_mut)
    {
        inputs.remove("sim_truth");
    }
    if profile == Profile::Drone {
        let drone = parse(
            "real-time settings",
            rt_from.unwrap_or(rt_config::DRONE_PROFILE),
        )?;
        for (process, section) in &drone {
            let Some(rt) = section.get("rt").and_then(toml::Value::as_table) else {
                continue;
            };
            let mut rt = rt.clone();
            if let Some(toml::Value::Array(cpus)) = rt.get_mut("cpus") {
                fold_cpus(cpus, cores);
            }
            if cfg.contains_key(process) {
                set(&mut cfg, &[process, "rt"], rt.into());
            }
        }
        if let Some(required) = drone.get("system").and_then(|s| s.get("rt_required")) {
            set(&mut cfg, &["system", "rt_required"], required.clone());
        }
    }
    toml::to_string(&cfg).map_err(|e| format!("load test configuration: {e}"))
}

/// Writes [`base`] to `path` with a header saying what it is; `rt_file` as `rt_from`.
pub fn write(
    profile: Profile,
    cores: usize,
    rt_file: Option<&Path>,
    path: &Path,
) -> Result<(), String> {
    let rt_from = rt_file
        .map(|f| {
            std::fs::read_to_string(f).map_err(|e| format!("--rt-from '{}': {e}", f.display()))
        })
        .transpose()?;
    let text = base(profile, cores, rt_from.as_deref())?;
    std::fs::write(
        path,
        format!(
            "# The base configuration of `cinepilot loadtest --profile {}`: the sim profile with\n# the vision loop of vision_latency.toml{}.\n{text}",
            profile.name(),
            match profile {
                Profile::Sim => "",
                Profile::Drone => " and the drone profile's real-time settings",
            }
        ),
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}

/// CPU `c` of the drone's computer becomes CPU `c mod cores` here, without duplicates.
fn fold_cpus(cpus: &mut Vec<toml::Value>, cores: usize) {
    let mut folded: Vec<i64> = Vec::new();
    for c in cpus.iter().filter_map(toml::Value::as_integer) {
        let c = c.rem_euclid(cores.max(1) as i64);
        if !folded.contains(&c) {
            folded.push(c);
        }
    }
    *cpus = folded.into_iter().map(toml::Value::from).collect();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drone_settings_come_from_the_drone_profile_folded_onto_the_machine() {
        let text = base(Profile::Drone, 1, None).unwrap();
        let cfg = rt_config::load_str(&text, Path::new("loadtest.toml")).unwrap();
        assert_eq!(cfg.tracker.rt.priority, 65);
        assert_eq!(cfg.tracker.rt.cpus, vec![0]);
        assert!(cfg.planner.rt.lock_memory && cfg.system.rt_required);
        assert!(cfg.sim.enabled, "the simulator flies the vehicle");
        assert!(text.contains("vtest.avi"), "the camera plays real footage");
        assert!(cfg.probe.inputs.contains_key("gimbal_cmd"));
    }

    #[test]
    fn the_sim_profile_has_no_real_time_settings() {
        let text = base(Profile::Sim, 2, None).unwrap();
        let cfg = rt_config::load_str(&text, Path::new("loadtest.toml")).unwrap();
        assert_eq!(cfg.tracker.rt.priority, 0);
        assert!(cfg.planner.rt.cpus.is_empty() && !cfg.system.rt_required);
    }
}
