//! The MCAP walk: top-level records in file order, chunks decoded in parallel when the file is indexed
//! (in one pass up to the first damage when it is not), and each message decoded into its role's
//! columns.

use std::borrow::Cow;
use std::collections::BTreeMap;

use mcap::records::{ChunkHeader, Record};
use nullstiff_schemas::Role;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::live::PositionSide;
use nullstiff_schemas::ros::{AnyMessage, Header, decode_any};

use super::frames::Columns;
use super::topics::{ChannelInfo, Channels, TopicMap};
use crate::error::{AnalyzeError, Result};

/// Decoded columns of (part of) a file.
#[derive(Default)]
pub(super) struct Decoded {
    pub(super) wrench: Columns,
    pub(super) joints: Columns,
    pub(super) pose: Columns,
    pub(super) disp: Columns,
    pub(super) events: Columns,
    pub(super) event_labels: Vec<String>,
    pub(super) event_postures: Vec<i32>,
    pub(super) joint_names: Vec<String>,
    pub(super) joint_side: Option<PositionSide>,
    pub(super) decode_errors: u64,
    pub(super) messages: u64,
    pub(super) counts: BTreeMap<u16, u64>,
}

impl Decoded {
    fn message(&mut self, channel_id: u16, info: Option<&ChannelInfo>, log: u64, data: &[u8]) {
        self.messages += 1;
        *self.counts.entry(channel_id).or_default() += 1;
        let Some(info) = info else { return };
        let Some(role) = info.role else { return };
        let Ok(message) = decode_any(&info.schema, data) else {
            self.decode_errors += 1;
            return;
        };
        match (role, message) {
            (Role::Wrench, AnyMessage::Wrench(w)) => {
                let (f, t) = (&w.wrench.force, &w.wrench.torque);
                self.wrench.frame.get_or_insert_with(|| w.header.frame_id.clone());
                self.wrench
                    .push(stamp(&w.header), log, &[f.x, f.y, f.z, t.x, t.y, t.z]);
            }
            (Role::JointState, AnyMessage::JointState(j)) => {
                if self.joint_names.is_empty() {
                    self.joint_side = Some(PositionSide::from_frame_id(&j.header.frame_id));
                    self.joint_names = j.name;
                }
                if j.position.len() != self.joint_names.len() {
                    self.decode_errors += 1;
                    return;
                }
                self.joints.push(stamp(&j.header), log, &j.position);
            }
            (Role::TcpPose, AnyMessage::TcpPose(p)) => {
                let (x, q) = (&p.pose.position, &p.pose.orientation);
                self.pose.frame.get_or_insert_with(|| p.header.frame_id.clone());
                self.pose
                    .push(stamp(&p.header), log, &[x.x, x.y, x.z, q.x, q.y, q.z, q.w]);
            }
            (Role::TcpDisplacement, AnyMessage::TcpDisplacement(d)) => {
                self.disp
                    .push(stamp(&d.header), log, &[d.vector.x, d.vector.y, d.vector.z]);
            }
            (Role::Events, AnyMessage::Event(e)) => {
                let f = &e.commanded_force;
                self.events.push(stamp(&e.header), log, &[f.x, f.y, f.z]);
                self.event_labels.push(e.load_step);
                self.event_postures.push(e.posture_index);
            }
            _ => self.decode_errors += 1,
        }
    }

    /// Appends a later part of the file.
    fn append(&mut self, other: Decoded) {
        for (mine, theirs) in [
            (&mut self.wrench, other.wrench),
            (&mut self.joints, other.joints),
            (&mut self.pose, other.pose),
            (&mut self.disp, other.disp),
            (&mut self.events, other.events),
        ] {
            mine.append(theirs);
        }
        self.event_labels.extend(other.event_labels);
        self.event_postures.extend(other.event_postures);
        if self.joint_names.is_empty() {
            self.joint_names = other.joint_names;
            self.joint_side = other.joint_side;
        }
        self.decode_errors += other.decode_errors;
        self.messages += other.messages;
        for (k, v) in other.counts {
            *self.counts.entry(k).or_default() += v;
        }
    }
}

/// A stamp in ns; 0 where the header has none (the frame then falls back to log time).
fn stamp(h: &Header) -> u64 {
    h.stamp.to_ns().unwrap_or(0)
}

/// What the walk found.
pub(super) struct Walked {
    pub(super) decoded: Decoded,
    pub(super) channels: Channels,
    pub(super) extras: FileExtras,
    /// What was wrong but did not stop reading.
    pub(super) warnings: Vec<String>,
}

/// The records read in file order: schemas and channels as they come, messages decoded at once.
struct Sequential<'t> {
    topics: &'t TopicMap,
    path: &'t str,
    schemas: BTreeMap<u16, String>,
}

