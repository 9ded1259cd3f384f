//! The trial configuration: postures, load protocol, joint stiffness, sensor and clock models, rates.
//! Every field has a default (the paper's experiment); a TOML file overrides any of them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DatasetsError, Result, io_error};
// The sensor, clock and rate models are written into the ground truth as they are configured: one
// type for both, kept beside the ground truth in schemas.
pub use nullstiff_schemas::metadata::{Clock, EncoderSide, Rates, Sensors};
use nullstiff_schemas::plan::Plan;

/// Everything that defines a synthetic trial besides the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrialConfig {
    /// Number of null-space postures (ignored when `explicit_postures` is set).
    pub postures: usize,
    /// Reference posture whose TCP point fixes the self-motion manifold (rad); a default per robot.
    pub q0_rad: Option<Vec<f64>>,
    /// Explicit postures (rad), used as given instead of sampling the manifold.
    pub explicit_postures: Option<Vec<Vec<f64>>>,
    /// Largest accepted condition number σ_max/σ_min of J at a chosen posture.
    pub max_condition: f64,
    /// Smallest joint-space distance ‖q_i − q_j‖ between two chosen postures (rad); planning fails
    /// when the acceptable part of the self-motion cannot hold `postures` this far apart.
    pub min_posture_separation_rad: f64,
    /// True diagonal joint stiffness (N·m/rad); the robot's nominal one when absent.
    pub joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    /// Coulomb friction torque τ_c per joint (N·m); empty for none. Each joint's deflection then
    /// lags the frictionless one by up to τ_c/k (a play operator), so an unloaded plateau after a load
    /// keeps a set.
    pub joint_friction_nm: Vec<f64>,
    /// Backlash per joint, the full width b of its dead band (rad); empty for none. A play of
    /// radius b/2 on the link position, in series with the friction.
    pub joint_backlash_rad: Vec<f64>,
    /// Load protocol.
    pub protocol: Protocol,
    /// Sensor noise models.
    pub sensors: Sensors,
    /// Clock effects.
    pub clock: Clock,
    /// Publishing rates.
    pub rates: Rates,
    /// Seed of every random stream.
    pub seed: u64,
    /// Source stamp of the trial start (ns since the Unix epoch); fixed so output is reproducible.
    pub start_ns: u64,
    /// The dynamic mode (`[dynamics]`): the joints are position servos on the arm's rigid-body
    /// dynamics, integrated in time. Without it every sample is the exact static equilibrium.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<Dynamics>,
}

impl Default for TrialConfig {
    fn default() -> Self {
        Self {
            postures: 4,
            q0_rad: None,
            explicit_postures: None,
            max_condition: 25.0,
            min_posture_separation_rad: 0.2,
            joint_stiffness_nm_per_rad: None,
            joint_friction_nm: Vec::new(),
            joint_backlash_rad: Vec::new(),
            protocol: Protocol::default(),
            sensors: Sensors::default(),
            clock: Clock::default(),
            rates: Rates::default(),
            seed: 1,
            // 2026-01-01T00:00:00Z
            start_ns: 1_767_225_600_000_000_000,
            dynamics: None,
        }
    }
}

/// The servo damping ratio ζ of the dynamic mode when none is configured. A joint position servo is
/// tuned under critical damping for a brisk response with little overshoot: ζ ≈ 0.4–0.7 is the
/// usual range, and 0.5 its middle. On `iiwa14` (its nominal joint stiffness) with 0.5 s ramps a hold
/// then starts 2–3 % short of its static displacement and the ramps' viscous loops are 4–5 % of the
/// displacement wide; the 11–16 % loops of issue 31's reference rigs take ζ ≈ 1.5 on this arm.
pub const DEFAULT_DAMPING_RATIO: f64 = 0.5;

