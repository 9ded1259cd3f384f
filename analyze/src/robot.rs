//! Resolving `--robot PRESET|FILE` into a model robot.

use std::path::Path;

use nullstiff_model::{Preset, Robot, RobotFile};

use crate::error::{AnalyzeError, Result};

/// A preset name, or a path to a robot file (TOML) whose URDF path is relative to the file.
pub fn load_robot(spec: &str) -> Result<Robot> {
    let path = Path::new(spec);
    if Preset::find(spec).is_ok() || !(path.exists() || spec.ends_with(".toml")) {
        return Ok(Robot::preset(spec)?);
    }
    let read = |p: &Path| {
        std::fs::read_to_string(p).map_err(|source| AnalyzeError::RobotFile {
            path: p.display().to_string(),
            source,
        })
    };
    let file = RobotFile::parse(&read(path)?)?;
    let urdf = match file.urdf_path() {
        Some(rel) => Some(read(&path.parent().unwrap_or(Path::new(".")).join(rel))?),
        None => None,
    };
    Ok(file.build(urdf.as_deref())?)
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
