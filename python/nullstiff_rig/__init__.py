"""Publish onto a nullstiff rig's iceoryx2 services from Python.

    from nullstiff_rig import Rig
    rig = Rig("lab1")
    rig.joint_state(positions_rad=[0.1, 0.2], stamp_ns=...)
    rig.wrench(force_n=(0, 0, 5), torque_nm=(0, 0, 0))
    rig.event(posture=2, load_step="x+", note="operator pushed")

The payloads mirror ``include/nullstiff/layout.json``; services are ``nullstiff/<rig>/<role>``,
opened with exactly the settings of the Rust side.
"""

from .payloads import (
    FRAME_ID_BYTES,
    JOINT_NAME_BYTES,
    LOAD_STEP_BYTES,
    MAX_JOINTS,
    NOTE_BYTES,
    PAYLOADS,
    JointStateSample,
    TcpDisplacementSample,
    TcpPoseSample,
    TrialEventSample,
    WrenchSample,
)
from .rig import Rig, ServiceSettings, service_settings

__all__ = [
    "FRAME_ID_BYTES",
    "JOINT_NAME_BYTES",
    "LOAD_STEP_BYTES",
    "MAX_JOINTS",
    "NOTE_BYTES",
    "PAYLOADS",
    "JointStateSample",
    "TcpDisplacementSample",
    "TcpPoseSample",
    "TrialEventSample",
    "WrenchSample",
    "Rig",
    "ServiceSettings",
    "service_settings",
]