/// The dynamic mode: every joint is a position servo with the trial's joint stiffness K as its
/// gain, a damping D and gravity feed-forward at the command,
/// τ = K (q_cmd − q) + D (q̇_cmd − q̇) + g(q_cmd), driving the arm's rigid-body dynamics
/// M(q) q̈ + C(q, q̇) q̇ + g(q) = τ + J(q)ᵀ F. At rest this is the static equilibrium of the
/// quasi-static mode, so the static truth holds for settled samples. The robot needs link inertials.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dynamics {
    /// Servo damping as a ratio ζ to critical, one value for every joint or one per joint:
    /// d_i = 2 ζ_i √(k_i M_ii(q)) at each posture's commanded q. [`DEFAULT_DAMPING_RATIO`] when
    /// neither this nor `damping_nms_per_rad` is set.
    #[serde(
        deserialize_with = "one_or_per_joint",
        skip_serializing_if = "Option::is_none"
    )]
    pub damping_ratio: Option<Vec<f64>>,
    /// Servo damping per joint (N·m·s/rad), the same at every posture; instead of `damping_ratio`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_nms_per_rad: Option<Vec<f64>>,
    /// Integration step (s). By default 1/20 of the shortest servo period over the postures, and at
    /// most 1 ms; a step above 1/10 of that period is refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_s: Option<f64>,
}

/// One number for every joint (a list of one) or a list of one per joint.
fn one_or_per_joint<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> std::result::Result<Option<Vec<f64>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged, expecting = "a number, or a list of numbers with one per joint")]
    enum OneOrPerJoint {
        One(f64),
        PerJoint(Vec<f64>),
    }
    Ok(Some(match OneOrPerJoint::deserialize(deserializer)? {
        OneOrPerJoint::One(v) => vec![v],
        OneOrPerJoint::PerJoint(v) => v,
    }))
}

/// The load protocol at each posture: a zero plateau, then for each load a ramp up, a hold and a ramp
/// back, each followed by a zero plateau. Moves between postures are self-motions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Protocol {
    /// Which load set to build when `loads` is empty.
    pub preset: ProtocolPreset,
    /// Loads, in order; when not empty they are used as given and `preset` is ignored.
    pub loads: Vec<Load>,
    /// Magnitude F of the preset loads (N).
    pub force_n: f64,
    /// Ramp duration (s).
    pub ramp_s: f64,
    /// Hold duration (s).
    pub hold_s: f64,
    /// Zero-load plateau duration (s).
    pub zero_s: f64,
    /// Self-motion between postures (s).
    pub move_s: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            preset: ProtocolPreset::Symmetric,
            loads: Vec::new(),
            force_n: 40.0,
            ramp_s: 0.5,
            hold_s: 2.0,
            zero_s: 1.0,
            move_s: 2.0,
        }
    }
}

/// The built-in load sets, along each task position axis in the order x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProtocolPreset {
    /// One-sided, as in the paper's Fig. 11: +F along each axis (x+, y+, z+).
    Paper,
    /// Both ways: +F, then −F along each axis (x+, x−, y+, y−, z+, z−).
    #[default]
    Symmetric,
    /// Both ways with unequal magnitudes: +F, −F/2 along x; +F, −0.75 F along y; +F, −F/2 along z.
    Asymmetric,
}

impl ProtocolPreset {
    /// Every preset, in the order the help lists them.
    pub const ALL: [ProtocolPreset; 3] = [Self::Paper, Self::Symmetric, Self::Asymmetric];

    /// The name used in TOML, on the command line and in the ground truth.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Symmetric => "symmetric",
            Self::Asymmetric => "asymmetric",
        }
    }

    /// The signed magnitudes (as multiples of F) of the loads along task position axis `axis`
    /// (0 x, 1 y, 2 z), in order.
    pub fn multiples(self, axis: usize) -> &'static [f64] {
        match (self, axis) {
            (Self::Paper, _) => &[1.0],
            (Self::Symmetric, _) => &[1.0, -1.0],
            (Self::Asymmetric, 1) => &[1.0, -0.75],
            (Self::Asymmetric, _) => &[1.0, -0.5],
        }
    }
}

