//! One robot description: the files that describe a robot (a robot file and the URDF it may refer to),
//! the [`Robot`] they build, and where they came from.
//!
//! A description is built from a preset ([`RobotDescription::preset`]), from a `--robot PRESET|FILE`
//! spec ([`RobotDescription::read`]) or from the files attached to a recording
//! ([`RobotDescription::from_files`]); its [`files`](RobotDescription::files) are what a recording
//! attaches, so a description rebuilt from them builds the same robot.
//!
//! The model crate does no I/O, with one documented exception: [`RobotDescription::read`] is the one
//! reader of robot files from disk, so that every binary resolves `--robot` the same way.

use std::path::Path;

use crate::error::{ModelError, Result};
use crate::file::{PRESETS, Preset, RobotFile};
use crate::robot::Robot;

/// Media type of a URDF robot description.
pub const MEDIA_TYPE_URDF: &str = "application/xml";
/// Media type of a nullstiff robot file (TOML).
pub const MEDIA_TYPE_TOML: &str = "application/toml";

/// File name of a robot file whose path has no file name (`..`, `/`).
const FALLBACK_ROBOT_FILE_NAME: &str = "robot.toml";

/// One description file: name (as attached, without the `robot_description/` prefix), media type,
/// contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DescriptionFile {
    /// File name; a URDF is named by the path its robot file gives for it.
    pub name: String,
    /// [`MEDIA_TYPE_TOML`] or [`MEDIA_TYPE_URDF`].
    pub media_type: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

impl DescriptionFile {
    fn new(name: impl Into<String>, media_type: &str, bytes: impl Into<Vec<u8>>) -> Self {
        Self {
            name: name.into(),
            media_type: media_type.into(),
            bytes: bytes.into(),
        }
    }
}

/// A robot, the files that describe it, and a label saying where it came from.
#[derive(Debug, Clone)]
pub struct RobotDescription {
    robot: Robot,
    label: String,
    is_preset: bool,
    files: Vec<DescriptionFile>,
}

impl RobotDescription {
    /// A built-in preset (`mrr-r1`, `sia10f-planar`, `sia10f`): its robot file, named `<preset>.toml`,
    /// and its URDF, if it has one.
    pub fn preset(name: &str) -> Result<Self> {
        let preset = Preset::find(name)?;
        let mut files = vec![DescriptionFile::new(
            format!("{}.toml", preset.name),
            MEDIA_TYPE_TOML,
            preset.robot_file,
        )];
        if let Some((urdf_name, text)) = preset.urdf {
            files.push(DescriptionFile::new(urdf_name, MEDIA_TYPE_URDF, text));
        }
        Ok(Self {
            robot: preset.robot()?,
            label: preset.name.into(),
            is_preset: true,
            files,
        })
    }

    /// Resolves `--robot SPEC`: a preset name, else a path to a robot file (TOML) whose URDF path is
    /// relative to the file. The robot is built here, so a bad description fails at start rather than
    /// in the analysis. The label is `spec` as given.
    ///
    /// A spec that is no preset and no existing file is an unknown robot, listing the presets, unless it
    /// ends in `.toml`: then it was meant as a file, and the error says why it cannot be read.
    ///
    /// This is the model crate's one function that reads files.
    pub fn read(spec: &str) -> Result<Self> {
        if Preset::find(spec).is_ok() {
            return Self::preset(spec);
        }
        let path = Path::new(spec);
        if !path.exists() && !spec.ends_with(".toml") {
            return Err(ModelError::UnknownRobot {
                spec: spec.into(),
                known: preset_names(),
            });
        }
        let in_spec = |cause: ModelError| ModelError::RobotDescription {
            spec: spec.into(),
            cause: Box::new(cause),
        };
        let robot_file = read_bytes(path).map_err(in_spec)?;
        let name = path.file_name().map_or_else(
            || FALLBACK_ROBOT_FILE_NAME.into(),
            |n| n.to_string_lossy().into_owned(),
        );
        let parsed = RobotFile::parse(&String::from_utf8_lossy(&robot_file)).map_err(in_spec)?;
        let mut files = vec![DescriptionFile::new(name, MEDIA_TYPE_TOML, robot_file)];
        if let Some(rel) = parsed.urdf_path() {
            let urdf_path = path.parent().unwrap_or(Path::new(".")).join(rel);
            let urdf = read_bytes(&urdf_path).map_err(in_spec)?;
            files.push(DescriptionFile::new(rel, MEDIA_TYPE_URDF, urdf));
        }
        let robot = build(&parsed, &files).map_err(in_spec)?;
        Ok(Self {
            robot,
            label: spec.into(),
            is_preset: false,
            files,
        })
    }

