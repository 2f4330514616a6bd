// Decode an MCAP log with Foxglove's libraries; print JSON [{topic, logTime, publishTime, schema, message}].
// usage: node tests/js/decode.mjs file.mcap
import { readFileSync } from "node:fs";
import { McapStreamReader } from "@mcap/core";
import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress as zstdDecompress } from "fzstd";

const data = readFileSync(process.argv[2]);
const reader = new McapStreamReader({
  decompressHandlers: { zstd: (buf, size) => zstdDecompress(buf, new Uint8Array(Number(size))) },
  validateCrcs: true,
});
reader.append(data);
const schemas = new Map(), channels = new Map(), readers = new Map(), out = [];
const plain = (v) => {
  if (typeof v === "bigint") return Number(v);
  if (ArrayBuffer.isView(v)) return Array.from(v, plain);
  if (Array.isArray(v)) return v.map(plain);
  if (v && typeof v === "object") return Object.fromEntries(Object.entries(v).map(([k, x]) => [k, plain(x)]));
  if (typeof v === "number" && !Number.isFinite(v)) return String(v);
  return v;
};
for (let rec; (rec = reader.nextRecord()); ) {
  if (rec.type === "Schema") schemas.set(rec.id, rec);
  else if (rec.type === "Channel") channels.set(rec.id, rec);
  else if (rec.type === "Message") {
    const ch = channels.get(rec.channelId), sc = schemas.get(ch.schemaId);
    if (sc.encoding !== "ros2msg" || ch.messageEncoding !== "cdr") throw new Error(`unexpected encodings on ${ch.topic}`);
    if (!readers.has(sc.id)) {
      const defs = parseMessageDefinition(new TextDecoder().decode(sc.data), { ros2: true });
      readers.set(sc.id, new MessageReader(defs));
    }
    const msg = readers.get(sc.id).readMessage(rec.data);
    out.push({ topic: ch.topic, schema: sc.name, logTime: String(rec.logTime), publishTime: String(rec.publishTime), message: plain(msg) });
  }
}
if (!reader.done()) throw new Error("MCAP stream incomplete");
process.stdout.write(JSON.stringify(out));
