//! Error types. Every map error names the file and where in it (line for text, byte offset
//! for binary) so the message says what to fix.

use std::path::PathBuf;

/// Failure to read or build a distance map.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("map file '{}': {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("map file '{}': line {line}: {message}", path.display())]
    Text {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("map file '{}': byte {offset}: {message}", path.display())]
    Binary {
        path: PathBuf,
        offset: u64,
        message: String,
    },
    #[error("map file '{}': unsupported file type (expected .ply, .pcd, .xyz, .txt, .csv or .pgm)", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("invalid map grid: {0}")]
    Grid(String),
}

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
    Map(#[from] MapError),
    #[error("scenario '{}': {source}", path.display())]
    Plan {
        path: PathBuf,
        #[source]
        source: PlanError,
    },
}
