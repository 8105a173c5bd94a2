//! CinePilot's online map (issue 16): what a depth camera or a LiDAR sees, integrated as a
//! truncated signed distance function (TSDF), and the two signed distance fields the planner
//! reads, kept up to date around the voxels whose state changed.
//!
//! Pure algorithm, as the planner is: no IPC, no clock of its own, no logging. The `mapper`
//! process wraps a [`Mapper`]: it feeds it [`DepthImage`]s or [`PointBatch`]es with their poses,
//! and publishes [`Mapper::take_changed_blocks`], which the planner writes into its map with
//! `SignedDistanceMap::apply_block`.
//!
//! Conventions: world frame ENU, metres; the grid is a planner [`GridSpec`] (voxel centres, x
//! fastest), so a block's values are an index range of the planner's field.

mod config;
mod esdf;
mod export;
mod input;
mod mapper;
mod range_image;
mod tsdf;

pub use config::MapperConfig;
pub use export::SurfaceError;
pub use input::{DepthImage, PointBatch};
pub use mapper::{BlockUpdate, Mapper, MapperStats};
pub use planner::GridSpec;
pub use tsdf::VoxelState;

/// Voxels per edge of a change-tracking block (blocks start at multiples of it; the blocks at
/// the grid's far edges are partial). The planner's [`planner::sdf::UPDATE_BLOCK`].
pub const BLOCK_EDGE: usize = planner::sdf::UPDATE_BLOCK;
/// Voxels in one block.
pub const BLOCK_VOXELS: usize = planner::sdf::UPDATE_BLOCK_VOXELS;

/// Why the mapper refused an input, a configuration or a file.
#[derive(Debug, thiserror::Error)]
pub enum MapperError {
    /// A field of an input or of the configuration that cannot be used, named as the caller
    /// spells it (`depth.fx`, `pose.translation`, `config.max_range_m`).
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// The map could not be built or written (the planner's and world's errors).
    #[error(transparent)]
    Map(#[from] world::MapError),
}

/// Shorthand for a refused field.
fn invalid(field: impl Into<String>, message: impl Into<String>) -> MapperError {
    MapperError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}
