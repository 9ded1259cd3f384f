//! The MCAP walk: top-level records in file order, chunks decoded in parallel when the file is indexed
//! (in one pass up to the first damage when it is not), and each message decoded into its role's
//! columns.

use std::collections::BTreeMap;

use mcap::records::{Record, op};
use nullstiff_schemas::Role;
use nullstiff_schemas::fast;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::live::PositionSide;
use nullstiff_schemas::records::{
    ChunkDecoder, ChunkRecord, RecordError, TopLevel, chunk_records, parse_record, read_summary,
    record_length_limit,
};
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
    /// Joint states whose names or count do not match the first one's.
    pub(super) joint_mismatches: u64,
    pub(super) messages: u64,
    pub(super) counts: ChannelCounts,
    /// The encoded name list of a joint state whose names are `joint_names` in order: a later
    /// message with these bytes is read in place.
    joint_names_cdr: Vec<u8>,
    /// The `header.frame_id` of that joint state, as its bytes.
    joint_frame_cdr: Vec<u8>,
}

impl Decoded {
    /// An empty part that knows the joint names found so far, so its joint states are read in place
    /// from its first one.
    pub(super) fn carrying(&self) -> Decoded {
        Decoded {
            wrench: self.wrench.empty_like(),
            joints: self.joints.empty_like(),
            pose: self.pose.empty_like(),
            disp: self.disp.empty_like(),
            events: self.events.empty_like(),
            joint_names: self.joint_names.clone(),
            joint_side: self.joint_side,
            joint_names_cdr: self.joint_names_cdr.clone(),
            joint_frame_cdr: self.joint_frame_cdr.clone(),
            ..Decoded::default()
        }
    }

    /// [`Decoded::carrying`] with room for as many rows as `like` has: chunks are alike, so this
    /// saves growing the next one's columns.
    pub(super) fn carrying_sized_like(&self, like: &Decoded) -> Decoded {
        Decoded {
            wrench: like.wrench.sized_like(),
            joints: like.joints.sized_like(),
            pose: like.pose.sized_like(),
            disp: like.disp.sized_like(),
            ..self.carrying()
        }
    }

    /// An empty part as the stream decodes into it: it takes only streams stamped throughout and
    /// aligns the force and the position, so its columns keep no log times, no torque and no
    /// orientation.
    pub(super) fn streamed() -> Decoded {
        Decoded {
            wrench: Columns::streamed(Some(3)),
            joints: Columns::streamed(None),
            pose: Columns::streamed(Some(3)),
            disp: Columns::streamed(None),
            events: Columns::streamed(None),
            ..Decoded::default()
        }
    }

    fn message(&mut self, channel_id: u16, info: Option<&ChannelInfo>, log: u64, data: &[u8]) {
        self.messages += 1;
        self.counts.add(channel_id, 1);
        let Some(info) = info else { return };
        let Some(role) = info.role else { return };
        if info.schema_role == Some(role) && self.read_in_place(role, log, data) {
            return;
        }
        let Ok(message) = decode_any(&info.schema, data) else {
            self.decode_errors += 1;
            return;
        };
        let names_in_order = matches!(&message, AnyMessage::JointState(j)
            if !j.name.is_empty() && (self.joint_names.is_empty() || j.name == self.joint_names));
        self.push(role, message, log);
        if names_in_order
            && self.joint_names_cdr.is_empty()
            && let Some(j) = fast::joint_state(data, None, None)
        {
            self.joint_names_cdr = j.names.to_vec();
            self.joint_frame_cdr = j.frame_id.to_vec();
        }
    }

