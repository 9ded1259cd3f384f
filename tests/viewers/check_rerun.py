#!/usr/bin/env python3
"""Converts a nullstiff recording with Rerun (`rerun mcap convert`) and reads the .rrd back with its
reader (`rerun.chunk.RrdReader`), against what the Python mcap-ros2 readers read from the MCAP file:

- /robot_description becomes a TextDocument holding the URDF, and Rerun's URDF decoder draws each
  link that has a visual (entities `/<robot>/visual_geometries/<link>/...`);
- every transform on /tf and /tf_static becomes a Transform3D row with the same parent and child
  frames, stamp, translation and rotation (Rerun keeps them as float32).

Prints one JSON line with what it checked; exits non-zero on the first disagreement.

    python check_rerun.py trial.mcap path/to/rerun
"""

import json
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rerun.chunk import RrdReader

FLOAT32 = 1e-6


def from_mcap(path):
    urdf, transforms = None, {"/tf": [], "/tf_static": []}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(
            topics=["/robot_description", "/tf", "/tf_static"]
        ):
            if channel.topic == "/robot_description":
                urdf = msg.data
                continue
            for t in msg.transforms:
                p, r = t.transform.translation, t.transform.rotation
                transforms[channel.topic].append(
                    (message.publish_time, t.header.frame_id, t.child_frame_id, (p.x, p.y, p.z), (r.x, r.y, r.z, r.w))
                )
    return urdf, transforms


def from_rrd(path):
    text, transforms, entities = [], {"/tf": [], "/tf_static": []}, set()
    for chunk in RrdReader(path).stream():
        entity = str(chunk.entity_path)
        entities.add(entity)
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if entity == "/robot_description" and "TextDocument:text" in names:
            text.extend(t[0] for t in batch.column("TextDocument:text").to_pylist())
        if entity in transforms and "Transform3D:child_frame" in names:
            column = lambda n: batch.column(n).to_pylist()
            stamps = batch.column("message_publish_time").cast("int64").to_pylist()
            rows = zip(
                stamps,
                column("Transform3D:parent_frame"),
                column("Transform3D:child_frame"),
                column("Transform3D:translation"),
                column("Transform3D:quaternion"),
            )
            for stamp, parent, child, translation, rotation in rows:
                transforms[entity].append((stamp, parent[0], child[0], tuple(translation[0]), tuple(rotation[0])))
    return text, transforms, entities


def main(mcap_path, rerun):
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "trial.rrd"
        subprocess.run([rerun, "mcap", "convert", mcap_path, "-o", str(rrd)], check=True, capture_output=True)
        text, drawn, entities = from_rrd(rrd)
    urdf, written = from_mcap(mcap_path)
    assert text == [urdf], f"/robot_description: {len(text)} text documents, not the URDF"
    robot = re.search(r'<robot name="([^"]+)"', urdf).group(1)
    links = [m.group(1) for m in re.finditer(r'<link name="([^"]+)">\s*<visual', urdf)]
    for link in links:
        prefix = f"/{robot}/visual_geometries/{link}/"
        assert any(e.startswith(prefix) for e in entities), f"no drawing of {link}: {sorted(entities)}"
    for topic in written:
        want, got = sorted(written[topic]), sorted(drawn[topic])
        assert len(want) == len(got) > 0, f"{topic}: {len(got)} Transform3D rows for {len(want)} transforms"
        key = lambda t: Counter((s, p, c) for s, p, c, _, _ in t)
        assert key(want) == key(got), f"{topic}: frames or stamps differ"
        for w, g in zip(want, got):
            off = max(max(abs(a - b) for a, b in zip(w[3], g[3])), max(abs(a - b) for a, b in zip(w[4], g[4])))
            assert off < FLOAT32, f"{topic}: {w[1]} -> {w[2]} at {w[0]} off by {off}"
    print(json.dumps({"robot": robot, "links_drawn": len(links), "tf": len(drawn["/tf"]),
                      "tf_static": len(drawn["/tf_static"])}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
