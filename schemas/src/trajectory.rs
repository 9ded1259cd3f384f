//! `control_msgs/action/FollowJointTrajectory` and the `trajectory_msgs` it carries, in the Jazzy layout
//! (control_msgs 5.x; Humble's control_msgs 4.x has the same fields): what `acquire run` sends a
//! ros2_control joint trajectory controller or MotoROS2, and what the simulated controller of
//! `datasets publish --ros2 --controller` serves.
//!
//! With feature `dds`, every type here is a `ros2_client::Message`, so that ros2-client's action
//! client and server carry them as CDR on RustDDS.

use serde::{Deserialize, Serialize};

use crate::ros::{Header, Quaternion, Vector3};

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Serialize, Deserialize)]
pub struct RosDuration {
    /// Whole seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds added to `sec`, 0 to 999 999 999.
    pub nanosec: u32,
}

impl RosDuration {
    /// The duration of `seconds`, rounded to the nanosecond and saturated at `int32` seconds.
    pub fn from_secs_f64(seconds: f64) -> Self {
        let ns = (seconds * 1e9).round();
        let ns = if ns.is_nan() {
            0.0
        } else {
            ns.clamp(i32::MIN as f64 * 1e9, i32::MAX as f64 * 1e9)
        } as i64;
        Self {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Seconds, as `f64`.
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `trajectory_msgs/msg/JointTrajectoryPoint`: positions (rad), velocities (rad/s), accelerations
/// (rad/s²), efforts (N·m); each list empty or one value per joint.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Positions (rad).
    pub positions: Vec<f64>,
    /// Velocities (rad/s).
    pub velocities: Vec<f64>,
    /// Accelerations (rad/s²).
    pub accelerations: Vec<f64>,
    /// Efforts (N·m).
    pub effort: Vec<f64>,
    /// When the point is due, from the trajectory's start.
    pub time_from_start: RosDuration,
}

/// `trajectory_msgs/msg/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Start time (zero: now, on receipt).
    pub header: Header,
    /// The controller's joint names, the order of every point's values.
    pub joint_names: Vec<String>,
    /// The points, in time order.
    pub points: Vec<JointTrajectoryPoint>,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RosTransform {
    /// Translation (m).
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear (m/s).
    pub linear: Vector3,
    /// Angular (rad/s).
    pub angular: Vector3,
}

/// `trajectory_msgs/msg/MultiDOFJointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiDofJointTrajectoryPoint {
    /// Per joint.
    pub transforms: Vec<RosTransform>,
    /// Per joint.
    pub velocities: Vec<Twist>,
    /// Per joint.
    pub accelerations: Vec<Twist>,
    /// When the point is due.
    pub time_from_start: RosDuration,
}

/// `trajectory_msgs/msg/MultiDOFJointTrajectory` (empty for an arm).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MultiDofJointTrajectory {
    /// Start time.
    pub header: Header,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Points.
    pub points: Vec<MultiDofJointTrajectoryPoint>,
}

/// `control_msgs/msg/JointTolerance`: 0 leaves the controller's default, negative means none.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTolerance {
    /// Joint.
    pub name: String,
    /// Position (rad).
    pub position: f64,
    /// Velocity (rad/s).
    pub velocity: f64,
    /// Acceleration (rad/s²).
    pub acceleration: f64,
}

/// `control_msgs/msg/JointComponentTolerance` (for multi-DOF joints).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointComponentTolerance {
    /// Joint.
    pub joint_name: String,
    /// `X_AXIS` 1 … `ROTATION` 5.
    pub component: u16,
    /// Position.
    pub position: f64,
    /// Velocity.
    pub velocity: f64,
    /// Acceleration.
    pub acceleration: f64,
}

