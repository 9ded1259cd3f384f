#!/usr/bin/env python3
"""Write fixtures/ros2_foreign.mcap with an independent ROS 2 writer (mcap-ros2-support).

The file stands in for a rosbag2 recording from another lab: its own topic names, the standard
message definitions as rosbag2 stores them (comments, default values, constants), and CDR bytes
produced by Python's encoder rather than ours. tests/mcap_files.rs decodes it with our decoders;
the values below are repeated there.

    pip install mcap mcap-ros2-support
    python3 schemas/scripts/make_ros2_fixture.py            # writes schemas/fixtures/ros2_foreign.mcap
    python3 schemas/scripts/make_ros2_fixture.py --golden   # prints CDR bytes for the golden tests
"""

import argparse
import pathlib

from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

SEP = "=" * 80

TIME = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""

HEADER = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""

VECTOR3 = """\
# This represents a vector in free space.

# This is semantically different than a point.
# A vector is always anchored at the origin.
# When a transform is applied to a vector, only the rotational component is applied.

float64 x
float64 y
float64 z
"""

POINT = """\
# This contains the position of a point in free space
float64 x
float64 y
float64 z
"""

QUATERNION = """\
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""


def full(top, *deps):
    text = top
    for name, body in deps:
        text += "\n" + SEP + "\nMSG: " + name + "\n" + body
    return text


JOINT_STATE = full(
    """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# All arrays in this message should have the same size, or be empty.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
""",
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)

WRENCH_STAMPED = full(
    """\
# A wrench with reference coordinate frame and timestamp
std_msgs/Header header
Wrench wrench
""",
    ("geometry_msgs/Wrench", "# This represents force in free space, separated into\n"
     "# its linear and angular parts.\nVector3  force\nVector3  torque\n"),
    ("geometry_msgs/Vector3", VECTOR3),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)

POSE_STAMPED = full(
    """\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
""",
    ("geometry_msgs/Pose", "# A representation of pose in free space, composed of position and orientation.\n\n"
     "Point position\nQuaternion orientation\n"),
    ("geometry_msgs/Point", POINT),
    ("geometry_msgs/Quaternion", QUATERNION),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)

VECTOR3_STAMPED = full(
    """\
# This represents a Vector3 with reference coordinate frame and timestamp

# Note that this follows vector semantics with it always anchored at the origin,
# so the rotational elements of a transform are the only parts applied when transforming.

std_msgs/Header header
Vector3 vector
""",
    ("geometry_msgs/Vector3", VECTOR3),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
)


def stamp(sec, nanosec, frame):
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame}


def write_fixture(path):
    with open(path, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        ws = writer.register_msgdef("geometry_msgs/msg/WrenchStamped", WRENCH_STAMPED)
        ps = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        vs = writer.register_msgdef("geometry_msgs/msg/Vector3Stamped", VECTOR3_STAMPED)
        for i in range(3):
            t = 1_700_000_000 + i
            log = t * 1_000_000_000 + 250_000_000
            writer.write_message(
                "/lbr/joint_states", js,
                {"header": stamp(t, 100 + i, ""),
                 "name": ["lbr_A1", "lbr_A2", "lbr_A3"],
                 "position": [0.1 * i, -0.5, 1.25],
                 "velocity": [] if i == 0 else [0.01, 0.02, 0.03],
                 "effort": [1.5, -2.5, 0.125]},
                log_time=log, publish_time=t * 1_000_000_000 + 100 + i, sequence=i)
            writer.write_message(
                "/ft_sensor/wrench_raw", ws,
                {"header": stamp(t, 200, "ft_sensor_link"),
                 "wrench": {"force": {"x": 1.0 + i, "y": -2.0, "z": 3.5},
                            "torque": {"x": 0.25, "y": 0.0, "z": -0.125}}},
                log_time=log, publish_time=t * 1_000_000_000 + 200, sequence=i)
            writer.write_message(
                "/tcp/pose", ps,
                {"header": stamp(t, 300, "lbr_link_0"),
                 "pose": {"position": {"x": 0.5, "y": 0.0, "z": 0.75 + 0.001 * i},
                          "orientation": {"x": 0.0, "y": 0.6, "z": 0.0, "w": 0.8}}},
                log_time=log, publish_time=t * 1_000_000_000 + 300, sequence=i)
            writer.write_message(
                "/tcp/displacement", vs,
                {"header": stamp(t, 400, "lbr_link_0"),
                 "vector": {"x": 0.001 * i, "y": -0.002, "z": 0.0}},
                log_time=log, publish_time=t * 1_000_000_000 + 400, sequence=i)
        writer.finish()


def golden():
    """CDR bytes of the golden messages in tests/cdr.rs, encoded by mcap-ros2-support."""
    from mcap_ros2._dynamic import serialize_dynamic

    cases = [
        ("sensor_msgs/msg/JointState", JOINT_STATE,
         {"header": stamp(10, 500, ""), "name": ["j1"], "position": [0.5], "velocity": [], "effort": [1.5]}),
        ("geometry_msgs/msg/WrenchStamped", WRENCH_STAMPED,
         {"header": stamp(1, 0, "ft"), "wrench": {"force": {"x": 1.0, "y": 0.0, "z": -1.0},
                                                  "torque": {"x": 0.5, "y": 0.0, "z": 0.0}}}),
        ("geometry_msgs/msg/PoseStamped", POSE_STAMPED,
         {"header": stamp(2, 3, "world"), "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0},
                                                   "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}),
        ("geometry_msgs/msg/Vector3Stamped", VECTOR3_STAMPED,
         {"header": stamp(1, 2, "base"), "vector": {"x": 1.0, "y": 2.0, "z": 3.0}}),
    ]
    for name, text, msg in cases:
        data = serialize_dynamic(name, text)[name](msg)
        print(name, data.hex())


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--golden", action="store_true", help="print golden CDR bytes instead")
    parser.add_argument("--out", type=pathlib.Path,
                        default=pathlib.Path(__file__).resolve().parent.parent / "fixtures" / "ros2_foreign.mcap")
    args = parser.parse_args()
    if args.golden:
        golden()
    else:
        write_fixture(args.out)
        print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")
