//! One definition of every nullstiff message: iceoryx2 payloads, ROS 2 schemas with CDR, topic and
//! service names, MCAP metadata keys.
//!
//! # Main types
//!
//! * [`Role`]: what a stream is (`joint_state`, `wrench`, `tcp_pose`, `tcp_displacement`, `events`,
//!   `recorder_stats`), with its default MCAP topic, ROS 2 type and iceoryx2 service name
//!   `nullstiff/<rig>/<role>`.
//! * [`live`]: the `#[repr(C)]` iceoryx2 payloads ([`live::JointStateSample`], [`live::WrenchSample`],
//!   [`live::TcpPoseSample`], [`live::TcpDisplacementSample`], [`live::TrialEventSample`]); every one
//!   carries `stamp_ns` and a per-publisher `sequence`.
//! * [`layout`]: every live payload's layout as data (field, type, unit, offset, layout version),
//!   exported as `include/nullstiff/layout.json` and the C header `include/nullstiff/payloads.h` for
//!   rig programs in Python, C and C++.
//! * [`service`]: opening a role's service with [`service::ServiceSettings`] under which a subscriber
//!   never loses samples silently (the settings and their trade-off are documented there).
//! * [`ros`]: the ROS 2 messages (`sensor_msgs/msg/JointState`, `geometry_msgs/msg/WrenchStamped`,
//!   `PoseStamped`, `Vector3Stamped`, `nullstiff_msgs/msg/TrialEvent`, `RecorderStats`),
//!   [`ros::encode`], [`ros::decode`], [`ros::decode_any`] by schema name, and live ⇄ ROS conversions.
//! * [`schema`]: [`schema::schema_text`], the rosbag2-style concatenated `ros2msg` definitions, and the
//!   encoding strings (`ros2msg`, `cdr`, profile `ros2`).
//! * [`file`](mod@file): [`file::TrialWriter`], an MCAP writer with a channel per role, over
//!   [`file::pipelined::PipelinedWriter`], which writes `mcap::Writer`'s bytes (zstd on its writing
//!   thread) but compresses each chunk on a worker thread while the next fills; [`file::decode_message`] and [`file::read_extras`]
//!   (metadata records and attachments) for readers.
//! * [`metadata`]: MCAP metadata record names and keys ([`metadata::TRIAL_RECORD`] `nullstiff.trial`,
//!   [`metadata::GROUND_TRUTH_RECORD`] `nullstiff.ground_truth`, [`metadata::RECORDER_SUMMARY_RECORD`]
//!   `nullstiff.recorder_summary`), the robot-description attachment, and typed views
//!   ([`metadata::TrialMetadata`], [`metadata::GroundTruth`]).
//! * [`results`]: the analysis results that `analyze` builds and `reports` draws
//!   ([`results::PostureFit`], [`results::Comparison`], [`results::Optimum`], ...), matrices as
//!   `nalgebra` values written row-major by [`results::row_major`].
//! * [`control`]: the request-response payloads that control a running rig gateway (the Net F/T
//!   tare on [`netft_control_service_name`] `nullstiff/<rig>/netft/control`).
//! * [`trajectory`]: `control_msgs/action/FollowJointTrajectory` and its `trajectory_msgs`, the
//!   goals `acquire run` sends a robot's controller.
//! * [`viewer`]: `/robot_description`, `/tf_static` and `/tf` as robot_state_publisher publishes
//!   them, from the joint states through the model, with the model's and the measured TCP as frames.
//! * [`SchemaError`]: the one error type; decoders return it, never panic, on bad input.
//!
//! # Sequence numbers and stamps
//!
//! The same two rules hold for every publisher, in any language:
//!
//! * `stamp_ns` is when the measurement was taken, in ns since the Unix epoch, on the rig's clock. It
//!   becomes the MCAP `publish_time`.
//! * `sequence` is numbered by the publisher, per service, +1 per sample. A jump is a lost sample, which
//!   the recorder counts as a sequence gap; a sample that could not be delivered keeps its number, so
//!   the loss stays visible.
//!
//! # File conventions
//!
//! * Header: profile `ros2`, library [`file::LIBRARY`].
//! * One schema (`ros2msg`, named e.g. `sensor_msgs/msg/JointState`) and one channel (`cdr`) per role,
//!   on [`Role::default_topic`] unless overridden; channel metadata `nullstiff.role` = role name.
//! * Message `publish_time` = source stamp, `log_time` = receive time, `sequence` = publisher sequence.
//! * Joint states say their position side in `header.frame_id`: `link_side` or `motor_side`.
//! * Metadata records and the `robot_description/<file>` attachment: see [`metadata`].
//!
//! # Example
//!
//! ```
//! use std::io::Cursor;
//! use nullstiff_schemas::file::TrialWriterOptions;
//! use nullstiff_schemas::live::WrenchSample;
//! use nullstiff_schemas::metadata::TrialMetadata;
//! use nullstiff_schemas::ros::{decode_any, AnyMessage};
//! use nullstiff_schemas::Role;
//!
//! # fn main() -> Result<(), nullstiff_schemas::SchemaError> {
//! let mut writer = TrialWriterOptions::new().create(Cursor::new(Vec::new()))?;
//! writer.write_metadata(&TrialMetadata { rig: "lab1".into(), ..Default::default() })?;
//! let sample = WrenchSample::new(1_000_000_000, 0, "ft_sensor", [0.0, 0.0, 5.0], [0.0; 3])?;
//! writer.write_sample(&sample, 1_000_200_000)?;
//! writer.finish()?;
//! let bytes = writer.into_inner()?.into_inner();
//!
//! for message in mcap::MessageStream::new(&bytes)? {
//!     let message = message?;
//!     let schema = message.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or_default();
//!     if let AnyMessage::Wrench(w) = decode_any(schema, &message.data)? {
//!         assert_eq!(w.wrench.force.z, 5.0);
//!         assert_eq!(message.channel.topic, Role::Wrench.default_topic());
//!     }
//! }
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod control;
#[cfg(feature = "dds")]
pub mod dds;
mod error;
pub mod fast;
pub mod file;
pub mod layout;
pub mod live;
pub mod metadata;
pub mod plan;
pub mod records;
pub mod results;
mod role;
pub mod ros;
pub mod schema;
pub mod service;
pub mod trajectory;
pub mod viewer;

pub use error::{Result, SchemaError};
pub use role::{MAX_RIG_NAME_LEN, Role, SERVICE_PREFIX, netft_control_service_name, parse_role_topic};
pub use schema::{schema_name, schema_text};
