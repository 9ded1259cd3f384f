//! Reading a recording (ours or a rosbag2 MCAP) into one polars frame per role, in one pass.
//!
//! Three steps, one file each: `topics.rs` decides which channel carries which role, `walk.rs` reads the
//! file's records and decodes the messages, and `frames.rs` builds the frames, with the column names of
//! [`crate::columns`]. `stream.rs` reads an indexed trial posture by posture instead, in bounded memory.
//! `recording.rs` hands a recording's columns to segmentation, which sits below the reader.

mod frames;
mod recording;
mod stream;
mod topics;
mod walk;

use std::path::Path;

use nullstiff_schemas::Role;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::live::PositionSide;
use nullstiff_schemas::ros::AnyMessage;
use polars::prelude::DataFrame;

pub use self::recording::{align, segment, trial_events};
pub use self::stream::{PostureRows, PostureStream, PostureWindows, StreamEnd, StreamSegmentation, Streamed};
pub use self::topics::TopicMap;
use crate::error::{AnalyzeError, Result};
use crate::topic::TopicInfo;

/// A recording as columns, named as [`crate::columns`] says. Times are `t_ns` (header stamp, or log
/// time where stamps are unset).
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

/// The topic of each role in the file at `path`, among its topics with messages, as `topics` maps
/// them, the recorder's counters included. From the summary when the file has one, else from a read
/// of the whole file.
pub fn role_topics(path: &Path, topics: &TopicMap) -> Result<std::collections::BTreeMap<Role, String>> {
    let found = match stream::summary_topics(path)? {
        Some(found) => found,
        None => read_recording(path, topics)?.topics,
    };
    Ok(topics.roles_in(&found))
}

/// Reads a recording. A damaged or truncated file is read up to the damage, with a warning.
pub fn read_recording(path: &Path, topics: &TopicMap) -> Result<Recording> {
    let bytes = std::fs::read(path).map_err(|source| AnalyzeError::Read {
        path: path.display().to_string(),
        source,
    })?;
    read_bytes(&bytes, &path.display().to_string(), topics)
}

/// Reads a recording held in memory. Indexed files are decoded chunk by chunk on every core; files
/// without a summary (truncated, unindexed) are read in one pass up to the first damage.
pub fn read_bytes(bytes: &[u8], path: &str, topics: &TopicMap) -> Result<Recording> {
    frames::recording(walk::walk(bytes, path, topics)?, path)
}

/// Samples received live, decoded into the same columns as a file's messages, so that a live
/// analysis and a file's analysis run the same code from here on.
#[derive(Default)]
pub struct LiveColumns {
    decoded: walk::Decoded,
}

impl LiveColumns {
    /// One message of `role`, received at `log_ns`.
    pub fn push(&mut self, role: Role, message: AnyMessage, log_ns: u64) {
        self.decoded.messages += 1;
        self.decoded.push(role, message, log_ns);
    }

    /// The recording of what was pushed, named `name`, with `extras` as its metadata.
    pub fn into_recording(self, name: &str, extras: FileExtras) -> Result<Recording> {
        frames::recording(
            walk::Walked {
                decoded: self.decoded,
                channels: Default::default(),
                extras,
                warnings: Vec::new(),
            },
            name,
        )
    }
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use nullstiff_schemas::Role;
    use nullstiff_schemas::file::{TrialWriter, TrialWriterOptions};
    use nullstiff_schemas::live::{JointStateSample, TcpPoseSample, TrialEventSample, WrenchSample};
    use nullstiff_schemas::metadata::TrialMetadata;

    use super::*;
    use crate::columns::{FORCE_N, LOAD_STEP, POSITION_M, POSTURE, f64_column, joint_rad, time_column};

    const T0_NS: u64 = 1_700_000_000_000_000_000;
    const MS: u64 = 1_000_000;
    const ALL: [Role; 4] = [Role::JointState, Role::Wrench, Role::TcpPose, Role::Events];

