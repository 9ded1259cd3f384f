//! What `acquire ros2` bridges: its options, its config file, and the command-line values that
//! override the file ([`Ros2Options::from_config`]).

use std::collections::BTreeMap;
use std::net::IpAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nullstiff_model::{RobotDescription, RobotSpec};
use nullstiff_schemas::Role;
use nullstiff_schemas::dds::{Discovery, Reliability, parse_peer, parse_tf};
use serde::Deserialize;

use crate::error::{AcquireError, Result, io_error};
use crate::record::StatusMode;
use crate::ros2::joints::JointMapping;
use crate::seconds;

/// Which QoS the bridge's readers request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QosChoice {
    /// What the topic's publishers offer, read from discovery: reliable if every publisher is
    /// reliable, best effort as soon as one is not (a reliable reader never matches it).
    #[default]
    Auto,
    /// This reliability, whatever the publishers offer.
    Fixed(Reliability),
}

/// A bridged role: its ROS 2 topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bridged {
    /// The role, whose service the samples go to.
    pub role: Role,
    /// The ROS 2 topic, e.g. `/joint_states`.
    pub topic: String,
}

/// What `acquire ros2` does.
#[derive(Debug, Clone)]
pub struct Ros2Options {
    /// Rig namespace of the services.
    pub rig: String,
    /// The roles to bridge, each from its topic.
    pub topics: Vec<Bridged>,
    /// The TCP pose as the transform of child in parent from `/tf` (`--tf PARENT:CHILD`).
    pub tf: Option<(String, String)>,
    /// How joint names map onto the robot.
    pub joints: JointMapping,
    /// Reader QoS.
    pub qos: QosChoice,
    /// Domain, discovery range and peers.
    pub discovery: Discovery,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Status display.
    pub status: StatusMode,
    /// Time between status lines.
    pub status_interval: Duration,
}

/// What the command line of `acquire ros2` says, before the config file fills in what it leaves out.
#[derive(Debug, Clone, Default)]
pub struct Ros2Flags {
    /// Rig namespace.
    pub rig: Option<String>,
    /// `ROLE=NAME` entries.
    pub topics: Vec<String>,
    /// `PARENT:CHILD`.
    pub tf: Option<String>,
    /// Robot preset, robot file or bare URDF, with its tip link.
    pub robot: Option<RobotSpec>,
    /// `DRIVER_NAME=ROBOT_NAME` entries.
    pub joint_map: Vec<String>,
    /// Reader QoS.
    pub qos: Option<QosChoice>,
    /// Static peers.
    pub peers: Vec<String>,
    /// Domain id, over `ROS_DOMAIN_ID`.
    pub domain_id: Option<u16>,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
    /// Status display.
    pub status: StatusMode,
    /// Seconds between status lines.
    pub status_interval_s: f64,
}

/// The config file of `acquire ros2 --config` (TOML).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Config {
    /// Rig namespace.
    pub rig: Option<String>,
    /// Robot preset or file.
    pub robot: Option<String>,
    /// The tip link of a bare URDF `robot` with several leaves.
    pub tip_link: Option<String>,
    /// `role = "topic"`, as `analyze --config` reads it.
    #[serde(default)]
    pub topics: BTreeMap<String, String>,
    /// `"PARENT:CHILD"`.
    pub tf: Option<String>,
    /// `"driver name" = "robot name"`.
    #[serde(default)]
    pub joint_map: BTreeMap<String, String>,
    /// `auto`, `best-effort` or `reliable`.
    pub qos: Option<String>,
    /// Static peers.
    #[serde(default)]
    pub peers: Vec<String>,
    /// Domain id.
    pub domain_id: Option<u16>,
}

/// Parses a `--qos` value.
pub fn parse_qos(text: &str) -> std::result::Result<QosChoice, String> {
    match text {
        "auto" => Ok(QosChoice::Auto),
        other => other
            .parse()
            .map(QosChoice::Fixed)
            .map_err(|_| format!("{other:?}: expected auto, best-effort or reliable")),
    }
}

/// The roles bridged when no topic is given, on their nullstiff topics.
pub const DEFAULT_ROLES: [Role; 4] = [Role::JointState, Role::Wrench, Role::TcpPose, Role::Events];

