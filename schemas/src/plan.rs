//! A planned trial: the postures and loads `analyze plan` chooses, which `datasets generate --plan`
//! simulates and a rig runs, and what the plan predicts about the identification.

use serde::{Deserialize, Serialize};

use crate::results::IdentificationModel;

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
    /// One posture: the null-space optimum for a Kxd from an earlier trial's identification, to
    /// measure it (`analyze plan --optimum-of`).
    Optimum,
}

impl PlanCriterion {
    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::DOptimal => "d-optimal",
            Self::IOptimal => "i-optimal",
            Self::Optimum => "optimum",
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

/// What `analyze plan --like FILE` estimated from a previous recording: the tracker's noise (medians
/// over its postures and task coordinates, as the fit's noise model gives them), its rate, and the
/// load timing and magnitude (medians over its loads). `None` where the recording does not show it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanLike {
    /// The recording.
    pub file: String,
    /// Postures fitted.
    pub postures: usize,
    /// Loads fitted, over all postures.
    pub loads: usize,
    /// Tracker noise, stationary standard deviation per axis (m).
    pub tracker_noise_m: Option<f64>,
    /// AR(1) coefficient of the tracker noise per tracker sample.
    pub tracker_noise_ar1: Option<f64>,
    /// Tracker rate (Hz).
    pub tracker_hz: Option<f64>,
    /// Hold per load (s).
    pub hold_s: Option<f64>,
    /// Each ramp (s).
    pub ramp_s: Option<f64>,
    /// Each zero plateau between two loads (s).
    pub zero_s: Option<f64>,
    /// Load magnitude (N).
    pub force_n: Option<f64>,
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

impl Plan {
    /// A plan file's contents, checked: at least one posture, every posture with as many finite joint
    /// values, finite loads and timing. The error says what is wrong, with the key where there is one.
    pub fn parse(text: &str) -> Result<Self, String> {
        let plan: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        let n = plan
            .postures
            .first()
            .map(|p| p.q.len())
            .ok_or("the plan has no posture")?;
        for (i, posture) in plan.postures.iter().enumerate() {
            if posture.q.len() != n {
                return Err(format!(
                    "postures[{i}] has {} joints, postures[0] {n}",
                    posture.q.len()
                ));
            }
            if !posture
                .q
                .iter()
                .chain([&posture.coordinate])
                .all(|v| v.is_finite())
            {
                return Err(format!("postures[{i}] has a value that is not a finite number"));
            }
        }
        for (i, load) in plan.loads.iter().enumerate() {
            if !load.force_n.iter().all(|f| f.is_finite() && f.abs() <= 1e5) {
                return Err(format!("loads[{i}].force_n must be finite and within 100 kN"));
            }
        }
        let t = &plan.timing;
        for (key, value) in [("hold_s", t.hold_s), ("ramp_s", t.ramp_s), ("zero_s", t.zero_s)] {
            if !(value.is_finite() && value > 0.0 && value <= 3600.0) {
                return Err(format!("timing.{key} = {value} is not within (0, 3600] s"));
            }
        }
        Ok(plan)
    }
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
    /// What the planned postures predict, for the identification's model: the loads' geometric
    /// stiffness (and gravity's, for a robot with link inertials) in each posture's sensitivity.
    pub predicted: PlanPrediction,
    /// The identification model the prediction is for.
    pub identification_model: IdentificationModel,
    /// The even spread of as many postures along the same self-motion.
    pub baseline: PlanBaseline,
    /// Worst joint's predicted relative standard error, baseline over plan (above 1: the plan is
    /// better).
    pub worst_joint_ratio: f64,
    /// Candidates the postures were chosen from.
    pub candidates: usize,
    /// Timing and noise the prediction assumed.
    pub timing: PlanTiming,
    /// Where they, and the load magnitude, come from: `flags` (the flags and their defaults),
    /// `like:FILE` (estimated from a recording), or `like:FILE; flags: …` naming the values flags
    /// gave, `; defaults: …` those the recording did not show.
    pub timing_source: String,
    /// What `--like` estimated, beside what was used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub like: Option<PlanLike>,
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

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"
robot = "sia10f-planar"
criterion = "d-optimal"
loads = [{ label = "x+", force_n = [40.0, 0.0, 0.0] }]
postures = [{ q = [0.1, 0.2, 0.3], coordinate = 0.5 }, { q = [0.2, 0.3, 0.4], coordinate = 1.0 }]
timing = { hold_s = 3.0, ramp_s = 1.0, zero_s = 2.0, tracker_hz = 250.0, tracker_noise_m = 5e-6, tracker_noise_ar1 = 0.0 }
"#;

    #[test]
    fn a_plan_file_parses_and_every_inconsistency_is_named() {
        let plan = Plan::parse(PLAN).unwrap();
        assert_eq!(plan.postures.len(), 2);
        let bad = [
            (
                PLAN.replace("[0.2, 0.3, 0.4]", "[0.2, 0.3]"),
                "postures[1] has 2 joints",
            ),
            (
                PLAN.replace("[40.0, 0.0, 0.0]", "[1e9, 0.0, 0.0]"),
                "loads[0].force_n",
            ),
            (PLAN.replace("hold_s = 3.0", "hold_s = -1.0"), "timing.hold_s"),
            (
                PLAN.replace("coordinate = 0.5", "coordinate = nan"),
                "postures[0] has a value",
            ),
            (PLAN.replace("robot =", "robots ="), "unknown field"),
        ];
        for (text, why) in bad {
            let e = Plan::parse(&text).unwrap_err();
            assert!(e.contains(why), "{e}");
        }
    }
}
