//! The analysis results: per-posture fits, their comparison with the model, the joint stiffness behind
//! the predictions and the null-space optimum. `analyze` builds them, prints them as JSON and hands them
//! to `reports`, which draws them; both crates use these types, so they live below both.
//!
//! Matrices and vectors are `nalgebra` values; they are written as row-major nested lists (`[[k_xx,
//! k_xy], [k_yx, k_yy]]`, `[q0, q1]`) by [`row_major`], the one serialisation edge.

use std::fmt;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::metadata::{GroundTruth, RecorderSummary, TrialMetadata};

/// Serde `with` module writing a [`DMatrix`] as row-major nested lists and a [`DVector`] as a list
/// (and an `Option` of either as the same or `null`). Reading rejects rows of unequal length.
pub mod row_major {
    use nalgebra::{DMatrix, DVector};
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// A value with a nested-list form.
    pub trait RowMajor: Sized {
        /// The nested-list form.
        type Rows: Serialize + for<'de> Deserialize<'de>;
        /// The value as nested lists.
        fn to_row_major(&self) -> Self::Rows;
        /// The value from nested lists; an error message when they do not form one.
        fn from_row_major(rows: Self::Rows) -> Result<Self, String>;
    }

    impl RowMajor for DMatrix<f64> {
        type Rows = Vec<Vec<f64>>;

        fn to_row_major(&self) -> Self::Rows {
            self.row_iter().map(|r| r.iter().copied().collect()).collect()
        }

        fn from_row_major(rows: Self::Rows) -> Result<Self, String> {
            let cols = rows.first().map_or(0, Vec::len);
            if let Some(bad) = rows.iter().position(|r| r.len() != cols) {
                return Err(format!(
                    "matrix row {bad} has {} values, row 0 has {cols}",
                    rows[bad].len()
                ));
            }
            Ok(DMatrix::from_fn(rows.len(), cols, |r, c| rows[r][c]))
        }
    }

    impl RowMajor for DVector<f64> {
        type Rows = Vec<f64>;

        fn to_row_major(&self) -> Self::Rows {
            self.iter().copied().collect()
        }

        fn from_row_major(rows: Self::Rows) -> Result<Self, String> {
            Ok(DVector::from_vec(rows))
        }
    }

    impl<T: RowMajor> RowMajor for Option<T> {
        type Rows = Option<T::Rows>;

        fn to_row_major(&self) -> Self::Rows {
            self.as_ref().map(T::to_row_major)
        }

        fn from_row_major(rows: Self::Rows) -> Result<Self, String> {
            rows.map(T::from_row_major).transpose()
        }
    }

    /// Writes `value` as nested lists.
    pub fn serialize<T: RowMajor, S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
        value.to_row_major().serialize(serializer)
    }

    /// Reads nested lists into a value.
    pub fn deserialize<'de, T: RowMajor, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
        T::from_row_major(T::Rows::deserialize(deserializer)?).map_err(D::Error::custom)
    }
}

/// One load plateau as fitted: mean force and displacement after drift compensation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadPoint {
    /// Load label, e.g. `x+`.
    pub label: String,
    /// Mean task force (N), one value per task coordinate.
    #[serde(with = "row_major")]
    pub force_n: DVector<f64>,
    /// Mean task displacement relative to the unloaded pose (m).
    #[serde(with = "row_major")]
    pub displacement_m: DVector<f64>,
    /// Wrench samples in the hold.
    pub samples: usize,
    /// From the hold's start (its first sample at 97 % of the force) to its first sample used, once
    /// the TCP had settled (s).
    #[serde(default)]
    pub settled_after_s: f64,
    /// From the end of the unloading ramp (the zero window's first sample) to the first sample used
    /// of the zero plateau after the load (s); 0 without one.
    #[serde(default)]
    pub zero_settled_after_s: f64,
    /// The load's ramps, hold and the zero plateau after it, as its force shows them; `None` where the
    /// force does not show a ramp's edges.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<LoadTiming>,
}