impl Sequential<'_> {
    fn record(&mut self, record: Record<'_>, decoded: &mut Decoded, channels: &mut Channels) -> Result<()> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            // Channel records repeat (in chunks and in the summary); the first one counts.
            Record::Channel(c) if channels.contains(c.id) => {}
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.insert(self.topics, c.id, c.topic, schema);
                channels.check(self.topics, self.path)?;
            }
            Record::Message { header, data } => {
                let info = channels.get(header.channel_id);
                decoded.message(header.channel_id, info, header.log_time, &data);
            }
            _ => {}
        }
        Ok(())
    }

    /// A chunk's records in order; the error of the first damage, if any.
    fn chunk(
        &mut self,
        header: ChunkHeader,
        data: &[u8],
        decoded: &mut Decoded,
        channels: &mut Channels,
    ) -> Result<Option<String>> {
        let inner = match mcap::read::ChunkReader::new(header, data) {
            Ok(inner) => inner,
            Err(e) => {
                let error = AnalyzeError::Corrupt {
                    path: self.path.into(),
                    reason: e.to_string(),
                };
                return Ok(Some(error.to_string()));
            }
        };
        for r in inner {
            match r {
                Ok(r) => self.record(r, decoded, channels)?,
                Err(e) => return Ok(Some(e.to_string())),
            }
        }
        Ok(None)
    }
}

/// Walks a recording held in memory. Indexed files are decoded chunk by chunk on every core; files
/// without a summary (truncated, unindexed) are read in one pass up to the first damage.
pub(super) fn walk(bytes: &[u8], path: &str, topics: &TopicMap) -> Result<Walked> {
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let summary = mcap::Summary::read(bytes)
        .ok()
        .flatten()
        .filter(|s| !s.channels.is_empty() && !s.chunk_indexes.is_empty());
    let mut channels = Channels::default();
    if let Some(summary) = &summary {
        for (id, c) in &summary.channels {
            let schema = c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            channels.insert(topics, *id, c.topic.clone(), schema);
        }
        channels.check(topics, path)?;
    }
    let reader =
        mcap::read::LinearReader::new_with_options(bytes, options).map_err(|e| AnalyzeError::Corrupt {
            path: path.into(),
            reason: e.to_string(),
        })?;
    let mut sequential = Sequential {
        topics,
        path,
        schemas: BTreeMap::new(),
    };
    let mut extras = FileExtras::default();
    let mut decoded = Decoded::default();
    let mut chunks = Vec::new();
    let mut damaged = None;
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                damaged = Some(e.to_string());
                break;
            }
        };
        // Metadata and attachments are collected as `schemas::file::read_extras` does, in this pass.
        let Some(record) = extras.take_record(record) else {
            continue;
        };
        match record {
            Record::Chunk { header, data } if summary.is_some() => chunks.push((header, data)),
            Record::Chunk { header, data } => {
                damaged = sequential.chunk(header, &data, &mut decoded, &mut channels)?;
                if damaged.is_some() {
                    break;
                }
            }
            other => sequential.record(other, &mut decoded, &mut channels)?,
        }
    }
    if !chunks.is_empty()
        && let Some(e) = decode_chunks(&chunks, &channels, &mut decoded)
    {
        damaged.get_or_insert(e);
    }
    let mut warnings = Vec::new();
    if let Some(e) = damaged {
        if decoded.messages == 0 && channels.is_empty() {
            return Err(AnalyzeError::Corrupt {
                path: path.into(),
                reason: e,
            });
        }
        warnings.push(format!(
            "the file is damaged after {} messages ({e}); analysed up to there",
            decoded.messages
        ));
    }
    Ok(Walked {
        decoded,
        channels,
        extras,
        warnings,
    })
}

/// Decodes the chunks of an indexed file on up to 8 threads into `decoded`, in file order up to the
/// first damaged chunk; returns that damage.
fn decode_chunks(
    chunks: &[(ChunkHeader, Cow<'_, [u8]>)],
    channels: &Channels,
    decoded: &mut Decoded,
) -> Option<String> {
    // Contiguous parts keep file order when they are appended.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 8);
    let per = chunks.len().div_ceil(workers);
    let parts: Vec<(Decoded, Option<String>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .chunks(per)
            .map(|part| {
                scope.spawn(move || {
                    let mut d = Decoded::default();
                    for (header, data) in part {
                        let reader = match mcap::read::ChunkReader::new(header.clone(), data) {
                            Ok(r) => r,
                            Err(e) => return (d, Some(e.to_string())),
                        };
                        for record in reader {
                            match record {
                                Ok(Record::Message { header, data }) => d.message(
                                    header.channel_id,
                                    channels.get(header.channel_id),
                                    header.log_time,
                                    &data,
                                ),
                                Ok(_) => {}
                                Err(e) => return (d, Some(e.to_string())),
                            }
                        }
                    }
                    (d, None)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| (Decoded::default(), Some("decoder thread failed".into())))
            })
            .collect()
    });
    for (part, error) in parts {
        decoded.append(part);
        if error.is_some() {
            return error;
        }
    }
    None
}
