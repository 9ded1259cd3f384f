"""A Cyclone DDS publisher of geometry_msgs/WrenchStamped under ROS 2's names and in plain CDR, as a ROS 2
node on rmw_cyclonedds sends it: the other DDS implementation `acquire ros2` must interoperate with.

    python wrench_publisher.py DOMAIN COUNT     (CYCLONEDDS_URI=file://.../loopback.xml)

Sample i has force (i, 0.5, -40) N, torque (0, 0, 0.1) N·m and the stamp 1.7e9 s + i ms.
"""
import sys
import time
from dataclasses import dataclass
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic
from cyclonedds.core import Qos, Policy
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, uint32
import cyclonedds.idl.annotations as annotate


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
@annotate.final
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
@annotate.final
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


domain, count = int(sys.argv[1]), int(sys.argv[2])
qos = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000), Policy.History.KeepLast(5000),
          Policy.DataRepresentation(use_cdrv0_representation=True))
dp = DomainParticipant(domain)
topic = Topic(dp, "rt/ft/wrench", WrenchStamped, qos=qos)
writer = DataWriter(dp, topic, qos=qos)
# Wait for the bridge's reader.
deadline = time.time() + 30
while writer.get_matched_subscriptions() == [] and time.time() < deadline:
    time.sleep(0.05)
time.sleep(1.0)
for i in range(count):
    writer.write(WrenchStamped(Header(Time(1_700_000_000 + i // 1000, (i % 1000) * 1_000_000), "ft_sensor"),
                               Wrench(Vector3(float(i), 0.5, -40.0), Vector3(0.0, 0.0, 0.1))))
    time.sleep(0.001)
time.sleep(2.0)
print("sent", count)
