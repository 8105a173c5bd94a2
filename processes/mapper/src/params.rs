//! `[mapper.params]`: the grid the mapper maps on (the planner's map grid: `cinepilot sim
//! --unknown-map` copies the scenario's bounds, voxel and truncation into both), the sensor's
//! range, the free space seeded around the drone's first scan, the refresh rate of blocks
//! already sent, and where the learnt map is written when the process stops.

use std::path::PathBuf;

use nalgebra::Vector3;
use rt_config::ParamError;
use serde::Deserialize;

use crate::{GridSpec, MapperConfig};

/// The box the grid covers, ENU m.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsParams {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapperParams {
    /// The planner's `map.bounds`.
    pub bounds: BoundsParams,
    /// The planner's `map.voxel_size_m`.
    pub voxel_size_m: f64,
    /// The planner's `map.truncation_m`.
    #[serde(default = "default_truncation")]
    pub truncation_m: f64,
    /// [m] returns beyond this are not returns.
    #[serde(default = "default_range")]
    pub max_range_m: f64,
    /// [m] the sphere around the sensor's first position taken as free (the drone stands in it).
    #[serde(default = "default_seed")]
    pub seed_free_radius_m: f64,
    /// [Hz] the most sweeps integrated a second: a sweep sooner than this after the last one is
    /// skipped (counted), so a fast sensor cannot make the map a backlog (the planner replans at
    /// 5 Hz).
    #[serde(default = "default_rate")]
    pub max_rate_hz: f64,
    /// Blocks already sent that each scan sends again, in turn, so that a planner that started
    /// late or missed a message converges (0: none).
    #[serde(default = "default_refresh")]
    pub refresh_blocks_per_scan: usize,
    /// Where the learnt map is written when the process stops (`surface.ply`, `map.sdf`),
    /// relative to the config file; none: not written.
    #[serde(default)]
    pub output_dir: Option<PathBuf>,
}

fn default_truncation() -> f64 {
    5.0
}
fn default_range() -> f64 {
    30.0
}
fn default_rate() -> f64 {
    5.0
}
fn default_seed() -> f64 {
    1.5
}
fn default_refresh() -> usize {
    32
}

impl MapperParams {
    /// The grid, as the planner builds it from the same bounds and voxel.
    pub fn grid(&self) -> Result<GridSpec, ParamError> {
        GridSpec::from_bounds(
            Vector3::from(self.bounds.min),
            Vector3::from(self.bounds.max),
            self.voxel_size_m,
        )
        .map_err(|e| ParamError::new("bounds", e.to_string()))
    }

    /// The mapper's settings.
    pub fn config(&self) -> Result<MapperConfig, ParamError> {
        let mut c = MapperConfig::new(self.grid()?);
        c.max_range_m = self.max_range_m;
        c.esdf_truncation_m = self.truncation_m;
        c.validate()
            .map_err(|e| ParamError::new("mapper", e.to_string()))?;
        Ok(c)
    }
}

impl rt_config::Params for MapperParams {
    fn validate(&self) -> Result<(), ParamError> {
        let check = ParamError::check_range;
        check("voxel_size_m", self.voxel_size_m, 0.01, 10.0)?;
        check("truncation_m", self.truncation_m, 0.05, 100.0)?;
        check("max_range_m", self.max_range_m, 0.5, 1_000.0)?;
        check("seed_free_radius_m", self.seed_free_radius_m, 0.0, 50.0)?;
        check("max_rate_hz", self.max_rate_hz, 0.1, 100.0)?;
        if self.refresh_blocks_per_scan > 4096 {
            return Err(ParamError::new(
                "refresh_blocks_per_scan",
                format!("{} is above 4096", self.refresh_blocks_per_scan),
            ));
        }
        self.config().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_config::Params;

    #[test]
    fn a_careless_grid_is_refused_naming_its_key() {
        let p: MapperParams = toml::from_str(
            "bounds = { min = [0.0, 0.0, 0.0], max = [1e9, 1e9, 1e9] }\nvoxel_size_m = 0.5",
        )
        .unwrap();
        assert_eq!(p.validate().unwrap_err().key, "bounds");
        let p: MapperParams = toml::from_str(
            "bounds = { min = [0.0, 0.0, 0.0], max = [10.0, 10.0, 5.0] }\nvoxel_size_m = 0.0",
        )
        .unwrap();
        assert_eq!(p.validate().unwrap_err().key, "voxel_size_m");
        assert!(toml::from_str::<MapperParams>("voxel = 1").is_err());
        let p: MapperParams = toml::from_str(
            "bounds = { min = [0.0, 0.0, 0.0], max = [10.0, 10.0, 5.0] }\nvoxel_size_m = 0.5",
        )
        .unwrap();
        p.validate().unwrap();
        assert_eq!(p.grid().unwrap().dims, [21, 21, 11]);
    }
}
