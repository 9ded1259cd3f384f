#!/usr/bin/env python3
"""Write analyze/tests/fixtures/rosbag2_trial.mcap: a trial as another lab's ROS 2 tools would record it.

The data come from the committed synthetic sample datasets/samples/mrr-r1.mcap (decoded with
mcap-ros2-support), re-written with the independent mcap-ros2-support writer: the standard .msg texts
as rosbag2 stores them (comments, defaults), lz4 chunks, its own topic names, no trial events, no
nullstiff metadata, and a second PoseStamped topic (a base marker) so the TCP topic must be chosen with
--topic. The test in analyze/tests/analysis.rs analyses it with:

    analyze fit rosbag2_trial.mcap --robot mrr-r1 --topic tcp_pose=/vicon/tcp/pose

    pip install mcap mcap-ros2-support
    python3 analyze/scripts/make_rosbag2_trial.py
"""

import importlib.util
import pathlib

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

ROOT = pathlib.Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("fixture", ROOT / "schemas/scripts/make_ros2_fixture.py")
defs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(defs)

TOPICS = {"/joint_states": "/lbr/joint_states", "/wrench": "/ati/ft_sensor/wrench", "/tcp_pose": "/vicon/tcp/pose"}


def header(h):
    return {"stamp": {"sec": h.stamp.sec, "nanosec": h.stamp.nanosec}, "frame_id": h.frame_id}


def main():
    source = ROOT / "datasets/samples/mrr-r1.mcap"
    out = ROOT / "analyze/tests/fixtures/rosbag2_trial.mcap"
    with open(source, "rb") as f_in, open(out, "wb") as f_out:
        writer = Writer(f_out, compression=CompressionType.LZ4)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", defs.JOINT_STATE)
        ws = writer.register_msgdef("geometry_msgs/msg/WrenchStamped", defs.WRENCH_STAMPED)
        ps = writer.register_msgdef("geometry_msgs/msg/PoseStamped", defs.POSE_STAMPED)
        seq = {}
        for schema, channel, message, msg in make_reader(f_in, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            topic = TOPICS.get(channel.topic)
            if topic is None:
                continue
            n = seq.get(topic, 0)
            seq[topic] = n + 1
            kw = dict(log_time=message.log_time, publish_time=message.publish_time, sequence=n)
            if channel.topic == "/joint_states":
                writer.write_message(topic, js, {"header": header(msg.header), "name": list(msg.name), "position": list(msg.position),
                                                 "velocity": list(msg.velocity), "effort": list(msg.effort)}, **kw)
            elif channel.topic == "/wrench":
                f, t = msg.wrench.force, msg.wrench.torque
                writer.write_message(topic, ws, {"header": header(msg.header), "wrench": {
                    "force": {"x": f.x, "y": f.y, "z": f.z}, "torque": {"x": t.x, "y": t.y, "z": t.z}}}, **kw)
            else:
                p, q = msg.pose.position, msg.pose.orientation
                pose = {"header": header(msg.header), "pose": {"position": {"x": p.x, "y": p.y, "z": p.z},
                                                               "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}}}
                writer.write_message(topic, ps, pose, **kw)
                # A fixed base marker on a second pose topic.
                marker = {"header": header(msg.header), "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                                                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
                writer.write_message("/vicon/base/pose", ps, marker, **kw)
        writer.finish()
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