/// The timing of one load as its force along the load shows it (s), each ramp taken as linear: what
/// `analyze plan --like` plans the next trial with.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadTiming {
    /// The ramp up: its time from 10 % to 90 % of the hold's force, over 0.8 (s).
    pub ramp_up_s: f64,
    /// The hold: from the ramp up's half-force crossing to the ramp down's, less half of each ramp (s).
    pub hold_s: f64,
    /// The ramp down, as `ramp_up_s` (s).
    pub ramp_down_s: f64,
    /// The zero plateau after the load up to the next load of the posture, timed as the hold (s);
    /// `None` after the posture's last load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero_after_s: Option<f64>,
}

/// The tracker's noise at one posture as the fit's noise model estimates it from the residuals of
/// the posture's plateaus ([`PostureFit::interval_method`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrackerNoise {
    /// Stationary standard deviation per task coordinate (m).
    #[serde(with = "row_major")]
    pub sd_m: DVector<f64>,
    /// AR(1) coefficient per tracker sample, per task coordinate.
    #[serde(with = "row_major")]
    pub ar1: DVector<f64>,
    /// Distinct tracker samples per second over the posture's plateaus (Hz): the rate `ar1` is per.
    pub rate_hz: f64,
}

/// The fit of the TCP stiffness at one posture. An empty (0×0) matrix means "not measured".
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PostureFit {
    /// Posture index, as in the trial events.
    pub index: usize,
    /// Mean joint posture at zero load (rad).
    #[serde(with = "row_major")]
    pub q: DVector<f64>,
    /// TCP stiffness Kx (N/m), m×m.
    #[serde(with = "row_major")]
    pub kx: DMatrix<f64>,
    /// Standard errors of Kx (N/m).
    #[serde(with = "row_major")]
    pub kx_stderr: DMatrix<f64>,
    /// Lower 95 % confidence bound of each Kx element (N/m).
    #[serde(with = "row_major")]
    pub kx_ci95_low: DMatrix<f64>,
    /// Upper 95 % confidence bound (N/m).
    #[serde(with = "row_major")]
    pub kx_ci95_high: DMatrix<f64>,
    /// The compliance C = Kx⁻¹ (m/N).
    #[serde(with = "row_major")]
    pub compliance_m_per_n: DMatrix<f64>,
    /// Standard errors of C (m/N).
    #[serde(with = "row_major")]
    pub compliance_stderr: DMatrix<f64>,
    /// Wrench samples used.
    pub samples: usize,
    /// Coefficient of determination of Δx.
    pub r2: f64,
    /// Residual RMS (m).
    pub residual_rms_m: f64,
    /// Condition number of the load set.
    pub load_condition: f64,
    /// The load plateaus.
    pub loads: Vec<LoadPoint>,
    /// Covariance of C's unique entries (m²/N²), in the row-major order of its upper triangle:
    /// (0,0) (0,1) … (0,m−1) (1,1) … (m−1,m−1).
    #[serde(with = "row_major", default)]
    pub compliance_covariance: DMatrix<f64>,
    /// The load set the fit used and what Kx means for it.
    #[serde(default)]
    pub protocol: LoadProtocol,
    /// Effective number of independent samples behind the fit, after the noise's correlation in time.
    #[serde(default)]
    pub effective_samples: f64,
    /// How the standard errors and intervals were computed.
    #[serde(default)]
    pub interval_method: String,
    /// Hysteresis of each load.
    #[serde(default)]
    pub hysteresis: Vec<Hysteresis>,
    /// The elastic Kx from the mid-line of the loading and unloading ramps (N/m), where ramps allow.
    #[serde(with = "row_major", default)]
    pub kx_elastic: Option<DMatrix<f64>>,
    /// Its standard errors (N/m).
    #[serde(with = "row_major", default)]
    pub kx_elastic_stderr: Option<DMatrix<f64>>,
    /// Covariance of the elastic compliance's unique entries (m²/N²), ordered as
    /// `compliance_covariance`; present with `kx_elastic`.
    #[serde(with = "row_major", default)]
    pub elastic_compliance_covariance: Option<DMatrix<f64>>,
    /// The even-order (loaded, CCT) part of the displacement along each direction loaded both ways.
    #[serde(default)]
    pub even_order: Vec<EvenOrder>,
    /// The tracker's noise behind the intervals; `None` where too few samples gave no noise model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker_noise: Option<TrackerNoise>,
}

