// Open MCAP files with the official TypeScript library (@mcap/core) and print one JSON summary per file.
//
//   node tests/mcap_js/summarize.mjs FILE...
//
// For each file, two readers: McapIndexedReader (summary section, chunk and message indexes: what
// viewers such as Foxglove use on a seekable file) and McapStreamReader (every record in order, CRCs
// validated).  Each gives per topic: message count, schema name / encoding, message encoding, first
// and last log_time [ns, as decimal strings]; a reader that refuses the file gives {"error": "..."}.
// tests/logformat/test_mcap_crossreaders.py compares these with Python mcap's two readers.
import { readFile, open } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress as zstdDecompress } from "fzstd";
import lz4 from "lz4js";

const decompressHandlers = {
  zstd: (buffer, size) => zstdDecompress(buffer, new Uint8Array(Number(size))),
  lz4: (buffer, size) => Uint8Array.from(lz4.decompress(buffer, Number(size))), // LZ4 frame format
};

function topicEntry(topics, channel, schema, logTime) {
  let entry = topics[channel.topic];
  if (entry === undefined) {
    entry = topics[channel.topic] = {
      messages: 0,
      schema: schema ? schema.name : "",
      schema_encoding: schema ? schema.encoding : "",
      message_encoding: channel.messageEncoding,
      start: null,
      end: null,
    };
  }
  if (logTime !== undefined) {
    entry.messages += 1;
    if (entry.start === null || logTime < BigInt(entry.start)) entry.start = logTime.toString();
    if (entry.end === null || logTime > BigInt(entry.end)) entry.end = logTime.toString();
  }
  return entry;
}

async function indexed(path) {
  const handle = await open(path, "r");
  try {
    const readable = {
      size: async () => BigInt((await handle.stat()).size),
      read: async (offset, length) => {
        const buffer = new Uint8Array(Number(length));
        await handle.read(buffer, 0, Number(length), Number(offset));
        return buffer;
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    const topics = {};
    for (const channel of reader.channelsById.values()) {
      topicEntry(topics, channel, reader.schemasById.get(channel.schemaId));
    }
    for await (const message of reader.readMessages({ validateCrcs: true })) {
      const channel = reader.channelsById.get(message.channelId);
      topicEntry(topics, channel, reader.schemasById.get(channel.schemaId), message.logTime);
    }
    const metadata = [];
    for await (const record of reader.readMetadata()) metadata.push(record.name);
    return { topics, metadata: metadata.sort(), chunks: reader.chunkIndexes.length };
  } finally {
    await handle.close();
  }
}

async function streamed(path) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(await readFile(path));
  const schemas = new Map();
  const channels = new Map();
  const topics = {};
  const metadata = [];
  let record;
  while ((record = reader.nextRecord()) !== undefined) {
    if (record.type === "Schema") schemas.set(record.id, record);
    else if (record.type === "Channel") {
      channels.set(record.id, record);
      topicEntry(topics, record, schemas.get(record.schemaId));
    } else if (record.type === "Message") {
      const channel = channels.get(record.channelId);
      topicEntry(topics, channel, schemas.get(channel.schemaId), record.logTime);
    } else if (record.type === "Metadata") metadata.push(record.name);
  }
  if (!reader.done()) throw new Error(`stream ended early, ${reader.bytesRemaining()} bytes left`);
  return { topics, metadata: metadata.sort() };
}

async function attempt(fn, path) {
  try {
    return await fn(path);
  } catch (error) {
    return { error: String(error && error.message ? error.message : error) };
  }
}

const out = {};
for (const path of process.argv.slice(2)) {
  out[path] = { indexed: await attempt(indexed, path), stream: await attempt(streamed, path) };
}
process.stdout.write(JSON.stringify(out) + "\n");