impl std::str::FromStr for ProtocolPreset {
    type Err = DatasetsError;

    fn from_str(text: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|p| p.name() == text).ok_or_else(|| {
            DatasetsError::Config(format!(
                "unknown protocol preset `{text}`; expected one of paper, symmetric, asymmetric"
            ))
        })
    }
}

/// One load step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Load {
    /// Label in trial events, e.g. `x+`.
    pub label: String,
    /// Force at the TCP in the base frame (N).
    pub force_n: [f64; 3],
}

/// Values given beside a configuration file (on the command line) that take precedence over it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrialOverrides {
    /// Number of null-space postures.
    pub postures: Option<usize>,
    /// Seed of the noise.
    pub seed: Option<u64>,
    /// Load magnitude of the preset protocol (N).
    pub force_n: Option<f64>,
    /// Load-set preset.
    pub protocol: Option<ProtocolPreset>,
    /// No sensor noise and perfect clocks.
    pub ideal: bool,
}

/// A committed trial configuration, selectable by name (`datasets generate --preset NAME`), with the
/// robot it is made for. The files are in `datasets/presets/`, built into the binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialPreset {
    /// The name on the command line.
    pub name: &'static str,
    /// The robot preset it is made for (`--robot` overrides it).
    pub robot: &'static str,
    /// What it is, in a few words.
    pub about: &'static str,
    /// The configuration, as TOML.
    pub toml: &'static str,
}

/// The committed trial presets.
pub const TRIAL_PRESETS: [TrialPreset; 2] = [
    TrialPreset {
        name: "dynamic-iiwa14",
        robot: "iiwa14",
        about: "7-DOF position servos with inertia, damping and gravity; 4 postures, ±30 N, 0.5 s ramps, 2 s holds",
        toml: include_str!("../presets/dynamic-iiwa14.toml"),
    },
    TrialPreset {
        name: "dynamic-iiwa14-paper",
        robot: "iiwa14",
        about: "as dynamic-iiwa14 with the paper's one-sided loads, +30 N along x, y and z",
        toml: include_str!("../presets/dynamic-iiwa14-paper.toml"),
    },
];

impl TrialPreset {
    /// The preset called `name`.
    pub fn named(name: &str) -> Result<&'static Self> {
        TRIAL_PRESETS.iter().find(|p| p.name == name).ok_or_else(|| {
            let names: Vec<&str> = TRIAL_PRESETS.iter().map(|p| p.name).collect();
            DatasetsError::Config(format!(
                "unknown trial preset `{name}`; expected one of {}",
                names.join(", ")
            ))
        })
    }

    /// Its configuration with `overrides` applied.
    pub fn config(&self, overrides: &TrialOverrides) -> Result<TrialConfig> {
        let config = TrialConfig::from_toml(self.toml)
            .map_err(|e| DatasetsError::Config(format!("trial preset `{}`: {e}", self.name)))?;
        Ok(config.with_overrides(overrides))
    }
}

impl TrialConfig {
    /// The configuration in the TOML file at `path` (the defaults without one), with `overrides` applied.
    pub fn from_config(path: Option<&Path>, overrides: &TrialOverrides) -> Result<Self> {
        let config = match path {
            Some(path) => Self::from_toml(&std::fs::read_to_string(path).map_err(io_error(path))?)?,
            None => Self::default(),
        };
        Ok(config.with_overrides(overrides))
    }

    /// This configuration with the values given beside it applied.
    pub fn with_overrides(self, overrides: &TrialOverrides) -> Self {
        let mut config = self;
        if let Some(n) = overrides.postures {
            config.postures = n;
        }
        if let Some(s) = overrides.seed {
            config.seed = s;
        }
        if let Some(f) = overrides.force_n {
            config.protocol.force_n = f;
        }
        if let Some(preset) = overrides.protocol {
            config.protocol.preset = preset;
        }
        if overrides.ideal {
            config = config.ideal();
        }
        config
    }

