// Reads a nullstiff recording with Foxglove's own TypeScript readers, as the Foxglove app does:
// @mcap/core's indexed reader (zstd chunks through fzstd), each channel's ros2msg schema parsed by
// @foxglove/rosmsg and its CDR decoded by @foxglove/rosmsg2-serialization. Checks that every message
// on /robot_description, /tf_static, /tf (and the trial topics) decodes, that the URDF is there and
// that each transform names its frames and has a unit rotation. Prints one JSON line.
//
//     node check_foxglove.mjs trial.mcap
import { open } from "node:fs/promises";

import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";

const file = await open(process.argv[2], "r");
const readable = {
  size: async () => BigInt((await file.stat()).size),
  read: async (offset, size) => {
    const buffer = new Uint8Array(Number(size));
    await file.read(buffer, 0, buffer.length, Number(offset));
    return buffer;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});

const decoders = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (channel.messageEncoding !== "cdr" || schema?.encoding !== "ros2msg") {
    throw new Error(`${channel.topic}: ${channel.messageEncoding} with ${schema?.encoding}`);
  }
  const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
  decoders.set(id, { topic: channel.topic, type: schema.name, reader: new MessageReader(definitions) });
}

const counts = {};
let urdf = "";
let transforms = 0;
const frames = new Set();
for await (const message of reader.readMessages()) {
  const { topic, reader: decoder } = decoders.get(message.channelId);
  const decoded = decoder.readMessage(message.data);
  counts[topic] = (counts[topic] ?? 0) + 1;
  if (topic === "/robot_description") {
    urdf = decoded.data;
  } else if (topic === "/tf" || topic === "/tf_static") {
    for (const t of decoded.transforms) {
      const { x, y, z, w } = t.transform.rotation;
      if (!t.header.frame_id || !t.child_frame_id || Math.abs(x * x + y * y + z * z + w * w - 1) > 1e-9) {
        throw new Error(`${topic}: bad transform ${JSON.stringify(t)}`);
      }
      frames.add(t.child_frame_id);
      transforms += 1;
    }
  }
}
await file.close();
if (!urdf.includes("<robot")) throw new Error("/robot_description holds no URDF");
for (const topic of ["/robot_description", "/tf_static", "/tf"]) {
  if (!counts[topic]) throw new Error(`no ${topic}`);
}
for (const frame of ["tcp", "tcp_measured"]) {
  if (!frames.has(frame)) throw new Error(`no ${frame} frame`);
}
console.log(JSON.stringify({ counts, transforms, frames: [...frames].sort(), urdf_bytes: urdf.length }));
