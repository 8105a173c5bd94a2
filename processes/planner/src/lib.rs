//! CinePilot trajectory planner (Bonatti et al., "Autonomous drone cinematographer", ISER 2018,
//! section 4): signed distance maps, shot geometry, the four cost terms and covariant gradient
//! descent. Pure algorithm: no IPC, no clock, no logging of its own.

pub mod edt;
pub mod error;
pub mod geometry;
pub mod grid;
pub mod map;
pub mod occupancy;
pub mod sdf;

pub use error::{MapError, PlanError, ScenarioError};
pub use geometry::Primitive;
pub use grid::GridSpec;
pub use occupancy::OccupancyGrid;
pub use sdf::SignedDistanceMap;
