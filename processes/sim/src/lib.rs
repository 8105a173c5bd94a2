//! CinePilot simulator models, free of networking: a PX4-like multirotor and its flight modes,
//! a gimbal, a scripted actor and a consumer-GPS noise model, stepped together by
//! [`world::SimState`]; and a LiDAR on the drone cast against the static world ([`lidar`]).

pub mod actor;
pub mod gimbal;
pub mod gps;
pub mod lidar;
pub mod mavlink_server;
pub mod modes;
pub mod params;
pub mod vehicle;
pub mod world;

pub use self::world::{SimConfig, SimError, SimState, StepEvents};
