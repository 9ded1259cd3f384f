//! Resolving `--robot PRESET|FILE` and parsing number lists from flags.

pub use nullstiff_model::RobotSpec;
use nullstiff_model::{Robot, RobotDescription};

use crate::error::{AnalyzeError, Result};

/// A preset name, a path to a robot file (TOML) or a bare URDF with its tip; see
/// [`RobotDescription::read_spec`].
pub fn load_robot(spec: &RobotSpec) -> Result<Robot> {
    Ok(RobotDescription::read_spec(spec)?.into_robot())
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