/// Whether the loads along the task directions push one way or both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoadSides {
    /// Every loaded direction is pushed one way only (the paper's +X, +Y): Kx is the secant.
    #[default]
    OneSided,
    /// Every loaded direction is pushed both ways: the even-order part is separated.
    TwoSided,
    /// Some directions both ways, some one way.
    Mixed,
}

impl fmt::Display for LoadSides {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::OneSided => "one-sided",
            Self::TwoSided => "two-sided",
            Self::Mixed => "mixed",
        })
    }
}

/// The load set of one posture's fit.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadProtocol {
    /// One-sided, two-sided or mixed.
    pub sides: LoadSides,
    /// The labels of the loads used, in order.
    pub loads: Vec<String>,
    /// Task directions loaded both ways, e.g. `["x", "y"]`.
    pub two_sided: Vec<String>,
    /// What the fitted Kx is for this load set, in words.
    pub kx_is: String,
}

impl PostureFit {
    /// Whether a load of this posture left a set that friction or backlash explains: its secant is
    /// then stiffer than the elastic stiffness.
    pub fn friction_detected(&self) -> bool {
        self.hysteresis
            .iter()
            .any(|h| h.cause == HysteresisCause::FrictionOrBacklash)
    }
}

/// Hysteresis of one load: the loop its ramps trace and the set it leaves, with what causes them as
/// far as the data can tell.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Hysteresis {
    /// Load label.
    pub label: String,
    /// Set left on the zero plateau after unloading, along the load's displacement (m).
    pub set_m: f64,
    /// Standard error of `set_m` under the posture's noise model (m); 0 without one.
    #[serde(default)]
    pub set_stderr_m: f64,
    /// Whether a zero plateau after the load was there to measure the set on.
    #[serde(default = "yes")]
    pub set_measured: bool,
    /// Widest gap between the loading and the unloading ramp at equal force, along the displacement (m).
    pub loop_width_m: f64,
    /// Standard error of `loop_width_m` (m).
    #[serde(default)]
    pub loop_width_stderr_m: f64,
    /// `loop_width_m` as a fraction of the hold's displacement.
    pub loop_fraction: f64,
    /// What the loop and the set say about its cause.
    #[serde(default)]
    pub cause: HysteresisCause,
    /// The unloading step, the hold's mean less the zero plateau's after it, per task coordinate (m):
    /// whatever the history, a joint's play of radius ρ takes 2ρ off its elastic deflection's part of
    /// it, so the identification fits the plays on it. `None` without a zero plateau after the load.
    #[serde(with = "row_major", default, skip_serializing_if = "Option::is_none")]
    pub unloading_step_m: Option<DVector<f64>>,
    /// Standard errors of `unloading_step_m` under the posture's noise model (m).
    #[serde(with = "row_major", default, skip_serializing_if = "Option::is_none")]
    pub unloading_step_stderr_m: Option<DVector<f64>>,
}

fn yes() -> bool {
    true
}

/// The cause of a load's hysteresis that its data support.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HysteresisCause {
    /// The loop is within its noise: nothing to explain.
    #[default]
    NoLoop,
    /// A loop that closes, with no set after unloading: the response lags the load (viscous damping,
    /// a servo still settling), and the settled holds give the static stiffness.
    RateDependent,
    /// A set above the noise after unloading: joint friction or backlash, a play on the deflection
    /// that stiffens the secant.
    FrictionOrBacklash,
    /// A loop whose set is neither clearly zero nor clearly a play's, or could not be measured.
    Undecided,
}