    /// The description in a recording's attachment files, or `None` when they hold no robot file.
    ///
    /// The first [`MEDIA_TYPE_TOML`] file is the robot file and labels the description; its URDF is the
    /// file named by the path the robot file gives. All files are kept, in order.
    pub fn from_files(files: Vec<DescriptionFile>) -> Result<Option<Self>> {
        let Some(robot_file) = files.iter().find(|f| f.media_type == MEDIA_TYPE_TOML) else {
            return Ok(None);
        };
        let label = robot_file.name.clone();
        let in_label = |cause: ModelError| ModelError::RobotDescription {
            spec: label.clone(),
            cause: Box::new(cause),
        };
        let parsed = RobotFile::parse(&String::from_utf8_lossy(&robot_file.bytes)).map_err(in_label)?;
        let robot = build(&parsed, &files).map_err(in_label)?;
        Ok(Some(Self {
            robot,
            label,
            is_preset: false,
            files,
        }))
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The robot, consuming the description.
    pub fn into_robot(self) -> Robot {
        self.robot
    }

    /// Preset name, the robot file's path as given to [`read`](Self::read), or the attached robot
    /// file's name.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Whether [`label`](Self::label) names a preset.
    pub fn is_preset(&self) -> bool {
        self.is_preset
    }

    /// The files to attach to a recording: the robot file first, then its URDF, if any.
    pub fn files(&self) -> &[DescriptionFile] {
        &self.files
    }
}

/// Builds the robot of `parsed`, taking the URDF it names from `files`.
fn build(parsed: &RobotFile, files: &[DescriptionFile]) -> Result<Robot> {
    let urdf = parsed
        .urdf_path()
        .and_then(|rel| files.iter().find(|f| f.name == rel))
        .map(|f| String::from_utf8_lossy(&f.bytes));
    parsed.build(urdf.as_deref())
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| ModelError::ReadFile {
        path: path.display().to_string(),
        cause: e.to_string(),
    })
}

