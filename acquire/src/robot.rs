//! `--robot PRESET|FILE`: the robot description files that go into a recording as attachments.

use std::path::Path;

use nullstiff_model::{Preset, RobotFile};
use nullstiff_schemas::metadata::{MEDIA_TYPE_TOML, MEDIA_TYPE_URDF};

use crate::error::{AcquireError, Result, io_error};

/// One description file: name (as attached, without the `robot_description/` prefix), media type,
/// contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DescriptionFile {
    /// File name.
    pub name: String,
    /// [`MEDIA_TYPE_TOML`] or [`MEDIA_TYPE_URDF`].
    pub media_type: &'static str,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// The files of a preset (`mrr-r1`, `sia10f-planar`, `sia10f`) or of a robot file (TOML) and the URDF
/// it refers to (relative to the file). The robot file is parsed, so a typo fails at start rather
/// than in the analysis.
pub fn robot_description(spec: &str) -> Result<Vec<DescriptionFile>> {
    let robot_error = |message: String| AcquireError::Robot {
        spec: spec.to_owned(),
        message,
    };
    if let Ok(preset) = Preset::find(spec) {
        let mut files = vec![DescriptionFile {
            name: format!("{spec}.toml"),
            media_type: MEDIA_TYPE_TOML,
            bytes: preset.robot_file.as_bytes().to_vec(),
        }];
        if let Some((name, text)) = preset.urdf {
            files.push(DescriptionFile {
                name: name.to_owned(),
                media_type: MEDIA_TYPE_URDF,
                bytes: text.as_bytes().to_vec(),
            });
        }
        return Ok(files);
    }
    let path = Path::new(spec);
    if !path.exists() {
        let presets: Vec<&str> = nullstiff_model::PRESETS.iter().map(|p| p.name).collect();
        return Err(robot_error(format!(
            "neither a preset ({}) nor an existing robot file",
            presets.join(", ")
        )));
    }
    let text = std::fs::read_to_string(path).map_err(io_error("read", path))?;
    let file = RobotFile::parse(&text).map_err(|e| robot_error(e.to_string()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "robot.toml".into());
    let mut files = vec![DescriptionFile {
        name,
        media_type: MEDIA_TYPE_TOML,
        bytes: text.into_bytes(),
    }];
    if let Some(rel) = file.urdf_path() {
        let urdf_path = path.parent().unwrap_or(Path::new(".")).join(rel);
        let urdf = std::fs::read(&urdf_path).map_err(io_error("read", &urdf_path))?;
        files.push(DescriptionFile {
            name: rel.to_owned(),
            media_type: MEDIA_TYPE_URDF,
            bytes: urdf,
        });
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_unknown_robots() {
        let files = robot_description("sia10f").unwrap();
        assert_eq!(files.len(), 2);
        assert_eq!(files[1].media_type, MEDIA_TYPE_URDF);
        assert_eq!(robot_description("mrr-r1").unwrap()[0].name, "mrr-r1.toml");
        let err = robot_description("no-such-robot").unwrap_err().to_string();
        assert!(err.contains("mrr-r1"), "{err}");
    }
}