impl fmt::Display for HysteresisCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NoLoop => "no loop",
            Self::RateDependent => "rate-dependent (viscous or servo lag)",
            Self::FrictionOrBacklash => "friction or backlash",
            Self::Undecided => "undecided",
        })
    }
}

/// The even-order part of the displacement along one direction loaded both ways: half the sum of the
/// displacements at +F and −F, which a linear compliance cannot produce.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EvenOrder {
    /// Task direction, e.g. `x`.
    pub direction: String,
    /// Load magnitude it is given at (N).
    pub force_n: f64,
    /// The even-order displacement (m), one value per task coordinate.
    #[serde(with = "row_major")]
    pub displacement_m: DVector<f64>,
    /// Its standard errors (m).
    #[serde(with = "row_major")]
    pub stderr_m: DVector<f64>,
}

/// The fits of one file, with what the file says about itself.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FileFit {
    /// The file.
    pub file: String,
    /// Robot used.
    pub robot: String,
    /// Task coordinates, e.g. `xy`.
    pub task: String,
    /// `events` or `automatic`.
    pub segmentation: String,
    /// Per-posture fits.
    pub postures: Vec<PostureFit>,
    /// Problems that did not stop the analysis.
    pub warnings: Vec<String>,
    /// Trial metadata, when the file has it.
    pub trial: Option<TrialMetadata>,
    /// Ground truth of synthetic trials.
    pub ground_truth: Option<GroundTruth>,
    /// The recorder's per-topic counters, when recorded by `acquire`.
    pub recorder_summary: Option<RecorderSummary>,
}

/// One posture compared with the model.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ComparedPosture {
    /// File the posture comes from.
    pub file: String,
    /// The fit.
    #[serde(flatten)]
    pub fit: PostureFit,
    /// Predicted Kx by series compliance of the joint stiffness (N/m).
    #[serde(with = "row_major")]
    pub kx_predicted: DMatrix<f64>,
    /// Predicted Kx including the loaded (CCT) correction at the applied loads (N/m).
    #[serde(with = "row_major")]
    pub kx_predicted_cct: DMatrix<f64>,
    /// ‖Kx − Kx_predicted‖_F / ‖Kx_predicted‖_F.
    pub error_rel: f64,
    /// The same against the CCT prediction.
    pub error_rel_cct: f64,
    /// Self-motion coordinate of the posture (rad), where the robot has a natural one.
    pub self_motion_coordinate: Option<f64>,
    /// True Kx of a synthetic trial (N/m).
    #[serde(with = "row_major", default)]
    pub kx_true: Option<DMatrix<f64>>,
    /// ‖Kx − Kx_true‖_F / ‖Kx_true‖_F.
    pub error_rel_true: Option<f64>,
    /// Leave-one-posture-out validation: Kx predicted (series compliance) from the joint stiffness
    /// identified on every other posture (N/m); `null` when the others do not identify it.
    #[serde(with = "row_major", default)]
    pub kx_predicted_loo: Option<DMatrix<f64>>,
    /// ‖Kx − Kx_predicted_loo‖_F / ‖Kx_predicted_loo‖_F: the prediction error of a posture the
    /// identification did not see, unlike `error_rel`.
    #[serde(default)]
    pub error_rel_loo: Option<f64>,
}

/// Where the joint stiffness of the predictions comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StiffnessOrigin {
    /// The robot's nominal stiffness, or one given by the user.
    #[default]
    Nominal,
    /// Identified from the measured postures.
    Identified,
}

impl fmt::Display for StiffnessOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Nominal => "nominal",
            Self::Identified => "identified",
        })
    }
}

