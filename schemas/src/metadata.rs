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
//! | | `postures` | JSON list of [`PostureTruth`] `{"index", "q_rad", "kx_n_per_m", "task", "kx_secant_n_per_m"?, "even_order"?}`, each Kx an m×m row-major nested list, `task` e.g. `"xy"` |
//! | | `protocol` | JSON [`ProtocolTruth`] (optional): preset, load steps, dwell times |
//! | | `noise` | JSON [`NoiseTruth`] (optional): sensor noise (sd, AR(1) coefficients), clocks, rates, seed |
//! | | `joints` | JSON [`JointTruth`] (optional): Coulomb friction, backlash and the play radius per joint |
//! | | `dynamics` | JSON [`DynamicsTruth`] (optional, dynamic trials only): the servo model, its damping per posture and joint, the integration step |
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
    /// JSON object: joint friction and backlash.
    pub const JOINTS: &str = "joints";
    /// JSON object: the servo model of a dynamic trial.
    pub const DYNAMICS: &str = "dynamics";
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
    /// True TCP stiffness (N/m), m×m, row-major nested rows: the series compliance J K⁻¹ Jᵀ inverted
    /// at the unloaded posture, without friction (the tangent at zero load).
    pub kx_n_per_m: Vec<Vec<f64>>,
    /// Task coordinates, e.g. `x`, `xy`, `xyz`.
    pub task: String,
    /// What a fit of noise-free, frictionless data with this trial's load set returns (N/m, m×m,
    /// row-major): C⁻¹ of [`nullstiff_model::LoadDesign`] fitted to the exact equilibrium displacements
    /// at the applied loads. Absent in older files, or when the load set does not determine C.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kx_secant_n_per_m: Option<Vec<Vec<f64>>>,
    /// The even-order displacements of that fit, one per task direction loaded both ways.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub even_order: Vec<EvenOrderTruth>,
}

/// The even-order displacement e_a of a direction loaded both ways (see [`nullstiff_model::LoadDesign`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EvenOrderTruth {
    /// Task coordinate index `a` of the direction.
    pub axis: usize,
    /// Mean load magnitude along it that e_a is scaled to (N).
    pub load_n: f64,
    /// e_a, one entry per task coordinate (m, rad for rotation axes).
    pub displacement_m: Vec<f64>,
}

/// One load step of a synthetic protocol.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct LoadTruth {
    /// Label in trial events, e.g. `x+`.
    pub label: String,
    /// Force at the TCP in the base frame (N).
    pub force_n: [f64; 3],
}

/// The load protocol of a synthetic trial (the `protocol` key). Every field defaults, so older and
/// foreign objects read.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ProtocolTruth {
    /// Which preset built the loads: `paper`, `symmetric`, `asymmetric`, or `explicit` when listed in
    /// the configuration; empty in older files.
    pub preset: String,
    /// Loads, in order, at every posture.
    pub loads: Vec<LoadTruth>,
    /// Ramp duration (s).
    pub ramp_s: f64,
    /// Hold duration (s).
    pub hold_s: f64,
    /// Zero-load plateau duration (s).
    pub zero_s: f64,
    /// Self-motion between postures (s).
    pub move_s: f64,
    /// How the displacements were made, in words.
    pub physics: String,
}

/// Sensor models of a synthetic trial, as `datasets` is configured with them and as its ground truth
/// records them. Noise is Gaussian; an AR(1) coefficient φ makes it x_k = φ x_{k−1} + w_k per sample at
/// the sensor's rate, with the `*_noise_*` value the stationary standard deviation (w_k has
/// sd·√(1−φ²)); φ = 0 is white noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sensors {
    /// F/T force noise, stationary standard deviation per axis (N).
    pub force_noise_n: f64,
    /// AR(1) coefficient φ of the force noise per F/T sample (at `rates.wrench_hz`): x_k = φ x_{k−1} +
    /// w_k with w_k of sd `force_noise_n`·√(1−φ²), so `force_noise_n` stays the stationary sd; 0 is
    /// white noise.
    pub force_noise_ar1: f64,
    /// F/T torque noise (N·m).
    pub torque_noise_nm: f64,
    /// F/T bias drift rate, per axis in a random direction (N/s).
    pub force_drift_n_per_s: f64,
    /// Tracker position noise, stationary standard deviation per axis (m).
    pub tracker_noise_m: f64,
    /// AR(1) coefficient φ of the tracker noise per tracker sample (at `rates.tracker_hz`), as
    /// `force_noise_ar1`.
    pub tracker_noise_ar1: f64,
    /// Tracker drift rate in a random direction (m/s).
    pub tracker_drift_m_per_s: f64,
    /// Encoder noise (rad).
    pub encoder_noise_rad: f64,
    /// Encoder resolution (rad); 0 for none.
    pub encoder_resolution_rad: f64,
    /// Where the encoders sit: `link` sees the joint deflection, `motor` does not.
    pub encoder_side: EncoderSide,
}