    /// The known types, read from their bytes without decoding them ([`fast`]); `false` leaves the
    /// message to the general decoder (the first joint state, a changed name list, anything odd).
    fn read_in_place(&mut self, role: Role, log: u64, data: &[u8]) -> bool {
        let stamp = |t: nullstiff_schemas::ros::Time| t.to_ns().unwrap_or(0);
        // A stream's frame is the first message's, which was checked.
        fn known(c: &Columns) -> Option<&[u8]> {
            c.frame.as_deref().map(str::as_bytes)
        }
        let first_frame = |c: &mut Columns, frame: &[u8]| {
            c.frame
                .get_or_insert_with(|| String::from_utf8_lossy(frame).into_owned());
        };
        match role {
            Role::Wrench => {
                let Some(w) = fast::wrench(data, known(&self.wrench)) else {
                    return false;
                };
                first_frame(&mut self.wrench, w.frame_id);
                self.wrench.push(stamp(w.stamp), log, &w.values);
            }
            Role::TcpPose => {
                let Some(p) = fast::pose(data, known(&self.pose)) else {
                    return false;
                };
                first_frame(&mut self.pose, p.frame_id);
                self.pose.push(stamp(p.stamp), log, &p.values);
            }
            Role::TcpDisplacement => {
                let Some(d) = fast::vector3(data, known(&self.disp)) else {
                    return false;
                };
                self.disp.push(stamp(d.stamp), log, &d.values);
            }
            Role::JointState => return self.joints_in_place(log, data),
            _ => return false,
        }
        true
    }

    /// [`Decoded::read_in_place`] of a joint state. Not inlined into the message loop: there the
    /// reader's answer went through the stack and stalled the loads after it.
    #[inline(never)]
    fn joints_in_place(&mut self, log: u64, data: &[u8]) -> bool {
        if self.joint_names_cdr.is_empty() {
            return false;
        }
        let frame = Some(&self.joint_frame_cdr[..]);
        let Some(j) = fast::joint_state_named(data, frame, &self.joint_names_cdr) else {
            return false;
        };
        if j.position.len() != self.joint_names.len() {
            return false;
        }
        let stamp_ns = j.stamp.to_ns().unwrap_or(0);
        self.joints.push_values(stamp_ns, log, j.position.iter());
        true
    }

    /// One decoded message of `role`, logged at `log` (ns): what a file's message and a live sample
    /// both go through.
    pub(super) fn push(&mut self, role: Role, message: AnyMessage, log: u64) {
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
                    self.joint_names = if j.name.is_empty() {
                        (0..j.position.len()).map(|i| format!("joint{i}")).collect()
                    } else {
                        j.name.clone()
                    };
                }
                match in_order(&self.joint_names, &j.name, &j.position) {
                    Some(positions) => self.joints.push(stamp(&j.header), log, &positions),
                    None => self.joint_mismatches += 1,
                }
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
    pub(super) fn append(&mut self, mut other: Decoded) {
        if !self.joint_names.is_empty()
            && !other.joint_names.is_empty()
            && other.joint_names != self.joint_names
        {
            // A part decoded on another thread met the joints in another order first.
            match permutation(&self.joint_names, &other.joint_names) {
                Some(order) => other.joints.reorder(&order),
                None => {
                    self.joint_mismatches += other.joints.len() as u64;
                    other.joints = Columns::default();
                }
            }
        }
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
        self.joint_mismatches += other.joint_mismatches;
        self.messages += other.messages;
        self.counts.merge(&other.counts);
    }
}

/// Messages per channel, counted for every message: the low channel ids (where writers number a
/// file's few channels from) by index, any others in a map, so that a file of many channels costs no
/// more than a map.
#[derive(Debug, Default, Clone)]
pub(super) struct ChannelCounts {
    low: [u64; ChannelCounts::LOW],
    rest: BTreeMap<u16, u64>,
}

impl ChannelCounts {
    /// Channel ids counted by index.
    const LOW: usize = 16;

    /// Inlined into the message loop, the map kept out of it.
    #[inline(always)]
    pub(super) fn add(&mut self, id: u16, n: u64) {
        match self.low.get_mut(usize::from(id)) {
            Some(count) => *count += n,
            None => self.add_to_rest(id, n),
        }
    }

    #[cold]
    #[inline(never)]
    fn add_to_rest(&mut self, id: u16, n: u64) {
        *self.rest.entry(id).or_default() += n;
    }

    pub(super) fn merge(&mut self, other: &ChannelCounts) {
        for (mine, theirs) in self.low.iter_mut().zip(&other.low) {
            *mine += theirs;
        }
        for (&id, &n) in &other.rest {
            self.add(id, n);
        }
    }

