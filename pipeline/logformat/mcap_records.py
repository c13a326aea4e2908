"""A chunked MCAP writer with a chosen zstd level, built on the ``mcap`` library's record classes.

Why not ``mcap.writer.Writer``: it compresses chunks at zstd's default level
(3) with no way to choose; the native v2 logs are written once and read
many times, and zstd level 19 makes them ~30 % smaller (measured on the
shipped pneumatic logs: 634 -> 452 kB of chunks).  Everything else follows
that writer: records serialised by ``mcap.records`` (Message and MessageIndex records, one per
message / channel and chunk, packed here to the same bytes in one ``struct`` call), schemas and channels at
the start of the first chunk that uses them, one **message index per channel
per chunk** (what @mcap/core's ``McapIndexedReader`` and Foxglove need),
chunk / metadata indexes, statistics, summary offsets, chunk, data-section
and summary CRCs.  Deterministic: no clock, fixed header strings.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import IO, Any

from pipeline.errors import BadInputError

__all__ = ["McapChannel", "McapSchema", "write_chunked_mcap"]

_MAGIC = b"\x89MCAP0\r\n"
#: Opcodes and fixed heads of the Message and MessageIndex records (the MCAP specification; the bytes
#: ``mcap.records`` writes): opcode, record length, then channel id, sequence, log time, publish time /
#: channel id, byte length of the (time, offset) pairs.
_OP_MESSAGE, _OP_MESSAGE_INDEX = 0x05, 0x07
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_INDEX_HEAD = struct.Struct("<BQHI")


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


class _DataSection:
    """The output stream with the data section's running CRC and offset."""

    def __init__(self, stream: IO[bytes]) -> None:
        self.stream = stream
        self.crc = 0
        self.offset = 0

    def emit(self, data: bytes) -> None:
        self.stream.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.offset += len(data)


class _Chunks:
    """Messages grouped into compressed chunks, each chunk followed by one message index per channel.

    Schemas and channels are written at the start of the first chunk that uses them (as
    ``mcap.writer.Writer``); counts, time span and chunk indexes are kept for the summary.
    """

    def __init__(self, out: _DataSection, rb: Any, kind: str, compress: Any, chunk_size: int,
                 schema_records: dict[int, Any], channel_records: dict[int, Any]) -> None:
        from mcap.data_stream import RecordBuilder

        self.out, self.rb, self.kind, self.compress, self.chunk_size = out, rb, kind, compress, chunk_size
        self.schema_records, self.channel_records = schema_records, channel_records
        self.chunk_indexes: list = []
        self.crcs: list[int] = []  # uncompressed CRC of every chunk, in file order
        self.counts = {cid: 0 for cid in channel_records}
        self.written_schemas: set[int] = set()
        self.written_channels: set[int] = set()
        self.times: dict[str, int | None] = {"first": None, "last": None}
        self.chunk = RecordBuilder()
        self.index: dict[int, list[tuple[int, int]]] = {}
        self.span: list[int | None] = [None, None]

    def add(self, cid: int, stamp: int, sequence: int, payload: bytes) -> None:
        chunk, span = self.chunk, self.span
        if cid not in self.written_channels:
            channel = self.channel_records[cid]
            if channel.schema_id and channel.schema_id not in self.written_schemas:
                self.schema_records[channel.schema_id].write(chunk)
                self.written_schemas.add(channel.schema_id)
            channel.write(chunk)
            self.written_channels.add(cid)
        self.index.setdefault(cid, []).append((stamp, chunk.count))
        # the bytes of mcap.records.Message(...).write(chunk), in one write (its seven calls per message and
        # the length patch cost ~0.1 ms, a few CPU-us per derived sample; tests/logformat checks the records)
        chunk.write(_MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + len(payload), cid, sequence, stamp, stamp))
        chunk.write(payload)
        self.counts[cid] += 1
        if span[0] is None:
            span[0] = span[1] = stamp
        elif stamp < span[0]:
            span[0] = stamp
        elif stamp > span[1]:
            span[1] = stamp
        if chunk.count >= self.chunk_size:
            self.close()

    def close(self) -> None:
        from mcap.records import Chunk, ChunkIndex

        index, span, rb, out = self.index, self.span, self.rb, self.out
        if not index:
            return
        data = self.chunk.end()
        compressed = self.compress(data)
        self.crcs.append(zlib.crc32(data))
        Chunk(compression=self.kind, data=compressed, message_start_time=span[0], message_end_time=span[1],
              uncompressed_crc=self.crcs[-1], uncompressed_size=len(data)).write(rb)
        blob = rb.end()
        start = out.offset
        out.emit(blob)
        offsets = {}
        for cid in sorted(index):
            offsets[cid] = out.offset + rb.count
            records = index[cid]  # mcap.records.MessageIndex(cid, records).write(rb), packed at once
            rb.write(_INDEX_HEAD.pack(_OP_MESSAGE_INDEX, 6 + 16 * len(records), cid, 16 * len(records)))
            rb.write(struct.pack(f"<{2 * len(records)}Q", *(x for pair in records for x in pair)))
        index_blob = rb.end()
        out.emit(index_blob)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=span[0], message_end_time=span[1], chunk_start_offset=start, chunk_length=len(blob),
            message_index_offsets=offsets, message_index_length=len(index_blob), compression=self.kind,
            compressed_size=len(compressed), uncompressed_size=len(data)))
        index.clear()
        times = self.times  # the file's first / last message times (the summary's statistics)
        times["first"] = span[0] if times["first"] is None else min(times["first"], span[0])
        times["last"] = span[1] if times["last"] is None else max(times["last"], span[1])
        span[0] = span[1] = None