    /// This configuration running `plan` (`analyze plan --out`): its postures, its loads and their
    /// timing. The sensors stay this configuration's: a plan assumes noise, a rig has its own.
    pub fn with_plan(mut self, plan: &Plan) -> Self {
        self.explicit_postures = Some(plan.postures.iter().map(|p| p.q.clone()).collect());
        self.postures = plan.postures.len();
        self.protocol.loads = plan
            .loads
            .iter()
            .map(|l| Load {
                label: l.label.clone(),
                force_n: l.force_n,
            })
            .collect();
        self.protocol.hold_s = plan.timing.hold_s;
        self.protocol.ramp_s = plan.timing.ramp_s;
        self.protocol.zero_s = plan.timing.zero_s;
        self
    }

    /// Reads a plan file (TOML, `analyze plan --out`).
    pub fn read_plan(path: &Path) -> Result<Plan> {
        let text = std::fs::read_to_string(path).map_err(io_error(path))?;
        Plan::parse(&text).map_err(|e| DatasetsError::Config(format!("{}: {e}", path.display())))
    }

    /// Parses a TOML configuration; absent fields keep their defaults.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| DatasetsError::Config(e.to_string()))
    }

    /// A noise-free, perfectly clocked variant (for tests and ground-truth checks).
    pub fn ideal(mut self) -> Self {
        self.sensors = Sensors::ideal();
        self.clock = Clock::ideal();
        self
    }

    /// Rejects values that cannot make a trial.
    pub fn validate(&self) -> Result<()> {
        let p = &self.protocol;
        let positive = [
            ("protocol.ramp_s", p.ramp_s),
            ("protocol.hold_s", p.hold_s),
            ("protocol.zero_s", p.zero_s),
            ("rates.wrench_hz", self.rates.wrench_hz),
            ("rates.joint_state_hz", self.rates.joint_state_hz),
            ("rates.tracker_hz", self.rates.tracker_hz),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(DatasetsError::Config(format!("{name} must be > 0, got {v}")));
            }
        }
        if !(p.move_s.is_finite() && p.move_s >= 0.0) {
            return Err(DatasetsError::Config(format!(
                "protocol.move_s must be ≥ 0, got {}",
                p.move_s
            )));
        }
        if !(0.0..1.0).contains(&self.clock.dropout_probability) {
            return Err(DatasetsError::Config(
                "clock.dropout_probability must be in [0, 1)".into(),
            ));
        }
        for (name, phi) in [
            ("sensors.force_noise_ar1", self.sensors.force_noise_ar1),
            ("sensors.tracker_noise_ar1", self.sensors.tracker_noise_ar1),
        ] {
            if !(phi.is_finite() && phi.abs() < 1.0) {
                return Err(DatasetsError::Config(format!(
                    "{name} must be in (−1, 1) for a stationary AR(1), got {phi}"
                )));
            }
        }
        for (name, values) in [
            ("joint_friction_nm", &self.joint_friction_nm),
            ("joint_backlash_rad", &self.joint_backlash_rad),
        ] {
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
                return Err(DatasetsError::Config(format!("{name} must be ≥ 0, got {v}")));
            }
        }
        let sep = self.min_posture_separation_rad;
        if !(sep.is_finite() && sep >= 0.0) {
            return Err(DatasetsError::Config(format!(
                "min_posture_separation_rad must be ≥ 0, got {sep}"
            )));
        }
        if self.postures == 0 && self.explicit_postures.is_none() {
            return Err(DatasetsError::Config(
                "postures must be ≥ 1 when explicit_postures is not given".into(),
            ));
        }
        if let Some(d) = &self.dynamics {
            self.validate_dynamics(d)?;
        }
        Ok(())
    }

    /// The checks of `[dynamics]` that need no robot (the robot's are made when the trial is planned).
    fn validate_dynamics(&self, d: &Dynamics) -> Result<()> {
        for (name, values) in [
            ("dynamics.damping_ratio", &d.damping_ratio),
            ("dynamics.damping_nms_per_rad", &d.damping_nms_per_rad),
        ] {
            let Some(values) = values else { continue };
            if values.is_empty() {
                return Err(DatasetsError::Config(format!(
                    "{name} is empty; give one value or one per joint"
                )));
            }
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(DatasetsError::Config(format!(
                    "{name} must be > 0 (a servo without damping never settles), got {v}"
                )));
            }
        }
        if d.damping_ratio.is_some() && d.damping_nms_per_rad.is_some() {
            return Err(DatasetsError::Config(
                "dynamics.damping_ratio and dynamics.damping_nms_per_rad both set; give one".into(),
            ));
        }
        if let Some(step) = d.step_s
            && !(step.is_finite() && step > 0.0)
        {
            return Err(DatasetsError::Config(format!(
                "dynamics.step_s must be > 0, got {step}"
            )));
        }
        // The play operator is a quasi-static model of friction: it has no state in time to put
        // into the equations of motion (stick–slip would need a friction model of its own).
        let has = |v: &[f64]| v.iter().any(|&x| x > 0.0);
        if has(&self.joint_friction_nm) || has(&self.joint_backlash_rad) {
            return Err(DatasetsError::Config(
                "[dynamics] does not simulate joint friction or backlash (their play operator is \
                 quasi-static); leave joint_friction_nm and joint_backlash_rad empty, or drop \
                 [dynamics] for a quasi-static trial with friction"
                    .into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toml_error(text: &str) -> String {
        TrialConfig::from_toml(text).unwrap_err().to_string()
    }

    #[test]
    fn parse_errors_name_the_field() {
        let e = toml_error("[protocol]\nhold_s = \"long\"\n");
        assert!(e.contains("hold_s"), "{e}");
        let e = toml_error("[sensors]\nforce_noise = 0.1\n");
        assert!(e.contains("force_noise"), "{e}");
        let e = toml_error("seed = -3\n");
        assert!(e.contains("seed"), "{e}");
        let e = toml_error("[sensors]\nencoder_side = \"elbow\"\n");
        assert!(e.contains("encoder_side") && e.contains("elbow"), "{e}");
    }

    #[test]
    fn absent_fields_keep_their_defaults() {
        let c = TrialConfig::from_toml("postures = 2\n[protocol]\nhold_s = 3.0\n").unwrap();
        let mut expected = TrialConfig {
            postures: 2,
            ..TrialConfig::default()
        };
        expected.protocol.hold_s = 3.0;
        assert_eq!(c, expected);
    }

    #[test]
    fn every_new_key_reads_from_toml() {
        let c = TrialConfig::from_toml(
            "min_posture_separation_rad = 0.3\njoint_friction_nm = [2.0, 1.0, 0.5]\n\
             joint_backlash_rad = [1e-4, 0.0, 0.0]\n[protocol]\npreset = \"asymmetric\"\n\
             hold_s = 20.0\nramp_s = 5.0\n[sensors]\ntracker_noise_ar1 = 0.95\nforce_noise_ar1 = 0.5\n",
        )
        .unwrap();
        assert_eq!(c.min_posture_separation_rad, 0.3);
        assert_eq!(c.joint_friction_nm, vec![2.0, 1.0, 0.5]);
        assert_eq!(c.joint_backlash_rad, vec![1e-4, 0.0, 0.0]);
        assert_eq!(c.protocol.preset, ProtocolPreset::Asymmetric);
        assert_eq!((c.protocol.hold_s, c.protocol.ramp_s), (20.0, 5.0));
        assert_eq!(
            (c.sensors.tracker_noise_ar1, c.sensors.force_noise_ar1),
            (0.95, 0.5)
        );
        assert!(c.validate().is_ok());
        let e = toml_error("[protocol]\npreset = \"one-sided\"\n");
        assert!(e.contains("preset") && e.contains("one-sided"), "{e}");
        assert_eq!("paper".parse::<ProtocolPreset>().unwrap(), ProtocolPreset::Paper);
        let e = "both".parse::<ProtocolPreset>().unwrap_err().to_string();
        assert!(e.contains("both") && e.contains("asymmetric"), "{e}");
    }

    #[test]
    fn the_example_configuration_reads_and_validates() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/rig_effects.toml");
        let c = TrialConfig::from_config(Some(&path), &TrialOverrides::default()).unwrap();
        c.validate().unwrap();
        assert_eq!(c.protocol.preset, ProtocolPreset::Paper);
        assert_eq!(c.sensors.tracker_noise_ar1, 0.95);
        assert_eq!(c.joint_friction_nm.len(), 3);
    }

    #[test]
    fn validation_names_the_bad_field() {
        let bad = |edit: fn(&mut TrialConfig), field: &str| {
            let mut c = TrialConfig::default();
            edit(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "`{e}` does not name {field}");
        };
        bad(|c| c.protocol.ramp_s = 0.0, "protocol.ramp_s");
        bad(|c| c.protocol.zero_s = f64::NAN, "protocol.zero_s");
        bad(|c| c.rates.tracker_hz = -1.0, "rates.tracker_hz");
        bad(|c| c.protocol.move_s = -1.0, "protocol.move_s");
        bad(|c| c.clock.dropout_probability = 1.0, "clock.dropout_probability");
        bad(|c| c.postures = 0, "postures");
        bad(|c| c.sensors.tracker_noise_ar1 = 1.0, "sensors.tracker_noise_ar1");
        bad(
            |c| c.sensors.force_noise_ar1 = f64::NAN,
            "sensors.force_noise_ar1",
        );
        bad(|c| c.joint_friction_nm = vec![1.0, -0.5], "joint_friction_nm");
        bad(
            |c| c.joint_backlash_rad = vec![f64::INFINITY],
            "joint_backlash_rad",
        );
        bad(
            |c| c.min_posture_separation_rad = -0.1,
            "min_posture_separation_rad",
        );
        assert!(TrialConfig::default().validate().is_ok());
        // Moves may be instantaneous.
        let mut c = TrialConfig::default();
        c.protocol.move_s = 0.0;
        assert!(c.validate().is_ok());
    }

    #[test]
    fn the_dynamics_section_reads_one_damping_ratio_or_one_per_joint() {
        assert_eq!(TrialConfig::from_toml("postures = 2\n").unwrap().dynamics, None);
        let c = TrialConfig::from_toml("[dynamics]\n").unwrap();
        assert_eq!(c.dynamics, Some(Dynamics::default()));
        let c = TrialConfig::from_toml("[dynamics]\ndamping_ratio = 0.7\nstep_s = 1e-4\n").unwrap();
        let d = c.dynamics.unwrap();
        assert_eq!((d.damping_ratio, d.step_s), (Some(vec![0.7]), Some(1e-4)));
        let c = TrialConfig::from_toml("[dynamics]\ndamping_ratio = [0.5, 1, 0.6]\n").unwrap();
        assert_eq!(c.dynamics.unwrap().damping_ratio, Some(vec![0.5, 1.0, 0.6]));
        let c = TrialConfig::from_toml("[dynamics]\ndamping_nms_per_rad = [10.0, 5.0]\n").unwrap();
        assert_eq!(c.dynamics.unwrap().damping_nms_per_rad, Some(vec![10.0, 5.0]));
        let e = toml_error("[dynamics]\ndamping_ratio = \"high\"\n");
        assert!(e.contains("damping_ratio") && e.contains("one per joint"), "{e}");
        let e = toml_error("[dynamics]\ndamping = 0.5\n");
        assert!(e.contains("damping"), "{e}");
    }

    #[test]
    fn bad_dynamics_are_refused_with_the_field() {
        let bad = |dynamics: Dynamics, edit: fn(&mut TrialConfig), field: &str| {
            let mut c = TrialConfig {
                dynamics: Some(dynamics),
                ..TrialConfig::default()
            };
            edit(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "`{e}` does not name {field}");
        };
        let ratio = |v: Vec<f64>| Dynamics {
            damping_ratio: Some(v),
            ..Dynamics::default()
        };
        bad(ratio(vec![0.0]), |_| {}, "dynamics.damping_ratio");
        bad(ratio(vec![0.5, f64::NAN]), |_| {}, "dynamics.damping_ratio");
        bad(ratio(vec![]), |_| {}, "dynamics.damping_ratio");
        bad(
            Dynamics {
                damping_nms_per_rad: Some(vec![-1.0]),
                ..Dynamics::default()
            },
            |_| {},
            "dynamics.damping_nms_per_rad",
        );
        bad(
            Dynamics {
                damping_nms_per_rad: Some(vec![1.0]),
                ..ratio(vec![0.5])
            },
            |_| {},
            "both set",
        );
        bad(
            Dynamics {
                step_s: Some(0.0),
                ..Dynamics::default()
            },
            |_| {},
            "dynamics.step_s",
        );
        bad(
            Dynamics::default(),
            |c| c.joint_backlash_rad = vec![1e-4],
            "joint_backlash_rad",
        );
        // Zero friction is no friction.
        let c = TrialConfig {
            dynamics: Some(Dynamics::default()),
            joint_friction_nm: vec![0.0; 7],
            ..TrialConfig::default()
        };
        assert!(c.validate().is_ok());
    }

    #[test]
    fn the_trial_presets_read_and_are_dynamic() {
        for preset in TRIAL_PRESETS {
            let c = preset.config(&TrialOverrides::default()).unwrap();
            c.validate().unwrap();
            assert!(c.dynamics.is_some(), "{}", preset.name);
            assert_eq!(
                (c.protocol.ramp_s, c.protocol.hold_s, c.protocol.force_n),
                (0.5, 2.0, 30.0)
            );
            assert_eq!(TrialPreset::named(preset.name).unwrap(), &preset);
        }
        assert_eq!(
            TrialPreset::named("dynamic-iiwa14-paper")
                .unwrap()
                .config(&TrialOverrides::default())
                .unwrap()
                .protocol
                .preset,
            ProtocolPreset::Paper
        );
        let e = TrialPreset::named("static").unwrap_err().to_string();
        assert!(e.contains("static") && e.contains("dynamic-iiwa14"), "{e}");
    }

    #[test]
    fn overrides_take_precedence_over_the_file() {
        let path =
            std::env::temp_dir().join(format!("nullstiff-datasets-config-{}.toml", std::process::id()));
        std::fs::write(&path, "postures = 2\nseed = 5\n[protocol]\nforce_n = 10.0\n").unwrap();
        let from_file = TrialConfig::from_config(Some(&path), &TrialOverrides::default()).unwrap();
        assert_eq!(
            (from_file.postures, from_file.seed, from_file.protocol.force_n),
            (2, 5, 10.0)
        );
        let overrides = TrialOverrides {
            postures: Some(3),
            seed: None,
            force_n: Some(20.0),
            protocol: Some(ProtocolPreset::Paper),
            ideal: true,
        };
        let merged = TrialConfig::from_config(Some(&path), &overrides).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(
            (merged.postures, merged.seed, merged.protocol.force_n),
            (3, 5, 20.0)
        );
        assert_eq!(merged.protocol.preset, ProtocolPreset::Paper);
        assert_eq!(merged.sensors, Sensors::ideal());
        assert_eq!(merged.clock, Clock::ideal());
        assert_eq!(
            TrialConfig::from_config(None, &TrialOverrides::default()).unwrap(),
            TrialConfig::default()
        );
        let missing = TrialConfig::from_config(Some(&path), &overrides)
            .unwrap_err()
            .to_string();
        assert!(missing.contains(&path.display().to_string()), "{missing}");
    }
}
