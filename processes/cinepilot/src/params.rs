//! The launcher checks every enabled process's own `params` before starting anything, so that
//! a bad value stops `cinepilot up` at once with the file, line and key named, instead of a
//! process dying in a restart loop. Each process's params type implements `rt_config::Params`,
//! the same check its process runs at start-up. The processes are rt_config's table
//! (`SystemConfig::processes`); [`CHECKS`] gives each its type, and a test keeps the two equal.

use rt_config::{Params, SystemConfig};

/// Parses and validates the params of process `name` as its library types them.
type Check = fn(&SystemConfig, &str) -> Result<(), String>;

/// Every process section's params type, by section name (one per `rt_config::PROCESS_NAMES`).
const CHECKS: &[(&str, Check)] = &[
    ("camera", checked::<camera::CameraParams>),
    ("depth_camera", checked::<depth_camera::DepthCameraParams>),
    ("probe", checked::<rt_config::ProbeParams>),
    ("detector", checked::<detector::DetectorParams>),
    ("tracker", checked::<tracker::params::TrackerParams>),
    ("forecaster", checked::<forecaster::ForecasterConfig>),
    ("localiser", checked::<localiser::LocaliserParams>),
    ("mapper", checked::<mapper::params::MapperParams>),
    ("director", checked::<director::DirectorParams>),
    ("planner", checked::<planner::params::PlannerParams>),
    ("autopilot", checked::<autopilot::AutopilotParams>),
    ("sim", checked::<sim::params::SimParams>),
];

/// Parses and validates the params of every enabled process.
pub fn check(cfg: &SystemConfig) -> Result<(), String> {
    for (name, common) in cfg.processes() {
        if !common.enabled {
            continue;
        }
        let (_, check) = CHECKS
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| format!("process '{name}': the launcher knows no params type for it"))?;
        check(cfg, name)?;
    }
    Ok(())
}

fn checked<P: Params>(cfg: &SystemConfig, name: &str) -> Result<(), String> {
    cfg.checked_params::<P>(name)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_process_of_the_schema_has_its_params_checked_before_start() {
        let checked: Vec<&str> = CHECKS.iter().map(|(n, _)| *n).collect();
        assert_eq!(checked, rt_config::PROCESS_NAMES);
    }

    #[test]
    fn an_enabled_process_s_bad_params_stop_the_launch_and_a_disabled_one_s_do_not() {
        let text = |enabled: bool| {
            format!("[system]\ndomain = \"t_params\"\n[mapper]\nenabled = {enabled}\nparams = {{ voxel = 1 }}\n")
        };
        let cfg =
            |enabled| rt_config::load_str(&text(enabled), std::path::Path::new("p.toml")).unwrap();
        check(&cfg(false)).unwrap();
        let e = check(&cfg(true)).unwrap_err();
        assert!(e.contains("p.toml") && e.contains("mapper.params"), "{e}");
    }
}
