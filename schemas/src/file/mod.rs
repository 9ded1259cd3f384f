//! MCAP trial files: a writer that registers the roles' channels and schemas, and small read helpers.
//!
//! Files have profile `ros2`, schemas `ros2msg` with the full rosbag2-style text, messages `cdr`.
//! Per message, `publish_time` is the source stamp, `log_time` the time the recorder received the
//! sample, and `sequence` the publisher's sequence number (its low 32 bits). Channels carry the
//! metadata key [`ROLE_CHANNEL_KEY`] with the role name, as a hint; readers still pick decoders by
//! schema name.
//!
//! [`TrialWriter`] writes through [`pipelined::PipelinedWriter`], which writes what `mcap::Writer`
//! writes but compresses each chunk on a worker thread while the next one fills.

pub mod pipelined;

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::sync::Arc;

use mcap::records::MessageHeader;
pub use mcap::{Compression, Summary};

use crate::live::LivePayload;
use crate::metadata::{
    GROUND_TRUTH_RECORD, GroundTruth, RECORDER_SUMMARY_RECORD, ROBOT_DESCRIPTION_PREFIX, RecorderSummary,
    TRIAL_RECORD, TrialMetadata,
};
use crate::ros::{RosMessage, ToRos, encode};
use crate::schema::{MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING, schema_text};
use crate::{Result, Role, SchemaError};
use pipelined::{PipelinedOptions, PipelinedWriter};

/// Channel-metadata key holding the role name.
pub const ROLE_CHANNEL_KEY: &str = "nullstiff.role";

/// The library string written into the MCAP header.
pub const LIBRARY: &str = concat!("nullstiff-schemas/", env!("CARGO_PKG_VERSION"), " (mcap-rust)");

/// A channel of a trial file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// The role.
    pub role: Role,
    /// The MCAP topic.
    pub topic: String,
    /// The MCAP channel id, for [`TrialWriter::write_to_channel`].
    pub channel_id: u16,
    /// The MCAP schema id.
    pub schema_id: u16,
}

/// Options of a [`TrialWriter`], built like `mcap::WriteOptions`.
#[derive(Debug, Clone)]
pub struct TrialWriterOptions {
    writer: PipelinedOptions,
    roles: Vec<Role>,
    topics: BTreeMap<Role, String>,
}

impl Default for TrialWriterOptions {
    fn default() -> Self {
        Self {
            writer: PipelinedOptions::new().profile(PROFILE).library(LIBRARY),
            roles: Role::ALL.to_vec(),
            topics: BTreeMap::new(),
        }
    }
}

impl TrialWriterOptions {
    /// Defaults: zstd chunks of 1 MiB compressed on one thread beside the writing one, a channel for
    /// every role on its default topic.
    pub fn new() -> Self {
        Self::default()
    }

    /// Chunk compression (`None`: uncompressed).
    pub fn compression(mut self, compression: Option<Compression>) -> Self {
        self.writer = self.writer.compression(compression);
        self
    }

    /// Compression level (0: the library default).
    pub fn compression_level(mut self, level: u32) -> Self {
        self.writer = self.writer.compression_level(level);
        self
    }

    /// Threads that compress chunks while the next one fills (0: compress on the writing thread;
    /// default 1).
    pub fn compression_threads(mut self, threads: u32) -> Self {
        self.writer = self.writer.workers(threads);
        self
    }

    /// Target uncompressed chunk size in bytes (`None`: one chunk until [`TrialWriter::flush`]).
    pub fn chunk_size(mut self, chunk_size: Option<u64>) -> Self {
        self.writer = self.writer.chunk_size(chunk_size);
        self
    }

    /// The roles to register channels for (default: all).
    pub fn roles(mut self, roles: &[Role]) -> Self {
        self.roles = roles.to_vec();
        self.roles.sort();
        self.roles.dedup();
        self
    }

    /// A topic other than [`Role::default_topic`] for a role.
    pub fn topic(mut self, role: Role, topic: impl Into<String>) -> Self {
        self.topics.insert(role, topic.into());
        self
    }

