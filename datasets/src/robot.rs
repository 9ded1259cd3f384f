//! Resolving `--robot PRESET|FILE` into a model robot and the files that describe it.

use std::path::Path;

use nullstiff_model::{Preset, Robot, RobotFile};
use nullstiff_schemas::metadata::{MEDIA_TYPE_TOML, MEDIA_TYPE_URDF};

use crate::error::{Result, io_error};

/// A robot with its provenance: what goes into a trial file's metadata and attachments.
#[derive(Debug, Clone)]
pub struct RobotSource {
    /// The model.
    pub robot: Robot,
    /// Preset name, or the robot file's path as given.
    pub label: String,
    /// Whether `label` names a preset.
    pub is_preset: bool,
    /// Description files: (name, media type, content).
    pub description: Vec<(String, &'static str, Vec<u8>)>,
}

/// A preset name (`mrr-r1`, `sia10f-planar`, `sia10f`) or a path to a robot file (TOML) whose URDF path
/// is relative to the file.
pub fn load_robot(spec: &str) -> Result<RobotSource> {
    if let Ok(preset) = Preset::find(spec) {
        let mut description = vec![(
            format!("{spec}.toml"),
            MEDIA_TYPE_TOML,
            preset.robot_file.as_bytes().to_vec(),
        )];
        if let Some((name, text)) = preset.urdf {
            description.push((name.to_string(), MEDIA_TYPE_URDF, text.as_bytes().to_vec()));
        }
        return Ok(RobotSource {
            robot: preset.robot()?,
            label: spec.into(),
            is_preset: true,
            description,
        });
    }
    let path = Path::new(spec);
    if !path.exists() && !spec.ends_with(".toml") {
        // Neither a preset nor a file: let the model name the presets that exist.
        return Err(Robot::preset(spec)
            .err()
            .map(Into::into)
            .unwrap_or_else(|| crate::DatasetsError::Config(format!("unknown robot `{spec}`"))));
    }
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    let file = RobotFile::parse(&text)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "robot.toml".into());
    let mut description = vec![(name, MEDIA_TYPE_TOML, text.into_bytes())];
    let urdf = match file.urdf_path() {
        Some(rel) => {
            let urdf_path = path.parent().unwrap_or(Path::new(".")).join(rel);
            let urdf = std::fs::read_to_string(&urdf_path).map_err(io_error(&urdf_path))?;
            description.push((rel.to_string(), MEDIA_TYPE_URDF, urdf.clone().into_bytes()));
            Some(urdf)
        }
        None => None,
    };
    Ok(RobotSource {
        robot: file.build(urdf.as_deref())?,
        label: spec.into(),
        is_preset: false,
        description,
    })
}
