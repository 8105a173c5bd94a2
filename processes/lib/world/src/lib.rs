//! CinePilot's world model: what several processes share about the world, so that none of them
//! imports another process's crate for it. Plain data and exact geometry: no IPC, no clock, no
//! logging, and no CinePilot crate below it.
//!
//! - [`geometry`]: obstacle primitives (spheres, boxes, cylinders) in exact geometry.
//! - [`spec`]: the map specification of scenario and config files ([`MapSpec`]), and
//!   [`map`]: its file loaders (PLY, PCD, XYZ point clouds; text and PGM height maps).
//! - [`world_map`]: the exact world of a spec ([`WorldMap`]: primitives, terrain, point clouds)
//!   and its occlusion and clearance queries, for the simulator, the camera's view and scoring.
//! - [`geodetic`]: WGS-84 geodetic <-> ECEF <-> the local ENU frame about the origin.
//! - [`angle`]: angle wrapping.
//!
//! The planner builds its signed distance map from a [`MapSpec`]; that map, its distance
//! transform and its cache are planning and stay in the planner.

pub mod angle;
pub mod cloud;
pub mod error;
pub mod geodetic;
pub mod geometry;
pub mod map;
pub mod spec;
pub mod world_map;

pub use error::MapError;
pub use geometry::Primitive;
pub use spec::{CloudKind, HeightMapSpec, MapSpec, PointCloudSpec};
pub use world_map::WorldMap;