    /// The counts by channel, of the channels counted.
    pub(super) fn to_map(&self) -> BTreeMap<u16, u64> {
        let mut map = self.rest.clone();
        for (id, &n) in (0u16..).zip(&self.low).filter(|(_, n)| **n > 0) {
            map.insert(id, n);
        }
        map
    }
}

/// For each name of `order`, where it is in `names`; `None` unless `names` is a permutation of it.
fn permutation(order: &[String], names: &[String]) -> Option<Vec<usize>> {
    if names.len() != order.len() {
        return None;
    }
    let mut seen = vec![false; names.len()];
    order
        .iter()
        .map(|name| {
            let i = names.iter().position(|n| n == name)?;
            (!std::mem::replace(&mut seen[i], true)).then_some(i)
        })
        .collect()
}

/// A joint state's positions in the order of the first one's names: mapped by name where the message
/// names its joints, taken as they are where it does not; `None` where they cannot be matched.
fn in_order<'p>(
    order: &[String],
    names: &[String],
    position: &'p [f64],
) -> Option<std::borrow::Cow<'p, [f64]>> {
    if position.len() != order.len() {
        return None;
    }
    if names.is_empty() || names == order {
        return Some(std::borrow::Cow::Borrowed(position));
    }
    let at = permutation(order, names)?;
    Some(std::borrow::Cow::Owned(
        at.into_iter().map(|i| position[i]).collect(),
    ))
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

    /// A chunk's records in order, its messages kept only if the whole chunk reads.
    fn chunk(
        &mut self,
        body: &[u8],
        limit: usize,
        decoded: &mut Decoded,
        channels: &mut Channels,
    ) -> Result<Option<String>> {
        let mut part = Decoded::default();
        let read = chunk_records(body, limit, |record| {
            self.record(record, &mut part, channels)
                .map_err(ChunkFailure::Fatal)
        });
        match read {
            Ok(()) => {
                decoded.append(part);
                Ok(None)
            }
            Err(ChunkFailure::Damaged(e)) => Ok(Some(e.to_string())),
            Err(ChunkFailure::Fatal(e)) => Err(e),
        }
    }
}

/// Why a chunk's records were not used: the chunk is damaged (skip it), or the analysis cannot go on.
enum ChunkFailure {
    Damaged(RecordError),
    Fatal(AnalyzeError),
}

impl From<RecordError> for ChunkFailure {
    fn from(e: RecordError) -> Self {
        Self::Damaged(e)
    }
}

/// Damage met on the walk.
#[derive(Default)]
struct Damage {
    /// The record where reading had to stop, if any.
    stopped: Option<String>,
    /// Chunks skipped whole, and the first one's cause.
    chunks: u64,
    first_chunk: Option<String>,
}

impl Damage {
    fn chunk(&mut self, cause: String) {
        self.chunks += 1;
        self.first_chunk.get_or_insert(cause);
    }
}

