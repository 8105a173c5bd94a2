//! The system configuration a load test flies: the sim profile (the simulator stands in for the
//! flight controller) with the `loadtest` variant (the vision loop of
//! `processes/tracker/bench/vision_latency.toml`: the file camera on real footage, the probe
//! timing capture -> gimbal command), and for the drone profile every process's
//! `[<process>.rt]` section and `system.rt_required` taken from `rt_config/profiles/drone.toml`,
//! its CPU numbers folded onto the cores this machine has. Building it from those files rather
//! than restating their settings keeps the test honest when they change.

use std::collections::BTreeMap;
use std::path::Path;

use rt_config::{Layered, Overlay};
use serde::Serialize;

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

/// A process's real-time settings, as the drone profile writes them.
#[derive(Serialize)]
struct RtSection {
    rt: toml::Table,
}

#[derive(Serialize)]
struct SystemRt {
    #[serde(skip_serializing_if = "Option::is_none")]
    rt_required: Option<toml::Value>,
}

/// The drone profile's real-time settings, on a machine with `cores` CPUs.
#[derive(Serialize)]
struct RtLayer {
    system: SystemRt,
    #[serde(flatten)]
    processes: BTreeMap<String, RtSection>,
}

/// The base configuration the scenario is laid over, for `profile` on a machine with `cores`
/// CPUs; `rt_from` is the configuration the drone profile's real-time settings come from
/// (None: the embedded drone profile).
pub fn base(profile: Profile, cores: usize, rt_from: Option<&Path>) -> Result<Layered, String> {
    let text = |e: rt_config::ConfigError| e.to_string();
    let mut cfg = Layered::profile("sim").map_err(text)?;
    cfg.add_variant("loadtest").map_err(text)?;
    if profile == Profile::Drone {
        let drone = match rt_from {
            Some(f) => Layered::from_file(f),
            None => Layered::profile("drone"),
        }
        .map_err(text)?;
        let mut processes = BTreeMap::new();
        for name in rt_config::PROCESS_NAMES {
            let Some(rt) = drone
                .get(&format!("{name}.rt"))
                .and_then(toml::Value::as_table)
            else {
                continue;
            };
            if cfg.get(name).is_none() {
                continue;
            }
            let mut rt = rt.clone();
            if let Some(toml::Value::Array(cpus)) = rt.get_mut("cpus") {
                fold_cpus(cpus, cores);
            }
            processes.insert(name.to_string(), RtSection { rt });
        }
        let replace = processes.keys().map(|p| format!("{p}.rt")).collect();
        let layer = RtLayer {
            system: SystemRt {
                rt_required: drone.get("system.rt_required").cloned(),
            },
            processes,
        };
        let mut o = Overlay::from_serialize(drone.source(), &layer).map_err(text)?;
        o.replace = replace;
        cfg.apply(&o).map_err(text)?;
    }
    Ok(cfg)
}

/// Writes [`base`] to `path` with a header saying what it is; `rt_file` as `rt_from`.
pub fn write(
    profile: Profile,
    cores: usize,
    rt_file: Option<&Path>,
    path: &Path,
) -> Result<(), String> {
    let cfg = base(profile, cores, rt_file)?;
    cfg.config().map_err(|e| e.to_string())?;
    let text = toml::to_string(cfg.table()).map_err(|e| format!("load test configuration: {e}"))?;
    std::fs::write(
        path,
        format!(
            "# The base configuration of `cinepilot loadtest --profile {}`: the sim profile with\n# the loadtest variant (the vision loop of vision_latency.toml){}.\n{text}",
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
        let layers = base(Profile::Drone, 1, None).unwrap();
        let text = toml::to_string(layers.table()).unwrap();
        let cfg = layers.config().unwrap();
        assert_eq!(cfg.tracker.rt.priority, 65);
        assert_eq!(cfg.tracker.rt.cpus, vec![0]);
        assert!(cfg.planner.rt.lock_memory && cfg.system.rt_required);
        assert!(cfg.sim.enabled, "the simulator flies the vehicle");
        assert!(text.contains("vtest.avi"), "the camera plays real footage");
        assert!(cfg.probe.inputs.contains_key("gimbal_cmd"));
    }

    #[test]
    fn the_sim_profile_has_no_real_time_settings() {
        let cfg = base(Profile::Sim, 2, None).unwrap().config().unwrap();
        assert_eq!(cfg.tracker.rt.priority, 0);
        assert!(cfg.planner.rt.cpus.is_empty() && !cfg.system.rt_required);
    }
}