    fn writer(roles: &[Role], chunk_size: Option<u64>) -> TrialWriter<Cursor<Vec<u8>>> {
        TrialWriterOptions::new()
            .roles(roles)
            .chunk_size(chunk_size)
            .create(Cursor::new(Vec::new()))
            .unwrap()
    }

    fn bytes(w: TrialWriter<Cursor<Vec<u8>>>) -> Vec<u8> {
        w.into_inner().unwrap().into_inner()
    }

    /// Samples `k = 0 … n−1` of each registered stream (events at every fifth k), with values set by k.
    fn write_samples(w: &mut TrialWriter<Cursor<Vec<u8>>>, n: u64, stamp: impl Fn(u64) -> u64) {
        let names = ["j0", "j1", "j2"];
        let (pose, events) = (
            w.channel(Role::TcpPose).is_some(),
            w.channel(Role::Events).is_some(),
        );
        for k in 0..n {
            let (t, log) = (stamp(k), T0_NS + k * MS + 7);
            let x = k as f64;
            w.write_sample(
                &WrenchSample::new(t, k, "tool0", [x, 2.0 * x, -x], [0.1 * x, 0.0, -0.1 * x]).unwrap(),
                log,
            )
            .unwrap();
            let q = [0.1 * x, 0.2, -0.3];
            let joints = JointStateSample::new(t, k, PositionSide::Motor, &names, &q, None, None).unwrap();
            w.write_sample(&joints, log).unwrap();
            if pose {
                let p = TcpPoseSample::new(t, k, "base_link", [0.5, 0.1 * x, 0.2], [0.0, 0.0, 0.0, 1.0]);
                w.write_sample(&p.unwrap(), log).unwrap();
            }
            if events && k % 5 == 0 {
                let label = if k == 0 { "zero" } else { "x+" };
                let event = TrialEventSample::new(t, k, 2, label, [10.0, 0.0, 0.0], "base_link", "").unwrap();
                w.write_sample(&event, log).unwrap();
            }
        }
    }

    fn names(df: &DataFrame) -> Vec<String> {
        df.get_column_names().iter().map(|n| n.to_string()).collect()
    }

