//! Roles: what a stream means, independent of how a file or a rig names it.

use std::fmt;
use std::str::FromStr;

use crate::{Result, SchemaError};

/// Longest rig name accepted in a service name.
pub const MAX_RIG_NAME_LEN: usize = 64;

/// Prefix of every iceoryx2 service: `nullstiff/<rig>/<role>`.
pub const SERVICE_PREFIX: &str = "nullstiff";

/// The part a stream plays in a trial.
///
/// Files recorded by nullstiff use [`Role::default_topic`]; files recorded by ROS 2 tools use their own
/// topic names, so readers identify a stream by its schema name ([`Role::from_schema_name`]) or by an
/// explicit `ROLE=TOPIC` mapping, never by guessing from topic names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Joint positions (rad), velocities (rad/s) and efforts (N·m): `sensor_msgs/msg/JointState`.
    JointState,
    /// Applied force (N) and torque (N·m): `geometry_msgs/msg/WrenchStamped`.
    Wrench,
    /// TCP position (m) and orientation (unit quaternion): `geometry_msgs/msg/PoseStamped`.
    TcpPose,
    /// TCP displacement (m): `geometry_msgs/msg/Vector3Stamped`.
    TcpDisplacement,
    /// Trial events (posture, load step, commanded force, note): `nullstiff_msgs/msg/TrialEvent`.
    Events,
    /// The recorder's per-topic counters: `nullstiff_msgs/msg/RecorderStats`. File only.
    RecorderStats,
}

impl Role {
    /// Every role, in table order.
    pub const ALL: [Role; 6] = [
        Role::JointState,
        Role::Wrench,
        Role::TcpPose,
        Role::TcpDisplacement,
        Role::Events,
        Role::RecorderStats,
    ];

    /// The roles that have an iceoryx2 service (all but [`Role::RecorderStats`]).
    pub const LIVE: [Role; 5] = [
        Role::JointState,
        Role::Wrench,
        Role::TcpPose,
        Role::TcpDisplacement,
        Role::Events,
    ];

    /// The role's name as used on command lines (`--topic ROLE=NAME`) and in service names.
    pub const fn name(self) -> &'static str {
        match self {
            Role::JointState => "joint_state",
            Role::Wrench => "wrench",
            Role::TcpPose => "tcp_pose",
            Role::TcpDisplacement => "tcp_displacement",
            Role::Events => "events",
            Role::RecorderStats => "recorder_stats",
        }
    }

    /// The MCAP topic nullstiff writes this role to.
    pub const fn default_topic(self) -> &'static str {
        match self {
            Role::JointState => "/joint_states",
            Role::Wrench => "/wrench",
            Role::TcpPose => "/tcp_pose",
            Role::TcpDisplacement => "/tcp_displacement",
            Role::Events => "/trial/events",
            Role::RecorderStats => "/recorder/stats",
        }
    }

    /// The ROS 2 type of the role's messages in files, e.g. `sensor_msgs/msg/JointState`.
    pub const fn ros_type(self) -> &'static str {
        match self {
            Role::JointState => "sensor_msgs/msg/JointState",
            Role::Wrench => "geometry_msgs/msg/WrenchStamped",
            Role::TcpPose => "geometry_msgs/msg/PoseStamped",
            Role::TcpDisplacement => "geometry_msgs/msg/Vector3Stamped",
            Role::Events => "nullstiff_msgs/msg/TrialEvent",
            Role::RecorderStats => "nullstiff_msgs/msg/RecorderStats",
        }
    }

    /// Whether the role has an iceoryx2 service.
    pub const fn is_live(self) -> bool {
        !matches!(self, Role::RecorderStats)
    }

    /// The iceoryx2 service name under a rig namespace: `nullstiff/<rig>/<role name>`.
    ///
    /// The rig name must be 1 to [`MAX_RIG_NAME_LEN`] characters from `[A-Za-z0-9_-]`, so that one rig
    /// cannot address another's services. [`Role::RecorderStats`] has no service.
    pub fn service_name(self, rig: &str) -> Result<String> {
        if !self.is_live() {
            return Err(SchemaError::NoLiveService { role: self });
        }
        validate_rig(rig)?;
        Ok(format!("{SERVICE_PREFIX}/{rig}/{}", self.name()))
    }

    /// The role whose file type has this schema name.
    ///
    /// Accepts both the ROS 2 form (`sensor_msgs/msg/JointState`) and the short form some tools write
    /// (`sensor_msgs/JointState`).
    pub fn from_schema_name(schema_name: &str) -> Option<Role> {
        let schema_name = schema_name.trim();
        Role::ALL.into_iter().find(|role| {
            let full = role.ros_type();
            full == schema_name || full.replacen("/msg/", "/", 1) == schema_name
        })
    }
}

