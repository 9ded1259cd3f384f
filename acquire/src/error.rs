//! The crate's one error type.

use std::path::PathBuf;

use nullstiff_schemas::SchemaError;

/// Result alias used throughout the crate.
pub type Result<T, E = AcquireError> = std::result::Result<T, E>;

/// Everything that can stop a recording, a mark or a recovery.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AcquireError {
    /// A file could not be created, opened, read, written or synced.
    #[error("{operation} {path}: {source}")]
    Io {
        /// What was attempted (`create`, `write`, `read`, ...).
        operation: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The live view could not be served: the address is in use or not this host's, or the server
    /// did not start.
    #[error("--foxglove {addr}: {message}")]
    Foxglove {
        /// The address asked for.
        addr: std::net::SocketAddr,
        /// Why.
        message: String,
    },
    /// Writing the recording failed (disk full, device gone, ...). The file is readable up to the last
    /// flush; `acquire recover` indexes it.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: SchemaError,
    },
    /// A message, metadata record or the MCAP layer failed.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// The MCAP library failed outside the trial writer (recovery).
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// iceoryx2 refused an operation.
    #[error("iceoryx2 {operation} failed: {message}")]
    Ipc {
        /// What was attempted.
        operation: String,
        /// iceoryx2's error, formatted.
        message: String,
    },
    /// A command-line value is not valid (a usage error: exit status 2).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A config file is not valid (bad input: exit status 1, like any other bad file).
    #[error("{path}: {message}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the key where there is one.
        message: String,
    },
    /// The robot description could not be loaded.
    #[error(transparent)]
    Robot(#[from] nullstiff_model::ModelError),
    /// `acquire mark` found no recorder on the events service.
    #[error("no subscriber on {service} after {waited_s:.1} s: is `acquire record` running with this --rig?")]
    NoRecorder {
        /// The events service.
        service: String,
        /// How long it waited.
        waited_s: f64,
    },
    /// `acquire tare` found no Net F/T gateway serving the rig's control service.
    #[error(
        "no netft gateway on {service} after {waited_s:.1} s: start `acquire netft` first (with this --rig)"
    )]
    NoGateway {
        /// The control service.
        service: String,
        /// How long it waited.
        waited_s: f64,
    },
    /// A gateway received the tare request but sent no answer at all.
    #[error("the gateway on {service} did not answer within {waited_s:.1} s")]
    GatewaySilent {
        /// The control service.
        service: String,
        /// How long it waited.
        waited_s: f64,
    },
    /// A gateway answered but took no tare.
    #[error("tare on {service}: {message}")]
    TareFailed {
        /// The control service.
        service: String,
        /// Why.
        message: String,
    },
    /// The file to recover has no MCAP magic at its start.
    #[error("{path} is not an MCAP file (no magic in its first {len} bytes)")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Bytes it has.
        len: usize,
    },
    /// Recovery found no message to keep.
    #[error("nothing to recover from {path}: {damaged} damaged chunks, {skipped_bytes} bytes skipped")]
    NothingRecovered {
        /// The file.
        path: PathBuf,
        /// Damaged chunks met.
        damaged: usize,
        /// Bytes that could not be parsed.
        skipped_bytes: u64,
    },
    /// The force/torque sensor could not be reached, configured or read.
    #[error("Net F/T sensor {host}: {message}")]
    Sensor {
        /// The sensor's address.
        host: String,
        /// What failed.
        message: String,
    },
    /// The output exists already: nothing recorded is overwritten unless `--force` says so.
    #[error("{path} exists already; choose another name, or give --force to replace it")]
    OutputExists {
        /// The existing file.
        path: PathBuf,
    },
    /// `acquire recover` was asked to write over the file it salvages.
    #[error("{path} would be both read and replaced; recover into another file")]
    RecoverInPlace {
        /// The file.
        path: PathBuf,
    },
    /// A ROS 2 joint state whose names do not map onto the robot description's joints.
    #[error(
        "joint names do not match the robot: received [{received}], robot [{robot}]; unknown: [{unknown}], \
         missing: [{missing}]. Map them with --joint-map DRIVER_NAME=ROBOT_NAME (or DRIVER_NAME=- to drop one)"
    )]
    JointNames {
        /// The names the message has.
        received: String,
        /// The robot's joints.
        robot: String,
        /// Received names that map to no joint.
        unknown: String,
        /// Robot joints no name maps to.
        missing: String,
    },
    /// The ROS 2 bridge could not set up or use DDS.
    #[error("ROS 2 {operation}: {message}")]
    Dds {
        /// What was attempted.
        operation: String,
        /// The library's error.
        message: String,
    },
    /// `acquire run` stopped: the robot, its controller or the operator ended the trial.
    #[error("run stopped: {0}")]
    Run(String),
    /// A worker thread stopped by panicking (a bug, never outside data).
    #[error("the {thread} thread panicked")]
    ThreadPanicked {
        /// Which thread.
        thread: &'static str,
    },
}

impl AcquireError {
    /// Whether a flag's value was at fault rather than the data, a file or the run: `acquire` then
    /// exits with status 2, as clap does for the errors it finds.
    pub fn is_usage(&self) -> bool {
        matches!(self, Self::Config(_))
    }
}

/// Maps an I/O error on `path` during `operation`.
pub(crate) fn io_error(
    operation: &'static str,
    path: impl Into<PathBuf>,
) -> impl FnOnce(std::io::Error) -> AcquireError {
    let path = path.into();
    move |source| AcquireError::Io {
        operation,
        path,
        source,
    }
}

/// Maps an iceoryx2 error.
pub(crate) fn ipc_error(operation: impl Into<String>, error: impl std::fmt::Debug) -> AcquireError {
    AcquireError::Ipc {
        operation: operation.into(),
        message: format!("{error:?}"),
    }
}
