//! The one error type of the datasets crate.

/// What can go wrong while generating or publishing a synthetic trial.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetsError {
    /// The model refused (bad robot, no redundancy, equilibrium failure, …).
    #[error(transparent)]
    Model(#[from] nullstiff_model::ModelError),
    /// A message could not be built or written.
    #[error(transparent)]
    Schema(#[from] nullstiff_schemas::SchemaError),
    /// A file could not be read or written.
    #[error("cannot read or write `{path}`")]
    Io {
        /// The path involved.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The trial configuration (TOML or flags) is invalid.
    #[error("bad trial configuration: {0}")]
    Config(String),
    /// Not enough well-conditioned postures on the self-motion manifold.
    #[error(
        "only {found} of the {wanted} postures asked for are well-conditioned (condition ≤ {limit}) on the self-motion manifold; ask for fewer postures, raise the limit or choose another --q0"
    )]
    TooFewPostures {
        /// Postures asked for.
        wanted: usize,
        /// Acceptable postures found.
        found: usize,
        /// Condition limit used.
        limit: f64,
    },
    /// The acceptable part of the self-motion cannot hold the postures asked for apart enough.
    #[error(
        "the {wanted} postures spread evenly over the {acceptable_arc_rad:.3} rad of well-conditioned self-motion are only {separation_rad:.3} rad apart in joint space, less than min_posture_separation_rad = {minimum_rad}; ask for fewer postures, lower the minimum, raise max_condition or choose another q0_rad"
    )]
    PosturesTooClose {
        /// Postures asked for.
        wanted: usize,
        /// Smallest joint-space distance between two of them (rad).
        separation_rad: f64,
        /// The configured minimum (rad).
        minimum_rad: f64,
        /// Joint-space arc length of the acceptable self-motion (rad).
        acceptable_arc_rad: f64,
    },
    /// iceoryx2 failed.
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// DDS (the simulated ROS 2 rig) failed.
    #[error("DDS: {0}")]
    Dds(String),
}

/// Result alias for the datasets crate.
pub type Result<T> = std::result::Result<T, DatasetsError>;

pub(crate) fn io_error(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> DatasetsError + '_ {
    move |source| DatasetsError::Io {
        path: path.display().to_string(),
        source,
    }
}