impl Default for Sensors {
    fn default() -> Self {
        Self {
            force_noise_n: 0.05,
            force_noise_ar1: 0.0,
            torque_noise_nm: 0.005,
            force_drift_n_per_s: 0.002,
            tracker_noise_m: 5e-6,
            tracker_noise_ar1: 0.0,
            tracker_drift_m_per_s: 2e-7,
            encoder_noise_rad: 2e-6,
            encoder_resolution_rad: 2.0 * std::f64::consts::PI / (1 << 20) as f64,
            encoder_side: EncoderSide::Motor,
        }
    }
}

impl Sensors {
    /// No noise, no drift, no quantisation.
    pub fn ideal() -> Self {
        Self {
            force_noise_n: 0.0,
            force_noise_ar1: 0.0,
            torque_noise_nm: 0.0,
            force_drift_n_per_s: 0.0,
            tracker_noise_m: 0.0,
            tracker_noise_ar1: 0.0,
            tracker_drift_m_per_s: 0.0,
            encoder_noise_rad: 0.0,
            encoder_resolution_rad: 0.0,
            encoder_side: EncoderSide::Link,
        }
    }
}

/// Encoder placement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderSide {
    /// After the joint elasticity: reads the loaded posture.
    Link,
    /// Before it: reads the commanded posture.
    Motor,
}

/// Clock effects of each source relative to true time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Clock {
    /// Clock offset of the robot controller (ns).
    pub robot_offset_ns: i64,
    /// Clock offset of the F/T sensor (ns).
    pub wrench_offset_ns: i64,
    /// Clock offset of the tracker (ns).
    pub tracker_offset_ns: i64,
    /// Stamp jitter, standard deviation (ns).
    pub jitter_ns: f64,
    /// Mean receive latency, log_time after the true time (ns).
    pub latency_ns: f64,
    /// Probability that a sample is lost in transport (its sequence number is skipped).
    pub dropout_probability: f64,
}

impl Default for Clock {
    fn default() -> Self {
        Self {
            robot_offset_ns: 0,
            wrench_offset_ns: 150_000,
            tracker_offset_ns: -300_000,
            jitter_ns: 20_000.0,
            latency_ns: 200_000.0,
            dropout_probability: 0.0,
        }
    }
}

impl Clock {
    /// Perfect clocks, no latency, no dropouts.
    pub fn ideal() -> Self {
        Self {
            robot_offset_ns: 0,
            wrench_offset_ns: 0,
            tracker_offset_ns: 0,
            jitter_ns: 0.0,
            latency_ns: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// Publishing rates (Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rates {
    /// F/T sensor.
    pub wrench_hz: f64,
    /// Robot joint states.
    pub joint_state_hz: f64,
    /// Tracker poses.
    pub tracker_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            wrench_hz: 1000.0,
            joint_state_hz: 250.0,
            tracker_hz: 250.0,
        }
    }
}

/// The noise model of a synthetic trial (the `noise` key).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct NoiseTruth {
    /// Sensor models.
    pub sensors: Sensors,
    /// Clock effects.
    pub clock: Clock,
    /// Rates.
    pub rates: Rates,
    /// Seed of every random stream.
    pub seed: u64,
}

/// Joint friction and backlash of a synthetic trial (the `joints` key). Each joint's link deflection
/// from the commanded posture follows the frictionless one δ* through a play operator
/// δ = clamp(δ⁻, δ* − ρ, δ* + ρ) of radius ρ = τ_c/k + b/2, reset to 0 at each new posture.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct JointTruth {
    /// Coulomb friction torque per joint (N·m); empty for none.
    pub friction_nm: Vec<f64>,
    /// Backlash, the full width of the dead band per joint (rad); empty for none.
    pub backlash_rad: Vec<f64>,
    /// The play radius ρ per joint (rad); empty when there is no play.
    pub play_radius_rad: Vec<f64>,
}

