"""ctypes mirrors of the Rust payloads in ``schemas/src/live.rs``.

Every structure carries the iceoryx2 type name of its Rust twin (``type_name``), which ends in the
layout version: iceoryx2 connects a publisher and a subscriber only if type name, size and alignment
agree. The package's layout test compares these structures with ``include/nullstiff/layout.json``,
which the Rust side generates from its own types.
"""

import ctypes

MAX_JOINTS = 16
JOINT_NAME_BYTES = 32
FRAME_ID_BYTES = 64
LOAD_STEP_BYTES = 32
NOTE_BYTES = 128

_u8, _u32, _i32, _u64, _f64 = (
    ctypes.c_uint8,
    ctypes.c_uint32,
    ctypes.c_int32,
    ctypes.c_uint64,
    ctypes.c_double,
)


def _named(type_name, role):
    """Gives a structure its iceoryx2 type name and the role whose service carries it."""

    def decorate(cls):
        cls.type_name = staticmethod(lambda: type_name)
        cls.ROLE = role
        return cls

    return decorate


@_named("nullstiff::JointStateSample/1", "joint_state")
class JointStateSample(ctypes.Structure):
    """Joint state of up to 16 joints. 920 bytes."""

    _fields_ = [
        ("stamp_ns", _u64),
        ("sequence", _u64),
        ("count", _u32),
        ("position_side", _u8),
        ("has_velocity", _u8),
        ("has_effort", _u8),
        ("reserved", _u8),
        ("names", (_u8 * JOINT_NAME_BYTES) * MAX_JOINTS),
        ("position_rad", _f64 * MAX_JOINTS),
        ("velocity_rad_per_s", _f64 * MAX_JOINTS),
        ("effort_nm", _f64 * MAX_JOINTS),
    ]


@_named("nullstiff::WrenchSample/1", "wrench")
class WrenchSample(ctypes.Structure):
    """Force (N) and torque (N·m) at the TCP in a named frame. 136 bytes."""

    _fields_ = [
        ("stamp_ns", _u64),
        ("sequence", _u64),
        ("force_n", _f64 * 3),
        ("torque_nm", _f64 * 3),
        ("status", _u32),
        ("reserved", _u32),
        ("frame_id", _u8 * FRAME_ID_BYTES),
    ]


@_named("nullstiff::TcpPoseSample/1", "tcp_pose")
class TcpPoseSample(ctypes.Structure):
    """TCP position (m) and unit quaternion x y z w in a named frame. 136 bytes."""

    _fields_ = [
        ("stamp_ns", _u64),
        ("sequence", _u64),
        ("position_m", _f64 * 3),
        ("orientation_xyzw", _f64 * 4),
        ("frame_id", _u8 * FRAME_ID_BYTES),
    ]


@_named("nullstiff::TcpDisplacementSample/1", "tcp_displacement")
class TcpDisplacementSample(ctypes.Structure):
    """TCP displacement (m) from the posture's reference. 104 bytes."""

    _fields_ = [
        ("stamp_ns", _u64),
        ("sequence", _u64),
        ("displacement_m", _f64 * 3),
        ("frame_id", _u8 * FRAME_ID_BYTES),
    ]


@_named("nullstiff::TrialEventSample/1", "events")
class TrialEventSample(ctypes.Structure):
    """A trial event: new posture, new load step, or a note. 272 bytes."""

    _fields_ = [
        ("stamp_ns", _u64),
        ("sequence", _u64),
        ("posture_index", _i32),
        ("reserved", _u32),
        ("commanded_force_n", _f64 * 3),
        ("frame_id", _u8 * FRAME_ID_BYTES),
        ("load_step", _u8 * LOAD_STEP_BYTES),
        ("note", _u8 * NOTE_BYTES),
    ]


#: Every payload, in the order of layout.json.
PAYLOADS = [
    JointStateSample,
    WrenchSample,
    TcpPoseSample,
    TcpDisplacementSample,
    TrialEventSample,
]
