//! CinePilot actor forecaster: turns the actor's GPS fixes into 10 s of predicted states.
//!
//! - [`Forecaster`]: a linear Kalman filter (constant velocity or constant acceleration) with
//!   outlier gating, gap resets and counters, and the forecast it publishes on every fix.
//! - [`ForecasterConfig`]: everything tunable, deserialised from the system TOML.
//! - [`ground`]: the actor's height from the terrain (the world's height map).
//!
//! The fixes arrive in the local ENU frame; the process converts the GPS's WGS-84 coordinates
//! with the world crate's `geodetic`, the same conversion the simulator's GPS model uses.

pub mod config;
mod forecaster;
pub mod ground;
mod kalman;

pub use config::{
    ConfigError, FilterConfig, ForecastConfig, ForecasterConfig, GpsBiasConfig, MotionModel,
};
pub use forecaster::{
    ActorEstimate, Fix, FixCounters, FixOutcome, ForecastSample, Forecaster, InvalidFix, Source,
    VisionFix,
};
