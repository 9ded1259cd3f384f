"""Well-formed seeds for the datagram, payload and calibration fuzzers."""
import struct
from pathlib import Path

corpus = Path(__file__).resolve().parent / "corpus"


def rdt_record(seq: int, counts) -> bytes:
    return struct.pack(">III6i", seq, seq, 0, *counts)


(corpus / "rdt_datagram" / "one-record").write_bytes(rdt_record(1, [1000, -2000, 30000, 5, -6, 7]))
(corpus / "rdt_datagram" / "buffered-three").write_bytes(b"".join(rdt_record(i, [i] * 6) for i in range(3)))
(corpus / "rdt_datagram" / "request").write_bytes(struct.pack(">HHI", 0x1234, 2, 0))

# kind byte (payload type), then the payload's bytes; zeros are a valid empty sample of each type.
sizes = {0: 920, 1: 136, 2: 136, 3: 104, 4: 272}
for kind, size in sizes.items():
    (corpus / "live_payloads" / f"kind-{kind}-zero").write_bytes(bytes([kind]) + bytes(size))
joint = bytearray(920)
struct.pack_into("<QQIBBBB", joint, 0, 1_700_000_000_000_000_000, 7, 2, 0, 1, 1, 0)
joint[24:30] = b"joint1"  # names start after the 24-byte head, 32 bytes each
joint[56:62] = b"joint2"
(corpus / "live_payloads" / "kind-0-two-joints").write_bytes(bytes([0]) + bytes(joint))

(corpus / "netft_calibration" / "netftapi2.xml").write_text(
    "<?xml version=\"1.0\"?><netft><cfgcpf>1000000</cfgcpf><cfgcpt>1000000</cfgcpt>"
    "<cfgfu>2</cfgfu><cfgtu>3</cfgtu></netft>"
)


class Cdr:
    """Plain CDR little endian after the encapsulation header, aligned from the body's start."""

    def __init__(self):
        self.body = bytearray()

    def align(self, n):
        self.body += bytes(-len(self.body) % n)

    def u32(self, v):
        self.align(4)
        self.body += struct.pack("<I", v)

    def i32(self, v):
        self.align(4)
        self.body += struct.pack("<i", v)

    def f64s(self, *vs):
        self.align(8)
        self.body += struct.pack(f"<{len(vs)}d", *vs)

    def string(self, s):
        data = s.encode() + b"\0"
        self.u32(len(data))
        self.body += data

    def header(self, sec, frame):
        self.i32(sec)
        self.u32(0)
        self.string(frame)

    def bytes(self):
        return b"\x00\x01\x00\x00" + bytes(self.body)


# kind byte (decoder: 0 joints onto a robot, 1 joints as named, 2 wrench, 3 pose, 4 /tf, 5 displacement,
# 6 event), then the CDR payload.
ros2 = corpus / "ros2_bridge"
ros2.mkdir(exist_ok=True)
joints = Cdr()
joints.header(1_700_000_000, "")
joints.u32(3)
for name in ("joint_3", "joint_1", "joint_2"):
    joints.string(name)
for values in ([0.3, 0.1, 0.2], [], [3.0, 1.0, 2.0]):
    joints.u32(len(values))
    if values:
        joints.f64s(*values)
for kind in (0, 1):
    (ros2 / f"kind-{kind}-joint-state").write_bytes(bytes([kind]) + joints.bytes())
wrench = Cdr()
wrench.header(1_700_000_000, "ft_sensor")
wrench.f64s(40.0, 0.0, 0.0, 0.0, 0.0, 0.0)
(ros2 / "kind-2-wrench").write_bytes(bytes([2]) + wrench.bytes())
pose = Cdr()
pose.header(1_700_000_000, "world")
pose.f64s(0.5, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0)
(ros2 / "kind-3-pose").write_bytes(bytes([3]) + pose.bytes())
tf = Cdr()
tf.u32(2)
for child in ("elbow", "tcp"):
    tf.header(1_700_000_000, "world")
    tf.string(child)
    tf.f64s(0.5, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0)
(ros2 / "kind-4-tf").write_bytes(bytes([4]) + tf.bytes())
event = Cdr()
event.header(1_700_000_000, "base_link")
event.i32(2)
event.string("x+")
event.f64s(40.0, 0.0, 0.0)
event.string("note")
(ros2 / "kind-6-event").write_bytes(bytes([6]) + event.bytes())