/// How well the posture set determines the joint compliances.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Identifiability {
    /// Rank of the (column-normalised) design matrix.
    pub rank: usize,
    /// Its condition number.
    pub condition: f64,
    /// Relative standard error of each joint stiffness (infinite, written `null`, when unobserved).
    #[serde(deserialize_with = "infinite_when_null")]
    pub relative_stderr: Vec<f64>,
    /// Joint names that are poorly observed or not observed at all.
    pub poorly_observed: Vec<String>,
    /// The model the compliances were fitted with; results written before it was recorded were
    /// identified by series compliance.
    #[serde(default)]
    pub model: IdentificationModel,
    /// Each joint's play radius ρ = τ_c/k + b/2 (rad), with the play model: `null` for a joint that
    /// never slid under these loads. Empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub play_rad: Vec<Option<f64>>,
}

/// What the identification fits the joint compliances cᵢ = 1/kᵢ with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IdentificationModel {
    /// Series compliance alone, Cx = Σ cᵢ Jᵢ Jᵢᵀ: the loads' own geometric stiffness goes into the
    /// joints.
    #[default]
    Series,
    /// Each posture's measured compliance as the model's exact equilibrium under that posture's loads
    /// gives it, fitted like the measurement: the loads' geometric stiffness (CCT) included.
    Loaded,
    /// [`Loaded`](Self::Loaded), and gravity's stiffness ∂g/∂q of a robot with link inertials.
    LoadedWithGravity,
    /// Series compliance with a play per joint (Coulomb friction or backlash), fitted to every load's
    /// unloading step where friction was found: each joint's part of a step is its elastic deflection
    /// less the play's width 2ρ, or nothing where it stayed stuck. The steps are corrected for the
    /// loads' geometric stiffness and gravity's first, as in [`Loaded`](Self::Loaded).
    LoadedWithPlay,
}

impl fmt::Display for IdentificationModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Series => "series compliance",
            Self::Loaded => "series compliance with the loads' geometric stiffness (CCT)",
            Self::LoadedWithGravity => {
                "series compliance with the loads' geometric stiffness (CCT) and gravity's (∂g/∂q)"
            }
            Self::LoadedWithPlay => {
                "series compliance with a play per joint (friction or backlash), the loads' geometric \
                 stiffness and gravity's"
            }
        })
    }
}

/// JSON writes infinity as `null`; read it back as infinity.
fn infinite_when_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let values: Vec<Option<f64>> = Vec::deserialize(d)?;
    Ok(values.into_iter().map(|v| v.unwrap_or(f64::INFINITY)).collect())
}

impl fmt::Display for Identifiability {
    /// `rank 3, condition 4.21, poorly observed: none`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "rank {}, condition {:.2}, poorly observed: {}",
            self.rank,
            self.condition,
            if self.poorly_observed.is_empty() {
                "none".to_string()
            } else {
                self.poorly_observed.join(", ")
            }
        )
    }
}

/// The joint stiffness behind the predictions.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointStiffness {
    /// Joint stiffness (N·m/rad); `null` where a joint is not observed by the task.
    pub values: Vec<Option<f64>>,
    /// Standard errors (N·m/rad); `null` where unknown.
    pub stderr: Vec<Option<f64>>,
    /// Nominal or identified.
    pub source: StiffnessOrigin,
    /// For identified stiffness: rank, condition and poorly observed joints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identifiability: Option<Identifiability>,
    /// Joints (indices) whose identified compliance sits at the bound cᵢ = 0: not observed by the
    /// postures, or the data prefer no compliance at all. Exactly the joints whose `values` entry is
    /// `null`; every prediction treats them as rigid ([`JointStiffness::compliances`],
    /// [`JointStiffness::finite_stiffness`]).
    #[serde(default)]
    pub at_bound: Vec<usize>,
    /// For identified stiffness: the covariance of the joint compliances cᵢ = 1/kᵢ (rad²/(N·m)²), zero
    /// for joints at the bound; what a prediction's interval propagates.
    #[serde(with = "row_major", default, skip_serializing_if = "Option::is_none")]
    pub compliance_covariance: Option<DMatrix<f64>>,
}

/// A joint at the bound cᵢ = 0 is rigid; where a model needs a finite stiffness (the loaded equilibrium,
/// the mismatch criterion), it gets this many times the stiffest known joint, which leaves its
/// compliance below round-off against the others'.
pub const RIGID_STIFFNESS_FACTOR: f64 = 1e6;

