//! A planned trial: the postures and loads `analyze plan` chooses, which `datasets generate --plan`
//! simulates and a rig runs, and what the plan predicts about the identification.

use serde::{Deserialize, Serialize};

/// What the postures are chosen for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanCriterion {
    /// The largest determinant of the joint compliances' information matrix: their joint confidence
    /// region is smallest.
    #[default]
    DOptimal,
    /// The smallest average variance of the predicted Kx along the self-motion, relative to its size:
    /// what the null-space optimum relies on.
    IOptimal,
}

impl PlanCriterion {
    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::DOptimal => "d-optimal",
            Self::IOptimal => "i-optimal",
        }
    }
}

/// One planned posture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedPosture {
    /// Joint positions (rad).
    pub q: Vec<f64>,
    /// Its coordinate along the self-motion (the model's self-motion coordinate, or the arc length
    /// from the TCP point's first posture, rad).
    pub coordinate: f64,
}

/// One planned load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedLoad {
    /// Label, e.g. `x+`.
    pub label: String,
    /// Force at the TCP in the base frame (N).
    pub force_n: [f64; 3],
}

/// The timing and noise a plan is predicted for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanTiming {
    /// Hold per load (s).
    pub hold_s: f64,
    /// Each ramp (s).
    pub ramp_s: f64,
    /// Each zero plateau (s).
    pub zero_s: f64,
    /// Tracker rate (Hz).
    pub tracker_hz: f64,
    /// Tracker noise, stationary standard deviation per axis (m).
    pub tracker_noise_m: f64,
    /// AR(1) coefficient of the tracker noise per sample.
    pub tracker_noise_ar1: f64,
}

/// A planned trial, as `--out plan.toml` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Robot preset or file the plan is for.
    pub robot: String,
    /// The tip link of a bare URDF robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_link: Option<String>,
    /// The criterion the postures were chosen by.
    pub criterion: PlanCriterion,
    /// Loads at every posture, in order.
    pub loads: Vec<PlannedLoad>,
    /// Postures, in the order to visit them.
    pub postures: Vec<PlannedPosture>,
    /// Timing and noise the prediction assumed.
    pub timing: PlanTiming,
}

/// The predicted relative standard errors of the joint stiffness for one posture set.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanPrediction {
    /// Per joint; `null` where the set cannot identify it.
    pub joint_relative_stderr: Vec<Option<f64>>,
    /// Condition number of the column-scaled information matrix's square root.
    pub condition: f64,
}

/// The evenly spread posture set a plan is compared with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanBaseline {
    /// Its postures.
    pub postures: Vec<PlannedPosture>,
    /// Per joint, as [`PlanPrediction::joint_relative_stderr`].
    pub joint_relative_stderr: Vec<Option<f64>>,
    /// Condition number, as [`PlanPrediction::condition`].
    pub condition: f64,
}

/// What `analyze plan --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanReport {
    /// Robot, as given.
    pub robot: String,
    /// The criterion.
    pub criterion: PlanCriterion,
    /// The planned postures.
    pub postures: Vec<PlannedPosture>,
    /// The loads.
    pub loads: Vec<PlannedLoad>,
    /// What the planned postures predict.
    pub predicted: PlanPrediction,
    /// The even spread of as many postures along the same self-motion.
    pub baseline: PlanBaseline,
    /// Worst joint's predicted relative standard error, baseline over plan (above 1: the plan is
    /// better).
    pub worst_joint_ratio: f64,
    /// Candidates the postures were chosen from.
    pub candidates: usize,
    /// Timing and noise the prediction assumed.
    pub timing: PlanTiming,
    /// What the planner warns about.
    pub warnings: Vec<String>,
}

impl PlanReport {
    /// The plan file of this report.
    pub fn plan(&self, tip_link: Option<String>) -> Plan {
        Plan {
            robot: self.robot.clone(),
            tip_link,
            criterion: self.criterion,
            loads: self.loads.clone(),
            postures: self.postures.clone(),
            timing: self.timing,
        }
    }
}
