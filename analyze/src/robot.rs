//! Resolving `--robot PRESET|FILE` and parsing number lists from flags.

use nullstiff_model::{Robot, RobotDescription};

use crate::error::{AnalyzeError, Result};

/// A preset name or a path to a robot file (TOML); see [`RobotDescription::read`].
pub fn load_robot(spec: &str) -> Result<Robot> {
    Ok(RobotDescription::read(spec)?.into_robot())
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
