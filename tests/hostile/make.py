#!/usr/bin/env python3
"""Writes the crafted MCAP files of this folder: each once crashed or hung a reader (issue 13).

Every file must make `analyze fit`, `analyze batch` (as a failed file) and `acquire recover` stop
with exit status 1 and a message naming the file; tests/tests/hostile.rs checks that.
Run from anywhere: python3 tests/hostile/make.py

record-longer-than-its-chunk.mcap is kept as the fuzzer found it (target `recover`): a record in an
uncompressed chunk claims more bytes than the chunk holds, and mcap's sans-io reader subtracted them
unchecked.
"""
import pathlib
import struct
import zlib

MAGIC = b"\x89MCAP0\r\n"
HERE = pathlib.Path(__file__).resolve().parent


def string(s: bytes) -> bytes:
    return struct.pack("<I", len(s)) + s


def record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


HEADER = record(0x01, string(b"ros2") + string(b"crafted"))
DATA_END = record(0x0F, struct.pack("<I", 0))


def chunk(records: bytes, compression: bytes, compressed: bytes, uncompressed_size: int, crc: int) -> bytes:
    body = struct.pack("<QQQI", 0, 0, uncompressed_size, crc) + string(compression)
    body += struct.pack("<Q", len(compressed)) + compressed
    return record(0x06, body)


def zstd_raw_frame(data: bytes) -> bytes:
    """A zstd frame holding `data` in one raw (stored) block: magic, single-segment header with a
    one-byte content size, a last raw block."""
    assert len(data) < 256
    block_header = 1 | (0 << 1) | (len(data) << 3)
    return struct.pack("<I", 0xFD2FB528) + bytes([0x20, len(data)]) + block_header.to_bytes(3, "little") + data


def schema_channel() -> bytes:
    schema = record(0x03, struct.pack("<H", 1) + string(b"geometry_msgs/msg/WrenchStamped") + string(b"ros2msg") + string(b""))
    channel = record(0x04, struct.pack("<HH", 1, 1) + string(b"/wrench") + string(b"cdr") + struct.pack("<I", 0))
    return schema + channel


def message(seq: int) -> bytes:
    return record(0x05, struct.pack("<HIQQ", 1, seq, 1000 + seq, 1000 + seq) + b"\x00\x01\x00\x00" + bytes(60))


def write(name: str, data: bytes) -> None:
    (HERE / name).write_bytes(data)


# An Attachment record of 32 bytes: times, empty name and media type, data length 0, and no room
# for the CRC. mcap 0.26 slices body[32..28] and panics.
write("short-attachment.mcap", MAGIC + HEADER + record(0x09, bytes(32)) + DATA_END + MAGIC)

# A zstd chunk whose 9 decompressed bytes are a Message opcode and a length of 2^40: the chunk
# reader reserved 1 TiB and aborted.
inner = struct.pack("<BQ", 0x05, 1 << 40)
write(
    "huge-record-in-chunk.mcap",
    MAGIC + HEADER + chunk(inner, b"zstd", zstd_raw_frame(inner), len(inner), 0) + DATA_END + MAGIC,
)

# A chunk with a schema, a channel and messages whose CRC does not match: its messages were
# analysed anyway, since the CRC was checked only after they had been handed out.
records = schema_channel() + b"".join(message(i) for i in range(4))
write(
    "bad-chunk-crc.mcap",
    MAGIC + HEADER + chunk(records, b"", records, len(records), zlib.crc32(records) ^ 1) + DATA_END + MAGIC,
)

# A metadata record whose length claims 2^63 bytes.
write("length-past-end.mcap", MAGIC + HEADER + struct.pack("<BQ", 0x0C, 1 << 63) + bytes(16))
