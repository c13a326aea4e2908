"""A chunked MCAP writer with a chosen zstd level, built on the ``mcap`` library's record classes.

Why not ``mcap.writer.Writer``: it compresses chunks at zstd's default level
(3) with no way to choose; the native v2 logs are written once and read
many times, and zstd level 19 makes them ~30 % smaller (measured on the
shipped pneumatic logs: 634 -> 452 kB of chunks).  Everything else follows
that writer: records serialised by ``mcap.records``, schemas and channels at
the start of the first chunk that uses them, one **message index per channel
per chunk** (what @mcap/core's ``McapIndexedReader`` and Foxglove need),
chunk / metadata indexes, statistics, summary offsets, chunk, data-section
and summary CRCs.  Deterministic: no clock, fixed header strings.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import IO

from pipeline.errors import BadInputError

__all__ = ["McapChannel", "McapSchema", "write_chunked_mcap"]

_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class McapSchema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class McapChannel:
    id: int
    topic: str
    message_encoding: str
    schema_id: int
    metadata: dict[str, str]


def _compressor(compression: str, level: int):
    if compression == "zstd":
        import zstandard

        return "zstd", zstandard.ZstdCompressor(level=level).compress
    if compression == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    if compression in ("none", ""):
        return "", bytes
    raise BadInputError(f"MCAP compression {compression!r}: choose zstd, lz4 or none")


def write_chunked_mcap(stream: IO[bytes], *, library: str, profile: str, metadata: list[tuple[str, dict[str, str]]],
                       schemas: list[McapSchema], channels: list[McapChannel],
                       messages: Iterable[tuple[int, int, int, bytes]], compression: str = "zstd",
                       level: int = 3, chunk_size: int = 1 << 20) -> None:
    """Write a complete MCAP file to ``stream``.

    ``messages``: (channel id, log_time = publish_time [ns], sequence, payload)
    in the order to write (log_time order for a well-formed file).  A chunk is
    closed once its uncompressed records reach ``chunk_size`` bytes.
    """
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, MessageIndex, Metadata,
                              MetadataIndex, Schema, Statistics, SummaryOffset)

    kind, compress = _compressor(compression, level)
    schema_records = {s.id: Schema(id=s.id, name=s.name, encoding=s.encoding, data=s.data) for s in schemas}
    channel_records = {c.id: Channel(id=c.id, topic=c.topic, message_encoding=c.message_encoding,
                                     schema_id=c.schema_id, metadata=dict(c.metadata)) for c in channels}
    state = {"crc": 0, "offset": 0}

    def emit(data: bytes) -> None:
        stream.write(data)
        state["crc"] = zlib.crc32(data, state["crc"])
        state["offset"] += len(data)

    rb = RecordBuilder()
    Header(profile=profile, library=library).write(rb)
    emit(_MAGIC + rb.end())
    metadata_indexes = []
    for name, record in metadata:
        Metadata(name=name, metadata=dict(record)).write(rb)
        blob = rb.end()
        metadata_indexes.append(MetadataIndex(offset=state["offset"], length=len(blob), name=name))
        emit(blob)

    chunk_indexes: list = []
    counts = {c.id: 0 for c in channels}
    written_schemas: set[int] = set()
    written_channels: set[int] = set()
    times = {"first": None, "last": None}
    chunk = RecordBuilder()
    index: dict[int, list[tuple[int, int]]] = {}
    span = [None, None]

    def close_chunk() -> None:
        if not index:
            return
        data = chunk.end()
        compressed = compress(data)
        Chunk(compression=kind, data=compressed, message_start_time=span[0], message_end_time=span[1],
              uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data)).write(rb)
        blob = rb.end()
        start = state["offset"]
        emit(blob)
        offsets = {}
        for cid in sorted(index):
            offsets[cid] = state["offset"] + rb.count
            MessageIndex(channel_id=cid, records=index[cid]).write(rb)
        index_blob = rb.end()
        emit(index_blob)
        chunk_indexes.append(ChunkIndex(
            message_start_time=span[0], message_end_time=span[1], chunk_start_offset=start, chunk_length=len(blob),
            message_index_offsets=offsets, message_index_length=len(index_blob), compression=kind,
            compressed_size=len(compressed), uncompressed_size=len(data)))
        index.clear()
        span[0] = span[1] = None

    for cid, stamp, sequence, payload in messages:
        channel = channel_records[cid]
        if channel.schema_id and channel.schema_id not in written_schemas:
            schema_records[channel.schema_id].write(chunk)
            written_schemas.add(channel.schema_id)
        if cid not in written_channels:
            channel.write(chunk)
            written_channels.add(cid)
        index.setdefault(cid, []).append((stamp, chunk.count))
        Message(channel_id=cid, sequence=sequence, log_time=stamp, publish_time=stamp, data=payload).write(chunk)
        counts[cid] += 1
        span[0] = stamp if span[0] is None else min(span[0], stamp)
        span[1] = stamp if span[1] is None else max(span[1], stamp)
        times["first"] = stamp if times["first"] is None else min(times["first"], stamp)
        times["last"] = stamp if times["last"] is None else max(times["last"], stamp)
        if chunk.count >= chunk_size:
            close_chunk()
    close_chunk()
    # channels without any message are still registered (topics without messages)
    for cid in sorted(set(channel_records) - written_channels):
        channel = channel_records[cid]
        if channel.schema_id and channel.schema_id not in written_schemas:
            schema_records[channel.schema_id].write(rb)
            written_schemas.add(channel.schema_id)
        channel.write(rb)
    if rb.count:
        emit(rb.end())
    DataEnd(data_section_crc=state["crc"]).write(rb)
    emit(rb.end())

    summary_start = state["offset"]
    sb = RecordBuilder()
    groups = []

    def group(opcode: int, records: Iterable) -> None:
        start = sb.count
        for record in records:
            record.write(sb)
        if sb.count > start:
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=sb.count - start))

    group(Opcode.SCHEMA, [schema_records[i] for i in sorted(schema_records)])
    group(Opcode.CHANNEL, [channel_records[i] for i in sorted(channel_records)])
    group(Opcode.STATISTICS, [Statistics(
        message_count=sum(counts.values()), schema_count=len(schema_records), channel_count=len(channel_records),
        attachment_count=0, metadata_count=len(metadata_indexes), chunk_count=len(chunk_indexes),
        message_start_time=times["first"] or 0, message_end_time=times["last"] or 0,
        channel_message_counts={cid: n for cid, n in sorted(counts.items()) if n})])
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.METADATA_INDEX, metadata_indexes)
    summary_offset_start = summary_start + sb.count
    for offset in groups:
        offset.write(sb)
    summary = sb.end()
    crc = zlib.crc32(summary)
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
    stream.write(summary)
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(rb)
    stream.write(rb.end() + _MAGIC)
