#!/usr/bin/env python3
"""Reads a nullstiff recording with the Python mcap + mcap-ros2-support readers (what Foxglove's and
rosbag2's Python tooling use) and checks its drawing of the robot against Pinocchio:

- /robot_description is one std_msgs/String whose URDF Pinocchio builds a model from;
- every transform on /tf_static and /tf (but the TCP frames, which the URDF does not have) is the
  placement of its child link in its parent link that Pinocchio's forward kinematics gives for the
  joint state with the same stamp (the fixed ones at any joint state).

Prints one JSON line with what it checked; exits non-zero on the first disagreement.

    python check_tf.py trial.mcap
"""

import json
import sys

import numpy as np
import pinocchio as pin
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TCP_FRAMES = {"tcp", "tcp_measured"}
TOLERANCE = 1e-9


def read(path):
    urdf, fixed, moving, joints = [], [], [], {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = ["/robot_description", "/tf_static", "/tf", "/joint_states"]
        for schema, channel, message, msg in reader.iter_decoded_messages(topics=topics):
            if channel.topic == "/robot_description":
                assert schema.name == "std_msgs/msg/String", schema.name
                urdf.append(msg.data)
            elif channel.topic == "/tf_static":
                fixed.extend(msg.transforms)
            elif channel.topic == "/tf":
                assert schema.name == "tf2_msgs/msg/TFMessage", schema.name
                moving.append((message.publish_time, msg.transforms))
            else:
                joints[message.publish_time] = (list(msg.name), list(msg.position))
    assert len(urdf) == 1, f"{len(urdf)} /robot_description messages"
    return urdf[0], fixed, moving, joints


def configuration(model, names, positions):
    q = pin.neutral(model)
    for name, value in zip(names, positions):
        if not model.existJointName(name):
            continue
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # a continuous joint: cos, sin
            q[joint.idx_q], q[joint.idx_q + 1] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value
    return q


def error(data, model, t):
    parent = data.oMf[model.getFrameId(t.header.frame_id)]
    child = data.oMf[model.getFrameId(t.child_frame_id)]
    want = parent.inverse() * child
    r, p = t.transform.rotation, t.transform.translation
    got = pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).matrix(), np.array([p.x, p.y, p.z]))
    return max(
        np.abs(want.translation - got.translation).max(), np.abs(want.rotation - got.rotation).max()
    )


def main(path):
    urdf, fixed, moving, joints = read(path)
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    checked, transforms, worst, measured = 0, 0, 0.0, 0
    for stamp, tf in moving:
        links = [t for t in tf if t.child_frame_id not in TCP_FRAMES]
        measured += len(tf) - len(links)
        if not links:
            continue
        assert stamp in joints, f"/tf at {stamp} has no joint state of its stamp"
        pin.framesForwardKinematics(model, data, configuration(model, *joints[stamp]))
        for t in links + [t for t in fixed if t.child_frame_id not in TCP_FRAMES]:
            e = error(data, model, t)
            worst = max(worst, e)
            assert e < TOLERANCE, f"{t.header.frame_id} -> {t.child_frame_id} at {stamp}: off by {e}"
            transforms += 1
        checked += 1
    assert checked > 0, "no /tf of the links"
    assert measured > 0, "no tcp_measured frame"
    assert any(t.child_frame_id == "tcp" for t in fixed), "no tcp frame on /tf_static"
    print(json.dumps({"robot": model.name, "tf_messages": checked, "transforms": transforms,
                      "tcp_measured": measured, "worst": worst}))


if __name__ == "__main__":
    main(sys.argv[1])
