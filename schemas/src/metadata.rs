//! MCAP metadata records and attachments: names, keys, and typed views of them.
//!
//! | record | key | value |
//! |---|---|---|
//! | `nullstiff.trial` | `rig` | rig name (the iceoryx2 namespace) |
//! | | `operator` | who ran the trial |
//! | | `robot_preset` | preset name (`mrr-r1`, ...) or robot file path |
//! | | `date` | ISO 8601 date or date-time of the trial |
//! | | `notes` | free text |
//! | | any other key | kept in [`TrialMetadata::extra`] |
//! | `nullstiff.ground_truth` | `joint_stiffness_nm_per_rad` | JSON list of numbers |
//! | | `postures` | JSON list of `{"index", "q_rad", "kx_n_per_m", "task"}`, `kx_n_per_m` an m×m row-major nested list, `task` e.g. `"xy"` |
//! | | `protocol` | JSON object, defined by `datasets` (load steps, dwell times, ...) |
//! | | `noise` | JSON object, defined by `datasets` (noise model and seed) |
//! | `nullstiff.recorder_summary` | `topics` | JSON list of [`TopicStats`] (final counters) |
//! | | `stop_reason` | why recording stopped (`ctrl-c`, `sigterm`, `duration`, ...) |
//!
//! The robot description is an attachment named `robot_description/<file name>` (see
//! [`ROBOT_DESCRIPTION_PREFIX`]) with media type [`MEDIA_TYPE_URDF`] or [`MEDIA_TYPE_TOML`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::ros::TopicStats;
use crate::{Result, SchemaError};

/// Name of the trial metadata record.
pub const TRIAL_RECORD: &str = "nullstiff.trial";
/// Name of the synthetic ground-truth metadata record.
pub const GROUND_TRUTH_RECORD: &str = "nullstiff.ground_truth";
/// Name of the recorder's final statistics record.
pub const RECORDER_SUMMARY_RECORD: &str = "nullstiff.recorder_summary";
/// Attachment-name prefix of robot descriptions.
pub const ROBOT_DESCRIPTION_PREFIX: &str = "robot_description/";
// The model owns the robot description's files, so it names their media types.
pub use nullstiff_model::{MEDIA_TYPE_TOML, MEDIA_TYPE_URDF};

/// Keys of [`TRIAL_RECORD`].
pub mod trial_keys {
    /// Rig name.
    pub const RIG: &str = "rig";
    /// Operator.
    pub const OPERATOR: &str = "operator";
    /// Robot preset or file.
    pub const ROBOT_PRESET: &str = "robot_preset";
    /// Date of the trial.
    pub const DATE: &str = "date";
    /// Free text.
    pub const NOTES: &str = "notes";
}

/// Keys of [`GROUND_TRUTH_RECORD`].
pub mod ground_truth_keys {
    /// JSON list of joint stiffnesses (N·m/rad).
    pub const JOINT_STIFFNESS: &str = "joint_stiffness_nm_per_rad";
    /// JSON list of postures.
    pub const POSTURES: &str = "postures";
    /// JSON object: the load protocol.
    pub const PROTOCOL: &str = "protocol";
    /// JSON object: the noise model.
    pub const NOISE: &str = "noise";
}

/// Keys of [`RECORDER_SUMMARY_RECORD`].
pub mod recorder_summary_keys {
    /// JSON list of per-topic counters.
    pub const TOPICS: &str = "topics";
    /// Why recording stopped.
    pub const STOP_REASON: &str = "stop_reason";
}

/// The `nullstiff.trial` record.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TrialMetadata {
    /// Rig name.
    pub rig: String,
    /// Who ran the trial.
    pub operator: String,
    /// Robot preset name or robot file.
    pub robot_preset: String,
    /// ISO 8601 date or date-time.
    pub date: String,
    /// Free text.
    pub notes: String,
    /// Any further keys, kept as they are.
    pub extra: BTreeMap<String, String>,
}

impl TrialMetadata {
    /// The record's key-value map.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        use trial_keys::*;
        let mut map = self.extra.clone();
        for (key, value) in [
            (RIG, &self.rig),
            (OPERATOR, &self.operator),
            (ROBOT_PRESET, &self.robot_preset),
            (DATE, &self.date),
            (NOTES, &self.notes),
        ] {
            map.insert(key.to_owned(), value.clone());
        }
        map
    }

    /// Reads a record's map; missing keys are empty strings, unknown keys go to `extra`.
    pub fn from_map(map: &BTreeMap<String, String>) -> Self {
        use trial_keys::*;
        let mut extra = map.clone();
        let mut take = |key: &str| extra.remove(key).unwrap_or_default();
        Self {
            rig: take(RIG),
            operator: take(OPERATOR),
            robot_preset: take(ROBOT_PRESET),
            date: take(DATE),
            notes: take(NOTES),
            extra,
        }
    }
}

/// One posture of the synthetic ground truth.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PostureTruth {
    /// Posture index, as in trial events.
    pub index: i32,
    /// Joint angles (rad).
    pub q_rad: Vec<f64>,
    /// True TCP stiffness (N/m), m×m, row-major nested rows.
    pub kx_n_per_m: Vec<Vec<f64>>,
    /// Task coordinates, e.g. `x`, `xy`, `xyz`.
    pub task: String,
}

