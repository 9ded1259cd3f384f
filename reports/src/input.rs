//! What a validation report is made from: the analysis results ([`Comparison`], shared with `analyze`
//! through `nullstiff-schemas`) and the few things only the report shows.

use nalgebra::DVector;
use nullstiff_schemas::results::{Comparison, row_major};
use nullstiff_schemas::ros::TopicStats;
use serde::{Deserialize, Serialize};

use crate::foxglove_layout::RecordingTopics;

/// Everything a validation report shows.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ReportInput {
    /// Report title.
    pub title: String,
    /// Recordings analysed.
    pub files: Vec<String>,
    /// Trial metadata records of the files (key → value), one list per file, shown escaped.
    pub trial_metadata: Vec<Vec<(String, String)>>,
    /// Recorder statistics per file and topic, when recorded by `acquire`.
    pub recorder: Vec<RecorderRow>,
    /// Joint names of the robot, in joint order.
    pub joint_names: Vec<String>,
    /// Nominal joint stiffness of the robot description (N·m/rad).
    #[serde(with = "row_major", default)]
    pub nominal_joint_stiffness: Option<DVector<f64>>,
    /// True joint stiffness of a synthetic trial (N·m/rad).
    #[serde(with = "row_major", default)]
    pub true_joint_stiffness: Option<DVector<f64>>,
    /// The topics of the recording the Foxglove layout beside the report is for (the first file); no
    /// layout without them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording_topics: Option<RecordingTopics>,
    /// The analysis results: postures, joint stiffness, optimum, robot and task, warnings. The robot is
    /// a preset or robot file name; the `robot` given to [`crate::render`] draws it.
    #[serde(flatten)]
    pub comparison: Comparison,
}

/// The recorder's counters of one topic of one file.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(into = "RecorderRowKeys", from = "RecorderRowKeys")]
pub struct RecorderRow {
    /// The file.
    pub file: String,
    /// The counters, as the recorder wrote them.
    pub stats: TopicStats,
}

/// The JSON keys of a [`RecorderRow`] in `report.json` (`gaps` for the sequence gaps, as always).
#[derive(Clone, Serialize, Deserialize)]
struct RecorderRowKeys {
    file: String,
    topic: String,
    received: u64,
    gaps: u64,
    dropped: u64,
    #[serde(default)]
    flagged: u64,
    /// Absent in reports of recordings made before the recorder counted it.
    #[serde(default)]
    out_of_order: u64,
}

impl From<RecorderRow> for RecorderRowKeys {
    fn from(r: RecorderRow) -> Self {
        Self {
            file: r.file,
            topic: r.stats.topic,
            received: r.stats.received,
            gaps: r.stats.sequence_gaps,
            dropped: r.stats.dropped,
            flagged: r.stats.flagged,
            out_of_order: r.stats.out_of_order,
        }
    }
}

impl From<RecorderRowKeys> for RecorderRow {
    fn from(r: RecorderRowKeys) -> Self {
        Self {
            file: r.file,
            stats: TopicStats {
                topic: r.topic,
                received: r.received,
                sequence_gaps: r.gaps,
                dropped: r.dropped,
                flagged: r.flagged,
                out_of_order: r.out_of_order,
            },
        }
    }
}