impl JointStiffness {
    /// The nominal stiffness (N·m/rad), all known.
    pub fn nominal(k: &DVector<f64>) -> Self {
        Self {
            values: k.iter().map(|&v| Some(v)).collect(),
            stderr: vec![None; k.len()],
            source: StiffnessOrigin::Nominal,
            identifiability: None,
            at_bound: Vec::new(),
            compliance_covariance: None,
        }
    }

    /// Whether joint `i` is at the bound cᵢ = 0 (rigid in every prediction). The one test every
    /// consumer uses; a joint without a value is at the bound whether or not `at_bound` lists it, so
    /// results written before the list existed read the same.
    pub fn is_at_bound(&self, i: usize) -> bool {
        self.values.get(i).is_none_or(Option::is_none) || self.at_bound.contains(&i)
    }

    /// Joint compliances (rad/N·m); a joint at the bound gets 0: rigid, it adds nothing to Cx.
    pub fn compliances(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.values.len(),
            (0..self.values.len()).map(|i| match self.values[i] {
                Some(k) if !self.is_at_bound(i) => 1.0 / k,
                _ => 0.0,
            }),
        )
    }

    /// Joint stiffness (N·m/rad) for the models that need a finite one: the value, and for a joint at
    /// the bound [`RIGID_STIFFNESS_FACTOR`] times the stiffest known joint (rigid, as in
    /// [`JointStiffness::compliances`]).
    pub fn finite_stiffness(&self) -> DVector<f64> {
        let known = |i: usize| self.values[i].filter(|_| !self.is_at_bound(i));
        let stiffest = (0..self.values.len())
            .filter_map(known)
            .fold(0.0, f64::max)
            .max(1.0);
        DVector::from_iterator(
            self.values.len(),
            (0..self.values.len()).map(|i| known(i).unwrap_or(RIGID_STIFFNESS_FACTOR * stiffest)),
        )
    }
}

/// The optimum of one criterion on the self-motion manifold.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CriterionOptimum {
    /// `offdiag` or `mismatch`.
    pub criterion: String,
    /// Optimal posture (rad).
    #[serde(with = "row_major")]
    pub q: DVector<f64>,
    /// Criterion value there.
    pub value: f64,
    /// At the start posture.
    pub start_value: f64,
    /// Predicted Kx at the optimum (N/m; series compliance of the joint stiffness used).
    #[serde(with = "row_major")]
    pub kx_predicted: DMatrix<f64>,
    /// Self-motion coordinate of the optimum (rad).
    pub self_motion_coordinate: Option<f64>,
    /// The criterion along the traced self-motion curve (arc length rad, value), for redundancy 1.
    pub curve: Option<Vec<(f64, f64)>>,
}

/// The null-space optimum of a TCP point for a desired Kxd.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Optimum {
    /// Desired TCP stiffness (N/m).
    #[serde(with = "row_major")]
    pub kxd: DMatrix<f64>,
    /// One optimum per criterion.
    pub optima: Vec<CriterionOptimum>,
    /// The optimum measured: a recording made at it (`--verify FILE`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verified: Option<VerifiedOptimum>,
}

/// The optimum measured, against what the identification predicts there.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct VerifiedOptimum {
    /// The recording at the optimum.
    pub file: String,
    /// The posture measured (rad).
    #[serde(with = "row_major")]
    pub q: DVector<f64>,
    /// Its largest joint distance from the mismatch criterion's optimum (rad).
    pub distance_rad: f64,
    /// Kx the identified joint stiffness predicts at the measured posture, for its loads (N/m).
    #[serde(with = "row_major")]
    pub kx_predicted: DMatrix<f64>,
    /// Standard errors of that prediction, propagated from the identified stiffness's (N/m).
    #[serde(with = "row_major")]
    pub kx_predicted_stderr: DMatrix<f64>,
    /// Kx measured there (N/m).
    #[serde(with = "row_major")]
    pub kx_measured: DMatrix<f64>,
    /// Its standard errors (N/m).
    #[serde(with = "row_major")]
    pub kx_measured_stderr: DMatrix<f64>,
    /// ‖measured − predicted‖ / ‖predicted‖ (Frobenius).
    pub error_rel: f64,
    /// ‖measured − Kxd‖ / ‖Kxd‖.
    pub kxd_error_rel: f64,
    /// Every entry of the measured Kx within 1.96 combined standard errors of the prediction.
    pub prediction_within_interval: bool,
    /// Every entry of Kxd within 1.96 standard errors of the measured Kx.
    pub kxd_within_interval: bool,
}

