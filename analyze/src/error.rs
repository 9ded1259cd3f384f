//! The one error type of the analysis library.

use nullstiff_model::ModelError;
use nullstiff_schemas::Role;

use crate::topic::TopicInfo;

fn list_topics(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "no topics at all".into();
    }
    topics
        .iter()
        .map(|t| format!("{} ({}, {} messages)", t.topic, t.schema, t.messages))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What can go wrong in an analysis command.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnalyzeError {
    /// The model refused the request (bad robot, singular posture, …).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A message or metadata record could not be handled.
    #[error(transparent)]
    Schema(#[from] nullstiff_schemas::SchemaError),
    /// A table operation failed.
    #[error("table operation failed: {0}")]
    Polars(#[from] polars::error::PolarsError),
    /// A command-line list of numbers could not be parsed.
    #[error("`{flag}`: cannot parse `{text}` as a comma-separated list of numbers")]
    BadNumbers {
        /// The flag.
        flag: &'static str,
        /// What was given.
        text: String,
    },
    /// A `--topic` entry is not `ROLE=NAME` with a known role.
    #[error(
        "bad --topic `{0}`: expected ROLE=NAME with ROLE one of joint_state, wrench, tcp_pose, tcp_displacement, events"
    )]
    BadTopicMap(String),
    /// The file cannot be read.
    #[error("cannot read `{path}`")]
    Read {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a readable MCAP file.
    #[error("`{path}` is not a readable MCAP file: {reason}")]
    Corrupt {
        /// The path.
        path: String,
        /// What the reader said.
        reason: String,
    },
    /// A role the analysis needs has no topic.
    #[error("no {role} data in `{path}`: the file has {}; map a topic with --topic {}=NAME", list_topics(.available), .role.name())]
    MissingRole {
        /// The missing role.
        role: Role,
        /// The file.
        path: String,
        /// What the file does contain.
        available: Vec<TopicInfo>,
    },
    /// Two topics carry the same type and no `--topic` says which to use.
    #[error("`{path}` has several {role} topics ({}); choose one with --topic {}=NAME", .topics.join(", "), .role.name())]
    AmbiguousRole {
        /// The role.
        role: Role,
        /// The candidate topics.
        topics: Vec<String>,
        /// The file.
        path: String,
    },
    /// NaN or infinite values in a stream.
    #[error(
        "`{path}`: {count} {role} messages contain NaN or infinite values (first at stamp {first_stamp_ns} ns); the stream cannot be fitted"
    )]
    NonFinite {
        /// The role.
        role: Role,
        /// The file.
        path: String,
        /// Messages affected.
        count: usize,
        /// Stamp of the first one.
        first_stamp_ns: u64,
    },
    /// The robot model and the file disagree on the number of joints.
    #[error("the robot `{robot}` has {robot_joints} joints but the file's joint states have {file_joints} ({}); pass the matching robot with --robot", .names.join(", "))]
    JointCountMismatch {
        /// Robot name.
        robot: String,
        /// Joints of the model.
        robot_joints: usize,
        /// Joints in the file.
        file_joints: usize,
        /// Joint names in the file.
        names: Vec<String>,
    },
    /// Segmentation failed.
    #[error("segmentation failed: {0}")]
    Segmentation(String),
    /// A rotational task axis cannot be fitted from forces and positions.
    #[error(
        "task axis `{0}` is rotational; fits need a position task (x, y, z): pass --task or a robot file with a position task"
    )]
    UnsupportedTask(String),
    /// The loads of a posture do not span the task space.
    #[error("posture {posture}: the loads do not span the task space (condition {condition:.3e}); missing load directions: {}. Add loads along them", .missing.join(", "))]
    LoadsDoNotSpan {
        /// Posture index.
        posture: usize,
        /// The missing directions.
        missing: Vec<String>,
        /// Condition number of the load set.
        condition: f64,
    },
    /// The fitted compliance is not positive definite.
    #[error(
        "posture {posture}: the fitted compliance is not positive definite; the displacements do not follow the loads"
    )]
    NotPositiveDefinite {
        /// Posture index.
        posture: usize,
    },
    /// The recording given to verify the optimum cannot verify it.
    #[error("{file}: cannot verify the optimum: {why}")]
    Verify {
        /// The recording.
        file: String,
        /// Why.
        why: String,
    },
    /// The joint compliances cannot be identified from these postures.
    #[error(
        "joint stiffness is not identifiable from these postures: rank {rank} for {joints} joints (condition {condition:.3e}); add postures that move the poorly observed joints"
    )]
    Unidentifiable {
        /// Rank of the design.
        rank: usize,
        /// Joints.
        joints: usize,
        /// Condition number.
        condition: f64,
    },
    /// Nothing says which robot made the recording.
    #[error(
        "`{path}` names no robot (no robot_description attachment, no robot_preset); pass --robot PRESET|FILE"
    )]
    NoRobot {
        /// The file.
        path: String,
    },
    /// The robot description attached to a recording cannot be used.
    #[error("`{path}`: its attached robot description is not usable ({source}); pass --robot PRESET|FILE")]
    AttachedRobot {
        /// The file.
        path: String,
        /// Why.
        source: ModelError,
    },
    /// Files of different robots in one comparison.
    #[error(
        "`{file}` was recorded with robot `{other}`, the first file with `{first}`; compare one robot at a time"
    )]
    MixedRobots {
        /// First robot.
        first: String,
        /// Other robot.
        other: String,
        /// The file.
        file: String,
    },
    /// No input files.
    #[error("no input files (check the paths and globs)")]
    NoFiles,
    /// The output exists already; it is replaced only with `--force`.
    #[error("{path} exists already; choose another --out, or give --force to replace it")]
    OutputExists {
        /// The existing file.
        path: String,
    },
    /// The robot has no nominal joint stiffness.
    #[error("the robot has no nominal joint stiffness; pass --joint-stiffness or --identify")]
    NoJointStiffness,
    /// Kxd has the wrong size.
    #[error("--kxd has {found} rows but the task has {expected} coordinates")]
    BadKxd {
        /// Task dimension.
        expected: usize,
        /// Rows given.
        found: usize,
    },
    /// The identification's least-squares solver failed.
    #[error("joint stiffness identification failed: {0}")]
    Identification(String),
    /// Kxd has a non-finite entry.
    #[error("--kxd has a non-finite entry at row {row}, column {col}")]
    KxdNotFinite {
        /// Row (0-based).
        row: usize,
        /// Column (0-based).
        col: usize,
    },
    /// Kxd is not symmetric.
    #[error(
        "--kxd is not symmetric: entry ({row}, {col}) is {upper} but ({col}, {row}) is {lower} (relative tolerance {tolerance:.0e}); a stiffness matrix is symmetric"
    )]
    KxdNotSymmetric {
        /// Row of the upper entry (0-based).
        row: usize,
        /// Its column.
        col: usize,
        /// Kxd(row, col).
        upper: f64,
        /// Kxd(col, row).
        lower: f64,
        /// Relative tolerance of the check.
        tolerance: f64,
    },
    /// Kxd is not positive definite.
    #[error(
        "--kxd is not positive definite: its smallest eigenvalue is {min_eigenvalue:.6e} N/m; a desired stiffness must resist every displacement"
    )]
    KxdNotPositiveDefinite {
        /// The smallest eigenvalue (N/m).
        min_eigenvalue: f64,
    },
    /// Writing output failed.
    #[error("cannot write output")]
    Output(#[from] std::io::Error),
    /// JSON encoding failed.
    #[error("cannot encode JSON")]
    Json(#[from] serde_json::Error),
    /// Rendering the report failed.
    #[error(transparent)]
    Report(#[from] nullstiff_reports::ReportError),
    /// A bad configuration file.
    #[error("bad analysis configuration: {0}")]
    Config(String),
    /// `analyze plan --like FILE`: the recording could not be fitted for its noise and timing.
    #[error("--like `{path}`: cannot estimate the noise and timing from it")]
    Like {
        /// The recording.
        path: String,
        /// Why its fit failed.
        #[source]
        source: Box<AnalyzeError>,
    },
    /// The live view's connection to the rig failed.
    #[error("live view: {0}")]
    Live(String),
    /// The live view needs a robot model and none was given.
    #[error(
        "analyze live needs the robot: give --robot (a preset: mrr-r1, sia10f-planar, sia10f; or a robot \
         file), or `robot` in --config; the live streams do not carry it"
    )]
    LiveNeedsRobot,
}

/// Result alias for the analysis library.
pub type Result<T> = std::result::Result<T, AnalyzeError>;