    /// Starts the file: header, then one schema and one channel per role.
    pub fn create<W: Write + Seek>(self, w: W) -> Result<TrialWriter<W>> {
        let mut writer = self.writer.create(w)?;
        let mut channels = Vec::with_capacity(self.roles.len());
        for role in self.roles {
            let topic = self
                .topics
                .get(&role)
                .cloned()
                .unwrap_or_else(|| role.default_topic().to_owned());
            let schema_id =
                writer.add_schema(role.ros_type(), SCHEMA_ENCODING, schema_text(role).as_bytes())?;
            let metadata = BTreeMap::from([(ROLE_CHANNEL_KEY.to_owned(), role.name().to_owned())]);
            let channel_id = writer.add_channel(schema_id, &topic, MESSAGE_ENCODING, &metadata)?;
            channels.push(ChannelInfo {
                role,
                topic,
                channel_id,
                schema_id,
            });
        }
        Ok(TrialWriter {
            inner: writer,
            channels,
            finished: false,
        })
    }
}

/// Writes one trial into an MCAP file. Call [`TrialWriter::finish`]; dropping finishes as a safety net
/// but swallows errors.
pub struct TrialWriter<W: Write + Seek> {
    inner: PipelinedWriter<W>,
    channels: Vec<ChannelInfo>,
    finished: bool,
}

