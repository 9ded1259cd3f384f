//! Reading a recording (ours or a rosbag2 MCAP) into one polars frame per role, in one pass.

use std::collections::BTreeMap;
use std::path::Path;
use std::str::FromStr;

use nullstiff_schemas::Role;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::live::PositionSide;
use nullstiff_schemas::ros::{AnyMessage, decode_any};
use polars::prelude::{Column, DataFrame, NamedFrom, Series};

use crate::error::{AnalyzeError, Result};

/// Which topic carries which role: `--topic ROLE=NAME` overrides; otherwise the channel's schema name
/// decides (a file with two channels of one type needs an override).
#[derive(Debug, Clone, Default)]
pub struct TopicMap {
    overrides: BTreeMap<Role, String>,
}

impl TopicMap {
    /// Parses `ROLE=NAME` entries such as `wrench=/ft/wrench`.
    pub fn parse(entries: &[String]) -> Result<Self> {
        let mut overrides = BTreeMap::new();
        for e in entries {
            let (role, topic) = e
                .split_once('=')
                .ok_or_else(|| AnalyzeError::BadTopicMap(e.clone()))?;
            let role = Role::from_str(role.trim()).map_err(|_| AnalyzeError::BadTopicMap(e.clone()))?;
            overrides.insert(role, topic.trim().to_string());
        }
        Ok(Self { overrides })
    }

    /// Adds entries from a config file's `[topics]` table (`role = "name"`); flags win.
    pub fn with_defaults(mut self, table: &BTreeMap<String, String>) -> Result<Self> {
        for (role, topic) in table {
            let r = Role::from_str(role).map_err(|_| AnalyzeError::BadTopicMap(format!("{role}={topic}")))?;
            self.overrides.entry(r).or_insert_with(|| topic.clone());
        }
        Ok(self)
    }
}

/// One topic of the file, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages read.
    pub messages: u64,
}

/// A recording as columns. Times are `t_ns` (header stamp, or log time where stamps are unset).
#[derive(Debug, Clone)]
pub struct Recording {
    /// The file read.
    pub path: String,
    /// `t_ns, fx, fy, fz, tx, ty, tz` (N, N·m).
    pub wrench: DataFrame,
    /// Frame the wrench is expressed in.
    pub wrench_frame: String,
    /// `t_ns, q0 … q{n−1}` (rad).
    pub joints: DataFrame,
    /// Joint names in column order.
    pub joint_names: Vec<String>,
    /// Link- or motor-side positions.
    pub joint_side: PositionSide,
    /// `t_ns, x, y, z, qx, qy, qz, qw` (m), if a pose topic exists.
    pub pose: Option<DataFrame>,
    /// `t_ns, dx, dy, dz` (m), if a displacement topic exists.
    pub displacement: Option<DataFrame>,
    /// `t_ns, posture, load_step, fx, fy, fz`, if trial events exist.
    pub events: Option<DataFrame>,
    /// Metadata records and attachments.
    pub extras: FileExtras,
    /// What was wrong but did not stop reading (damage, unknown schemas, …).
    pub warnings: Vec<String>,
    /// Every topic of the file.
    pub topics: Vec<TopicInfo>,
}

#[derive(Default)]
struct Columns {
    t: Vec<i64>,
    v: Vec<Vec<f64>>,
    frame: Option<String>,
    stamps_missing: usize,
    log_t: Vec<i64>,
    non_finite: usize,
    first_non_finite_ns: Option<u64>,
}

impl Columns {
    fn push(&mut self, stamp_ns: u64, log_ns: u64, values: &[f64]) {
        if self.v.is_empty() {
            self.v = vec![Vec::new(); values.len()];
        }
        if stamp_ns == 0 {
            self.stamps_missing += 1;
        }
        if values.iter().any(|v| !v.is_finite()) {
            self.non_finite += 1;
            self.first_non_finite_ns.get_or_insert(stamp_ns);
        }
        self.t.push(stamp_ns as i64);
        self.log_t.push(log_ns as i64);
        for (col, &x) in self.v.iter_mut().zip(values) {
            col.push(x);
        }
    }

    fn append(&mut self, other: Columns) {
        if self.v.is_empty() {
            self.v = vec![Vec::new(); other.v.len()];
        }
        self.t.extend(other.t);
        self.log_t.extend(other.log_t);
        for (mine, theirs) in self.v.iter_mut().zip(other.v) {
            mine.extend(theirs);
        }
        self.frame = self.frame.take().or(other.frame);
        self.stamps_missing += other.stamps_missing;
        self.non_finite += other.non_finite;
        self.first_non_finite_ns = self.first_non_finite_ns.or(other.first_non_finite_ns);
    }