    #[test]
    fn a_written_trial_reads_back_into_one_frame_per_role_with_the_columns_and_values_written() {
        let mut w = writer(&ALL, None);
        let trial = TrialMetadata {
            rig: "test rig".into(),
            ..TrialMetadata::default()
        };
        w.write_metadata(&trial).unwrap();
        w.attach_robot_description("arm.toml", "application/toml", b"name = 'arm'")
            .unwrap();
        write_samples(&mut w, 10, |k| T0_NS + k * MS);
        let rec = read_bytes(&bytes(w), "memory", &TopicMap::default()).unwrap();

        assert_eq!(names(&rec.wrench), ["t_ns", "fx", "fy", "fz", "tx", "ty", "tz"]);
        assert_eq!(rec.wrench.height(), 10);
        assert_eq!(time_column(&rec.wrench).unwrap()[3], (T0_NS + 3 * MS) as i64);
        assert_eq!(f64_column(&rec.wrench, FORCE_N[1]).unwrap()[4], 8.0);
        assert_eq!(f64_column(&rec.wrench, "tz").unwrap()[5], -0.5);
        assert_eq!(rec.wrench_frame, "tool0");

        assert_eq!(names(&rec.joints), ["t_ns", "q0", "q1", "q2"]);
        assert_eq!(rec.joint_names, ["j0", "j1", "j2"]);
        assert_eq!(rec.joint_side, PositionSide::Motor);
        assert!((f64_column(&rec.joints, &joint_rad(0)).unwrap()[7] - 0.7).abs() < 1e-15);
        assert_eq!(f64_column(&rec.joints, &joint_rad(2)).unwrap()[7], -0.3);

        let pose = rec.pose.as_ref().unwrap();
        assert_eq!(names(pose), ["t_ns", "x", "y", "z", "qx", "qy", "qz", "qw"]);
        assert_eq!(f64_column(pose, POSITION_M[1]).unwrap()[2], 0.2);
        assert_eq!(f64_column(pose, "qw").unwrap()[9], 1.0);
        assert!(rec.displacement.is_none());

        let events = rec.events.as_ref().unwrap();
        assert_eq!(names(events), ["t_ns", "posture", "load_step", "fx", "fy", "fz"]);
        assert_eq!(
            time_column(events).unwrap(),
            [T0_NS as i64, (T0_NS + 5 * MS) as i64]
        );
        let postures: Vec<i32> = events
            .column(POSTURE)
            .unwrap()
            .i32()
            .unwrap()
            .into_no_null_iter()
            .collect();
        assert_eq!(postures, [2, 2]);
        let labels: Vec<&str> = events
            .column(LOAD_STEP)
            .unwrap()
            .str()
            .unwrap()
            .iter()
            .flatten()
            .collect();
        assert_eq!(labels, ["zero", "x+"]);
        assert_eq!(f64_column(events, FORCE_N[0]).unwrap(), [10.0, 10.0]);

        assert_eq!(rec.extras.trial().unwrap().rig, "test rig");
        assert_eq!(rec.extras.attachments.len(), 1);
        assert_eq!(rec.extras.attachments[0].data, b"name = 'arm'");
        assert!(rec.warnings.is_empty(), "{:?}", rec.warnings);
        let counts: Vec<(&str, u64)> = rec
            .topics
            .iter()
            .map(|t| (t.topic.as_str(), t.messages))
            .collect();
        assert_eq!(counts.len(), 4);
        assert!(counts.contains(&(Role::Wrench.default_topic(), 10)));
        assert!(counts.contains(&(Role::Events.default_topic(), 2)));
    }

    #[test]
    fn out_of_order_stamps_are_sorted_and_a_stream_without_stamps_falls_back_to_log_time() {
        // Stamps 9, 8, …, 0 ms: reversed.
        let mut w = writer(&ALL, None);
        write_samples(&mut w, 10, |k| T0_NS + (9 - k) * MS);
        let rec = read_bytes(&bytes(w), "memory", &TopicMap::default()).unwrap();
        let t = time_column(&rec.wrench).unwrap();
        assert!(t.is_sorted());
        assert_eq!(f64_column(&rec.wrench, FORCE_N[0]).unwrap()[0], 9.0);

        let mut w = writer(&ALL, None);
        write_samples(&mut w, 4, |_| 0);
        let rec = read_bytes(&bytes(w), "memory", &TopicMap::default()).unwrap();
        let log: Vec<i64> = (0..4).map(|k| (T0_NS + k * MS + 7) as i64).collect();
        assert_eq!(time_column(&rec.wrench).unwrap(), log.as_slice());
        assert_eq!(time_column(&rec.joints).unwrap(), log.as_slice());
    }

    #[test]
    fn a_truncated_file_is_read_up_to_the_damage_with_its_metadata_and_a_warning() {
        let mut w = writer(&ALL, Some(4096));
        w.write_metadata(&TrialMetadata {
            rig: "cut".into(),
            ..TrialMetadata::default()
        })
        .unwrap();
        write_samples(&mut w, 400, |k| T0_NS + k * MS);
        let full = bytes(w);
        let whole = read_bytes(&full, "memory", &TopicMap::default()).unwrap();
        let cut = read_bytes(&full[..full.len() / 2], "cut", &TopicMap::default()).unwrap();
        assert!(cut.wrench.height() > 0 && cut.wrench.height() < whole.wrench.height());
        assert_eq!(cut.extras.trial().unwrap().rig, "cut");
        assert_eq!(cut.warnings.len(), 1);
        assert!(cut.warnings[0].contains("damaged after"), "{}", cut.warnings[0]);
        // The rows read are the rows written.
        let n = cut.wrench.height();
        assert_eq!(
            f64_column(&cut.wrench, FORCE_N[0]).unwrap(),
            &f64_column(&whole.wrench, FORCE_N[0]).unwrap()[..n]
        );
        let not_mcap = read_bytes(b"not an mcap file", "junk", &TopicMap::default());
        assert!(matches!(not_mcap, Err(AnalyzeError::Corrupt { .. })));
    }

