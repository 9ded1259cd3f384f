//! Robot files (TOML) and the built-in presets, which are robot files themselves.

use nalgebra::DVector;
use serde::Deserialize;

use crate::error::{ModelError, Result};
use crate::robot::{DhConvention, DhRow, Robot, TaskSpace, pose_to_isometry};

/// A robot file: a chain, the task coordinates, a tool offset and a nominal joint stiffness.
///
/// ```toml
/// name = "my-arm"
/// task = "xy"                                # subset of x, y, z, rx, ry, rz
/// nominal_joint_stiffness = [4e4, 2.5e4, 1.2e4]  # N·m/rad (N/m for prismatic joints)
/// [chain]
/// type = "planar"                            # or "dh" (rows, convention) or "urdf" (path, base_link, tip_link)
/// link_lengths_m = [0.36, 0.36, 0.155]
/// [tool]                                     # optional flange → TCP offset
/// xyz_m = [0.0, 0.0, 0.1]
/// rpy_rad = [0.0, 0.0, 0.0]
/// ```
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Robot name.
    pub name: String,
    /// Task coordinates, e.g. `xy`.
    pub task: String,
    /// Nominal diagonal joint stiffness.
    #[serde(default)]
    pub nominal_joint_stiffness: Option<Vec<f64>>,
    /// The kinematic chain.
    pub chain: ChainSpec,
    /// Optional tool offset.
    #[serde(default)]
    pub tool: Option<ToolSpec>,
}

/// The chain part of a robot file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ChainSpec {
    /// Planar revolute chain in the horizontal plane.
    Planar {
        /// Link lengths (m).
        link_lengths_m: Vec<f64>,
    },
    /// Denavit–Hartenberg rows.
    Dh {
        /// Standard or modified.
        #[serde(default)]
        convention: DhConvention,
        /// One row per joint.
        rows: Vec<DhRow>,
    },
    /// A URDF serial chain.
    Urdf {
        /// Path to the URDF, relative to the robot file.
        path: String,
        /// Base link name.
        base_link: String,
        /// Tip link name.
        tip_link: String,
    },
}

/// Tool offset flange → TCP.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ToolSpec {
    /// Translation (m).
    #[serde(default)]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw about fixed axes (rad).
    #[serde(default)]
    pub rpy_rad: [f64; 3],
}

impl RobotFile {
    /// Parses a robot file's text.
    pub fn parse(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| ModelError::RobotFile(e.to_string()))
    }

    /// The URDF path this file needs, if any (relative to the robot file).
    pub fn urdf_path(&self) -> Option<&str> {
        match &self.chain {
            ChainSpec::Urdf { path, .. } => Some(path),
            _ => None,
        }
    }

    /// Builds the robot; `urdf_text` is the content of [`RobotFile::urdf_path`] for URDF chains.
    pub fn build(&self, urdf_text: Option<&str>) -> Result<Robot> {
        let task = TaskSpace::parse(&self.task)?;
        let robot = match &self.chain {
            ChainSpec::Planar { link_lengths_m } => {
                let mut r = Robot::planar(self.name.clone(), link_lengths_m, task)?;
                r.name.clone_from(&self.name);
                r
            }
            ChainSpec::Dh { convention, rows } => Robot::dh(self.name.clone(), rows, *convention, task)?,
            ChainSpec::Urdf {
                path,
                base_link,
                tip_link,
            } => {
                let text = urdf_text.ok_or_else(|| {
                    ModelError::RobotFile(format!(
                        "the chain needs the URDF `{path}`, which was not supplied"
                    ))
                })?;
                let mut r = Robot::urdf(text, base_link, tip_link, task)?;
                r.name.clone_from(&self.name);
                r
            }
        };
        let robot = match &self.tool {
            Some(t) => robot.with_tool(pose_to_isometry(&t.xyz_m, &t.rpy_rad)),
            None => robot,
        };
        match &self.nominal_joint_stiffness {
            Some(k) => robot.with_nominal_joint_stiffness(DVector::from_column_slice(k)),
            None => Ok(robot),
        }
    }
}

/// A built-in robot: its name and the files that describe it.
#[derive(Debug, Clone, Copy)]
pub struct Preset {
    /// Preset name.
    pub name: &'static str,
    /// The robot file (TOML).
    pub robot_file: &'static str,
    /// The URDF it refers to, if any: (file name, text).
    pub urdf: Option<(&'static str, &'static str)>,
}

/// The URDF of the SIA10F kinematic skeleton.
pub const SIA10F_URDF: &str = include_str!("../robots/sia10f.urdf");

/// The URDF of the KUKA LBR iiwa 14, with link inertials.
pub const IIWA14_URDF: &str = include_str!("../robots/iiwa14.urdf");

/// All built-in presets.
pub const PRESETS: [Preset; 4] = [
    Preset {
        name: "mrr-r1",
        robot_file: include_str!("../robots/mrr-r1.toml"),
        urdf: None,
    },
    Preset {
        name: "sia10f-planar",
        robot_file: include_str!("../robots/sia10f-planar.toml"),
        urdf: None,
    },
    Preset {
        name: "sia10f",
        robot_file: include_str!("../robots/sia10f.toml"),
        urdf: Some(("sia10f.urdf", SIA10F_URDF)),
    },
    Preset {
        name: "iiwa14",
        robot_file: include_str!("../robots/iiwa14.toml"),
        urdf: Some(("iiwa14.urdf", IIWA14_URDF)),
    },
];

impl Preset {
    /// Looks a preset up by name.
    pub fn find(name: &str) -> Result<Self> {
        PRESETS
            .iter()
            .find(|p| p.name == name)
            .copied()
            .ok_or_else(|| ModelError::UnknownPreset {
                name: name.into(),
                known: PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            })
    }

    /// Builds the preset robot.
    pub fn robot(&self) -> Result<Robot> {
        RobotFile::parse(self.robot_file)?.build(self.urdf.map(|(_, text)| text))
    }
}

impl Robot {
    /// A built-in robot by name: `mrr-r1`, `sia10f-planar`, `sia10f` or `iiwa14`.
    pub fn preset(name: &str) -> Result<Self> {
        Preset::find(name)?.robot()
    }
}
