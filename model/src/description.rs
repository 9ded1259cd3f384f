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

/// What `--robot` and `--tip` name: a preset, a robot file or a bare URDF, and for a bare URDF with
/// several leaf links the one that is the tip.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RobotSpec {
    /// A preset name or a path.
    pub spec: String,
    /// The tip link of a bare URDF.
    pub tip_link: Option<String>,
}

impl From<&str> for RobotSpec {
    fn from(spec: &str) -> Self {
        spec.to_string().into()
    }
}

impl From<String> for RobotSpec {
    fn from(spec: String) -> Self {
        Self { spec, tip_link: None }
    }
}

impl RobotSpec {
    /// `spec` with its tip link, if a robot is given at all (a flag or a config file's `robot` and
    /// `tip_link`).
    pub fn given(spec: Option<String>, tip_link: Option<String>) -> Option<Self> {
        spec.map(|spec| Self { spec, tip_link })
    }
}

impl std::fmt::Display for RobotSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.tip_link {
            Some(tip) => write!(f, "{} (tip {tip})", self.spec),
            None => f.write_str(&self.spec),
        }
    }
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
        Self::read_with_tip(spec, None)
    }

    /// [`read_with_tip`](Self::read_with_tip) of a `--robot` spec with its `--tip`.
    pub fn read_spec(spec: &RobotSpec) -> Result<Self> {
        Self::read_with_tip(&spec.spec, spec.tip_link.as_deref())
    }

    /// [`read`](Self::read), where `spec` may also be a bare URDF (by its `.urdf` name or by its
    /// content): its base is the root link, its tip `tip`, or else the URDF's one leaf link. Its task
    /// is `xyz`, and it has no nominal joint stiffness. A robot file is made for it, so that a
    /// recording attaches the same two files as for any URDF robot.
    pub fn read_with_tip(spec: &str, tip: Option<&str>) -> Result<Self> {
        if Preset::find(spec).is_ok() {
            if let Some(tip) = tip {
                return Err(ModelError::RobotDescription {
                    spec: spec.into(),
                    cause: Box::new(ModelError::RobotFile(format!(
                        "a tip link (`{tip}`) applies to a bare URDF, not to a preset"
                    ))),
                });
            }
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
        if is_urdf(&name, &robot_file) {
            return Self::bare_urdf(spec, &name, robot_file, tip).map_err(in_spec);
        }
        if let Some(tip) = tip {
            return Err(in_spec(ModelError::RobotFile(format!(
                "a tip link (`{tip}`) applies to a bare URDF; a robot file names its own `tip_link`"
            ))));
        }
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

    /// A bare URDF `urdf` (file name `name`) with a robot file made for it.
    fn bare_urdf(spec: &str, name: &str, urdf: Vec<u8>, tip: Option<&str>) -> Result<Self> {
        let text = String::from_utf8_lossy(&urdf);
        let model = urdf_rs::read_from_string(&text).map_err(|e| ModelError::Urdf(e.to_string()))?;
        let is_child = |link: &str| model.joints.iter().any(|j| j.child.link == link);
        let is_parent = |link: &str| model.joints.iter().any(|j| j.parent.link == link);
        let names = |links: &[&str]| links.join(", ");
        let roots: Vec<&str> = model
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !is_child(l))
            .collect();
        let [base] = roots[..] else {
            return Err(ModelError::RobotFile(format!(
                "a bare URDF needs one root link for the base; this one has {} ({})",
                roots.len(),
                names(&roots)
            )));
        };
        let tip_given = tip.is_some();
        let tip = match tip {
            Some(tip) => tip.to_string(),
            None => {
                let leaves: Vec<&str> = model
                    .links
                    .iter()
                    .map(|l| l.name.as_str())
                    .filter(|l| !is_parent(l))
                    .collect();
                match leaves[..] {
                    [leaf] => leaf.to_string(),
                    _ => {
                        return Err(ModelError::RobotFile(format!(
                            "the URDF has {} leaf links ({}): name the tip with `--tip LINK`, or in a robot file \
                             (`[chain] type = \"urdf\"`, `tip_link`)",
                            leaves.len(),
                            names(&leaves)
                        )));
                    }
                }
            }
        };
        let stem = Path::new(name)
            .file_stem()
            .map_or("robot".into(), |s| s.to_string_lossy());
        let robot_name = if model.name.is_empty() {
            stem.to_string()
        } else {
            model.name.clone()
        };
        let robot_file = format!(
            "# Made by nullstiff for the bare URDF `{name}`: base = its root link, tip = {how}.\n\
             name = {robot_name:?}\ntask = \"xyz\"\n\n[chain]\ntype = \"urdf\"\npath = {name:?}\n\
             base_link = {base:?}\ntip_link = {tip:?}\n",
            how = if tip_given {
                "the tip asked for"
            } else {
                "its one leaf link"
            },
        );
        let parsed = RobotFile::parse(&robot_file)?;
        let files = vec![
            DescriptionFile::new(format!("{stem}.toml"), MEDIA_TYPE_TOML, robot_file.into_bytes()),
            DescriptionFile::new(name, MEDIA_TYPE_URDF, urdf),
        ];
        let robot = build(&parsed, &files)?;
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

/// Whether a `--robot` file is a URDF rather than a robot file: by its name, or by an XML start.
fn is_urdf(name: &str, bytes: &[u8]) -> bool {
    let lower = name.to_ascii_lowercase();
    lower.ends_with(".urdf") || lower.ends_with(".xml") || bytes.trim_ascii_start().starts_with(b"<")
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

    #[test]
    fn a_bare_urdf_is_a_robot_from_its_root_to_its_one_leaf() {
        let d = dir();
        let path = d.path().join("arm.urdf");
        std::fs::write(&path, SIA10F_URDF).unwrap();
        let desc = RobotDescription::read(path.to_str().unwrap()).unwrap();
        assert_eq!(desc.robot().dof(), 7);
        assert_eq!(
            desc.robot().joints(),
            RobotDescription::preset("sia10f").unwrap().robot().joints()
        );
        // A recording attaches a robot file and the URDF, and they rebuild the same robot.
        let names: Vec<&str> = desc.files().iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["arm.toml", "arm.urdf"]);
        let again = RobotDescription::from_files(desc.files().to_vec())
            .unwrap()
            .unwrap();
        assert_eq!(again.robot(), desc.robot());
        // By content too: a URDF saved under another name is no TOML parse error.
        let other = d.path().join("arm.description");
        std::fs::write(&other, SIA10F_URDF).unwrap();
        assert_eq!(
            RobotDescription::read(other.to_str().unwrap())
                .unwrap()
                .robot()
                .dof(),
            7
        );
    }

    #[test]
    fn a_bare_urdf_with_several_leaves_needs_a_tip_and_lists_them() {
        let d = dir();
        let path = d.path().join("two.urdf");
        let urdf = r#"<robot name="two">
            <link name="base"/><link name="a"/><link name="b"/>
            <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
              <origin xyz="0 0 0.1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
            <joint name="jb" type="revolute"><parent link="base"/><child link="b"/><axis xyz="0 1 0"/>
              <origin xyz="0 0 0.2"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          </robot>"#;
        std::fs::write(&path, urdf).unwrap();
        let spec = path.to_str().unwrap();
        let err = RobotDescription::read(spec).unwrap_err().to_string();
        assert!(
            err.contains("2 leaf links (a, b)") && err.contains("tip_link"),
            "{err}"
        );
        assert!(err.contains("two.urdf"), "the file is named: {err}");
        let b = RobotDescription::read_with_tip(spec, Some("b")).unwrap();
        assert_eq!(b.robot().joints()[0].name, "jb");
        let err = RobotDescription::read_with_tip(spec, Some("c"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`c`"), "{err}");
    }
}
