"""A joint trajectory controller on Cyclone DDS, as a ROS 2 node on rmw_cyclonedds puts one on the wire:
the `control_msgs/action/FollowJointTrajectory` server `acquire run --rmw cyclonedds` must drive, and
the joint states of the arm it moves.

    python trajectory_server.py DOMAIN CONTROLLER JOINTS Q0     (CYCLONEDDS_URI=file://.../loopback.xml)

CONTROLLER is `/arm_controller` (the action is CONTROLLER/follow_joint_trajectory), JOINTS the joint
names and Q0 the start positions (rad), both comma-separated.

On the wire, as rmw_cyclonedds (control_msgs 5.x, Jazzy's layout):
- the action's three services are the topics `rq/<action>/_action/<service>Request` and
  `rr/<action>/_action/<service>Reply`, of the types `control_msgs::action::dds_::
  FollowJointTrajectory_SendGoal_Request_` and so on, and every request and reply starts with
  rmw_cyclonedds's `cdds_request_header_t` (`uint64 guid`, `int64 seq`) in front of the message's
  CDR: the server reads it and writes it back unchanged in the reply, which is how the client knows
  the reply is its own;
- the status is `rt/<action>/_action/status` (transient local, keep last 1); no feedback is sent;
- joint states are `rt/joint_states` at 100 Hz: the commanded positions, interpolated linearly
  between the goal's points by their time_from_start, from where the arm was when the goal came.

A goal is accepted at once; its result (SUCCEEDED, error_code 0) is the reply to get_result once the
last point's time has passed. A cancel is accepted and the arm holds where it is.

stdout has one line per event for the test to read: `GOAL <n> <points>` per goal accepted,
`CANCEL <n>` per goal cancelled, and `FINAL <q,...>` at exit (SIGTERM or SIGINT). stderr says what came.
"""
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import List

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int8, int32, int64, sequence, uint8, uint16, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


def log(*what):
    print("trajectory_server:", *what, file=sys.stderr, flush=True)


def event(*what):
    print(*what, flush=True)


# --- builtin_interfaces, std_msgs, geometry_msgs, sensor_msgs ---


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
@annotate.final
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


# --- trajectory_msgs, control_msgs (5.x) ---


@dataclass
@annotate.final
class JointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectoryPoint_"):
    positions: sequence[float64]
    velocities: sequence[float64]
    accelerations: sequence[float64]
    effort: sequence[float64]
    time_from_start: Duration


@dataclass
@annotate.final
class JointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::JointTrajectory_"):
    header: Header
    joint_names: sequence[str]
    points: sequence[JointTrajectoryPoint]


@dataclass
@annotate.final
class MultiDOFJointTrajectoryPoint(IdlStruct, typename="trajectory_msgs::msg::dds_::MultiDOFJointTrajectoryPoint_"):
    transforms: sequence[Transform]
    velocities: sequence[Twist]
    accelerations: sequence[Twist]
    time_from_start: Duration


@dataclass
@annotate.final
class MultiDOFJointTrajectory(IdlStruct, typename="trajectory_msgs::msg::dds_::MultiDOFJointTrajectory_"):
    header: Header
    joint_names: sequence[str]
    points: sequence[MultiDOFJointTrajectoryPoint]


@dataclass
@annotate.final
class JointTolerance(IdlStruct, typename="control_msgs::msg::dds_::JointTolerance_"):
    name: str
    position: float64
    velocity: float64
    acceleration: float64


@dataclass
@annotate.final
class JointComponentTolerance(IdlStruct, typename="control_msgs::msg::dds_::JointComponentTolerance_"):
    joint_name: str
    component: uint16
    position: float64
    velocity: float64
    acceleration: float64


