//! CinePilot trajectory planner (Bonatti et al., "Autonomous drone cinematographer", ISER 2018,
//! section 4): signed distance maps, shot geometry, the four cost terms and covariant gradient
//! descent. Pure algorithm: no IPC, no clock of its own, no logging. The world it plans in
//! (primitives, map specifications and their files) is the `world` crate's.
//!
//! The 5 Hz planner process and the evaluation use [`Planner`]: build a
//! [`SignedDistanceMap`] once (from a world map spec with [`map::BuildDistanceMap`]: primitives,
//! point clouds or a height map, via [`OccupancyGrid`] and the exact distance transform in
//! [`edt`], optionally cached with [`map::cache`]), then call [`Planner::plan`] with each
//! forecast. Offline runs go through
//! [`scenario::plan_scenario`].

pub mod actor;
pub mod banded;
pub mod config;
pub mod cost;
pub mod edt;
pub mod error;
pub mod feasible;
pub mod grid;
pub mod hold;
pub mod map;
pub mod occupancy;
pub mod optimizer;
pub mod params;
pub mod planner;
pub mod safety;
pub mod scan;
pub mod scenario;
pub mod sdf;
pub mod shot;
pub mod sight;
pub mod trajectory;

pub use actor::ActorSample;
pub use error::{PlanError, ScenarioError};
pub use grid::GridSpec;
pub use occupancy::OccupancyGrid;
pub use optimizer::{OptimizerConfig, StopReason};
pub use planner::{
    CostBreakdown, CostWeights, DroneState, EnabledCosts, PlanRequest, PlanResult, Planner,
    PlannerConfig, Rejected, Rejection,
};
pub use scenario::{plan_scenario, PlanReport, Scenario};
pub use sdf::SignedDistanceMap;
pub use shot::{Framing, Shot, ShotError, ShotParams, ShotScale};
pub use trajectory::{DynamicLimits, LimitCheck, TimedTrajectory};