/// Parses one `ROLE=NAME` entry of `--topic` (`wrench=/ft/wrench`), as `analyze` and `acquire ros2`
/// read it; the error says what is wrong with the entry.
pub fn parse_role_topic(entry: &str) -> std::result::Result<(Role, String), String> {
    let (role, topic) = entry
        .split_once('=')
        .ok_or_else(|| format!("{entry}: expected ROLE=NAME, e.g. wrench=/ft/wrench"))?;
    let role = Role::from_str(role.trim()).map_err(|e| format!("{entry}: {e}"))?;
    let topic = topic.trim();
    if topic.is_empty() {
        return Err(format!("{entry}: the topic name is empty"));
    }
    Ok((role, topic.to_owned()))
}

/// The request-response service that controls a rig's Net F/T gateway (`acquire netft`):
/// `nullstiff/<rig>/netft/control`, with [`crate::control::NetFtRequest`] and
/// [`crate::control::NetFtResponse`]. The rig name is checked as in [`Role::service_name`].
pub fn netft_control_service_name(rig: &str) -> Result<String> {
    validate_rig(rig)?;
    Ok(format!("{SERVICE_PREFIX}/{rig}/netft/control"))
}

/// Checks that a rig name can be used as one segment of a service name.
pub(crate) fn validate_rig(rig: &str) -> Result<()> {
    let ok = !rig.is_empty()
        && rig.len() <= MAX_RIG_NAME_LEN
        && rig
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(SchemaError::InvalidRig {
            rig: rig.to_owned(),
            max: MAX_RIG_NAME_LEN,
        })
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Role {
    type Err = SchemaError;

    fn from_str(s: &str) -> Result<Self> {
        Role::ALL
            .into_iter()
            .find(|role| role.name() == s)
            .ok_or_else(|| SchemaError::UnknownRole(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_services_follow_the_table() {
        for role in Role::ALL {
            assert_eq!(role.name().parse::<Role>().unwrap(), role);
            assert_eq!(Role::from_schema_name(role.ros_type()), Some(role));
        }
        assert_eq!(
            Role::JointState.service_name("lab1").unwrap(),
            "nullstiff/lab1/joint_state"
        );
        assert_eq!(Role::Events.service_name("sim").unwrap(), "nullstiff/sim/events");
        assert_eq!(
            netft_control_service_name("lab1").unwrap(),
            "nullstiff/lab1/netft/control"
        );
        assert!(netft_control_service_name("a/b").is_err());
        assert_eq!(Role::Events.default_topic(), "/trial/events");
        assert!(matches!(
            Role::RecorderStats.service_name("lab1"),
            Err(SchemaError::NoLiveService { .. })
        ));
        assert!(matches!(
            Role::Wrench.service_name("a/b"),
            Err(SchemaError::InvalidRig { .. })
        ));
        assert!(matches!(
            Role::Wrench.service_name(""),
            Err(SchemaError::InvalidRig { .. })
        ));
        assert!(matches!(
            "wrenches".parse::<Role>(),
            Err(SchemaError::UnknownRole(_))
        ));
        assert_eq!(
            Role::from_schema_name("geometry_msgs/WrenchStamped"),
            Some(Role::Wrench)
        );
        assert_eq!(Role::from_schema_name("geometry_msgs/msg/Wrench"), None);
        assert_eq!(
            parse_role_topic(" wrench = /ft/wrench").unwrap(),
            (Role::Wrench, "/ft/wrench".to_owned())
        );
        for bad in ["wrench", "force=/x", "wrench="] {
            assert!(parse_role_topic(bad).unwrap_err().contains(bad));
        }
    }
}