/// Measured against predicted over all files.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Comparison {
    /// Every posture of every file.
    pub postures: Vec<ComparedPosture>,
    /// The joint stiffness used for the predictions.
    pub joint_stiffness: JointStiffness,
    /// Null-space optimum, when a Kxd was given.
    pub optimum: Option<Optimum>,
    /// Robot used.
    pub robot: String,
    /// Task coordinates.
    pub task: String,
    /// Warnings of all files, each prefixed with its file.
    pub warnings: Vec<String>,
}

/// A fitted posture, as `analyze live` reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LivePosture {
    /// The fit, exactly as `analyze fit` gives it on the recording.
    #[serde(flatten)]
    pub fit: PostureFit,
    /// What the fit warns about (the file's rules).
    pub posture_warnings: Vec<String>,
    /// How it was segmented: `events` or `automatic`.
    pub segmentation: String,
    /// Stamp of the end of its last zero plateau (ns).
    pub closed_at_ns: i64,
    /// From the arrival of the sample that ended the posture to this result (ms).
    pub latency_ms: f64,
}

/// The predicted Kx at a point of the self-motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpcomingPrediction {
    /// Self-motion coordinate (rad), where the robot has one.
    pub self_motion_coordinate: Option<f64>,
    /// Joint vector (rad).
    #[serde(with = "row_major")]
    pub q: DVector<f64>,
    /// Predicted Kx (N/m) with the joint stiffness of the comparison.
    #[serde(with = "row_major")]
    pub kx_predicted: DMatrix<f64>,
}

/// The comparison with the model over the postures so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveIdentification {
    /// Postures the identification is made from.
    pub postures: usize,
    /// Predictions, identification (with its identifiability) and optimum, as `analyze compare`.
    pub comparison: Comparison,
    /// The prediction along the self-motion through the last posture, where the postures still to
    /// come lie.
    pub upcoming: Vec<UpcomingPrediction>,
}

/// One thing `analyze live` reports: a line of its `--json`, which `acquire run` reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum LiveEvent {
    /// A load's hold and the zero plateau after it have been seen: the operator may go on.
    LoadDone {
        /// The posture.
        posture: usize,
        /// The load step's label (`x+`).
        label: String,
        /// How long the force was held within 3 % of its level (s).
        hold_s: f64,
    },
    /// A posture was fitted.
    PostureFitted(Box<LivePosture>),
    /// The comparison with the model was updated.
    IdentificationUpdated(Box<LiveIdentification>),
    /// A posture at the optimum (`--verify-from`) measured against the identification before it.
    OptimumVerified(Box<VerifiedOptimum>),
    /// Something the operator should know now.
    Warning {
        /// Posture concerned, if any.
        posture: Option<usize>,
        /// What is wrong and what to do.
        message: String,
    },
}

#[cfg(test)]
mod tests {
    use nalgebra::{dmatrix, dvector};

    use super::*;

    #[test]
    fn matrices_are_written_row_major_and_read_back() {
        let fit = PostureFit {
            q: dvector![0.5, -1.0],
            kx: dmatrix![1.0, 2.0; 3.0, 4.0],
            ..PostureFit::default()
        };
        let json = serde_json::to_value(&fit).unwrap();
        assert_eq!(json["kx"], serde_json::json!([[1.0, 2.0], [3.0, 4.0]]));
        assert_eq!(json["q"], serde_json::json!([0.5, -1.0]));
        assert_eq!(json["kx_stderr"], serde_json::json!([]));
        let back: PostureFit = serde_json::from_value(json).unwrap();
        assert_eq!(back, fit);
    }