fn preset_names() -> String {
    PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::file::SIA10F_URDF;

    fn dir() -> tempfile::TempDir {
        tempfile::tempdir().unwrap()
    }

    #[test]
    fn presets_and_unknown_robots() {
        let sia10f = RobotDescription::read("sia10f").unwrap();
        let files = sia10f.files();
        assert_eq!(files.len(), 2);
        assert_eq!(files[1].media_type, MEDIA_TYPE_URDF);
        assert!(sia10f.is_preset());
        assert_eq!(sia10f.label(), "sia10f");
        assert_eq!(sia10f.robot().dof(), 7);
        assert_eq!(
            RobotDescription::read("mrr-r1").unwrap().files()[0].name,
            "mrr-r1.toml"
        );
        let err = RobotDescription::read("no-such-robot").unwrap_err();
        assert!(matches!(&err, ModelError::UnknownRobot { spec, .. } if spec == "no-such-robot"));
        let message = err.to_string();
        assert!(message.contains("mrr-r1"), "{message}");
        assert!(message.contains("known presets"), "{message}");
        assert!(
            message.contains("unknown robot preset `no-such-robot`"),
            "{message}"
        );
    }

    #[test]
    fn a_robot_file_brings_the_urdf_next_to_it() {
        let dir = dir();
        let preset = Preset::find("sia10f").unwrap();
        let toml_path = dir.path().join("arm.toml");
        std::fs::write(&toml_path, preset.robot_file).unwrap();
        std::fs::write(dir.path().join("sia10f.urdf"), SIA10F_URDF).unwrap();
        let spec = toml_path.to_str().unwrap();
        let from_file = RobotDescription::read(spec).unwrap();
        assert!(!from_file.is_preset());
        assert_eq!(from_file.label(), spec);
        let names: Vec<&str> = from_file.files().iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["arm.toml", "sia10f.urdf"]);
        assert_eq!(from_file.files()[0].media_type, MEDIA_TYPE_TOML);
        assert_eq!(from_file.files()[1].bytes, SIA10F_URDF.as_bytes());
        assert_eq!(
            from_file.robot(),
            RobotDescription::preset("sia10f").unwrap().robot()
        );

        // Without its URDF the file is named in the error, with the path that was missing.
        std::fs::remove_file(dir.path().join("sia10f.urdf")).unwrap();
        let err = RobotDescription::read(spec).unwrap_err();
        assert!(
            matches!(&err, ModelError::RobotDescription { spec: s, cause } if s == spec && matches!(**cause, ModelError::ReadFile { .. })),
            "{err}"
        );
        assert!(err.to_string().contains("sia10f.urdf"), "{err}");
    }

    #[test]
    fn a_missing_robot_file_is_named_with_the_cause() {
        let dir = dir();
        let missing = dir.path().join("arm.toml");
        let spec = missing.to_str().unwrap();
        let err = RobotDescription::read(spec).unwrap_err();
        assert!(
            matches!(&err, ModelError::RobotDescription { spec: s, cause } if s == spec && matches!(**cause, ModelError::ReadFile { .. })),
            "{err}"
        );
        let message = err.to_string();
        assert!(
            message.contains(&format!("`{spec}`")) && message.contains("No such file"),
            "{message}"
        );
    }

    #[test]
    fn a_bad_robot_file_is_named_in_the_error() {
        let dir = dir();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, "name = 1").unwrap();
        let spec = path.to_str().unwrap();
        let err = RobotDescription::read(spec).unwrap_err();
        assert!(
            matches!(&err, ModelError::RobotDescription { spec: s, cause } if s == spec && matches!(**cause, ModelError::RobotFile(_))),
            "{err}"
        );
        assert!(err.to_string().contains("bad.toml"), "{err}");
    }

    #[test]
    fn attached_files_rebuild_the_same_robot() {
        for preset in PRESETS {
            let original = RobotDescription::preset(preset.name).unwrap();
            let rebuilt = RobotDescription::from_files(original.files().to_vec())
                .unwrap()
                .unwrap();
            assert_eq!(rebuilt.files(), original.files());
            assert_eq!(rebuilt.label(), format!("{}.toml", preset.name));
            assert_eq!(rebuilt.robot(), original.robot());
        }
    }

    #[test]
    fn attachments_without_a_robot_file_describe_nothing() {
        let urdf_only = vec![DescriptionFile::new("sia10f.urdf", MEDIA_TYPE_URDF, SIA10F_URDF)];
        assert!(RobotDescription::from_files(urdf_only).unwrap().is_none());
        assert!(RobotDescription::from_files(Vec::new()).unwrap().is_none());
        let mut missing_urdf = RobotDescription::preset("sia10f").unwrap().files().to_vec();
        missing_urdf.truncate(1);
        let err = RobotDescription::from_files(missing_urdf).unwrap_err();
        assert!(
            matches!(&err, ModelError::RobotDescription { spec, .. } if spec == "sia10f.toml"),
            "{err}"
        );
    }
}