/// The servo model of a dynamic synthetic trial (the `dynamics` key): each joint a position servo
/// τ = K (q_cmd − q) + D (q̇_cmd − q̇) + g(q_cmd), with K the true joint stiffness, on the arm's
/// rigid-body dynamics. Settled samples are the static equilibrium, so the postures' Kx stay the
/// truth; the samples right after a ramp lag it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct DynamicsTruth {
    /// The servo and the equations of motion, in words.
    pub servo: String,
    /// Damping ratio ζ per joint as configured (d_i = 2 ζ_i √(k_i M_ii(q)) at each posture); empty
    /// when the damping was given explicitly.
    pub damping_ratio: Vec<f64>,
    /// Servo damping D per posture (outer, in posture order) and joint (N·m·s/rad).
    pub damping_nms_per_rad: Vec<Vec<f64>>,
    /// Integration step (s).
    pub step_s: f64,
    /// The shortest period 2π/ω of the servo modes over the postures (s).
    pub shortest_period_s: f64,
}

/// The `nullstiff.ground_truth` record of a synthetic trial.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GroundTruth {
    /// True joint stiffness (N·m/rad), one per joint.
    pub joint_stiffness_nm_per_rad: Vec<f64>,
    /// True Kx per posture.
    pub postures: Vec<PostureTruth>,
    /// Load protocol; absent in foreign files.
    pub protocol: Option<ProtocolTruth>,
    /// Noise model; absent in foreign files.
    pub noise: Option<NoiseTruth>,
    /// Joint friction and backlash; absent (none) in older files.
    pub joints: Option<JointTruth>,
    /// The servo model of a dynamic trial; absent for quasi-static trials and in older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsTruth>,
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

/// The `(key, JSON)` entry of an optional value: none when the value is `None`.
fn optional_json<T: Serialize>(
    record: &'static str,
    key: &'static str,
    value: &Option<T>,
) -> Result<Option<(String, String)>> {
    value
        .as_ref()
        .map(|v| json_value(record, key, v).map(|text| (key.to_owned(), text)))
        .transpose()
}

fn optional_field<T: for<'de> Deserialize<'de>>(
    map: &BTreeMap<String, String>,
    record: &'static str,
    key: &'static str,
) -> Result<Option<T>> {
    if map.contains_key(key) {
        json_field(map, record, key)
    } else {
        Ok(None)
    }
}

impl GroundTruth {
    /// The record's key-value map (each value JSON).
    pub fn to_map(&self) -> Result<BTreeMap<String, String>> {
        use ground_truth_keys::*;
        let r = GROUND_TRUTH_RECORD;
        Ok([
            (
                JOINT_STIFFNESS.to_owned(),
                json_value(r, JOINT_STIFFNESS, &self.joint_stiffness_nm_per_rad)?,
            ),
            (POSTURES.to_owned(), json_value(r, POSTURES, &self.postures)?),
        ]
        .into_iter()
        .chain(optional_json(r, PROTOCOL, &self.protocol)?)
        .chain(optional_json(r, NOISE, &self.noise)?)
        .chain(optional_json(r, JOINTS, &self.joints)?)
        .chain(optional_json(r, DYNAMICS, &self.dynamics)?)
        .collect())
    }