impl<W: Write + Seek> std::fmt::Debug for TrialWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrialWriter")
            .field("channels", &self.channels)
            .field("finished", &self.finished)
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> TrialWriter<W> {
    /// The registered channels, one per role.
    pub fn channels(&self) -> &[ChannelInfo] {
        &self.channels
    }

    /// The channel of a role, if registered.
    pub fn channel(&self, role: Role) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.role == role)
    }

    fn live(&mut self) -> Result<&mut PipelinedWriter<W>> {
        if self.finished {
            Err(SchemaError::WriterFinished)
        } else {
            Ok(&mut self.inner)
        }
    }

    /// Writes already-encoded CDR to a channel id from [`TrialWriter::channels`]: the recorder's fast
    /// path, no lookup by role.
    pub fn write_to_channel(
        &mut self,
        channel_id: u16,
        publish_time_ns: u64,
        log_time_ns: u64,
        sequence: u32,
        cdr: &[u8],
    ) -> Result<()> {
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.live()?.write_to_known_channel(&header, cdr)
    }

    /// Writes already-encoded CDR (with encapsulation header) on a role's channel.
    pub fn write(
        &mut self,
        role: Role,
        publish_time_ns: u64,
        log_time_ns: u64,
        sequence: u32,
        cdr: &[u8],
    ) -> Result<()> {
        let channel_id = self
            .channel(role)
            .ok_or(SchemaError::RoleNotRegistered { role })?
            .channel_id;
        self.write_to_channel(channel_id, publish_time_ns, log_time_ns, sequence, cdr)
    }

    /// Encodes and writes a ROS message on its role's channel.
    pub fn write_message<T: RosMessage>(
        &mut self,
        publish_time_ns: u64,
        log_time_ns: u64,
        sequence: u32,
        msg: &T,
    ) -> Result<()> {
        let channel_id = self
            .channel(T::ROLE)
            .ok_or(SchemaError::RoleNotRegistered { role: T::ROLE })?
            .channel_id;
        self.write_encoded(channel_id, publish_time_ns, log_time_ns, sequence, msg)
    }

    /// Converts, encodes and writes a live sample: `publish_time` is its stamp, `sequence` the low 32
    /// bits of its sequence number, `log_time_ns` the time it was received.
    pub fn write_sample<T>(&mut self, sample: &T, log_time_ns: u64) -> Result<()>
    where
        T: LivePayload + ToRos,
    {
        let msg = sample.to_ros()?;
        // MCAP sequence numbers are 32 bits; gaps are counted on the full 64-bit value live.
        let sequence = sample.sequence() as u32;
        self.write_message(sample.stamp_ns(), log_time_ns, sequence, &msg)
    }

    /// Writes a metadata record with any name.
    pub fn write_metadata_record(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        let record = mcap::records::Metadata {
            name: name.to_owned(),
            metadata,
        };
        self.live()?.write_metadata(&record)
    }

    /// Writes the `nullstiff.trial` record.
    pub fn write_metadata(&mut self, trial: &TrialMetadata) -> Result<()> {
        self.write_metadata_record(TRIAL_RECORD, trial.to_map())
    }

    /// Writes the `nullstiff.ground_truth` record.
    pub fn write_ground_truth(&mut self, truth: &GroundTruth) -> Result<()> {
        self.write_metadata_record(GROUND_TRUTH_RECORD, truth.to_map()?)
    }

    /// Writes the `nullstiff.recorder_summary` record.
    pub fn write_recorder_summary(&mut self, summary: &RecorderSummary) -> Result<()> {
        self.write_metadata_record(RECORDER_SUMMARY_RECORD, summary.to_map()?)
    }

    /// Registers `/robot_description`, `/tf_static` and `/tf` (see [`crate::viewer`]); no role has
    /// their types, so readers of the trial pass them by.
    pub fn add_viewer_channels(&mut self) -> Result<crate::viewer::ViewerChannels> {
        use crate::schema::{STRING_FULL, TF_MESSAGE_FULL};
        use crate::viewer::{
            ROBOT_DESCRIPTION_TOPIC, STRING_TYPE, TF_STATIC_TOPIC, TF_TOPIC, ViewerChannels,
        };
        let w = self.live()?;
        let string = w.add_schema(STRING_TYPE, SCHEMA_ENCODING, STRING_FULL.as_bytes())?;
        let tf = w.add_schema(
            crate::ros::TfMessage::TYPE_NAME,
            SCHEMA_ENCODING,
            TF_MESSAGE_FULL.as_bytes(),
        )?;
        let none = BTreeMap::new();
        Ok(ViewerChannels {
            robot_description: w.add_channel(string, ROBOT_DESCRIPTION_TOPIC, MESSAGE_ENCODING, &none)?,
            tf_static: w.add_channel(tf, TF_STATIC_TOPIC, MESSAGE_ENCODING, &none)?,
            tf: w.add_channel(tf, TF_TOPIC, MESSAGE_ENCODING, &none)?,
        })
    }

    /// Encodes `msg` as CDR and writes it to a channel id from [`TrialWriter::add_viewer_channels`]
    /// or [`TrialWriter::channels`].
    pub fn write_encoded<T: serde::Serialize>(
        &mut self,
        channel_id: u16,
        publish_time_ns: u64,
        log_time_ns: u64,
        sequence: u32,
        msg: &T,
    ) -> Result<()> {
        let cdr = encode(msg)?;
        self.write_to_channel(channel_id, publish_time_ns, log_time_ns, sequence, &cdr)
    }

    /// Attaches the robot description as `robot_description/<name>` (the prefix is not doubled).
    pub fn attach_robot_description(&mut self, name: &str, media_type: &str, bytes: &[u8]) -> Result<()> {
        let name = if name.starts_with(ROBOT_DESCRIPTION_PREFIX) {
            name.to_owned()
        } else {
            format!("{ROBOT_DESCRIPTION_PREFIX}{name}")
        };
        let attachment = mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name,
            media_type: media_type.to_owned(),
            data: bytes.into(),
        };
        self.live()?.attach(&attachment)
    }

    /// Closes the current chunk, writes it and every chunk still being compressed, and flushes, so
    /// that an interrupted file is readable up to here.
    pub fn flush(&mut self) -> Result<()> {
        self.live()?.flush()
    }

    /// Writes the summary section and the footer. Further writes fail with
    /// [`SchemaError::WriterFinished`].
    pub fn finish(&mut self) -> Result<Summary> {
        let summary = self.inner.finish()?;
        self.finished = true;
        Ok(summary)
    }

    /// Finishes (if not yet) and returns the underlying writer.
    pub fn into_inner(mut self) -> Result<W> {
        if !self.finished {
            self.finish()?;
        }
        self.inner.into_inner()
    }
}

/// The role of a channel read from a file: by schema name, so foreign topic names do not matter.
pub fn channel_role(channel: &mcap::Channel<'_>) -> Option<Role> {
    channel
        .schema
        .as_ref()
        .and_then(|schema| Role::from_schema_name(&schema.name))
}