/// The goal of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowJointTrajectoryGoal {
    /// The joints' trajectory.
    pub trajectory: JointTrajectory,
    /// Planar and floating joints' trajectory (empty for an arm).
    pub multi_dof_trajectory: MultiDofJointTrajectory,
    /// Tolerances along the way; a violation aborts with [`PATH_TOLERANCE_VIOLATED`].
    pub path_tolerance: Vec<JointTolerance>,
    /// Multi-DOF tolerances along the way.
    pub component_path_tolerance: Vec<JointComponentTolerance>,
    /// Tolerances at the end; a violation aborts with [`GOAL_TOLERANCE_VIOLATED`].
    pub goal_tolerance: Vec<JointTolerance>,
    /// Multi-DOF tolerances at the end.
    pub component_goal_tolerance: Vec<JointComponentTolerance>,
    /// How late the end may be reached.
    pub goal_time_tolerance: RosDuration,
}

/// Result code: the trajectory was followed.
pub const SUCCESSFUL: i32 = 0;
/// Result code: the goal is malformed.
pub const INVALID_GOAL: i32 = -1;
/// Result code: the joint names are not the controller's.
pub const INVALID_JOINTS: i32 = -2;
/// Result code: the header's stamp is in the past.
pub const OLD_HEADER_TIMESTAMP: i32 = -3;
/// Result code: a joint left its path tolerance.
pub const PATH_TOLERANCE_VIOLATED: i32 = -4;
/// Result code: a joint missed its goal tolerance.
pub const GOAL_TOLERANCE_VIOLATED: i32 = -5;

/// The result of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowJointTrajectoryResult {
    /// [`SUCCESSFUL`] or a negative code.
    pub error_code: i32,
    /// Why, for people.
    pub error_string: String,
}

impl FollowJointTrajectoryResult {
    /// The name of the result code.
    pub fn code_name(&self) -> &'static str {
        match self.error_code {
            SUCCESSFUL => "SUCCESSFUL",
            INVALID_GOAL => "INVALID_GOAL",
            INVALID_JOINTS => "INVALID_JOINTS",
            OLD_HEADER_TIMESTAMP => "OLD_HEADER_TIMESTAMP",
            PATH_TOLERANCE_VIOLATED => "PATH_TOLERANCE_VIOLATED",
            GOAL_TOLERANCE_VIOLATED => "GOAL_TOLERANCE_VIOLATED",
            _ => "an unknown code",
        }
    }
}

/// The feedback of `control_msgs/action/FollowJointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowJointTrajectoryFeedback {
    /// When.
    pub header: Header,
    /// The joints of the three points.
    pub joint_names: Vec<String>,
    /// Where the joints should be.
    pub desired: JointTrajectoryPoint,
    /// Where they are.
    pub actual: JointTrajectoryPoint,
    /// desired − actual.
    pub error: JointTrajectoryPoint,
    /// Multi-DOF joints.
    pub multi_dof_joint_names: Vec<String>,
    /// Multi-DOF desired.
    pub multi_dof_desired: MultiDofJointTrajectoryPoint,
    /// Multi-DOF actual.
    pub multi_dof_actual: MultiDofJointTrajectoryPoint,
    /// Multi-DOF error.
    pub multi_dof_error: MultiDofJointTrajectoryPoint,
}

/// `motoros2_interfaces/srv/StartTrajMode`'s request: empty, so it has the one member ROS 2 gives an
/// empty structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StartTrajModeRequest {
    /// Always 0.
    pub structure_needs_at_least_one_member: u8,
}

/// `motoros2_interfaces/msg/MotionReadyEnum`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MotionReadyEnum {
    /// [`MOTION_READY`], or why not (an alarm, the pendant, an e-stop, ...).
    pub value: i32,
}

/// MotoROS2 is ready for trajectories.
pub const MOTION_READY: i32 = 1;

/// `motoros2_interfaces/srv/StartTrajMode`'s response.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StartTrajModeResponse {
    /// Whether it is ready.
    pub result_code: MotionReadyEnum,
    /// Why, for people.
    pub message: String,
}

/// MotoROS2's service that puts the controller in trajectory mode.
pub const START_TRAJ_MODE: (&str, &str) = ("motoros2_interfaces", "StartTrajMode");