    fn frame(self, names: &[&str]) -> Result<DataFrame> {
        // Header stamps are preferred; a stream without them falls back to log time.
        let t = if self.stamps_missing > 0 {
            self.log_t
        } else {
            self.t
        };
        let mut cols: Vec<Column> = vec![Series::new("t_ns".into(), t).into()];
        for (name, v) in names.iter().zip(self.v) {
            cols.push(Series::new((*name).into(), v).into());
        }
        let sorted = cols[0].i64()?.cont_slice().is_ok_and(|t| t.is_sorted());
        let df = DataFrame::new_infer_height(cols)?;
        // Streams arrive in stamp order almost always; sort only the ones that do not.
        if sorted {
            Ok(df)
        } else {
            Ok(df.sort(["t_ns"], Default::default())?)
        }
    }
}

/// Reads a recording. A damaged or truncated file is read up to the damage, with a warning.
pub fn read_recording(path: &Path, topics: &TopicMap) -> Result<Recording> {
    let bytes = std::fs::read(path).map_err(|source| AnalyzeError::Read {
        path: path.display().to_string(),
        source,
    })?;
    read_bytes(&bytes, &path.display().to_string(), topics)
}

/// A channel as the reader sees it.
#[derive(Debug, Clone)]
struct ChannelInfo {
    topic: String,
    schema: String,
    role: Option<Role>,
}

/// Decoded columns of (part of) a file.
#[derive(Default)]
struct Decoded {
    wrench: Columns,
    joints: Columns,
    pose: Columns,
    disp: Columns,
    events: Columns,
    event_labels: Vec<String>,
    event_postures: Vec<i32>,
    joint_names: Vec<String>,
    joint_side: Option<PositionSide>,
    decode_errors: u64,
    messages: u64,
    counts: BTreeMap<u16, u64>,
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

fn check_ambiguity(topics: &TopicMap, channels: &BTreeMap<u16, ChannelInfo>, path: &str) -> Result<()> {
    let mut seen: BTreeMap<Role, &str> = BTreeMap::new();
    for c in channels.values() {
        if let Some(role) = c.role
            && !topics.overrides.contains_key(&role)
            && let Some(other) = seen.insert(role, &c.topic)
        {
            return Err(AnalyzeError::AmbiguousRole {
                role,
                topics: vec![other.to_string(), c.topic.clone()],
                path: path.into(),
            });
        }
    }
    Ok(())
}

/// Reads a recording held in memory. Indexed files are decoded chunk by chunk on every core; files
/// without a summary (truncated, unindexed) are read in one pass up to the first damage.
pub fn read_bytes(bytes: &[u8], path: &str, topics: &TopicMap) -> Result<Recording> {
    use mcap::records::Record;
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let summary = mcap::Summary::read(bytes)
        .ok()
        .flatten()
        .filter(|s| !s.channels.is_empty() && !s.chunk_indexes.is_empty());
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    if let Some(summary) = &summary {
        for (id, c) in &summary.channels {
            let schema = c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            let role = role_of(topics, &c.topic, &schema);
            channels.insert(
                *id,
                ChannelInfo {
                    topic: c.topic.clone(),
                    schema,
                    role,
                },
            );
        }
        check_ambiguity(topics, &channels, path)?;
    }
    let reader =
        mcap::read::LinearReader::new_with_options(bytes, options).map_err(|e| AnalyzeError::Corrupt {
            path: path.into(),
            reason: e.to_string(),
        })?;
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut extras = FileExtras::default();
    let mut warnings = Vec::new();
    let mut decoded = Decoded::default();
    let mut chunks = Vec::new();
    let mut damaged = None;
    // Sequential records, and in the sequential path the chunks' contents, in file order.
    let mut handle = |record: Record<'_>,
                      decoded: &mut Decoded,
                      channels: &mut BTreeMap<u16, ChannelInfo>|
     -> Result<()> {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            // Channel records repeat (in chunks and in the summary); the first one counts.
            Record::Channel(c) if channels.contains_key(&c.id) => {}
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let role = role_of(topics, &c.topic, &schema);
                channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        schema,
                        role,
                    },
                );
                check_ambiguity(topics, channels, path)?;
            }
            Record::Message { header, data } => {
                let info = channels.get(&header.channel_id);
                decoded.message(header.channel_id, info, header.log_time, &data);
            }
            _ => {}
        }
        Ok(())
    };
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                damaged = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Metadata(m) => {
                extras.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, data, .. } => {
                extras.attachments.push(nullstiff_schemas::file::AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    data: data.into_owned(),
                })
            }
            Record::Chunk { header, data } if summary.is_some() => chunks.push((header, data)),
            Record::Chunk { header, data } => {
                let inner = mcap::read::ChunkReader::new(header, &data).map_err(|e| AnalyzeError::Corrupt {
                    path: path.into(),
                    reason: e.to_string(),
                });
                match inner {
                    Ok(inner) => {
                        for r in inner {
                            match r {
                                Ok(r) => handle(r, &mut decoded, &mut channels)?,
                                Err(e) => {
                                    damaged = Some(e.to_string());
                                    break;
                                }
                            }
                        }
                    }
                    Err(e) => damaged = Some(e.to_string()),
                }
                if damaged.is_some() {
                    break;
                }
            }
            other => handle(other, &mut decoded, &mut channels)?,
        }
    }
    if !chunks.is_empty() {
        // Contiguous halves keep file order when the parts are appended.
        let workers = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .clamp(1, 8);
        let per = chunks.len().div_ceil(workers);
        let channels = &channels;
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
                                        channels.get(&header.channel_id),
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
            if let Some(e) = error {
                damaged.get_or_insert(e);
                break;
            }
        }
    }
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
    finish(decoded, channels, extras, warnings, path)
}

