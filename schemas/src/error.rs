//! The crate's one error type.

use crate::Role;

/// Result alias used throughout the crate.
pub type Result<T, E = SchemaError> = std::result::Result<T, E>;

/// Everything that can go wrong while building, encoding, decoding or writing a message.
///
/// Decoders return one of these for truncated, corrupt or oversized input; they never panic.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SchemaError {
    /// The input ended before a fixed-size part (e.g. the CDR encapsulation header) was complete.
    #[error("input truncated: needed {needed} bytes, {available} available")]
    Truncated {
        /// Bytes the fixed-size part needs.
        needed: usize,
        /// Bytes that were there.
        available: usize,
    },
    /// The CDR body ended in the middle of a field.
    #[error("CDR body of {schema} ended early ({len} bytes after the encapsulation header)")]
    UnexpectedEnd {
        /// Schema name being decoded.
        schema: &'static str,
        /// Length of the CDR body.
        len: usize,
    },
    /// The input is larger than any message of this crate may be.
    #[error("message of {len} bytes exceeds the limit of {max} bytes")]
    Oversized {
        /// Length of the input.
        len: usize,
        /// The limit ([`crate::ros::MAX_MESSAGE_BYTES`]).
        max: usize,
    },
    /// The encapsulation header names a representation other than plain CDR.
    #[error("unsupported CDR encapsulation {kind:#06x} (expected CDR_BE 0x0000 or CDR_LE 0x0001)")]
    UnsupportedEncapsulation {
        /// The representation identifier found.
        kind: u16,
    },
    /// More bytes follow the message than CDR padding can explain.
    #[error("{count} bytes after the end of {schema} (at most {max} padding bytes allowed)")]
    TrailingBytes {
        /// Schema name being decoded.
        schema: &'static str,
        /// Bytes left over.
        count: usize,
        /// Padding tolerated.
        max: usize,
    },
    /// A joint state has more joints than a live sample holds.
    #[error("{count} joints, at most {max} fit a live joint state")]
    TooManyJoints {
        /// Joints requested.
        count: usize,
        /// [`crate::live::MAX_JOINTS`].
        max: usize,
    },
    /// Parallel arrays disagree in length.
    #[error("field {field} has {len} entries, expected {expected}")]
    LengthMismatch {
        /// Field name.
        field: &'static str,
        /// Entries found.
        len: usize,
        /// Entries expected.
        expected: usize,
    },
    /// A string does not fit its fixed-size field.
    #[error("string of {len} bytes does not fit a fixed string of at most {max} bytes")]
    StringTooLong {
        /// Length of the string in bytes.
        len: usize,
        /// Capacity in bytes (the field size minus the NUL terminator).
        max: usize,
    },
    /// A fixed-size string from shared memory is not UTF-8.
    #[error("fixed string is not UTF-8 (valid up to byte {valid_up_to})")]
    InvalidUtf8 {
        /// Bytes that were valid.
        valid_up_to: usize,
    },
    /// A `position_side` byte is neither link (0) nor motor (1).
    #[error("invalid position side {value} (0 = link, 1 = motor)")]
    InvalidPositionSide {
        /// The byte found.
        value: u8,
    },
    /// A flag byte is neither 0 nor 1.
    #[error("flag {field} = {value}, expected 0 or 1")]
    InvalidFlag {
        /// Field name.
        field: &'static str,
        /// The byte found.
        value: u8,
    },
    /// A nanosecond stamp does not fit `builtin_interfaces/Time` (seconds are `int32`).
    #[error("stamp {stamp_ns} ns does not fit builtin_interfaces/Time")]
    StampOutOfRange {
        /// The stamp.
        stamp_ns: u64,
    },
    /// A `builtin_interfaces/Time` is negative or has `nanosec` >= 1e9.
    #[error("time {sec} s + {nanosec} ns is not a valid non-negative stamp")]
    InvalidTime {
        /// Seconds.
        sec: i32,
        /// Nanoseconds.
        nanosec: u32,
    },
    /// A role name that is not one of `joint_state`, `wrench`, ...
    #[error(
        "unknown role {0:?} (expected joint_state, wrench, tcp_pose, tcp_displacement, events or recorder_stats)"
    )]
    UnknownRole(String),
    /// A schema name no decoder of this crate handles.
    #[error("no decoder for schema {0:?}")]
    UnknownSchema(String),
    /// The role has no iceoryx2 service (recorder statistics only exist in files).
    #[error("role {role} has no live service")]
    NoLiveService {
        /// The role.
        role: Role,
    },
    /// A rig name that cannot be part of a service name.
    #[error("invalid rig name {rig:?}: use 1 to {max} characters from [A-Za-z0-9_-]")]
    InvalidRig {
        /// The rig name.
        rig: String,
        /// Maximum length.
        max: usize,
    },
    /// iceoryx2 refused an operation.
    #[error("iceoryx2 {operation} failed: {message}")]
    Ipc {
        /// What was attempted (e.g. "open service nullstiff/lab/wrench").
        operation: String,
        /// iceoryx2's error, formatted.
        message: String,
    },
    /// A metadata record lacks a required key.
    #[error("metadata record {record} lacks key {key}")]
    MissingMetadataKey {
        /// Record name.
        record: &'static str,
        /// Key name.
        key: &'static str,
    },
    /// A metadata value is not what the key documents.
    #[error("metadata record {record}, key {key}: {source}")]
    MetadataValue {
        /// Record name.
        record: &'static str,
        /// Key name.
        key: &'static str,
        /// The JSON error.
        source: serde_json::Error,
    },
    /// The writer has no channel for this role (it was left out of the options).
    #[error("role {role} has no channel in this file")]
    RoleNotRegistered {
        /// The role.
        role: Role,
    },
    /// A write after [`crate::file::TrialWriter::finish`] (or the pipelined writer's).
    #[error("the trial writer is already finished")]
    WriterFinished,
    /// A thread that compresses chunks of [`crate::file::pipelined::PipelinedWriter`] has stopped.
    #[error("a chunk compression thread stopped")]
    ChunkWorkerStopped,
    /// A ROS 2 topic or type name that no `rmw` would accept.
    #[error("ROS 2 name {name:?}: {why}")]
    BadRosName {
        /// The name.
        name: String,
        /// What is wrong with it.
        why: String,
    },
    /// A ROS 2 environment variable with a value ROS 2 would not accept.
    #[error("{variable}={value:?}: expected {expected}")]
    BadRosEnvironment {
        /// The variable.
        variable: String,
        /// Its value.
        value: String,
        /// What it may be.
        expected: String,
    },
    /// A static DDS peer on another host: RustDDS announces itself by unicast only to this host.
    #[error(
        "static peer {peer}: only peers on this host are supported (RustDDS sends discovery by unicast \
         only to 127.0.0.1); reach another host by multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), \
         or run the bridge on the robot's host"
    )]
    UnsupportedPeer {
        /// The peer.
        peer: std::net::IpAddr,
    },
    /// The DDS library refused an operation.
    #[error("DDS: {operation} failed: {message}")]
    Dds {
        /// What was attempted.
        operation: String,
        /// The library's error.
        message: String,
    },
    /// CDR (de)serialisation failed.
    #[error("CDR: {0}")]
    Cdr(#[from] cdr_encoding::Error),
    /// The MCAP library failed.
    #[error("MCAP: {0}")]
    Mcap(#[from] ::mcap::McapError),
    /// An MCAP record is malformed or claims more bytes than there are.
    #[error("MCAP: {0}")]
    Record(#[from] crate::records::RecordError),
}
