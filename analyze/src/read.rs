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
        let df = DataFrame::new_infer_height(cols)?;
        Ok(df.sort(["t_ns"], Default::default())?)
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

/// Reads a recording held in memory.
pub fn read_bytes(bytes: &[u8], path: &str, topics: &TopicMap) -> Result<Recording> {
    use mcap::records::Record;
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let reader =
        mcap::read::ChunkFlattener::new_with_options(bytes, options).map_err(|e| AnalyzeError::Corrupt {
            path: path.into(),
            reason: e.to_string(),
        })?;
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut extras = FileExtras::default();
    let mut warnings = Vec::new();
    let (mut wrench, mut joints, mut pose, mut disp, mut events) = (
        Columns::default(),
        Columns::default(),
        Columns::default(),
        Columns::default(),
        Columns::default(),
    );
    let mut event_labels: Vec<String> = Vec::new();
    let mut event_postures: Vec<i32> = Vec::new();
    let mut joint_names: Vec<String> = Vec::new();
    let mut joint_side = PositionSide::Link;
    let mut roles: BTreeMap<u16, Option<Role>> = BTreeMap::new();
    let mut messages = 0u64;
    let mut decode_errors = 0u64;
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                if messages == 0 && channels.is_empty() {
                    return Err(AnalyzeError::Corrupt {
                        path: path.into(),
                        reason: e.to_string(),
                    });
                }
                warnings.push(format!(
                    "the file is damaged after {messages} messages ({e}); analysed up to there"
                ));
                break;
            }
        };
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            // Channel records repeat (in chunks and in the summary); the first one counts.
            Record::Channel(c) if channels.contains_key(&c.id) => {}
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                if let Some(role) = role_of(topics, &c.topic, &schema)
                    && !topics.overrides.contains_key(&role)
                    && let Some((other, _)) = channels
                        .values()
                        .find(|(t, s)| role_of(topics, t, s) == Some(role))
                {
                    return Err(AnalyzeError::AmbiguousRole {
                        role,
                        topics: vec![other.clone(), c.topic.clone()],
                        path: path.into(),
                    });
                }
                channels.insert(c.id, (c.topic, schema));
            }
            Record::Metadata(m) => {
                extras.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, data, .. } => {
                extras.attachments.push(nullstiff_schemas::file::AttachmentData {
                    name: header.name,
                    media_type: header.media_type,
                    data: data.into_owned(),
                });
            }
            Record::Message { header, data } => {
                messages += 1;
                *counts.entry(header.channel_id).or_default() += 1;
                let role = *roles.entry(header.channel_id).or_insert_with(|| {
                    channels
                        .get(&header.channel_id)
                        .and_then(|(topic, schema)| role_of(topics, topic, schema))
                });
                let Some(role) = role else { continue };
                let schema = channels
                    .get(&header.channel_id)
                    .map(|c| c.1.as_str())
                    .unwrap_or("");
                let message = match decode_any(schema, &data) {
                    Ok(m) => m,
                    Err(_) => {
                        decode_errors += 1;
                        continue;
                    }
                };
                let log = header.log_time;
                match (role, message) {
                    (Role::Wrench, AnyMessage::Wrench(w)) => {
                        let (f, t) = (&w.wrench.force, &w.wrench.torque);
                        wrench.frame.get_or_insert_with(|| w.header.frame_id.clone());
                        wrench.push(stamp(&w.header), log, &[f.x, f.y, f.z, t.x, t.y, t.z]);
                    }
                    (Role::JointState, AnyMessage::JointState(j)) => {
                        if joint_names.is_empty() {
                            joint_names = j.name.clone();
                            joint_side = PositionSide::from_frame_id(&j.header.frame_id);
                        }
                        if j.position.len() != joint_names.len() {
                            decode_errors += 1;
                            continue;
                        }
                        joints.push(stamp(&j.header), log, &j.position);
                    }
                    (Role::TcpPose, AnyMessage::TcpPose(p)) => {
                        let (x, q) = (&p.pose.position, &p.pose.orientation);
                        pose.frame.get_or_insert_with(|| p.header.frame_id.clone());
                        pose.push(stamp(&p.header), log, &[x.x, x.y, x.z, q.x, q.y, q.z, q.w]);
                    }
                    (Role::TcpDisplacement, AnyMessage::TcpDisplacement(d)) => {
                        disp.push(stamp(&d.header), log, &[d.vector.x, d.vector.y, d.vector.z]);
                    }
                    (Role::Events, AnyMessage::Event(e)) => {
                        let f = &e.commanded_force;
                        events.push(stamp(&e.header), log, &[f.x, f.y, f.z]);
                        event_labels.push(e.load_step);
                        event_postures.push(e.posture_index);
                    }
                    _ => decode_errors += 1,
                }
            }
            _ => {}
        }
    }
    if decode_errors > 0 {
        warnings.push(format!(
            "{decode_errors} messages could not be decoded or were malformed and were skipped"
        ));
    }
    let topics_seen: Vec<TopicInfo> = channels
        .iter()
        .map(|(id, (topic, schema))| TopicInfo {
            topic: topic.clone(),
            schema: schema.clone(),
            messages: counts.get(id).copied().unwrap_or(0),
        })
        .collect();
    for (role, cols) in [
        (Role::Wrench, &wrench),
        (Role::JointState, &joints),
        (Role::TcpPose, &pose),
        (Role::TcpDisplacement, &disp),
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
    if wrench.t.is_empty() {
        return Err(missing(Role::Wrench));
    }
    if joints.t.is_empty() {
        return Err(missing(Role::JointState));
    }
    if pose.t.is_empty() && disp.t.is_empty() {
        return Err(missing(Role::TcpPose));
    }
    let wrench_frame = wrench.frame.clone().unwrap_or_default();
    let joint_cols: Vec<String> = (0..joint_names.len()).map(|i| format!("q{i}")).collect();
    let joint_col_refs: Vec<&str> = joint_cols.iter().map(String::as_str).collect();
    let events_df = if events.t.is_empty() {
        None
    } else {
        let stamps_ok = events.stamps_missing == 0;
        let t = if stamps_ok {
            events.t.clone()
        } else {
            events.log_t.clone()
        };
        let mut df = DataFrame::new_infer_height(vec![
            Series::new("t_ns".into(), t).into(),
            Series::new("posture".into(), event_postures).into(),
            Series::new("load_step".into(), event_labels).into(),
            Series::new("fx".into(), events.v[0].clone()).into(),
            Series::new("fy".into(), events.v[1].clone()).into(),
            Series::new("fz".into(), events.v[2].clone()).into(),
        ])?;
        df = df.sort(["t_ns"], Default::default())?;
        Some(df)
    };
    Ok(Recording {
        path: path.into(),
        wrench: wrench.frame(&["fx", "fy", "fz", "tx", "ty", "tz"])?,
        wrench_frame,
        joints: joints.frame(&joint_col_refs)?,
        joint_names,
        joint_side,
        pose: if pose.t.is_empty() {
            None
        } else {
            Some(pose.frame(&["x", "y", "z", "qx", "qy", "qz", "qw"])?)
        },
        displacement: if disp.t.is_empty() {
            None
        } else {
            Some(disp.frame(&["dx", "dy", "dz"])?)
        },
        events: events_df,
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
    let role = Role::from_schema_name(schema)?;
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
