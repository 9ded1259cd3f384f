//! What a validation report is made from: plain data filled by `analyze` (this crate does not depend on
//! the analysis crate, so the `analyze` binary can depend on this one).

use serde::{Deserialize, Serialize};

/// Everything a validation report shows.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ReportInput {
    /// Report title.
    pub title: String,
    /// Recordings analysed.
    pub files: Vec<String>,
    /// Robot preset or robot file name; the `robot` given to [`crate::render`] draws it.
    pub robot: String,
    /// Task coordinates, e.g. `xy`, `xyz` (position axes only).
    pub task: String,
    /// Trial metadata records of the files (key → value), one map per file, shown escaped.
    pub trial_metadata: Vec<Vec<(String, String)>>,
    /// Recorder statistics per file and topic, when recorded by `acquire`.
    pub recorder: Vec<RecorderRow>,
    /// Data-quality warnings.
    pub warnings: Vec<String>,
    /// The measured postures.
    pub postures: Vec<PostureReport>,
    /// The joint stiffness used for the predictions.
    pub joint_stiffness: JointStiffnessReport,
    /// Null-space optimum and cost landscape, when computed.
    pub optimum: Option<OptimumInput>,
}

/// Recorder counters of one topic.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecorderRow {
    /// File.
    pub file: String,
    /// Topic.
    pub topic: String,
    /// Messages written.
    pub received: u64,
    /// Sequence gaps.
    pub gaps: u64,
    /// Dropped (received, not written).
    pub dropped: u64,
}

/// One measured posture.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PostureReport {
    /// File it comes from.
    pub file: String,
    /// Posture index.
    pub index: usize,
    /// Joint coordinates (rad).
    pub q: Vec<f64>,
    /// Measured Kx (N/m), row-major m×m.
    pub kx: Vec<Vec<f64>>,
    /// Its standard errors.
    pub kx_stderr: Vec<Vec<f64>>,
    /// Predicted Kx by series compliance.
    pub kx_predicted: Vec<Vec<f64>>,
    /// Predicted Kx with the loaded (CCT) correction.
    pub kx_predicted_cct: Vec<Vec<f64>>,
    /// Ground truth of a synthetic trial.
    pub kx_true: Option<Vec<Vec<f64>>>,
    /// Relative Frobenius error measured vs predicted.
    pub error_rel: f64,
    /// Against the truth, when known.
    pub error_rel_true: Option<f64>,
    /// R² of the fit.
    pub r2: f64,
    /// Residual RMS (m).
    pub residual_rms_m: f64,
    /// Condition number of the load set.
    pub load_condition: f64,
    /// Self-motion coordinate (rad), where the robot has one.
    pub self_motion_coordinate: Option<f64>,
    /// The load plateaus: label, mean task force (N), mean task displacement (m).
    pub loads: Vec<LoadReport>,
}

/// One load plateau.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LoadReport {
    /// Label, e.g. `x+`.
    pub label: String,
    /// Mean task force (N).
    pub force_n: Vec<f64>,
    /// Mean task displacement (m).
    pub displacement_m: Vec<f64>,
}

/// The joint stiffness of the comparison.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct JointStiffnessReport {
    /// Joint names.
    pub names: Vec<String>,
    /// Values (N·m/rad); `None` where not observed.
    pub values: Vec<Option<f64>>,
    /// Standard errors.
    pub stderr: Vec<Option<f64>>,
    /// `nominal` or `identified`.
    pub source: String,
    /// True joint stiffness of a synthetic trial.
    pub truth: Option<Vec<f64>>,
    /// Nominal joint stiffness of the robot description.
    pub nominal: Option<Vec<f64>>,
    /// Identifiability summary (rank, condition, poorly observed joints), as text.
    pub identifiability: Option<String>,
}

/// The null-space optimum along the self-motion of the trial's TCP point.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct OptimumInput {
    /// Desired TCP stiffness (N/m).
    pub kxd: Vec<Vec<f64>>,
    /// Per criterion: name, optimal q, value, start value, Kx predicted at the optimum, coordinate.
    pub optima: Vec<CriterionReport>,
}

/// The optimum of one criterion.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CriterionReport {
    /// `offdiag` or `mismatch`.
    pub criterion: String,
    /// Optimal joint coordinates (rad).
    pub q: Vec<f64>,
    /// Criterion at the optimum.
    pub value: f64,
    /// Criterion at the first measured posture.
    pub start_value: f64,
    /// Predicted Kx at the optimum (N/m).
    pub kx_predicted: Vec<Vec<f64>>,
    /// Self-motion coordinate of the optimum (rad).
    pub self_motion_coordinate: Option<f64>,
    /// The criterion along the traced self-motion curve: (arc length rad, value), for redundancy 1.
    pub curve: Option<Vec<(f64, f64)>>,
}