/// The `nullstiff.ground_truth` record of a synthetic trial.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GroundTruth {
    /// True joint stiffness (N·m/rad), one per joint.
    pub joint_stiffness_nm_per_rad: Vec<f64>,
    /// True Kx per posture.
    pub postures: Vec<PostureTruth>,
    /// Load protocol (free-form JSON defined by `datasets`).
    pub protocol: serde_json::Value,
    /// Noise model (free-form JSON defined by `datasets`).
    pub noise: serde_json::Value,
}

fn json_value<T: Serialize>(record: &'static str, key: &'static str, value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|source| SchemaError::MetadataValue { record, key, source })
}

fn json_field<T: for<'de> Deserialize<'de>>(
    map: &BTreeMap<String, String>,
    record: &'static str,
    key: &'static str,
) -> Result<T> {
    let text = map
        .get(key)
        .ok_or(SchemaError::MissingMetadataKey { record, key })?;
    serde_json::from_str(text).map_err(|source| SchemaError::MetadataValue { record, key, source })
}

impl GroundTruth {
    /// The record's key-value map (each value JSON).
    pub fn to_map(&self) -> Result<BTreeMap<String, String>> {
        use ground_truth_keys::*;
        let r = GROUND_TRUTH_RECORD;
        Ok(BTreeMap::from([
            (
                JOINT_STIFFNESS.to_owned(),
                json_value(r, JOINT_STIFFNESS, &self.joint_stiffness_nm_per_rad)?,
            ),
            (POSTURES.to_owned(), json_value(r, POSTURES, &self.postures)?),
            (PROTOCOL.to_owned(), json_value(r, PROTOCOL, &self.protocol)?),
            (NOISE.to_owned(), json_value(r, NOISE, &self.noise)?),
        ]))
    }

    /// Reads a record's map; `joint_stiffness_nm_per_rad` and `postures` are required, `protocol` and
    /// `noise` default to JSON `null`.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self> {
        use ground_truth_keys::*;
        let r = GROUND_TRUTH_RECORD;
        let optional = |key| {
            if map.contains_key(key) {
                json_field(map, r, key)
            } else {
                Ok(serde_json::Value::Null)
            }
        };
        Ok(Self {
            joint_stiffness_nm_per_rad: json_field(map, r, JOINT_STIFFNESS)?,
            postures: json_field(map, r, POSTURES)?,
            protocol: optional(PROTOCOL)?,
            noise: optional(NOISE)?,
        })
    }
}

/// The `nullstiff.recorder_summary` record: the recorder's final counters.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecorderSummary {
    /// Final per-topic counters.
    pub topics: Vec<TopicStats>,
    /// Why recording stopped.
    pub stop_reason: String,
}

impl RecorderSummary {
    /// The record's key-value map.
    pub fn to_map(&self) -> Result<BTreeMap<String, String>> {
        use recorder_summary_keys::*;
        Ok(BTreeMap::from([
            (
                TOPICS.to_owned(),
                json_value(RECORDER_SUMMARY_RECORD, TOPICS, &self.topics)?,
            ),
            (STOP_REASON.to_owned(), self.stop_reason.clone()),
        ]))
    }

    /// Reads a record's map; `topics` is required.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self> {
        use recorder_summary_keys::*;
        Ok(Self {
            topics: json_field(map, RECORDER_SUMMARY_RECORD, TOPICS)?,
            stop_reason: map.get(STOP_REASON).cloned().unwrap_or_default(),
        })
    }
}

/// `YYYY-MM-DDTHH:MM:SSZ` of a Unix time in ns (proleptic Gregorian, UTC).
pub fn iso8601(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's days-from-civil inverse.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_through_string_maps() {
        let trial = TrialMetadata {
            rig: "lab1".into(),
            operator: "ada".into(),
            robot_preset: "mrr-r1".into(),
            date: "2025-03-01".into(),
            notes: "first run".into(),
            extra: BTreeMap::from([("room".into(), "B12".into())]),
        };
        let map = trial.to_map();
        assert_eq!(map["robot_preset"], "mrr-r1");
        assert_eq!(TrialMetadata::from_map(&map), trial);

        let truth = GroundTruth {
            joint_stiffness_nm_per_rad: vec![1000.0, 800.0],
            postures: vec![PostureTruth {
                index: 0,
                q_rad: vec![0.3, 1.2],
                kx_n_per_m: vec![vec![5000.0]],
                task: "x".into(),
            }],
            protocol: serde_json::json!({"load_steps_n": [5, 10]}),
            noise: serde_json::json!({"force_n_std": 0.1}),
        };
        let map = truth.to_map().unwrap();
        assert_eq!(map["joint_stiffness_nm_per_rad"], "[1000.0,800.0]");
        assert_eq!(GroundTruth::from_map(&map).unwrap(), truth);

        let mut broken = map.clone();
        broken.insert("postures".into(), "[{".into());
        assert!(matches!(
            GroundTruth::from_map(&broken),
            Err(SchemaError::MetadataValue { key: "postures", .. })
        ));
        broken.remove("postures");
        assert!(matches!(
            GroundTruth::from_map(&broken),
            Err(SchemaError::MissingMetadataKey { key: "postures", .. })
        ));
    }

    #[test]
    fn iso8601_formats_unix_time_in_utc() {
        assert_eq!(super::iso8601(1_767_225_600_000_000_000), "2026-01-01T00:00:00Z");
        assert_eq!(super::iso8601(951_782_399_000_000_000), "2000-02-28T23:59:59Z");
        assert_eq!(super::iso8601(0), "1970-01-01T00:00:00Z");
    }
}