fn finish(
    d: Decoded,
    channels: BTreeMap<u16, ChannelInfo>,
    extras: FileExtras,
    mut warnings: Vec<String>,
    path: &str,
) -> Result<Recording> {
    if d.decode_errors > 0 {
        warnings.push(format!(
            "{} messages could not be decoded or were malformed and were skipped",
            d.decode_errors
        ));
    }
    let topics_seen: Vec<TopicInfo> = channels
        .iter()
        .map(|(id, c)| TopicInfo {
            topic: c.topic.clone(),
            schema: c.schema.clone(),
            messages: d.counts.get(id).copied().unwrap_or(0),
        })
        .collect();
    for (role, cols) in [
        (Role::Wrench, &d.wrench),
        (Role::JointState, &d.joints),
        (Role::TcpPose, &d.pose),
        (Role::TcpDisplacement, &d.disp),
    ] {
        if cols.non_finite > 0 {
            return Err(AnalyzeError::NonFinite {
                role,
                path: path.into(),
                count: cols.non_finite,
                first_stamp_ns: cols.first_non_finite_ns.unwrap_or(0),
            });
        }
    }
    let missing = |role: Role| AnalyzeError::MissingRole {
        role,
        path: path.into(),
        available: topics_seen.clone(),
    };
    if d.wrench.t.is_empty() {
        return Err(missing(Role::Wrench));
    }
    if d.joints.t.is_empty() {
        return Err(missing(Role::JointState));
    }
    if d.pose.t.is_empty() && d.disp.t.is_empty() {
        return Err(missing(Role::TcpPose));
    }
    let wrench_frame = d.wrench.frame.clone().unwrap_or_default();
    let joint_cols: Vec<String> = (0..d.joint_names.len()).map(|i| format!("q{i}")).collect();
    let joint_col_refs: Vec<&str> = joint_cols.iter().map(String::as_str).collect();
    let events = if d.events.t.is_empty() {
        None
    } else {
        let t = if d.events.stamps_missing == 0 {
            d.events.t.clone()
        } else {
            d.events.log_t.clone()
        };
        let df = DataFrame::new_infer_height(vec![
            Series::new("t_ns".into(), t).into(),
            Series::new("posture".into(), d.event_postures).into(),
            Series::new("load_step".into(), d.event_labels).into(),
            Series::new("fx".into(), d.events.v[0].clone()).into(),
            Series::new("fy".into(), d.events.v[1].clone()).into(),
            Series::new("fz".into(), d.events.v[2].clone()).into(),
        ])?;
        Some(df.sort(["t_ns"], Default::default())?)
    };
    Ok(Recording {
        path: path.into(),
        wrench: d.wrench.frame(&["fx", "fy", "fz", "tx", "ty", "tz"])?,
        wrench_frame,
        joints: d.joints.frame(&joint_col_refs)?,
        joint_names: d.joint_names,
        joint_side: d.joint_side.unwrap_or_default(),
        pose: if d.pose.t.is_empty() {
            None
        } else {
            Some(d.pose.frame(&["x", "y", "z", "qx", "qy", "qz", "qw"])?)
        },
        displacement: if d.disp.t.is_empty() {
            None
        } else {
            Some(d.disp.frame(&["dx", "dy", "dz"])?)
        },
        events,
        extras,
        warnings,
        topics: topics_seen,
    })
}

fn stamp(h: &nullstiff_schemas::ros::Header) -> u64 {
    h.stamp.to_ns().unwrap_or(0)
}

fn role_of(map: &TopicMap, topic: &str, schema: &str) -> Option<Role> {
    if let Some((role, _)) = map.overrides.iter().find(|(_, t)| t.as_str() == topic) {
        return Some(*role);
    }
    // The recorder's own statistics come from the summary metadata; the stream is not analysed.
    let role = Role::from_schema_name(schema).filter(|r| *r != Role::RecorderStats)?;
    // A role mapped explicitly to another topic ignores this one.
    if map.overrides.contains_key(&role) {
        None
    } else {
        Some(role)
    }
}

/// A column of a frame as a slice of f64.
pub fn f64_column<'a>(df: &'a DataFrame, name: &str) -> Result<&'a [f64]> {
    Ok(df.column(name)?.f64()?.cont_slice()?)
}

/// The `t_ns` column.
pub fn time_column(df: &DataFrame) -> Result<&[i64]> {
    Ok(df.column("t_ns")?.i64()?.cont_slice()?)
}
