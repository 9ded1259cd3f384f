//! The one error type of the analysis library.

use nullstiff_model::ModelError;

/// What can go wrong in an analysis command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnalyzeError {
    /// The model refused the request (bad robot, singular posture, …).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A robot could not be loaded (unreadable file, bad description).
    #[error(transparent)]
    Robot(#[from] nullstiff_datasets::DatasetsError),
    /// A command-line list of numbers could not be parsed.
    #[error("`{flag}`: cannot parse `{text}` as a comma-separated list of numbers")]
    BadNumbers {
        /// The flag.
        flag: &'static str,
        /// What was given.
        text: String,
    },
    /// Writing output failed.
    #[error("cannot write output")]
    Output(#[from] std::io::Error),
    /// JSON encoding failed.
    #[error("cannot encode JSON")]
    Json(#[from] serde_json::Error),
}

/// Result alias for the analysis library.
pub type Result<T> = std::result::Result<T, AnalyzeError>;
