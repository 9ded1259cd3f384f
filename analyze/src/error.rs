//! The one error type of the analysis library.

use nullstiff_model::ModelError;

/// What can go wrong in an analysis command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnalyzeError {
    /// The model refused the request (bad robot, singular posture, …).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A robot file could not be read.
    #[error("cannot read robot file `{path}`: {source}")]
    RobotFile {
        /// The path given.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A command-line list of numbers could not be parsed.
    #[error("`{flag}`: cannot parse `{text}` as a comma-separated list of numbers")]
    BadNumbers {
        /// The flag.
        flag: &'static str,
        /// What was given.
        text: String,
    },
    /// Writing output failed.
    #[error("cannot write output: {0}")]
    Output(#[from] std::io::Error),
    /// JSON encoding failed.
    #[error("cannot encode JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Result alias for the analysis library.
pub type Result<T> = std::result::Result<T, AnalyzeError>;