/// Walks a recording held in memory. Indexed files are decoded chunk by chunk on every core; files
/// without a summary (truncated, unindexed) in one pass. A damaged chunk is skipped whole; a damaged
/// record outside chunks ends the walk there.
pub(super) fn walk(bytes: &[u8], path: &str, topics: &TopicMap) -> Result<Walked> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(AnalyzeError::Corrupt {
            path: path.into(),
            reason: "not an MCAP file (it does not start with the MCAP magic)".into(),
        });
    }
    let limit = record_length_limit(bytes.len());
    let summary = read_summary(bytes)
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
    let mut sequential = Sequential {
        topics,
        path,
        schemas: BTreeMap::new(),
    };
    let mut extras = FileExtras::default();
    let mut decoded = Decoded::default();
    let mut chunks = Vec::new();
    let mut damage = Damage::default();
    for raw in TopLevel::new(bytes) {
        let raw = match raw {
            Ok(raw) => raw,
            Err(e) => {
                damage.stopped = Some(e.to_string());
                break;
            }
        };
        if raw.opcode == op::CHUNK {
            if summary.is_some() {
                chunks.push(raw.body);
            } else if let Some(cause) = sequential.chunk(raw.body, limit, &mut decoded, &mut channels)? {
                damage.chunk(cause);
            }
            continue;
        }
        let record = match parse_record(raw.opcode, raw.body) {
            Ok(record) => record,
            Err(e) => {
                damage.stopped = Some(format!("at byte {}: {e}", raw.offset));
                break;
            }
        };
        // Metadata and attachments are collected as `schemas::file::read_extras` does, in this pass.
        if let Some(record) = extras.take_record(record) {
            sequential.record(record, &mut decoded, &mut channels)?;
        }
    }
    decode_chunks(&chunks, limit, &channels, &mut decoded, &mut damage);
    let mut warnings = Vec::new();
    if decoded.messages == 0
        && let Some(cause) = damage.stopped.clone().or_else(|| damage.first_chunk.clone())
    {
        return Err(AnalyzeError::Corrupt {
            path: path.into(),
            reason: cause,
        });
    }
    if damage.chunks > 0 {
        warnings.push(format!(
            "{} damaged chunk{} skipped whole, their messages not analysed (first: {})",
            damage.chunks,
            if damage.chunks == 1 { "" } else { "s" },
            damage.first_chunk.unwrap_or_default()
        ));
    }
    if let Some(e) = damage.stopped {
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

/// Decodes the chunks of an indexed file on up to 8 threads into `decoded`, in file order; a damaged
/// chunk is skipped whole and counted in `damage`.
fn decode_chunks(
    chunks: &[&[u8]],
    limit: usize,
    channels: &Channels,
    decoded: &mut Decoded,
    damage: &mut Damage,
) {
    if chunks.is_empty() {
        return;
    }
    // Contiguous parts keep file order when they are appended.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 8);
    let per = chunks.len().div_ceil(workers);
    let parts: Vec<(Decoded, Damage)> = std::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .chunks(per)
            .map(|part| {
                scope.spawn(move || {
                    let mut decoded = Decoded::default();
                    let mut damage = Damage::default();
                    let mut decoder = ChunkDecoder::default();
                    for body in part {
                        match decode_chunk(&mut decoder, body, limit, channels, decoded.carrying()) {
                            Ok(chunk) => decoded.append(chunk),
                            Err(e) => damage.chunk(e.to_string()),
                        }
                    }
                    (decoded, damage)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    let mut damage = Damage::default();
                    damage.chunk("decoder thread failed".into());
                    (Decoded::default(), damage)
                })
            })
            .collect()
    });
    for (part, part_damage) in parts {
        decoded.append(part);
        damage.chunks += part_damage.chunks;
        if let Some(cause) = part_damage.first_chunk {
            damage.first_chunk.get_or_insert(cause);
        }
    }
}

/// The messages of one chunk (its record body), decoded into `chunk` (empty, or
/// [`Decoded::carrying`] what came before); an error if the chunk is damaged anywhere.
pub(super) fn decode_chunk(
    decoder: &mut ChunkDecoder,
    body: &[u8],
    limit: usize,
    channels: &Channels,
    mut chunk: Decoded,
) -> std::result::Result<Decoded, RecordError> {
    decoder.messages(body, limit, |record| {
        if let ChunkRecord::Message(m) = record {
            chunk.message(m.channel_id, channels.get(m.channel_id), m.log_time, m.data);
        }
        Ok::<_, RecordError>(())
    })?;
    Ok(chunk)
}

#[cfg(test)]
mod tests {
    use nullstiff_schemas::ros::{
        Header, JointState, Pose, PoseStamped, Quaternion, Time, Vector3, Vector3Stamped, Wrench,
        WrenchStamped, encode,
    };
    use polars::prelude::DataFrame;

    use super::*;

    #[test]
    fn channel_counts_beyond_the_low_ids_are_counted_in_the_map_and_merge_in_full() {
        let (mut a, mut b) = (ChannelCounts::default(), ChannelCounts::default());
        for id in 0..20u16 {
            a.add(id, u64::from(id));
            a.add(id % 3, 1);
            b.add(19 - id, 2);
        }
        a.merge(&b);
        let map = a.to_map();
        assert_eq!(map.len(), 20);
        for id in 0..20u16 {
            assert_eq!(
                map[&id],
                u64::from(id) + 2 + u64::from(id < 3) * [7, 7, 6][usize::from(id % 3)]
            );
        }
    }

