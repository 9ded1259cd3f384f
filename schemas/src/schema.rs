//! `ros2msg` schema texts, concatenated the way rosbag2 stores them in MCAP files.
//!
//! A complete definition starts with the top-level `.msg` text. Each dependency follows, depth first
//! in the order rosbag2 visits them, after a blank line, a line of 80 `=` and a line `MSG: pkg/Type`.
//! Decoding never parses these texts (decoders are chosen by schema name); they are there so that
//! Foxglove, `ros2 bag` and `mcap-ros2-support` can decode the file without our code.

use crate::Role;

/// MCAP profile of every file nullstiff writes.
pub const PROFILE: &str = "ros2";
/// MCAP schema encoding of every schema nullstiff writes.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// MCAP message encoding of every channel nullstiff writes.
pub const MESSAGE_ENCODING: &str = "cdr";

/// The line that separates the definitions in a concatenated schema text (80 `=`).
pub const SEPARATOR: &str =
    "================================================================================";

// The texts live in a macro so that `concat!` can join them into the full definitions at compile time.
macro_rules! msg_text {
    (TIME_MSG) => {
        "\
# Time since the Unix epoch (or since the start of a simulation).
# Seconds; may be negative for times before the epoch.
int32 sec

# Nanoseconds within the second, 0 to 999999999.
uint32 nanosec
"
    };
    (HEADER_MSG) => {
        "\
# Stamp and frame of higher-level stamped data types.

# When the data was taken (source stamp).
builtin_interfaces/Time stamp

# Frame the data is expressed in.
string frame_id
"
    };
    (JOINT_STATE_MSG) => {
        "\
# State of a set of joints. All arrays have the same length as name, except that velocity and
# effort may be empty when not measured.
# Units: position rad (revolute) or m (prismatic); velocity rad/s or m/s; effort N*m or N.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"
    };
    (VECTOR3_MSG) => {
        "\
# A vector in free space. Use Point for positions.

float64 x
float64 y
float64 z
"
    };
    (WRENCH_MSG) => {
        "\
# Force (N) and torque (N*m) in free space, separated into linear and angular parts.

Vector3  force
Vector3  torque
"
    };
    (WRENCH_STAMPED_MSG) => {
        "\
# A wrench with reference frame and stamp.

std_msgs/Header header
Wrench wrench
"
    };
    (POINT_MSG) => {
        "\
# Position of a point in free space (m).

float64 x
float64 y
float64 z
"
    };
    (QUATERNION_MSG) => {
        "\
# Orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"
    };
    (POSE_MSG) => {
        "\
# A pose in free space: position and orientation.

Point position
Quaternion orientation
"
    };
    (POSE_STAMPED_MSG) => {
        "\
# A pose with reference frame and stamp.

std_msgs/Header header
Pose pose
"
    };
    (VECTOR3_STAMPED_MSG) => {
        "\
# A vector with reference frame and stamp.

std_msgs/Header header
Vector3 vector
"
    };
    (TRIAL_EVENT_MSG) => {
        "\
# A mark in a stiffness trial: a new posture, a new load step, or a note.
# header.stamp is the source stamp; header.frame_id is the frame of commanded_force.

std_msgs/Header header

# Index of the null-space posture the event belongs to; -1 if none.
int32 posture_index

# Load-step label, e.g. \"step_3\", \"unload\"; empty if none.
string load_step

# Commanded force at the TCP (N).
geometry_msgs/Vector3 commanded_force

# Free text.
string note
"
    };
    (STRING_MSG) => {
        "\
# A string (here: the URDF of the robot the recording is for, on /robot_description).

string data
"
    };
    (TRANSFORM_MSG) => {
        "\
# The transform between two coordinate frames in free space.

Vector3 translation
Quaternion rotation
"
    };
    (TRANSFORM_STAMPED_MSG) => {
        "\
# The pose of the frame child_frame_id in the frame header.frame_id, at header.stamp.

std_msgs/Header header
string child_frame_id
Transform transform
"
    };
    (TF_MESSAGE_MSG) => {
        "\
geometry_msgs/TransformStamped[] transforms
"
    };
    (RECORDER_STATS_MSG) => {
        "\
# The recorder's counters, one entry per recorded topic; all arrays have the length of topics.
# Counters are cumulative since the start of the recording.

std_msgs/Header header

# MCAP topic names.
string[] topics

# Samples received and written.
uint64[] received

# Samples missing according to the publishers' sequence numbers.
uint64[] sequence_gaps

# Samples received but not written (e.g. the writer could not keep up).
uint64[] dropped

# Samples written with a non-zero sensor status word.
uint64[] flagged

# Samples whose sequence number went backwards on the same publisher, or jumped further ahead than
# the publisher can have sent (the recorder then counts from the new number again).
uint64[] out_of_order
"
    };
}

/// `builtin_interfaces/msg/Time`.
pub const TIME_MSG: &str = msg_text!(TIME_MSG);

/// `std_msgs/msg/Header`.
pub const HEADER_MSG: &str = msg_text!(HEADER_MSG);

/// `sensor_msgs/msg/JointState`.
pub const JOINT_STATE_MSG: &str = msg_text!(JOINT_STATE_MSG);

/// `geometry_msgs/msg/Vector3`.
pub const VECTOR3_MSG: &str = msg_text!(VECTOR3_MSG);