    /// Reads a record's map; `joint_stiffness_nm_per_rad` and `postures` are required; `protocol`,
    /// `noise`, `joints` and `dynamics` are `None` when absent or JSON `null`, and their absent
    /// fields default.
    pub fn from_map(map: &BTreeMap<String, String>) -> Result<Self> {
        use ground_truth_keys::*;
        let r = GROUND_TRUTH_RECORD;
        Ok(Self {
            joint_stiffness_nm_per_rad: json_field(map, r, JOINT_STIFFNESS)?,
            postures: json_field(map, r, POSTURES)?,
            protocol: optional_field(map, r, PROTOCOL)?,
            noise: optional_field(map, r, NOISE)?,
            joints: optional_field(map, r, JOINTS)?,
            dynamics: optional_field(map, r, DYNAMICS)?,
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
                kx_secant_n_per_m: Some(vec![vec![4990.0]]),
                even_order: vec![EvenOrderTruth {
                    axis: 0,
                    load_n: 40.0,
                    displacement_m: vec![1e-6],
                }],
            }],
            protocol: Some(ProtocolTruth {
                preset: "paper".into(),
                loads: vec![LoadTruth {
                    label: "x+".into(),
                    force_n: [40.0, 0.0, 0.0],
                }],
                hold_s: 20.0,
                ..ProtocolTruth::default()
            }),
            noise: Some(NoiseTruth {
                sensors: Sensors {
                    tracker_noise_ar1: 0.95,
                    ..Sensors::default()
                },
                seed: 3,
                ..NoiseTruth::default()
            }),
            joints: Some(JointTruth {
                friction_nm: vec![2.0, 1.0],
                backlash_rad: vec![],
                play_radius_rad: vec![0.002, 0.00125],
            }),
            dynamics: Some(DynamicsTruth {
                servo: "position servo".into(),
                damping_ratio: vec![0.5],
                damping_nms_per_rad: vec![vec![30.0, 12.0]],
                step_s: 1e-4,
                shortest_period_s: 0.004,
            }),
        };
        let map = truth.to_map().unwrap();
        assert_eq!(map["joint_stiffness_nm_per_rad"], "[1000.0,800.0]");
        assert_eq!(GroundTruth::from_map(&map).unwrap(), truth);
        // A quasi-static trial has no `dynamics` key, in the record or in its JSON.
        let quasi_static = GroundTruth {
            dynamics: None,
            ..truth.clone()
        };
        assert!(!quasi_static.to_map().unwrap().contains_key("dynamics"));
        let json = serde_json::to_string(&quasi_static).unwrap();
        assert!(!json.contains("dynamics"), "{json}");
        assert_eq!(serde_json::from_str::<GroundTruth>(&json).unwrap(), quasi_static);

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
    fn older_ground_truth_records_still_read() {
        // As datasets wrote them before the typed protocol, noise and joints: no `joints`, no
        // secant Kx, no preset or AR(1) coefficients; a foreign `protocol` object reads as defaults.
        let map = BTreeMap::from([
            ("joint_stiffness_nm_per_rad".to_string(), "[1000.0]".to_string()),
            (
                "postures".to_string(),
                r#"[{"index":0,"q_rad":[0.1],"kx_n_per_m":[[5.0]],"task":"x"}]"#.to_string(),
            ),
            (
                "protocol".to_string(),
                r#"{"loads":[{"label":"x+","force_n":[40.0,0.0,0.0]}],"ramp_s":0.5,"hold_s":2.0,"zero_s":1.0,"move_s":2.0,"physics":"exact"}"#
                    .to_string(),
            ),
            (
                "noise".to_string(),
                r#"{"sensors":{"force_noise_n":0.05,"encoder_side":"motor"},"clock":{"jitter_ns":20000.0},"rates":{"wrench_hz":1000.0},"seed":1}"#
                    .to_string(),
            ),
        ]);
        let truth = GroundTruth::from_map(&map).unwrap();
        assert_eq!(truth.postures[0].kx_secant_n_per_m, None);
        let protocol = truth.protocol.unwrap();
        assert_eq!((protocol.preset.as_str(), protocol.hold_s), ("", 2.0));
        assert_eq!(protocol.loads[0].force_n, [40.0, 0.0, 0.0]);
        let noise = truth.noise.unwrap();
        assert_eq!(noise.sensors.force_noise_n, 0.05);
        assert_eq!(noise.sensors.tracker_noise_ar1, 0.0);
        assert_eq!(
            (noise.clock.jitter_ns, noise.rates.wrench_hz, noise.seed),
            (20000.0, 1000.0, 1)
        );
        assert_eq!((truth.joints, truth.dynamics), (None, None));
        let mut foreign = map.clone();
        foreign.insert("protocol".into(), r#"{"load_steps_n":[5,10]}"#.into());
        foreign.insert("noise".into(), "null".into());
        let truth = GroundTruth::from_map(&foreign).unwrap();
        assert_eq!(truth.protocol, Some(ProtocolTruth::default()));
        assert_eq!(truth.noise, None);
    }

    #[test]
    fn iso8601_formats_unix_time_in_utc() {
        assert_eq!(super::iso8601(1_767_225_600_000_000_000), "2026-01-01T00:00:00Z");
        assert_eq!(super::iso8601(951_782_399_000_000_000), "2000-02-28T23:59:59Z");
        assert_eq!(super::iso8601(0), "1970-01-01T00:00:00Z");
    }
}