    #[test]
    fn a_load_written_before_the_settling_test_reads_as_used_from_its_start() {
        let old: LoadPoint = serde_json::from_str(
            r#"{"label": "x+", "force_n": [40.0], "displacement_m": [1e-3], "samples": 500}"#,
        )
        .unwrap();
        assert_eq!((old.settled_after_s, old.zero_settled_after_s), (0.0, 0.0));
        assert_eq!(old.timing, None);
    }

    #[test]
    fn a_joint_at_the_bound_is_rigid_for_every_consumer() {
        let js = JointStiffness {
            values: vec![Some(2.0e4), None, Some(5.0e3)],
            at_bound: vec![1],
            ..JointStiffness::default()
        };
        assert!(js.is_at_bound(1) && !js.is_at_bound(0) && !js.is_at_bound(2));
        assert_eq!(js.compliances(), dvector![5e-5, 0.0, 2e-4]);
        assert_eq!(
            js.finite_stiffness(),
            dvector![2.0e4, RIGID_STIFFNESS_FACTOR * 2.0e4, 5.0e3]
        );
        // Results written before `at_bound` existed: a null value is at the bound all the same.
        let old: JointStiffness = serde_json::from_str(
            r#"{"values": [1.0, null], "stderr": [null, null], "source": "identified"}"#,
        )
        .unwrap();
        assert!(old.is_at_bound(1));
        assert_eq!(old.compliances(), dvector![1.0, 0.0]);
        assert_eq!(old.finite_stiffness(), dvector![1.0, RIGID_STIFFNESS_FACTOR]);
        assert!(JointStiffness::nominal(&dvector![3.0, 4.0]).at_bound.is_empty());
    }

    #[test]
    fn the_leave_one_out_fields_are_written_and_old_results_still_read() {
        let p = ComparedPosture {
            kx_predicted_loo: Some(dmatrix![7.0]),
            error_rel_loo: Some(0.25),
            ..ComparedPosture::default()
        };
        let json = serde_json::to_value(&p).unwrap();
        assert_eq!(json["kx_predicted_loo"], serde_json::json!([[7.0]]));
        assert_eq!(json["error_rel_loo"], 0.25);
        let mut old = json.clone();
        let obj = old.as_object_mut().unwrap();
        obj.remove("kx_predicted_loo");
        obj.remove("error_rel_loo");
        let back: ComparedPosture = serde_json::from_value(old).unwrap();
        assert_eq!(back.kx_predicted_loo, None);
        assert_eq!(back.error_rel_loo, None);
    }

    #[test]
    fn ragged_rows_are_an_error() {
        let err = serde_json::from_str::<Optimum>(r#"{"kxd": [[1.0, 2.0], [3.0]], "optima": []}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("row 1 has 1 values"), "{err}");
    }

    #[test]
    fn a_compared_posture_flattens_its_fit_and_infinity_survives() {
        let p = ComparedPosture {
            file: "a.mcap".into(),
            kx_true: Some(dmatrix![5.0]),
            ..ComparedPosture::default()
        };
        let json = serde_json::to_value(&p).unwrap();
        assert_eq!(json["index"], 0);
        assert_eq!(json["kx_true"], serde_json::json!([[5.0]]));
        assert_eq!(serde_json::from_value::<ComparedPosture>(json).unwrap(), p);
        let id: Identifiability = serde_json::from_str(
            r#"{"rank": 1, "condition": 2.0, "relative_stderr": [0.1, null], "poorly_observed": ["j2"]}"#,
        )
        .unwrap();
        assert_eq!(id.relative_stderr[1], f64::INFINITY);
        assert_eq!(id.to_string(), "rank 1, condition 2.00, poorly observed: j2");
    }
}