/// The ROS 2 action type.
pub const FOLLOW_JOINT_TRAJECTORY: (&str, &str) = ("control_msgs", "FollowJointTrajectory");
/// The message of a controller's bare trajectory topic (`~/joint_trajectory`, `--topic-only`).
pub const JOINT_TRAJECTORY: (&str, &str) = ("trajectory_msgs", "JointTrajectory");
/// [`JOINT_TRAJECTORY`] as a ROS 2 type name.
pub const JOINT_TRAJECTORY_TYPE: &str = "trajectory_msgs/msg/JointTrajectory";

#[cfg(feature = "dds")]
mod message {
    use super::*;

    impl ros2_client::Message for JointTrajectory {}
    impl ros2_client::Message for FollowJointTrajectoryGoal {}
    impl ros2_client::Message for FollowJointTrajectoryResult {}
    impl ros2_client::Message for FollowJointTrajectoryFeedback {}
    impl ros2_client::Message for StartTrajModeRequest {}
    impl ros2_client::Message for StartTrajModeResponse {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_round_trips_through_seconds_and_keeps_nanoseconds_non_negative() {
        let d = RosDuration::from_secs_f64(-1.25);
        assert_eq!((d.sec, d.nanosec), (-2, 750_000_000));
        assert!((d.as_secs_f64() + 1.25).abs() < 1e-12);
        assert_eq!(RosDuration::from_secs_f64(f64::NAN), RosDuration::default());
        assert_eq!(RosDuration::from_secs_f64(1e30).sec, i32::MAX);
    }

    #[test]
    fn motoros2s_start_traj_mode_is_one_byte_out_and_a_code_and_message_back() {
        let request = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&StartTrajModeRequest::default());
        assert_eq!(request.unwrap(), [0]);
        let mut bytes = MOTION_READY.to_le_bytes().to_vec();
        bytes.extend(6u32.to_le_bytes());
        bytes.extend(b"ready\0");
        let (response, _): (StartTrajModeResponse, _) =
            cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes).unwrap();
        assert_eq!(response.result_code.value, MOTION_READY);
        assert_eq!(response.message, "ready");
    }

    #[test]
    fn a_goal_encodes_as_the_jazzy_layout_byte_for_byte() {
        // Hand-encoded CDR (little endian) of a goal with one joint and one point.
        let goal = FollowJointTrajectoryGoal {
            trajectory: JointTrajectory {
                joint_names: vec!["j".into()],
                points: vec![JointTrajectoryPoint {
                    positions: vec![0.5],
                    time_from_start: RosDuration { sec: 2, nanosec: 0 },
                    ..Default::default()
                }],
                ..Default::default()
            },
            goal_time_tolerance: RosDuration { sec: 1, nanosec: 0 },
            ..Default::default()
        };
        let bytes = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&goal).unwrap();
        let mut want = Vec::new();
        let u32le = |v: u32, w: &mut Vec<u8>| w.extend(v.to_le_bytes());
        // trajectory.header: stamp (sec, nanosec), frame_id "" (length 1, NUL).
        u32le(0, &mut want);
        u32le(0, &mut want);
        u32le(1, &mut want);
        want.extend([0, 0, 0, 0]); // NUL + padding to 4
        u32le(1, &mut want); // joint_names: 1
        u32le(2, &mut want); // "j\0"
        want.extend([b'j', 0, 0, 0]);
        u32le(1, &mut want); // points: 1
        u32le(1, &mut want); // positions: 1
        u32le(0, &mut want); // padding to 8
        want.extend(0.5f64.to_le_bytes());
        for _ in 0..3 {
            u32le(0, &mut want); // velocities, accelerations, effort: empty
        }
        u32le(2, &mut want); // time_from_start
        u32le(0, &mut want);
        // multi_dof_trajectory: header, names, points.
        u32le(0, &mut want);
        u32le(0, &mut want);
        u32le(1, &mut want);
        want.extend([0, 0, 0, 0]);
        u32le(0, &mut want);
        u32le(0, &mut want);
        for _ in 0..4 {
            u32le(0, &mut want); // the four tolerance lists
        }
        u32le(1, &mut want); // goal_time_tolerance
        u32le(0, &mut want);
        assert_eq!(bytes, want);
        let back: FollowJointTrajectoryGoal = cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&bytes)
            .unwrap()
            .0;
        assert_eq!(back, goal);
    }
}
