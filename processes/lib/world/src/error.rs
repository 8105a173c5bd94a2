//! Why a map could not be read. Every error names the file and where in it (line for text, byte
//! offset for binary, the field for a specification) so the message says what to fix.

use std::path::PathBuf;

/// Failure to read a map file or a map specification.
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
    /// The file reads, but what it holds cannot make a map (too few points, too wide a span).
    #[error("map file '{}': {message}", path.display())]
    Content { path: PathBuf, message: String },
    #[error("map file '{}': unsupported file type (expected .ply, .pcd, .xyz, .txt, .csv or .pgm)", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("invalid map grid: {0}")]
    Grid(String),
    /// A field of a map specification (`map.primitives[2].radius`) in the scenario or config
    /// file `path`.
    #[error("scenario '{}': field '{field}': {message}", path.display())]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
}