    #[test]
    fn a_missing_role_names_the_topics_there_are() {
        let mut w = writer(&[Role::JointState, Role::Wrench], None);
        write_samples(&mut w, 3, |k| T0_NS + k * MS);
        let Err(AnalyzeError::MissingRole { role, available, .. }) =
            read_bytes(&bytes(w), "memory", &TopicMap::default())
        else {
            panic!("expected a missing role");
        };
        assert_eq!(role, Role::TcpPose);
        assert_eq!(available.len(), 2);
        assert!(available.iter().all(|t| t.messages == 3));
    }

    #[test]
    fn non_finite_values_are_an_error_with_the_first_stamp() {
        let mut w = writer(&ALL, None);
        write_samples(&mut w, 3, |k| T0_NS + k * MS);
        let bad = WrenchSample::new(T0_NS + 3 * MS, 3, "tool0", [f64::NAN, 0.0, 0.0], [0.0; 3]).unwrap();
        w.write_sample(&bad, T0_NS).unwrap();
        let err = read_bytes(&bytes(w), "memory", &TopicMap::default()).unwrap_err();
        assert!(matches!(
            err,
            AnalyzeError::NonFinite { role: Role::Wrench, count: 1, first_stamp_ns, .. }
                if first_stamp_ns == T0_NS + 3 * MS
        ));
    }

    #[test]
    fn an_override_picks_the_topic_of_a_role() {
        let mut w = TrialWriterOptions::new()
            .roles(&ALL)
            .topic(Role::TcpPose, "/vicon/tcp")
            .create(Cursor::new(Vec::new()))
            .unwrap();
        write_samples(&mut w, 3, |k| T0_NS + k * MS);
        let data = bytes(w);
        // Mapped to a topic the file does not have, the pose is missing; mapped to its own, it is read.
        let elsewhere = TopicMap::parse(&["tcp_pose=/other".to_string()]).unwrap();
        let err = read_bytes(&data, "memory", &elsewhere).unwrap_err();
        assert!(matches!(
            err,
            AnalyzeError::MissingRole {
                role: Role::TcpPose,
                ..
            }
        ));
        let here = TopicMap::parse(&["tcp_pose=/vicon/tcp".to_string()]).unwrap();
        assert_eq!(
            read_bytes(&data, "memory", &here).unwrap().pose.unwrap().height(),
            3
        );
    }

