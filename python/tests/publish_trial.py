"""Publishes a small whole trial onto a rig's services, as a rig program would, and writes every
sample it sent as one JSON line (floats as their IEEE 754 bits) into a file, so that a test can
compare them with the recording.

Usage: python publish_trial.py <rig> <sent.jsonl>
Waits for a recorder on every role first; exits 1 if any sample reached no subscriber.
"""

import json
import math
import struct
import sys
import time

from nullstiff_rig import Rig

JOINTS = ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]
POSTURES = 2
LOAD_STEPS = ["zero", "x+", "x-"]
SAMPLES_PER_STEP = 20
ROLES = ["joint_state", "wrench", "tcp_pose", "tcp_displacement", "events"]


def bits(value):
    """The IEEE 754 bits of a float: JSON numbers need not round-trip exactly, these do."""
    return struct.unpack("<Q", struct.pack("<d", float(value)))[0]


def main(name, sent_path):
    rig = Rig(name, joint_names=JOINTS, frame_id="base_link")
    if not rig.wait_for_subscribers(ROLES, timeout_s=60):
        print("no recorder subscribed within 60 s", file=sys.stderr)
        return 1
    sent = []

    def record(role, stamp, values, texts):
        sent.append(
            {"role": role, "sequence": sum(1 for s in sent if s["role"] == role),
             "stamp_ns": stamp, "value_bits": [bits(v) for v in values], "texts": texts}
        )

    stamp = time.time_ns()
    for posture in range(POSTURES):
        for step, label in enumerate(LOAD_STEPS):
            stamp += 1_000_000
            force = [0.0, 0.0, 0.0]
            if label != "zero":
                force[0] = 10.0 if label == "x+" else -10.0
            note = f"posture {posture}, step {label}"
            rig.event(posture=posture, load_step=label, note=note, commanded_force_n=force, stamp_ns=stamp)
            record("events", stamp, [float(posture)] + force, [label, note])
            for k in range(SAMPLES_PER_STEP):
                stamp += 1_000_000
                t = (posture * 100 + step * SAMPLES_PER_STEP + k) * 1e-3
                q = [0.1 * posture + 0.01 * j + t for j in range(len(JOINTS))]
                qd = [math.cos(t + j) for j in range(len(JOINTS))]
                rig.joint_state(positions_rad=q, velocities_rad_per_s=qd, stamp_ns=stamp)
                record("joint_state", stamp, q + qd, JOINTS)
                f = [force[0] + 0.01 * k, -0.5, 2.0 + t]
                tq = [0.1, 0.2 * t, -0.3]
                rig.wrench(force_n=f, torque_nm=tq, stamp_ns=stamp)
                record("wrench", stamp, f + tq, ["base_link"])
                half = 0.5 * (0.3 + t)
                quat = [0.0, 0.0, math.sin(half), math.cos(half)]
                pos = [0.4 + 1e-5 * force[0], 0.1, 0.5 - t]
                rig.tcp_pose(position_m=pos, orientation_xyzw=quat, stamp_ns=stamp)
                record("tcp_pose", stamp, pos + quat, ["base_link"])
                d = [1e-5 * force[0], 0.0, -1e-6 * k]
                rig.tcp_displacement(displacement_m=d, stamp_ns=stamp)
                record("tcp_displacement", stamp, d, ["base_link"])
    with open(sent_path, "w", encoding="utf-8") as f:
        for line in sent:
            f.write(json.dumps(line) + "\n")
    lost = {r: n for r, n in rig.undelivered.items() if n}
    if lost:
        print(f"samples that reached no recorder: {lost}", file=sys.stderr)
        return 1
    print(f"published {len(sent)} samples: {rig.sent}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