/// Decodes a message read with the `mcap` crate by its channel's schema name.
pub fn decode_message(message: &mcap::Message<'_>) -> Result<crate::ros::AnyMessage> {
    let schema: Option<&Arc<mcap::Schema<'_>>> = message.channel.schema.as_ref();
    let name = schema.map(|s| s.name.as_str()).unwrap_or_default();
    crate::ros::decode_any(name, &message.data)
}

/// An attachment read from a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentData {
    /// Attachment name, e.g. `robot_description/sia10f.urdf`.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Contents.
    pub data: Vec<u8>,
}

/// The metadata records and attachments of a file: what `analyze` needs besides the messages.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileExtras {
    /// Metadata records by name (a later record of the same name replaces an earlier one).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments, in file order.
    pub attachments: Vec<AttachmentData>,
}

impl FileExtras {
    /// The `nullstiff.trial` record, if present.
    pub fn trial(&self) -> Option<TrialMetadata> {
        self.metadata.get(TRIAL_RECORD).map(TrialMetadata::from_map)
    }

    /// The `nullstiff.ground_truth` record, if present.
    pub fn ground_truth(&self) -> Result<Option<GroundTruth>> {
        self.metadata
            .get(GROUND_TRUTH_RECORD)
            .map(GroundTruth::from_map)
            .transpose()
    }

    /// The `nullstiff.recorder_summary` record, if present.
    pub fn recorder_summary(&self) -> Result<Option<RecorderSummary>> {
        self.metadata
            .get(RECORDER_SUMMARY_RECORD)
            .map(RecorderSummary::from_map)
            .transpose()
    }

    /// The first attachment named `robot_description/...`, if any.
    pub fn robot_description(&self) -> Option<&AttachmentData> {
        self.attachments
            .iter()
            .find(|a| a.name.starts_with(ROBOT_DESCRIPTION_PREFIX))
    }

    /// The `robot_description/...` attachments as description files, named without the prefix, in
    /// file order: what [`RobotDescription::from_files`](nullstiff_model::RobotDescription::from_files)
    /// takes.
    pub fn robot_description_files(&self) -> Vec<nullstiff_model::DescriptionFile> {
        self.attachments
            .iter()
            .filter_map(|a| {
                Some(nullstiff_model::DescriptionFile {
                    name: a.name.strip_prefix(ROBOT_DESCRIPTION_PREFIX)?.to_owned(),
                    media_type: a.media_type.clone(),
                    bytes: a.data.clone(),
                })
            })
            .collect()
    }
}

impl FileExtras {
    /// Keeps a top-level record if it is a metadata record or an attachment and hands any other back,
    /// for readers that walk the file themselves and meet these records on the way.
    pub fn take_record<'a>(
        &mut self,
        record: mcap::records::Record<'a>,
    ) -> Option<mcap::records::Record<'a>> {
        match record {
            mcap::records::Record::Metadata(m) => {
                self.metadata.insert(m.name, m.metadata);
                None
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                self.attachments.push(AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    data: data.into_owned(),
                });
                None
            }
            other => Some(other),
        }
    }
}

/// Reads metadata records and attachments by scanning the file's top-level records, so it also works
/// on files without a summary section or end magic (as long as the records themselves are whole).
pub fn read_extras(mcap_bytes: &[u8]) -> Result<FileExtras> {
    if !mcap_bytes.starts_with(mcap::MAGIC) {
        return Err(mcap::McapError::BadMagic.into());
    }
    let mut extras = FileExtras::default();
    for record in crate::records::TopLevel::new(mcap_bytes) {
        let record = match record {
            Ok(record) => record,
            // A file cut at a record boundary still has whole records before the cut.
            Err(crate::records::RecordError::Unfinished { .. }) => break,
            Err(e) => return Err(e.into()),
        };
        if matches!(
            record.opcode,
            mcap::records::op::METADATA | mcap::records::op::ATTACHMENT
        ) {
            extras.take_record(crate::records::parse_record(record.opcode, record.body)?);
        }
    }
    Ok(extras)
}