    fn header(k: u64) -> Header {
        Header {
            stamp: Time {
                sec: 1_700_000_000 + (k / 1000) as i32,
                nanosec: (k % 1000) as u32 * 1_000_000,
            },
            frame_id: if k.is_multiple_of(7) {
                "tool0".into()
            } else {
                "base_link".into()
            },
        }
    }

    fn joints(k: u64, names: &[&str]) -> Vec<u8> {
        let x = k as f64;
        encode(&JointState {
            header: header(k),
            name: names.iter().map(|n| n.to_string()).collect(),
            position: (0..names.len()).map(|i| 0.1 * x + i as f64).collect(),
            velocity: vec![0.5; names.len() * (k as usize % 2)],
            effort: Vec::new(),
        })
        .unwrap()
    }

    /// A stream of every role's messages, with joint states whose names are in order, reordered,
    /// foreign or missing, a truncated message and one with trailing garbage.
    fn messages() -> Vec<(Role, Vec<u8>)> {
        let mut out = Vec::new();
        for k in 0..60u64 {
            let x = k as f64;
            let names: &[&str] = match k % 10 {
                3 => &["c", "a", "b"],
                5 => &["x", "y", "z"],
                8 => &[],
                _ => &["a", "b", "c"],
            };
            out.push((Role::JointState, joints(k, names)));
            let w = encode(&WrenchStamped {
                header: header(k),
                wrench: Wrench {
                    force: Vector3 { x, y: -x, z: 0.5 },
                    torque: Vector3 { x: 0.1, y: 0.2, z: x },
                },
            })
            .unwrap();
            let mut broken = w.clone();
            match k % 13 {
                4 => broken.truncate(broken.len() - 3),
                9 => broken.extend([1; 12]),
                _ => {}
            }
            out.push((Role::Wrench, broken));
            out.push((
                Role::TcpPose,
                encode(&PoseStamped {
                    header: header(k),
                    pose: Pose {
                        position: Vector3 { x: 0.5, y: x, z: 0.2 },
                        orientation: Quaternion {
                            x: 0.0,
                            y: 0.0,
                            z: 0.0,
                            w: 1.0,
                        },
                    },
                })
                .unwrap(),
            ));
            out.push((
                Role::TcpDisplacement,
                encode(&Vector3Stamped {
                    header: header(k),
                    vector: Vector3 {
                        x: 1e-6 * x,
                        y: 0.0,
                        z: -1e-6,
                    },
                })
                .unwrap(),
            ));
        }
        out
    }

    fn decoded(in_place: bool) -> Decoded {
        let mut d = Decoded::default();
        for (i, (role, data)) in messages().into_iter().enumerate() {
            let info = ChannelInfo {
                topic: role.default_topic().into(),
                schema: role.ros_type().into(),
                role: Some(role),
                // Without the schema's role no message is read in place.
                schema_role: in_place.then_some(role),
            };
            d.message(role as u16, Some(&info), 1_000 + i as u64, &data);
        }
        d
    }

    fn frames(d: Decoded) -> Vec<Option<DataFrame>> {
        let walked = Walked {
            decoded: d,
            channels: Channels::default(),
            extras: FileExtras::default(),
            warnings: Vec::new(),
        };
        let rec = super::super::frames::recording(walked, "memory").unwrap();
        assert!(rec.warnings.iter().any(|w| w.contains("could not be decoded")));
        assert_eq!(rec.joint_names, ["a", "b", "c"]);
        vec![Some(rec.wrench), Some(rec.joints), rec.pose, rec.displacement]
    }

    #[test]
    fn messages_read_in_place_give_the_general_decoders_columns() {
        let (fast, general) = (decoded(true), decoded(false));
        assert!(
            !fast.joint_names_cdr.is_empty(),
            "joint states were read in place"
        );
        assert_eq!(
            (fast.decode_errors, fast.joint_mismatches, fast.messages),
            (general.decode_errors, general.joint_mismatches, general.messages)
        );
        assert_eq!(fast.decode_errors, 9, "the truncated and padded wrenches");
        for (f, g) in frames(fast).into_iter().zip(frames(general)) {
            let (f, g) = (f.unwrap(), g.unwrap());
            assert!(f.equals_missing(&g), "{f}\n{g}");
        }
    }
}
