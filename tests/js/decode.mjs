// Decode an MCAP with @mcap/core + @foxglove/rosmsg + @foxglove/rosmsg2-serialization and print
// JSON lines: {"topic", "log_time", "message"} for every message (bigints as strings).
// Usage: node decode.mjs FILE.mcap [MAX_PER_TOPIC]
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";

const [file, maxArg] = process.argv.slice(2);
const maxPerTopic = maxArg ? Number(maxArg) : Infinity;
const handle = await open(file, "r");
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await handle.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
if (reader.header.profile !== "ros2") throw new Error(`profile ${reader.header.profile}`);
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  if (schema.encoding !== "ros2msg" || ch.messageEncoding !== "cdr") throw new Error(`encoding of ${ch.topic}`);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, new MessageReader(defs));
}
const counts = new Map();
const out = [];
for await (const msg of reader.readMessages()) {
  const ch = reader.channelsById.get(msg.channelId);
  const n = counts.get(ch.topic) ?? 0;
  counts.set(ch.topic, n + 1);
  if (n >= maxPerTopic) continue;
  const decoded = readers.get(msg.channelId).readMessage(msg.data);
  out.push(JSON.stringify({ topic: ch.topic, log_time: msg.logTime.toString(), message: decoded },
    (k, v) => (typeof v === "bigint" ? v.toString()
      : ArrayBuffer.isView(v) ? Array.from(v, (x) => (typeof x === "bigint" ? x.toString() : x)) : v)));
}
out.push(JSON.stringify({ counts: Object.fromEntries(counts), metadata: [...(reader.metadataIndexes ?? [])].map((m) => m.name) }));
process.stdout.write(out.join("\n") + "\n");
await handle.close();
