//! What can stop an evaluation run, each error naming the configuration or file involved.

use std::path::PathBuf;

use planner::PlanError;
use world::MapError;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("options: {0}")]
    Options(String),
    #[error(
        "world with {spheres} spheres, configuration {index}: only {placed} spheres fit the \
         feasibility rules; widen the region or shrink the spheres"
    )]
    InfeasibleWorld {
        spheres: usize,
        index: usize,
        placed: usize,
    },
    #[error("world with {spheres} spheres, configuration {index}: distance map: {source}")]
    Map {
        spheres: usize,
        index: usize,
        source: MapError,
    },
    #[error("world with {spheres} spheres, configuration {index}, {setting}: plan at t = {t:.1} s: {source}")]
    Plan {
        spheres: usize,
        index: usize,
        setting: &'static str,
        t: f64,
        source: PlanError,
    },
    #[error("world with {spheres} spheres, configuration {index}: the forecaster gave no forecast at t = {t:.1} s")]
    NoForecast {
        spheres: usize,
        index: usize,
        t: f64,
    },
    #[error("writing '{path}': {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing '{path}': {message}")]
    Figure { path: PathBuf, message: String },
}
