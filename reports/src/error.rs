//! The error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong while rendering a report or the paper's figures.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// A file or folder could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The Foxglove layout could not be serialised.
    #[error("cannot write the Foxglove layout {path}")]
    Json {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// The model refused an input (e.g. a posture with the wrong number of joints).
    #[error(transparent)]
    Model(#[from] nullstiff_model::ModelError),
    /// A matrix of the input has the wrong shape.
    #[error("posture {posture}: {what} is {rows}×{cols}, expected {expected}×{expected}")]
    Shape {
        /// Posture index in the input.
        posture: usize,
        /// Which matrix.
        what: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found (of the shortest row).
        cols: usize,
        /// The task dimension m.
        expected: usize,
    },
    /// The embedded font could not be loaded.
    #[error("the embedded font ({bytes} bytes) is not a valid TrueType font")]
    Font {
        /// Size of the font data.
        bytes: usize,
    },
    /// plotters failed to draw a figure.
    #[error("cannot draw figure {figure}: {message}")]
    Draw {
        /// Figure name.
        figure: String,
        /// The backend's message.
        message: String,
    },
    /// A PNG could not be encoded.
    #[error("cannot encode figure {figure} ({width}×{height} px) as PNG: {message}")]
    Png {
        /// Figure name.
        figure: String,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// The encoder's message.
        message: String,
    },
}

/// Result with [`ReportError`].
pub type Result<T, E = ReportError> = std::result::Result<T, E>;
