//! `--robot PRESET|FILE`, the joint stiffness given or nominal, and number lists from flags.

use nalgebra::DVector;
pub use nullstiff_model::RobotSpec;
use nullstiff_model::{Robot, RobotDescription};

use crate::error::{AnalyzeError, Result};

/// A preset name, a path to a robot file (TOML) or a bare URDF with its tip; see
/// [`RobotDescription::read_spec`].
pub fn load_robot(spec: &RobotSpec) -> Result<Robot> {
    Ok(RobotDescription::read_spec(spec)?.into_robot())
}

/// The joint stiffness given, else the robot's nominal one (N·m/rad).
pub fn given_or_nominal(robot: &Robot, given: Option<&DVector<f64>>) -> Result<DVector<f64>> {
    match given {
        Some(k) => Ok(k.clone()),
        None => robot
            .nominal_joint_stiffness
            .clone()
            .ok_or(AnalyzeError::NoJointStiffness),
    }
}

/// Parses `1.0,2.5,-3` into numbers.
pub fn parse_numbers(flag: &'static str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|_| AnalyzeError::BadNumbers {
            flag,
            text: text.into(),
        })
}