    /// Offsets of the chunk records of a file, in order.
    fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
        nullstiff_schemas::records::TopLevel::new(bytes)
            .map_while(std::result::Result::ok)
            .filter(|r| r.opcode == mcap::records::op::CHUNK)
            .map(|r| r.offset)
            .collect()
    }

    #[test]
    fn a_damaged_chunk_is_dropped_whole_and_counted_whether_the_file_is_indexed_or_not() {
        let mut w = writer(&ALL, Some(4096));
        write_samples(&mut w, 400, |k| T0_NS + k * MS);
        let whole = bytes(w);
        let all = read_bytes(&whole, "whole", &TopicMap::default()).unwrap();
        let chunks = chunk_offsets(&whole);
        assert!(chunks.len() > 4, "{} chunks", chunks.len());
        // Flip bytes inside the third chunk's compressed records, its lengths intact.
        let mut damaged = whole.clone();
        let at = chunks[2] + 9 + 60;
        for b in &mut damaged[at..at + 8] {
            *b ^= 0x5a;
        }
        // Indexed (the summary is intact) and, cut before the summary, read in one pass.
        let cut = chunks[chunks.len() - 1];
        for (name, bytes) in [("indexed", &damaged[..]), ("unindexed", &damaged[..cut])] {
            let rec = read_bytes(bytes, name, &TopicMap::default()).unwrap();
            let height = rec.wrench.height();
            assert!(height > 0 && height < all.wrench.height(), "{name}: {height}");
            assert!(
                rec.warnings
                    .iter()
                    .any(|w| w.starts_with("1 damaged chunk skipped whole")),
                "{name}: {:?}",
                rec.warnings
            );
            // What is kept is what was written: the rows before the damaged chunk are the first rows.
            let kept = f64_column(&rec.wrench, FORCE_N[0]).unwrap();
            let written = f64_column(&all.wrench, FORCE_N[0]).unwrap();
            assert!(kept.iter().all(|f| written.contains(f)), "{name}");
        }
    }

    #[test]
    fn a_file_with_only_unreadable_records_is_an_error_that_names_it() {
        let mut bytes = mcap::MAGIC.to_vec();
        // An attachment too short for its own header, then a record that claims 2^40 bytes.
        bytes.push(mcap::records::op::ATTACHMENT);
        bytes.extend_from_slice(&32u64.to_le_bytes());
        bytes.extend_from_slice(&[0; 32]);
        let err = read_bytes(&bytes, "short.mcap", &TopicMap::default()).unwrap_err();
        assert!(err.to_string().contains("short.mcap"), "{err}");
        bytes.truncate(8);
        bytes.push(mcap::records::op::METADATA);
        bytes.extend_from_slice(&(1u64 << 40).to_le_bytes());
        let err = read_bytes(&bytes, "long.mcap", &TopicMap::default()).unwrap_err();
        assert!(matches!(err, AnalyzeError::Corrupt { .. }), "{err}");
    }

    #[test]
    fn joints_are_taken_by_name_in_every_message_that_names_them() {
        let mut w = writer(&[Role::JointState, Role::Wrench, Role::TcpPose], None);
        let q = [0.1, 0.2, 0.3];
        let joint = |k: u64, names: &[&str], q: &[f64]| {
            JointStateSample::new(T0_NS + k * MS, k, PositionSide::Link, names, q, None, None).unwrap()
        };
        for k in 0..4 {
            let wrench = WrenchSample::new(T0_NS + k * MS, k, "base", [1.0; 3], [0.0; 3]).unwrap();
            w.write_sample(&wrench, T0_NS + k * MS).unwrap();
            let pose = TcpPoseSample::new(T0_NS + k * MS, k, "base", [0.5; 3], [0.0, 0.0, 0.0, 1.0]).unwrap();
            w.write_sample(&pose, T0_NS + k * MS).unwrap();
        }
        w.write_sample(&joint(0, &["a", "b", "c"], &q), T0_NS).unwrap();
        // The same posture, listed in another order: a foreign bag may do that.
        w.write_sample(&joint(1, &["c", "a", "b"], &[0.3, 0.1, 0.2]), T0_NS + MS)
            .unwrap();
        // Other joints entirely: skipped and counted.
        w.write_sample(&joint(3, &["x", "y", "z"], &q), T0_NS + 3 * MS)
            .unwrap();
        let rec = read_bytes(&bytes(w), "memory", &TopicMap::default()).unwrap();
        assert_eq!(rec.joint_names, ["a", "b", "c"]);
        assert_eq!(rec.joints.height(), 2);
        for (i, &qi) in q.iter().enumerate() {
            assert_eq!(f64_column(&rec.joints, &joint_rad(i)).unwrap(), [qi, qi]);
        }
        assert!(
            rec.warnings
                .iter()
                .any(|w| w.starts_with("1 joint states were skipped")),
            "{:?}",
            rec.warnings
        );
    }
}
