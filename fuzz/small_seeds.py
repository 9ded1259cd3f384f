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