impl Ros2Options {
    /// The bridge a config file and the command line describe; flags override the file. The robot
    /// is loaded here, so that a bad robot file fails before anything is bridged.
    pub fn from_config(config_file: Option<&Path>, flags: Ros2Flags) -> Result<Self> {
        let config = match config_file {
            Some(path) => load_config(path)?,
            None => Ros2Config::default(),
        };
        let in_file = |message: String| AcquireError::ConfigFile {
            path: config_file.map_or_else(|| PathBuf::from("config"), Path::to_path_buf),
            message,
        };

        let mut topics = BTreeMap::new();
        for (role, topic) in &config.topics {
            let role: Role = role
                .parse()
                .map_err(|e| in_file(format!("[topics] {role}: {e}")))?;
            topics.insert(role, topic.clone());
        }
        for entry in &flags.topics {
            let (role, topic) = nullstiff_schemas::parse_role_topic(entry)
                .map_err(|e| AcquireError::Config(format!("--topic {e}")))?;
            topics.insert(role, topic);
        }
        let tf = match flags.tf.or(config.tf) {
            Some(spec) => Some(parse_tf(&spec).map_err(AcquireError::Config)?),
            None => None,
        };
        if topics.is_empty() {
            for role in DEFAULT_ROLES {
                let topic = match (role, &tf) {
                    (Role::TcpPose, Some(_)) => "/tf",
                    _ => role.default_topic(),
                };
                topics.insert(role, topic.to_owned());
            }
        }
        if let Some(role) = topics.keys().find(|r| !r.is_live()) {
            return Err(AcquireError::Config(format!(
                "{role} is written by the recorder, not bridged"
            )));
        }
        if tf.is_some() && !topics.contains_key(&Role::TcpPose) {
            return Err(AcquireError::Config(
                "--tf needs a tcp_pose topic (e.g. tcp_pose=/tf)".into(),
            ));
        }
        for topic in topics.values() {
            nullstiff_schemas::dds::topic_name(topic)
                .map_err(|e| AcquireError::Config(format!("--topic: {e}")))?;
        }

        let robot = flags
            .robot
            .or_else(|| RobotSpec::given(config.robot.clone(), config.tip_link.clone()));
        let robot = match robot {
            Some(spec) => Some(
                RobotDescription::read_spec(&spec)?
                    .robot()
                    .joints()
                    .iter()
                    .map(|j| j.name.clone())
                    .collect(),
            ),
            None => None,
        };
        let mut renames = config.joint_map;
        renames.extend(JointMapping::parse_renames(&flags.joint_map)?);

        let qos = match (flags.qos, config.qos) {
            (Some(q), _) => q,
            (None, Some(text)) => parse_qos(&text).map_err(|e| in_file(format!("qos: {e}")))?,
            (None, None) => QosChoice::Auto,
        };
        let mut peers = Vec::new();
        for peer in config.peers.iter().chain(&flags.peers) {
            let ip: IpAddr = parse_peer(peer).map_err(|e| AcquireError::Config(format!("--peer {e}")))?;
            peers.push(ip);
        }
        let discovery = Discovery::from_env(
            |v| std::env::var(v).ok(),
            flags.domain_id.or(config.domain_id),
            peers,
        )?;

        let rig = flags.rig.or(config.rig).unwrap_or_else(|| "sim".into());
        Role::JointState.service_name(&rig)?;
        let status_interval = seconds("status-interval", flags.status_interval_s)?;
        if status_interval.is_zero() {
            return Err(AcquireError::Config("--status-interval must be above 0".into()));
        }
        Ok(Self {
            rig,
            topics: topics
                .into_iter()
                .map(|(role, topic)| Bridged { role, topic })
                .collect(),
            tf,
            joints: JointMapping { robot, renames },
            qos,
            discovery,
            duration: flags.duration_s.map(|d| seconds("duration", d)).transpose()?,
            status: flags.status,
            status_interval,
        })
    }
}

fn load_config(path: &Path) -> Result<Ros2Config> {
    let text = std::fs::read_to_string(path).map_err(io_error("read", path))?;
    toml::from_str(&text).map_err(|e| AcquireError::ConfigFile {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flags() -> Ros2Flags {
        Ros2Flags {
            status_interval_s: 1.0,
            ..Ros2Flags::default()
        }
    }

    #[test]
    fn defaults_bridge_the_nullstiff_topics_and_tf_takes_the_pose_from_tf() {
        let opts = Ros2Options::from_config(None, flags()).unwrap();
        let topics: Vec<(Role, &str)> = opts.topics.iter().map(|b| (b.role, b.topic.as_str())).collect();
        assert_eq!(
            topics,
            [
                (Role::JointState, "/joint_states"),
                (Role::Wrench, "/wrench"),
                (Role::TcpPose, "/tcp_pose"),
                (Role::Events, "/trial/events")
            ]
        );
        let opts = Ros2Options::from_config(
            None,
            Ros2Flags {
                tf: Some("world:tool0".into()),
                ..flags()
            },
        )
        .unwrap();
        assert_eq!(opts.tf, Some(("world".into(), "tool0".into())));
        assert!(
            opts.topics
                .iter()
                .any(|b| b.role == Role::TcpPose && b.topic == "/tf")
        );
    }

    #[test]
    fn flags_override_the_config_file_and_bad_values_name_their_flag() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.toml");
        std::fs::write(
            &path,
            "rig = \"lab1\"\nrobot = \"sia10f-planar\"\nqos = \"reliable\"\n[topics]\nwrench = \"/ft/wrench\"\n\
             joint_state = \"/joint_states\"\n[joint_map]\n\"group_1/joint_1\" = \"joint_1\"\n",
        )
        .unwrap();
        let opts = Ros2Options::from_config(
            Some(&path),
            Ros2Flags {
                topics: vec!["wrench=/netft/data".into()],
                qos: Some(QosChoice::Fixed(Reliability::BestEffort)),
                ..flags()
            },
        )
        .unwrap();
        assert_eq!(opts.rig, "lab1");
        assert_eq!(opts.qos, QosChoice::Fixed(Reliability::BestEffort));
        assert!(
            opts.topics
                .iter()
                .any(|b| b.role == Role::Wrench && b.topic == "/netft/data")
        );
        assert_eq!(opts.joints.robot.as_ref().map(Vec::len), Some(3));
        assert_eq!(opts.joints.renames["group_1/joint_1"], "joint_1");

        for bad in [
            Ros2Flags {
                topics: vec!["force=/x".into()],
                ..flags()
            },
            Ros2Flags {
                topics: vec!["wrench=/bad name".into()],
                ..flags()
            },
            Ros2Flags {
                tf: Some("world".into()),
                ..flags()
            },
            Ros2Flags {
                peers: vec!["robot".into()],
                ..flags()
            },
        ] {
            assert!(Ros2Options::from_config(None, bad).is_err());
        }
        std::fs::write(&path, "[topics]\nforce = \"/x\"\n").unwrap();
        let e = Ros2Options::from_config(Some(&path), flags())
            .unwrap_err()
            .to_string();
        assert!(e.contains("rig.toml") && e.contains("force"), "{e}");
        assert!(parse_qos("sometimes").is_err());
    }
}
