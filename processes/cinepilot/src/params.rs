//! The launcher checks every process's own `params` before starting anything, so that a bad
//! value stops `cinepilot up` at once with the key named, instead of a process dying in a
//! restart loop. Each process's params type implements `rt_config::Params`, the same check its
//! process runs at start-up.

use rt_config::{Params, SystemConfig};

/// Parses and validates the params of every process whose library owns its params type.
pub fn check(cfg: &SystemConfig) -> Result<(), String> {
    checked::<forecaster::ForecasterConfig>(cfg, "forecaster")?;
    if cfg.localiser.enabled {
        checked::<localiser::LocaliserParams>(cfg, "localiser")?;
    }
    if cfg.mapper.enabled {
        checked::<mapper::params::MapperParams>(cfg, "mapper")?;
    }
    checked::<planner::params::PlannerParams>(cfg, "planner")?;
    checked::<autopilot::AutopilotParams>(cfg, "autopilot")?;
    checked::<sim::params::SimParams>(cfg, "sim")?;
    checked::<detector::DetectorParams>(cfg, "detector")?;
    checked::<tracker::params::TrackerParams>(cfg, "tracker")?;
    if cfg.director.enabled {
        checked::<director::DirectorParams>(cfg, "director")?;
    }
    checked::<camera::CameraParams>(cfg, "camera")?;
    if cfg.depth_camera.enabled {
        checked::<depth_camera::DepthCameraParams>(cfg, "depth_camera")?;
    }
    Ok(())
}

fn checked<P: Params>(cfg: &SystemConfig, name: &str) -> Result<(), String> {
    cfg.checked_params::<P>(name)
        .map(|_| ())
        .map_err(|e| e.to_string())
}
