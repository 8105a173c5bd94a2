//! The mapper's settings: the grid it maps on, the sensor range, the TSDF's truncation and
//! weights, and the distance fields' truncation. Checked once, when a [`crate::Mapper`] is made.

use planner::GridSpec;

use crate::error::{invalid, MapperError};

/// Settings of a [`crate::Mapper`]; [`MapperConfig::new`] gives the defaults for a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapperConfig {
    /// The grid mapped, the planner's map grid.
    pub grid: GridSpec,
    /// Returns beyond this are no returns, and no voxel farther from the sensor is touched, m.
    pub max_range_m: f64,
    /// Half-width of the TSDF band around a return, m (default three voxels): a voxel more than
    /// this behind the return is left as it was.
    pub tsdf_truncation_m: f64,
    /// Cap on a voxel's accumulated weight (one per observation): beyond it, the running mean
    /// becomes a moving average, so a voxel that changes (a door opens) follows in a few dozen
    /// observations instead of never.
    pub max_weight: f32,
    /// Whether a depth pixel with no return (0, NaN, inf or beyond range) is free space out to
    /// `max_range_m` (the sky). Off by default: no return may equally be a black or shiny
    /// surface, and a wrongly free voxel is a crash where a wrongly unknown one is a detour.
    pub no_return_is_free: bool,
    /// The distance fields are clamped to ±this, m (the planner's `map.truncation_m`).
    pub esdf_truncation_m: f64,
}

impl MapperConfig {
    /// The defaults on `grid`: 30 m range, a band of three voxels, weights capped at 64, no
    /// return unknown, fields clamped at 5 m.
    pub fn new(grid: GridSpec) -> Self {
        Self {
            grid,
            max_range_m: 30.0,
            tsdf_truncation_m: 3.0 * grid.voxel_size,
            max_weight: 64.0,
            no_return_is_free: false,
            esdf_truncation_m: 5.0,
        }
    }

    /// Refuses a setting the mapper cannot work with, naming it.
    pub fn validate(&self) -> Result<(), MapperError> {
        let g = &self.grid;
        if !(g.voxel_size.is_finite() && g.voxel_size > 0.0) {
            return Err(invalid(
                "config.grid.voxel_size",
                format!("must be a positive number of metres, got {}", g.voxel_size),
            ));
        }
        if !g.origin.iter().all(|v| v.is_finite()) {
            return Err(invalid("config.grid.origin", "must be finite"));
        }
        if g.dims.iter().any(|&d| d < 2) || g.len() > planner::grid::MAX_VOXELS {
            return Err(invalid(
                "config.grid.dims",
                format!(
                    "need at least 2 voxels per axis and at most {} in all, got {:?}",
                    planner::grid::MAX_VOXELS,
                    g.dims
                ),
            ));
        }
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    format!("config.{field}"),
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        positive("max_range_m", self.max_range_m)?;
        positive("tsdf_truncation_m", self.tsdf_truncation_m)?;
        positive("max_weight", self.max_weight as f64)?;
        positive("esdf_truncation_m", self.esdf_truncation_m)?;
        if self.tsdf_truncation_m < 0.5 * g.voxel_size {
            return Err(invalid(
                "config.tsdf_truncation_m",
                format!(
                    "must be at least half a voxel ({} m): a thinner band leaves no voxel behind a surface",
                    0.5 * g.voxel_size
                ),
            ));
        }
        Ok(())
    }
}
