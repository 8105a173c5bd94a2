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
pub mod depth_frame;
mod error;
mod esdf;
mod export;
mod input;
mod mapper;
pub mod params;
mod range_image;
mod tsdf;

pub use config::MapperConfig;
pub use error::MapperError;
pub use esdf::{BLOCK_EDGE, BLOCK_VOXELS};
pub use export::SurfaceError;
pub use input::{DepthImage, PointBatch};
pub use mapper::{BlockUpdate, Mapper, MapperStats};
pub use planner::GridSpec;
pub use tsdf::VoxelState;

/// The key the mapper's `map.sdf` is written with (`planner::map::cache`): a learnt map, not
/// one built from a spec.
pub const CACHE_KEY: u32 = 0x4d41_5050; // "MAPP"
