// Reads an MCAP log the way Foxglove does: @mcap/core's indexed reader (summary, chunk and
// message indexes, zstd through @mcap/support), ROS 2 .msg schemas parsed by @foxglove/rosmsg
// and CDR decoded by @foxglove/rosmsg2-serialization, JSON channels parsed as JSON.
// Prints {"counts": {topic: n}, "last": {topic: decoded}, "schemas": {topic: name}}.
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { open } from "node:fs/promises";

const fh = await open(process.argv[2], "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
const decoders = new Map();
for (const [id, schema] of reader.schemasById) {
  if (schema.encoding === "ros2msg") {
    decoders.set(id, new MessageReader(parse(new TextDecoder().decode(schema.data), { ros2: true })));
  }
}
const counts = {}, last = {}, schemas = {};
for await (const msg of reader.readMessages()) {
  const channel = reader.channelsById.get(msg.channelId);
  const decoder = decoders.get(channel.schemaId);
  const value = decoder ? decoder.readMessage(msg.data) : JSON.parse(new TextDecoder().decode(msg.data));
  counts[channel.topic] = (counts[channel.topic] || 0) + 1;
  last[channel.topic] = value;
  schemas[channel.topic] = reader.schemasById.get(channel.schemaId)?.name ?? null;
}
await fh.close();
console.log(JSON.stringify({ counts, last, schemas }, (k, v) => (typeof v === "bigint" ? Number(v) : v)));
