//! CinePilot actor forecaster: turns the actor's GPS fixes into 10 s of predicted states.
//!
//! - [`geodetic`]: exact WGS-84 geodetic <-> ECEF <-> local ENU conversion (also used by the
//!   simulator's GPS model, so the conversion exists once).
//! - [`Forecaster`]: a linear Kalman filter (constant velocity or constant acceleration) with
//!   outlier gating, gap resets and counters, and the forecast it publishes on every fix.
//! - [`ForecasterConfig`]: everything tunable, deserialised from the system TOML.

pub mod config;
mod forecaster;
pub mod geodetic;
pub mod ground;
mod kalman;

pub use config::{ConfigError, FilterConfig, ForecastConfig, ForecasterConfig, MotionModel};
pub use forecaster::{
    ActorEstimate, Fix, FixCounters, FixOutcome, ForecastSample, Forecaster, InvalidFix,
};
