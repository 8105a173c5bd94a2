//! Why the mapper refused an input, a configuration or a file: the field is named as the caller
//! spells it, so the message says what to fix.

/// Why the mapper refused an input, a configuration or a file.
#[derive(Debug, thiserror::Error)]
pub enum MapperError {
    /// A field of an input or of the configuration that cannot be used, named as the caller
    /// spells it (`depth.fx`, `pose.translation`, `config.max_range_m`).
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// The map could not be built or written (the planner's and world's errors).
    #[error(transparent)]
    Map(#[from] world::MapError),
}

/// Shorthand for a refused field.
pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> MapperError {
    MapperError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}