def _write_summary(stream: IO[bytes], rb: Any, summary_start: int, chunks: _Chunks, metadata_indexes: list,
                   attachment_indexes: list) -> None:
    """Summary section (schemas, channels, statistics, chunk, attachment and metadata indexes, summary offsets),
    footer, magic."""
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import Footer, Statistics, SummaryOffset

    schema_records, channel_records, counts, times = (chunks.schema_records, chunks.channel_records, chunks.counts,
                                                      chunks.times)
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
        attachment_count=len(attachment_indexes), metadata_count=len(metadata_indexes), chunk_count=len(chunks.chunk_indexes),
        message_start_time=times["first"] or 0, message_end_time=times["last"] or 0,
        channel_message_counts={cid: n for cid, n in sorted(counts.items()) if n})])
    group(Opcode.CHUNK_INDEX, chunks.chunk_indexes)
    group(Opcode.ATTACHMENT_INDEX, attachment_indexes)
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


def write_chunked_mcap(stream: IO[bytes], *, library: str, profile: str, metadata: list[tuple[str, dict[str, str]]],
                       schemas: list[McapSchema], channels: list[McapChannel],
                       messages: Iterable[tuple[int, int, int, bytes]], compression: str = "zstd",
                       level: int = 3, chunk_size: int = 1 << 20,
                       attachment: Callable[[list[int]], tuple[str, str, bytes]] | None = None) -> None:
    """Write a complete MCAP file to ``stream``.

    ``messages``: (channel id, log_time = publish_time [ns], sequence, payload)
    in the order to write (log_time order for a well-formed file).  A chunk is
    closed once its uncompressed records reach ``chunk_size`` bytes.
    ``attachment``: called with the chunks' uncompressed CRCs (file order) once
    every chunk is written; its ``(name, media type, data)`` is written as an
    Attachment record (log/create time 0) after the chunks, indexed in the summary.
    """
    from mcap.data_stream import RecordBuilder
    from mcap.records import Attachment, AttachmentIndex, Channel, DataEnd, Header, Metadata, MetadataIndex, Schema

    kind, compress = _compressor(compression, level)
    schema_records = {s.id: Schema(id=s.id, name=s.name, encoding=s.encoding, data=s.data) for s in schemas}
    channel_records = {c.id: Channel(id=c.id, topic=c.topic, message_encoding=c.message_encoding,
                                     schema_id=c.schema_id, metadata=dict(c.metadata)) for c in channels}
    out = _DataSection(stream)
    rb = RecordBuilder()
    Header(profile=profile, library=library).write(rb)
    out.emit(_MAGIC + rb.end())
    metadata_indexes = []
    for name, record in metadata:
        Metadata(name=name, metadata=dict(record)).write(rb)
        blob = rb.end()
        metadata_indexes.append(MetadataIndex(offset=out.offset, length=len(blob), name=name))
        out.emit(blob)

    chunks = _Chunks(out, rb, kind, compress, chunk_size, schema_records, channel_records)
    for cid, stamp, sequence, payload in messages:
        chunks.add(cid, stamp, sequence, payload)
    chunks.close()
    # channels without any message are still registered (topics without messages)
    for cid in sorted(set(channel_records) - chunks.written_channels):
        channel = channel_records[cid]
        if channel.schema_id and channel.schema_id not in chunks.written_schemas:
            schema_records[channel.schema_id].write(rb)
            chunks.written_schemas.add(channel.schema_id)
        channel.write(rb)
    if rb.count:
        out.emit(rb.end())
    attachment_indexes = []
    if attachment is not None:
        name, media_type, data = attachment(list(chunks.crcs))
        Attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data).write(rb)
        blob = rb.end()
        attachment_indexes.append(AttachmentIndex(offset=out.offset, length=len(blob), log_time=0, create_time=0,
                                                  data_size=len(data), name=name, media_type=media_type))
        out.emit(blob)
    DataEnd(data_section_crc=out.crc).write(rb)
    out.emit(rb.end())
    _write_summary(stream, rb, out.offset, chunks, metadata_indexes, attachment_indexes)
