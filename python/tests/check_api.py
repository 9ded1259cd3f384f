"""The Rig API without a recorder: bad input raises ValueError naming the field and publishes
nothing; a sample nobody receives is reported and counted; numpy arrays are accepted.

Usage: python check_api.py <rig>   (a rig name no recorder listens on)
"""

import sys

from nullstiff_rig import Rig, service_settings

failures = []


def expect_value_error(what, field, call, rig, role):
    sent = dict(rig.sent)
    sequence = rig._next_sequence.get(role)
    try:
        call()
    except ValueError as e:
        if field not in str(e):
            failures.append(f"{what}: ValueError {e!r} does not name {field!r}")
    else:
        failures.append(f"{what}: no ValueError")
    if rig.sent != sent or rig._next_sequence.get(role) != sequence:
        failures.append(f"{what}: something was published ({sent} -> {rig.sent})")


def main(name):
    rig = Rig(name, joint_names=["j1", "j2", "j3"], frame_id="base_link")
    # No recorder: the sample reaches nobody, which the return value and the counter say.
    if rig.wrench(force_n=(1, 2, 3), torque_nm=(0, 0, 0), stamp_ns=1) != 0:
        failures.append("a wrench without a recorder claims recipients")
    if rig.undelivered["wrench"] != 1 or rig.sent["wrench"] != 1:
        failures.append(f"undelivered not counted: {rig.undelivered}, sent {rig.sent}")

    bad = [
        ("joint count", "positions_rad", lambda: rig.joint_state([0.1, 0.2], stamp_ns=5), "joint_state"),
        ("NaN position", "positions_rad[1]", lambda: rig.joint_state([0.1, float("nan"), 0.3], 5), "joint_state"),
        ("infinite force", "force_n[2]", lambda: rig.wrench((0, 0, float("inf")), (0, 0, 0), 5), "wrench"),
        ("short torque", "torque_nm", lambda: rig.wrench((0, 0, 0), (0, 0), 5), "wrench"),
        ("float stamp", "stamp_ns", lambda: rig.wrench((0, 0, 0), (0, 0, 0), stamp_ns=1.5), "wrench"),
        ("negative stamp", "stamp_ns", lambda: rig.wrench((0, 0, 0), (0, 0, 0), stamp_ns=-1), "wrench"),
        ("bool stamp", "stamp_ns", lambda: rig.tcp_pose((0, 0, 0), (0, 0, 0, 1), stamp_ns=True), "tcp_pose"),
        ("quaternion", "orientation_xyzw", lambda: rig.tcp_pose((0, 0, 0), (0, 0, 0, 2), 5), "tcp_pose"),
        ("text position", "position_m", lambda: rig.tcp_pose("abc", (0, 0, 0, 1), 5), "tcp_pose"),
        ("long note", "note", lambda: rig.event(note="x" * 128), "events"),
        ("float posture", "posture", lambda: rig.event(posture=1.0), "events"),
    ]
    for what, field, call, role in bad:
        expect_value_error(what, field, call, rig, role)

    # A publisher without joint_names takes its joint count from its first message.
    free = Rig(name)
    free.joint_state([0.0] * 4, stamp_ns=1)
    expect_value_error("count after first", "expected 4 joints", lambda: free.joint_state([0.0] * 5, 2), free, "joint_state")

    try:
        import numpy as np
    except ImportError:
        failures.append("numpy is not installed in this environment: its path is untested")
    else:
        rig.joint_state(np.array([0.1, 0.2, 0.3]), stamp_ns=np.int64(7))
        rig.tcp_pose(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), stamp_ns=np.uint64(8))
        expect_value_error("numpy NaN", "displacement_m[0]", lambda: rig.tcp_displacement(np.array([np.nan, 0, 0]), 9), rig, "tcp_displacement")
        if rig._next_sequence.get("joint_state") != 1 or rig._next_sequence.get("tcp_pose") != 1:
            failures.append(f"numpy samples not numbered: {rig._next_sequence}")

    # A service another program created with another payload: the error names ours.
    import ctypes

    import iceoryx2 as iox2

    class Foreign(ctypes.Structure):
        _fields_ = [("a", ctypes.c_uint64)]

        @staticmethod
        def type_name():
            return "other::Foreign/1"

    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    _foreign = (
        node.service_builder(iox2.ServiceName.new(f"nullstiff/{name}-foreign/wrench"))
        .publish_subscribe(Foreign)
        .create()
    )
    try:
        Rig(f"{name}-foreign").wrench((0, 0, 0), (0, 0, 0), 1)
    except RuntimeError as e:
        if "nullstiff::WrenchSample/1 (136 bytes, alignment 8)" not in str(e):
            failures.append(f"a foreign payload's error does not name ours: {e}")
    else:
        failures.append("a service with a foreign payload was opened")

    if service_settings("wrench").subscriber_max_buffer_size != 14016:
        failures.append("wrench buffer is not the Rust side's 14016")
    for f in failures:
        print(f, file=sys.stderr)
    print(f"{len(bad) + 2} bad inputs checked, {len(failures)} failures")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
