//! Error types of planning and of scenario files. Map errors are the world's
//! ([`world::MapError`]), wrapped here; a map specification's field error becomes a scenario
//! field error, so every field error of a scenario has one shape.

use std::path::PathBuf;

use world::MapError;

/// Failure to plan: the request itself is unusable (never a numerical accident of the optimiser,
/// which returns its best trajectory instead).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("actor forecast is empty")]
    EmptyForecast,
    #[error("{what} is not finite")]
    NotFinite { what: &'static str },
    #[error("actor forecast times must increase: sample {index} at t = {t} s")]
    UnorderedForecast { index: usize, t: f64 },
    #[error("invalid planner configuration: {0}")]
    Config(String),
    /// A position or speed no flight has (1e30 m from the origin), refused before it can make
    /// every distance along the plan overflow.
    #[error("{what} is out of range ({value:e})")]
    OutOfRange { what: &'static str, value: f64 },
}

/// Failure to load or run a scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("scenario '{}': {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario '{}': field '{field}': {message}", path.display())]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(transparent)]
    Map(MapError),
    #[error("scenario '{}': {source}", path.display())]
    Plan {
        path: PathBuf,
        #[source]
        source: PlanError,
    },
}

impl From<MapError> for ScenarioError {
    fn from(e: MapError) -> Self {
        match e {
            MapError::Field {
                path,
                field,
                message,
            } => ScenarioError::Field {
                path,
                field,
                message,
            },
            other => ScenarioError::Map(other),
        }
    }
}
