"""A Foxglove WebSocket protocol client, as the Foxglove app connects to `acquire record --foxglove`.

Usage: live_client.py URL OUT.json [--stall-until FILE]

It speaks the subprotocol `foxglove.sdk.v1`, waits for `serverInfo` and the channels' `advertise`,
subscribes to every channel and counts the `messageData` it receives per topic. It decodes the
first messages of each topic with the advertised `ros2msg` schema (mcap_ros2's CDR decoder) and
keeps what the test checks. With --stall-until it stops reading right after subscribing, until FILE
exists, as a client that falls behind; then it reads what is left. It prints "caught up" once only the stats have come for 1 s, reads
on until the server closes the connection, and writes OUT.json.
"""

import json
import os
import socket
import struct
import sys
import time

from mcap_ros2._dynamic import generate_dynamic
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

DECODED_PER_TOPIC = 3


def main():
    url, out = sys.argv[1], sys.argv[2]
    stall_until = sys.argv[4] if len(sys.argv) > 4 and sys.argv[3] == "--stall-until" else None
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    sock = socket.create_connection((host, int(port)))
    # No keepalive pings: a stalled client would miss their pongs and close itself.
    with connect(url, sock=sock, subprotocols=["foxglove.sdk.v1"], max_size=None, max_queue=4,
                 ping_interval=None, close_timeout=5) as ws:
        result = run(ws, stall_until)
    with open(out, "w") as f:
        json.dump(result, f)


def run(ws, stall_until):
    """Subscribes to everything and counts and decodes what comes."""
    result = {"subprotocol": ws.subprotocol, "server_info": None, "channels": {}, "counts": {},
              "decoded": {}, "raw": {}}
    channels = {}  # id -> channel
    subscriptions = {}  # subscription id -> channel
    decoders = {}
    deadline = time.monotonic() + 20
    # serverInfo, then advertise (all channels in one message here).
    while time.monotonic() < deadline and not channels:
        msg = ws.recv(timeout=20)
        if isinstance(msg, str):
            op = json.loads(msg)
            if op["op"] == "serverInfo":
                result["server_info"] = op
            elif op["op"] == "advertise":
                for c in op["channels"]:
                    channels[c["id"]] = c
    for c in channels.values():
        result["channels"][c["topic"]] = {k: c.get(k) for k in ("encoding", "schemaName", "schema",
                                                               "schemaEncoding")}
    subs = [{"id": i + 1, "channelId": cid} for i, cid in enumerate(sorted(channels))]
    for s in subs:
        subscriptions[s["id"]] = channels[s["channelId"]]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    print("subscribed", flush=True)
    if stall_until:
        while not os.path.exists(stall_until):
            time.sleep(0.05)
    last_data = time.monotonic()
    caught_up = False
    give_up = time.monotonic() + 100
    while time.monotonic() < give_up:
        if not caught_up and time.monotonic() - last_data > 1:
            print("caught up", flush=True)
            caught_up = True
        try:
            msg = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        except ConnectionClosed:
            break
        if isinstance(msg, str):
            op = json.loads(msg)
            if op["op"] == "advertise":
                for c in op["channels"]:
                    channels[c["id"]] = c
            continue
        if msg[0] != 0x01:
            continue
        sub_id, _log_time = struct.unpack_from("<IQ", msg, 1)
        channel = subscriptions[sub_id]
        topic = channel["topic"]
        result["counts"][topic] = result["counts"].get(topic, 0) + 1
        if topic != "/recorder/stats":
            last_data = time.monotonic()
        if stall_until or len(result["decoded"].setdefault(topic, [])) >= DECODED_PER_TOPIC:
            continue
        name = channel["schemaName"]
        if name not in decoders:
            decoders[name] = generate_dynamic(name, channel["schema"])[name]
        payload = bytes(msg[13:])
        decoded = decoders[name](payload)
        result["decoded"][topic].append(summary(topic, decoded))
        result["raw"].setdefault(topic, []).append(payload.hex())
    return result


def summary(topic, m):
    """What the test checks of a decoded message."""
    if topic == "/wrench":
        f = m.wrench.force
        return {"frame_id": m.header.frame_id, "force": [f.x, f.y, f.z]}
    if topic in ("/tf", "/tf_static"):
        return {"frames": [[t.header.frame_id, t.child_frame_id] for t in m.transforms]}
    if topic == "/robot_description":
        return {"urdf": m.data}
    return {}


if __name__ == "__main__":
    main()