/// `geometry_msgs/msg/Wrench`.
pub const WRENCH_MSG: &str = msg_text!(WRENCH_MSG);

/// `geometry_msgs/msg/WrenchStamped`.
pub const WRENCH_STAMPED_MSG: &str = msg_text!(WRENCH_STAMPED_MSG);

/// `geometry_msgs/msg/Point`.
pub const POINT_MSG: &str = msg_text!(POINT_MSG);

/// `geometry_msgs/msg/Quaternion`.
pub const QUATERNION_MSG: &str = msg_text!(QUATERNION_MSG);

/// `geometry_msgs/msg/Pose`.
pub const POSE_MSG: &str = msg_text!(POSE_MSG);

/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED_MSG: &str = msg_text!(POSE_STAMPED_MSG);

/// `geometry_msgs/msg/Vector3Stamped`.
pub const VECTOR3_STAMPED_MSG: &str = msg_text!(VECTOR3_STAMPED_MSG);

/// `nullstiff_msgs/msg/TrialEvent`.
pub const TRIAL_EVENT_MSG: &str = msg_text!(TRIAL_EVENT_MSG);

/// `nullstiff_msgs/msg/RecorderStats`.
pub const RECORDER_STATS_MSG: &str = msg_text!(RECORDER_STATS_MSG);

/// Builds a rosbag2-style concatenated text from a top-level text and `(name, text)` dependencies.
macro_rules! concat_msgs {
    ($top:ident $(, $name:literal => $text:ident)* $(,)?) => {
        concat!(
            msg_text!($top)
            $(, "\n", "================================================================================",
               "\nMSG: ", $name, "\n", msg_text!($text))*
        )
    };
}

// Dependencies are listed depth first, each package's set sorted by name, every type once: the
// order rosbag2's LocalMessageDefinitionSource produces.
const JOINT_STATE_FULL: &str = concat_msgs!(
    JOINT_STATE_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);
const WRENCH_STAMPED_FULL: &str = concat_msgs!(
    WRENCH_STAMPED_MSG,
    "geometry_msgs/Wrench" => WRENCH_MSG,
    "geometry_msgs/Vector3" => VECTOR3_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);
const POSE_STAMPED_FULL: &str = concat_msgs!(
    POSE_STAMPED_MSG,
    "geometry_msgs/Pose" => POSE_MSG,
    "geometry_msgs/Point" => POINT_MSG,
    "geometry_msgs/Quaternion" => QUATERNION_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);
const VECTOR3_STAMPED_FULL: &str = concat_msgs!(
    VECTOR3_STAMPED_MSG,
    "geometry_msgs/Vector3" => VECTOR3_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);
const TRIAL_EVENT_FULL: &str = concat_msgs!(
    TRIAL_EVENT_MSG,
    "geometry_msgs/Vector3" => VECTOR3_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);
const RECORDER_STATS_FULL: &str = concat_msgs!(
    RECORDER_STATS_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);

/// `std_msgs/msg/String`, complete.
pub const STRING_FULL: &str = msg_text!(STRING_MSG);
/// `tf2_msgs/msg/TFMessage`, complete.
pub const TF_MESSAGE_FULL: &str = concat_msgs!(
    TF_MESSAGE_MSG,
    "geometry_msgs/TransformStamped" => TRANSFORM_STAMPED_MSG,
    "geometry_msgs/Transform" => TRANSFORM_MSG,
    "geometry_msgs/Quaternion" => QUATERNION_MSG,
    "geometry_msgs/Vector3" => VECTOR3_MSG,
    "std_msgs/Header" => HEADER_MSG,
    "builtin_interfaces/Time" => TIME_MSG,
);

/// The MCAP schema name of a role, e.g. `sensor_msgs/msg/JointState` (same as [`Role::ros_type`]).
pub const fn schema_name(role: Role) -> &'static str {
    role.ros_type()
}

/// The complete `ros2msg` definition of a role's type, with every dependency, as rosbag2 writes it.
pub const fn schema_text(role: Role) -> &'static str {
    match role {
        Role::JointState => JOINT_STATE_FULL,
        Role::Wrench => WRENCH_STAMPED_FULL,
        Role::TcpPose => POSE_STAMPED_FULL,
        Role::TcpDisplacement => VECTOR3_STAMPED_FULL,
        Role::Events => TRIAL_EVENT_FULL,
        Role::RecorderStats => RECORDER_STATS_FULL,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texts_follow_the_rosbag2_layout() {
        assert_eq!(SEPARATOR.len(), 80);
        assert!(SEPARATOR.bytes().all(|b| b == b'='));
        let text = schema_text(Role::JointState);
        assert!(text.starts_with(JOINT_STATE_MSG));
        let parts: Vec<&str> = text.split(&format!("\n{SEPARATOR}\n")).collect();
        assert_eq!(parts.len(), 3);
        assert!(parts[1].starts_with("MSG: std_msgs/Header\n"));
        assert!(parts[2].starts_with("MSG: builtin_interfaces/Time\n"));
        for role in Role::ALL {
            let text = schema_text(role);
            let deps = text.matches("\nMSG: ").count();
            assert_eq!(deps, text.matches(SEPARATOR).count(), "{role}");
            assert!(text.contains("MSG: builtin_interfaces/Time\n"), "{role}");
        }
    }
}