@dataclass
@annotate.final
class Goal(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_Goal_"):
    trajectory: JointTrajectory
    multi_dof_trajectory: MultiDOFJointTrajectory
    path_tolerance: sequence[JointTolerance]
    component_path_tolerance: sequence[JointComponentTolerance]
    goal_tolerance: sequence[JointTolerance]
    component_goal_tolerance: sequence[JointComponentTolerance]
    goal_time_tolerance: Duration


@dataclass
@annotate.final
class Result(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_Result_"):
    error_code: int32 = 0
    error_string: str = ""


# --- unique_identifier_msgs, action_msgs ---


@dataclass
@annotate.final
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: array[uint8, 16]


@dataclass
@annotate.final
class GoalInfo(IdlStruct, typename="action_msgs::msg::dds_::GoalInfo_"):
    goal_id: UUID
    stamp: Time


@dataclass
@annotate.final
class GoalStatus(IdlStruct, typename="action_msgs::msg::dds_::GoalStatus_"):
    goal_info: GoalInfo
    status: int8


@dataclass
@annotate.final
class GoalStatusArray(IdlStruct, typename="action_msgs::msg::dds_::GoalStatusArray_"):
    status_list: sequence[GoalStatus]


ACCEPTED, EXECUTING, SUCCEEDED, CANCELED = 1, 2, 4, 5


# --- the services, each request and reply behind rmw_cyclonedds's request header ---


@dataclass
@annotate.final
class RequestHeader(IdlStruct, typename="cdds_request_header_t"):
    """rmw_cyclonedds's serdata.hpp: the client's request writer (8 bytes) and the request's number."""
    guid: uint64
    seq: int64


@dataclass
@annotate.final
class SendGoalRequest(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_SendGoal_Request_"):
    header: RequestHeader
    goal_id: UUID
    goal: Goal


@dataclass
@annotate.final
class SendGoalResponse(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_SendGoal_Response_"):
    header: RequestHeader
    accepted: bool
    stamp: Time


@dataclass
@annotate.final
class GetResultRequest(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_GetResult_Request_"):
    header: RequestHeader
    goal_id: UUID


@dataclass
@annotate.final
class GetResultResponse(IdlStruct, typename="control_msgs::action::dds_::FollowJointTrajectory_GetResult_Response_"):
    header: RequestHeader
    status: int8
    result: Result


@dataclass
@annotate.final
class CancelGoalRequest(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Request_"):
    header: RequestHeader
    goal_info: GoalInfo


@dataclass
@annotate.final
class CancelGoalResponse(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Response_"):
    header: RequestHeader
    return_code: int8
    goals_canceling: sequence[GoalInfo]


def now_stamp() -> Time:
    ns = time.time_ns()
    return Time(ns // 1_000_000_000, ns % 1_000_000_000)


def seconds(d: Duration) -> float:
    return d.sec + d.nanosec * 1e-9


def goal_key(goal_id: UUID) -> bytes:
    return bytes(goal_id.uuid)


class Trajectory:
    """A goal being followed: from `start` at `t0` through its points by their time_from_start."""

    def __init__(self, start: List[float], t0: float, names: List[str], goal: Goal, joints: List[str]):
        order = [names.index(j) for j in joints]
        self.start, self.t0 = start, t0
        self.times = [seconds(p.time_from_start) for p in goal.trajectory.points]
        self.points = [[p.positions[i] for i in order] for p in goal.trajectory.points]

    def at(self, t: float) -> List[float]:
        s = t - self.t0
        previous_t, previous_q = 0.0, self.start
        for due, q in zip(self.times, self.points):
            if s < due:
                a = (s - previous_t) / (due - previous_t) if due > previous_t else 1.0
                return [p + a * (n - p) for p, n in zip(previous_q, q)]
            previous_t, previous_q = due, q
        return list(previous_q)

    def done(self, t: float) -> bool:
        return t - self.t0 >= (self.times[-1] if self.times else 0.0)


def main():
    domain, controller, joints, q0 = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
    joints = joints.split(",")
    q = [float(v) for v in q0.split(",")]
    action = controller.rstrip("/") + "/follow_joint_trajectory"
    base = action.lstrip("/") + "/_action/"

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append("SIGTERM"))
    signal.signal(signal.SIGINT, lambda *_: stop.append("SIGINT"))

    # rmw_qos_profile_services_default, rmw_qos_profile_action_status_default, the default profile; in
    # plain CDR (XCDR1), as rmw_cyclonedds writes.
    cdr = Policy.DataRepresentation(use_cdrv0_representation=True)
    reliable = Policy.Reliability.Reliable(max_blocking_time=100_000_000)
    service_qos = Qos(reliable, Policy.Durability.Volatile, Policy.History.KeepLast(10), cdr)
    status_qos = Qos(reliable, Policy.Durability.TransientLocal, Policy.History.KeepLast(1), cdr)
    dp = DomainParticipant(int(domain))

    def server(service, request_type, response_type):
        rq = Topic(dp, f"rq/{base}{service}Request", request_type, qos=service_qos)
        rr = Topic(dp, f"rr/{base}{service}Reply", response_type, qos=service_qos)
        return DataReader(dp, rq, qos=service_qos), DataWriter(dp, rr, qos=service_qos)

    goals_in, goals_out = server("send_goal", SendGoalRequest, SendGoalResponse)
    results_in, results_out = server("get_result", GetResultRequest, GetResultResponse)
    cancels_in, cancels_out = server("cancel_goal", CancelGoalRequest, CancelGoalResponse)
    status_out = DataWriter(dp, Topic(dp, f"rt/{base}status", GoalStatusArray, qos=status_qos), qos=status_qos)
    joints_out = DataWriter(dp, Topic(dp, "rt/joint_states", JointState, qos=service_qos), qos=service_qos)
    log(f"serving {action} for joints {','.join(joints)} from {q}")

    def take(reader, kind, what):
        """The requests that came, one by one, so that one that does not decode loses no other."""
        while True:
            try:
                got = reader.take(1)
            except Exception as e:  # whatever fails to decode is logged and skipped
                log(f"a {what} request does not decode as rmw_cyclonedds's (header + message): {e!r}")
                continue
            if not got:
                return
            if isinstance(got[0], kind):
                yield got[0]

    goals = {}  # goal id → [GoalInfo, status]
    pending_results = {}  # goal id → [RequestHeader]
    running = None  # (goal id, Trajectory)
    count = 0

    def publish_status():
        status_out.write(GoalStatusArray([GoalStatus(info, status) for info, status in goals.values()]))

    def finish(key, status):
        goals[key][1] = status
        publish_status()
        for header in pending_results.pop(key, []):
            results_out.write(GetResultResponse(header, status, Result(0, "")))
        log(f"goal {key.hex()} ended with status {status}")

    while not stop:
        t = time.monotonic()
        for request in take(goals_in, SendGoalRequest, "send_goal"):
            points = request.goal.trajectory.points
            names = list(request.goal.trajectory.joint_names)
            key = goal_key(request.goal_id)
            log(f"send_goal guid={request.header.guid:#018x} seq={request.header.seq} goal {key.hex()}: "
                f"{len(points)} points for {names}, the last due at "
                f"{seconds(points[-1].time_from_start) if points else 0:.3f} s")
            accepted = sorted(names) == sorted(joints) and len(points) > 0
            stamp = now_stamp()
            if accepted:
                if running is not None:
                    finish(running[0], CANCELED)  # preempted, as ros2_control does
                count += 1
                event("GOAL", count, len(points))
                goals[key] = [GoalInfo(request.goal_id, stamp), EXECUTING]
                running = (key, Trajectory(list(q), t, names, request.goal, joints))
            else:
                log("rejected: the joints are not the controller's, or there are no points")
            goals_out.write(SendGoalResponse(request.header, accepted, stamp))
            publish_status()
        for request in take(results_in, GetResultRequest, "get_result"):
            key = goal_key(request.goal_id)
            log(f"get_result guid={request.header.guid:#018x} seq={request.header.seq} goal {key.hex()}")
            if key not in goals:
                results_out.write(GetResultResponse(request.header, 0, Result(0, "")))
            elif goals[key][1] in (SUCCEEDED, CANCELED):
                results_out.write(GetResultResponse(request.header, goals[key][1], Result(0, "")))
            else:
                pending_results.setdefault(key, []).append(request.header)
        for request in take(cancels_in, CancelGoalRequest, "cancel_goal"):
            key = goal_key(request.goal_info.goal_id)
            log(f"cancel_goal guid={request.header.guid:#018x} seq={request.header.seq} goal {key.hex()}")
            if running is not None and running[0] == key:
                running = None
                event("CANCEL", count)
                cancels_out.write(CancelGoalResponse(request.header, 0, [goals[key][0]]))
                finish(key, CANCELED)
            else:
                cancels_out.write(CancelGoalResponse(request.header, 2 if key not in goals else 3, []))
        if running is not None:
            q = running[1].at(t)
            if running[1].done(t):
                finish(running[0], SUCCEEDED)
                running = None
        joints_out.write(JointState(Header(now_stamp(), ""), joints, q, [], []))
        time.sleep(max(0.0, 0.01 - (time.monotonic() - t)))

    log(f"stopped by {stop[0]} after {count} goals")
    event("FINAL", ",".join(f"{v:.9f}" for v in q))


if __name__ == "__main__":
    main()
