//! The launcher checks every process's own `params` before starting anything, so that a bad
//! value stops `cinepilot up` at once with the key named, instead of a process dying in a
//! restart loop.

use rt_config::SystemConfig;

/// Parses and validates the params of every process whose library owns its params type.
pub fn check(cfg: &SystemConfig) -> Result<(), String> {
    let forecaster: cinepilot_forecaster::ForecasterConfig = cfg
        .params("forecaster", &cfg.forecaster.params)
        .map_err(|e| e.to_string())?;
    forecaster.validate().map_err(|e| {
        format!(
            "config file '{}': key 'forecaster.params.{}': {e}",
            cfg.source.display(),
            e.key
        )
    })?;
    let planner: cinepilot_planner::process::PlannerParams = cfg
        .params("planner", &cfg.planner.params)
        .map_err(|e| e.to_string())?;
    planner.validate().map_err(|(key, why)| {
        format!(
            "config file '{}': key 'planner.params.{key}': {why}",
            cfg.source.display()
        )
    })?;
    let autopilot: autopilot::AutopilotParams = cfg
        .params("autopilot", &cfg.autopilot.params)
        .map_err(|e| e.to_string())?;
    autopilot.validate().map_err(|e| {
        format!(
            "config file '{}': key 'autopilot.params.{}': {}",
            cfg.source.display(),
            e.key,
            e.reason
        )
    })?;
    let sim: cinepilot_sim::process::SimParams = cfg
        .params("sim", &cfg.sim.params)
        .map_err(|e| e.to_string())?;
    sim.server_config().map_err(|(key, why)| {
        format!(
            "config file '{}': key 'sim.params.{key}': {why}",
            cfg.source.display()
        )
    })?;
    let detector: cinepilot_detector::DetectorParams = cfg
        .params("detector", &cfg.detector.params)
        .map_err(|e| e.to_string())?;
    detector.validate().map_err(|e| {
        format!(
            "config file '{}': key 'detector.params.{}': {}",
            cfg.source.display(),
            e.key,
            e.why
        )
    })?;
    let tracker: cinepilot_tracker::params::TrackerParams = cfg
        .params("tracker", &cfg.tracker.params)
        .map_err(|e| e.to_string())?;
    tracker.validate().map_err(|e| {
        format!(
            "config file '{}': key 'tracker.params.{}': {}",
            cfg.source.display(),
            e.key,
            e.why
        )
    })?;
    if cfg.director.enabled {
        let director: cinepilot_director::DirectorParams = cfg
            .params("director", &cfg.director.params)
            .map_err(|e| e.to_string())?;
        director.message().map_err(|(key, why)| {
            format!(
                "config file '{}': key 'director.params.{key}': {why}",
                cfg.source.display()
            )
        })?;
    }
    let camera: camera::CameraParams = cfg
        .params("camera", &cfg.camera.params)
        .map_err(|e| e.to_string())?;
    camera.validate().map_err(|(key, why)| {
        format!(
            "config file '{}': key 'camera.params.{key}': {why}",
            cfg.source.display()
        )
    })?;
    Ok(())
}
