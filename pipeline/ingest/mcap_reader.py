"""MCAP reader of the ingest stage: any layout, salvage of damaged files, bulk decoding.

:func:`read_mcap` walks the file's records itself instead of using the mcap
library's readers: the seeking reader needs the summary section (it returns
nothing on a truncated file) and both decode one message at a time in Python
(13 s per 4.8 M messages here, 45 to 140 s with ``json.loads``).  Here each
chunk is decompressed with ``zstandard`` / ``lz4`` directly, its CRC checked,
and its records parsed in bulk by numba kernels
(:mod:`pipeline.ingest.mcap_kernels`); payloads are decoded per topic and
chunk in bulk (:mod:`pipeline.ingest.mcap_decode`).

**Layouts** (detected per topic, overridable with a
:class:`~pipeline.ingest.mcap_mapping.McapMapping`): one topic per channel
(``{"value": x}`` or one numeric field: source = topic), one message with
several numeric fields (source = ``topic/field``), batched arrays (with a
time array, or log_time + index / rate).  Encodings: ``json`` (with or
without a ``jsonschema``), ``protobuf`` (schema = FileDescriptorSet) and the
ROS ones, ``cdr`` (ROS 2, ``ros2msg`` / ``ros2idl`` schemas) and ``ros1``
(:mod:`pipeline.ingest.ros_mcap`, bulk decoded by :mod:`pipeline.ingest.ros_layout`).  Our
native layout (``datasets/README.md``) needs no mapping: units come from the
channel metadata, ``Log.metadata`` from the ``rig`` record.

**Integrity**: chunk CRCs (of the decompressed records) and the data-section
CRC (of every byte before the DataEnd record) are always checked when the
writer stored them (0 = not stored: warned, contents unverified).  The
summary section is CRC-checked, cross-checked against the data-section
copies of the schema/channel records, and used only to list topics without
messages and to recover channel/schema definitions lost with a damaged chunk
(ignored when its CRC fails).

**Salvage** (never raises on a damaged file if anything is recoverable):

- cut at any byte -> every complete chunk, plus the decodable prefix of the
  cut chunk (streaming zstd / lz4 decompression: whole compression blocks,
  whole records); ``completeness = "truncated"``, ``kept`` = the time range
  read.  A cut in the summary section or a bad end magic is also
  ``truncated``, with a warning that the data section itself was complete;
- a chunk whose CRC fails (or that does not decompress) -> only that chunk is
  skipped; ``completeness = "corrupt"`` and a :class:`~pipeline.ingest.raw.Gap`
  with the chunk's message time range (its header times when they fit
  between the neighbours, else the neighbours' times);
- a damaged record header (bad opcode, impossible length, malformed body)
  -> resynchronise at the next self-consistent Chunk record; only where no
  chunk follows, at a chain of 8 plain records (unchunked files, the DataEnd
  and summary after the last chunk), and then, in a file that has chunks,
  Message/Schema/Channel records found that way are skipped (they may be
  the inside of the damaged chunk); the bytes between are a gap, ``corrupt``;
- data-section CRC mismatch -> ``corrupt`` with a warning: the damage is
  outside the chunk contents (metadata, channel records, chunk headers,
  unchunked messages) and cannot be located.  Message records outside
  chunks in a damaged file that has chunks (a normal writer never puts them
  there) are then dropped: the file is read again without them;
- messages that do not decode are skipped and counted (``corrupt``: samples
  are missing inside the kept range); a topic none of whose messages decodes
  is a :class:`~pipeline.ingest.errors.DecodeError` (documented choice).

**Errors** (all :class:`~pipeline.ingest.errors.IngestError`, message names
the file): empty file -> ``FileEmptyError`` ("file seems to be empty");
bad start magic -> ``MagicError`` ("not an MCAP file: start magic is
invalid"); no message records (or none recoverable) -> ``NoMessagesError``;
a topic whose payloads are all undecodable -> ``DecodeError`` (topic and
time); unreadable path -> ``IngestError``.

**Time**: ``RawLog.time_origin_ns`` is ``start_time_ns`` of the metadata when
given (native files: 0 when absent, so ``t = log_time / 1e9`` as
``read_mcap_native`` reads it), else the earliest sample.  Messages are put in
log_time order per topic (MCAP's order); samples inside a message keep their
order, so decreasing payload times reach validation.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest import mcap_kernels as K
from pipeline.ingest.mcap_batches import NativeBatchDecoder, is_native_batch_schema
from pipeline.ingest.errors import DecodeError, FileEmptyError, IngestError, MagicError, NoMessagesError
from pipeline.ingest.mcap_decode import (
    Batch,
    JsonDecoder,
    ProtobufDecoder,
    SourceOut,
    TopicDecoder,
    message_class_from_schema,
)
from pipeline.ingest.mcap_mapping import McapMapping, as_mapping
from pipeline.ingest.raw import Gap, RawChannel, RawLog, SourceInfo, worst_completeness

__all__ = ["MAGIC", "read_mcap"]

#: MCAP magic (start and end of file).
MAGIC = b"\x89MCAP0\r\n"
#: Bytes read at a time for runs of top-level records (unchunked files) and resync.
BLOCK_SIZE = 4 << 20

_NATIVE_FORMAT_RECORD = "pipeline.logformat"
_NATIVE_RIG_RECORD = "rig"
_NATIVE_FORMAT = "pipeline-native-mcap"


def read_mcap(path: str | os.PathLike[str], mapping: McapMapping | Mapping[str, Any] | None = None,
              *, protobuf_decoder: str = "auto") -> RawLog:
    """Read an MCAP file into a :class:`~pipeline.ingest.raw.RawLog` (source channels, no unit conversion).

    Args:
        path: the file.
        mapping: per-topic layout overrides (a :class:`McapMapping` or its
            plain-table form, see ``McapMapping.from_dict``); None detects.
        protobuf_decoder: ``"auto"`` (numba kernel for flat numeric messages,
            checked against the library on the first message of every chunk)
            or ``"library"`` (the protobuf library for every message).

    Returns:
        The decoded log with ``completeness``, ``warnings``, ``kept`` and ``gaps``.

    Raises:
        FileEmptyError, MagicError, NoMessagesError, DecodeError, IngestError:
        see the module docstring.
    """
    if protobuf_decoder not in ("auto", "library"):
        raise ValueError("protobuf_decoder must be 'auto' or 'library'")
    spec = as_mapping(mapping)
    reader = _McapFile(Path(path), spec, protobuf_decoder == "library")
    try:
        return reader.read()
    except _UnverifiableRuns as exc:
        # top-level messages in a chunked file that the damaged data-section CRC cannot vouch for
        again = _McapFile(Path(path), spec, protobuf_decoder == "library", skip_top_level_messages=True)
        raw = again.read()
        raw.warnings.append(f"{exc.count} message records outside chunks skipped: the file has chunks and its "
                            "data-section CRC does not vouch for them (damage)")
        return raw


# ---------------------------------------------------------------- records


class _Malformed(Exception):
    """A record body does not parse (damage)."""


class _UnverifiableRuns(Exception):
    """Top-level messages were decoded in a chunked file whose data-section CRC then failed."""

    def __init__(self, count: int) -> None:
        super().__init__(count)
        self.count = count


class _Body:
    """Little-endian field reader over a record body; raises _Malformed past the end."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise _Malformed
        out = bytes(self.data[self.pos : self.pos + n])
        self.pos += n
        return out

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _Malformed from exc

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > len(self.data):
            raise _Malformed
        out: dict[str, str] = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise _Malformed
        return out


@dataclass
class _Schema:
    name: str
    encoding: str
    data: bytes


@dataclass
class _Channel:
    topic: str
    message_encoding: str
    schema_id: int
    metadata: dict[str, str]


def _parse_schema(body: bytes | memoryview) -> tuple[int, _Schema]:
    b = _Body(body)
    sid = b.u16()
    name, enc = b.string(), b.string()
    data = b.take(b.u32())
    return sid, _Schema(name, enc, data)


def _parse_channel(body: bytes | memoryview) -> tuple[int, _Channel]:
    b = _Body(body)
    cid, sid = b.u16(), b.u16()
    topic, enc = b.string(), b.string()
    return cid, _Channel(topic, enc, sid, b.string_map())


@dataclass
class _ChunkHeader:
    start_ns: int
    end_ns: int
    usize: int
    crc: int
    compression: str
    data_start: int  # offset of the records in the body
    data_len: int


def _parse_chunk_header(body: bytes | memoryview) -> _ChunkHeader:
    b = _Body(body)
    t0, t1, usize, crc = b.u64(), b.u64(), b.u64(), b.u32()
    comp = b.string()
    dlen = b.u64()
    return _ChunkHeader(t0, t1, usize, crc, comp, b.pos, dlen)


class _Unsupported(TopicDecoder):
    """A topic we cannot decode (encoding / schema): counts its messages."""

    def __init__(self, topic: str, reason: str, fatal: bool) -> None:
        super().__init__(topic, {}, None)
        self.reason = reason
        self.fatal = fatal

    def feed(self, batch: Batch) -> None:
        self.counts.total += batch.size
        self._bad_stamps(batch, np.ones(batch.size, bool), self.reason)

    def finish(self, origin_hint_ns: int) -> list[SourceOut]:
        if self.fatal:
            return super().finish(origin_hint_ns)
        if self.counts.total:
            self.warnings.append(f"topic {self.topic!r}: {self.reason}; its {self.counts.total} messages are skipped")
        return []


_SKIP = object()  # decoder slot of a topic the mapping excludes


# ---------------------------------------------------------------- the walk


@dataclass
class _Segment:
    """A unit of the data section in file order: kept messages or lost bytes."""

    kept: bool
    t0: int | None  # ns: message time range (kept) or the chunk header's (lost)
    t1: int | None
    reason: str = ""
    truncation: bool = False  # the end of the file, not a gap


class _McapFile:
    def __init__(self, path: Path, mapping: McapMapping, protobuf_library_only: bool,
                 skip_top_level_messages: bool = False) -> None:
        self.skip_top_level_messages = skip_top_level_messages
        self.top_level_count = 0
        self.path = path
        self.mapping = mapping
        self.pb_library = protobuf_library_only
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self.summary_schemas: dict[int, _Schema] = {}
        self.summary_channels: dict[int, _Channel] = {}
        self.decoders: dict[int, Any] = {}
        self.pb_classes: dict[int, Any] = {}
        self.records: dict[str, dict[str, str]] = {}
        self.header: dict[str, str] = {}
        self.segments: list[_Segment] = []
        self.warnings: list[str] = []
        self.truncated: str | None = None  # reason
        self.corrupt: list[str] = []
        self.pending: list[tuple[str, int, int]] = []  # ("chunk"|"run", pos, length) with unknown channel ids
        self.pending_ids: set[int] = set()
        self.unverified_chunks = 0
        self.malformed_messages = 0
        self.n_messages = 0
        self.top_level_messages = False
        self.crc_chain = True  # the running CRC covers every byte so far
        self.chain_resynced = False  # resynchronised on plain records (no chunk followed)
        self.seen_chunk = False
        self.summary_ok = True  # no summary CRC mismatch seen
        self.data_end = False

    # -- io
    def _read(self, pos: int, n: int) -> bytes:
        """Up to ``n`` bytes at ``pos`` (never more than the file holds: lengths may be damaged)."""
        n = min(n, self.size - pos)
        if n <= 0:
            return b""
        self.fh.seek(pos)
        return self.fh.read(n)

    def read(self) -> RawLog:
        try:
            self.size = self.path.stat().st_size
            self.fh = open(self.path, "rb")
        except OSError as exc:
            raise IngestError(self.path, f"cannot read the file ({exc.strerror or exc})") from exc
        try:
            return self._read_all()
        finally:
            self.fh.close()

    def _read_all(self) -> RawLog:
        if self.size == 0:
            raise FileEmptyError(self.path, "file seems to be empty (0 bytes)")
        head = self._read(0, 8)
        if head != MAGIC:
            if len(head) < 8 and MAGIC.startswith(head):
                raise NoMessagesError(self.path, f"nothing recoverable: the file is truncated at byte {self.size}, "
                                      "inside the start magic")
            raise MagicError(self.path, f"not an MCAP file: start magic is invalid (first bytes {head[:8]!r})")
        self._walk()
        damaged = bool(self.corrupt) or (self.truncated is not None and not self.data_end)
        if self.top_level_count and self.seen_chunk and damaged and not self.skip_top_level_messages:
            raise _UnverifiableRuns(self.top_level_count)
        if self.pending:
            self._resolve_pending()
        if self.summary_ok:  # topics registered without messages may be listed only there
            for cid, ch in self.summary_channels.items():
                self.channels.setdefault(cid, ch)
        return self._result()

    def _walk(self) -> None:
        size = self.size
        pos = 8
        crc = zlib.crc32(MAGIC)
        in_summary = False
        summary_start: int | None = None
        summary_crc = 0
        while True:
            remaining = size - pos
            if remaining == 0:
                self._cut(pos, "summary" if in_summary else "data")
                return
            if remaining < 9:
                self._cut(pos, "summary" if in_summary else "data")
                return
            head = self._read(pos, 9)
            op = head[0]
            length = struct.unpack_from("<Q", head, 1)[0]
            if op == 0 or 0x10 <= op < 0x80:
                if in_summary:
                    self.warnings.append(f"summary section damaged at byte {pos} (record opcode 0x{op:02x}); "
                                         "the rest of it is ignored (the data section was complete)")
                    return
                new = self._resync(pos, f"invalid record opcode 0x{op:02x} at byte {pos}")
                if new is None:
                    return
                pos = new
                continue
            if length > remaining - 9:
                if in_summary:
                    self._cut(pos, "summary")
                    return
                if op == K.OP_CHUNK:
                    self.seen_chunk = True
                if op == K.OP_CHUNK and self._partial_chunk(pos, length):
                    return  # a cut inside the last chunk: salvaged its prefix
                new = self._resync(pos, f"record at byte {pos} claims {length} bytes, past the end of the file",
                                   truncation_if_none=True)
                if new is None:
                    return
                pos = new
                continue
            end = pos + 9 + length
            if in_summary:
                body = self._read(pos + 9, length) if length <= (64 << 20) else b""
                record_bytes = head + body
                if op == K.OP_FOOTER:
                    self._footer(pos, body, summary_start, summary_crc)
                    return
                summary_crc = zlib.crc32(record_bytes, summary_crc)
                try:
                    if op == K.OP_SCHEMA:
                        sid, schema = _parse_schema(body)
                        self.summary_schemas[sid] = schema
                        self._cross_check("schema", sid, self.schemas.get(sid), schema)
                    elif op == K.OP_CHANNEL:
                        cid, ch = _parse_channel(body)
                        self.summary_channels[cid] = ch
                        self._cross_check("channel", cid, self.channels.get(cid), ch)
                except _Malformed:
                    self.warnings.append(f"summary record at byte {pos} is malformed; ignored")
                pos = end
                continue

            if op in (K.OP_MESSAGE, K.OP_SCHEMA, K.OP_CHANNEL, K.OP_MESSAGE_INDEX):
                block = self._read(pos, max(min(remaining, BLOCK_SIZE), 9 + length))
                buf = np.frombuffer(block, np.uint8)
                ops, offs, lens, stop, _status = K.walk_records(buf, 0, buf.size, True)
                if stop == 0:  # cannot happen (the first record fits), but never loop forever
                    stop = 9 + length
                crc = zlib.crc32(memoryview(block)[:stop], crc)
                if self.skip_top_level_messages:
                    pass
                elif self.chain_resynced and self.seen_chunk:
                    n_msg = int(np.count_nonzero(ops == K.OP_MESSAGE))
                    if n_msg or np.any((ops == K.OP_SCHEMA) | (ops == K.OP_CHANNEL)):
                        self.warnings.append(f"{n_msg} message records at byte {pos} after a resynchronisation "
                                             "skipped: they may be the inside of a damaged chunk (unverifiable)")
                else:
                    self._unit(buf, ops, offs, lens, ("run", pos, int(stop)))
                pos += int(stop)
                continue
            if op == K.OP_CHUNK:
                self.seen_chunk = True
                record = self._read(pos, 9 + length)
                crc = zlib.crc32(record, crc)
                if not self._chunk(pos, memoryview(record)[9:], partial=False):
                    new = self._resync(pos, f"chunk record at byte {pos} is malformed")
                    if new is None:
                        return
                    pos = new
                    continue
                pos = end
                continue
            if op == K.OP_DATA_END:
                body = self._read(pos + 9, length)
                if len(body) < 4:
                    new = self._resync(pos, f"DataEnd record at byte {pos} is malformed")
                    if new is None:
                        return
                    pos = new
                    continue
                data_crc = struct.unpack_from("<I", body, 0)[0]
                if data_crc != 0 and self.crc_chain and data_crc != crc:
                    self.corrupt.append("data-section CRC mismatch")
                    self.warnings.append(
                        "data-section CRC mismatch: some bytes outside the chunk contents are damaged "
                        "(header, metadata, channel records, chunk headers or unchunked messages); "
                        "values from CRC-checked chunks are intact, the rest is unverified")
                elif data_crc == 0:
                    self.warnings.append("the file stores no data-section CRC; records outside chunks are unverified")
                self.data_end = True
                in_summary = True
                pos = end
                summary_start = pos
                continue
            # any other record: read it (CRC), parse what we use
            body = self._read(pos + 9, length) if length <= (256 << 20) else None
            if body is None:  # a huge attachment: stream it through the CRC
                crc = zlib.crc32(head, crc)
                done = 0
                while done < length:
                    piece = self._read(pos + 9 + done, min(BLOCK_SIZE, length - done))
                    crc = zlib.crc32(piece, crc)
                    done += len(piece)
            else:
                crc = zlib.crc32(body, zlib.crc32(head, crc))
            try:
                if op == K.OP_HEADER:
                    b = _Body(body)
                    self.header = {"profile": b.string(), "library": b.string()}
                elif op == K.OP_METADATA:
                    b = _Body(body)
                    name = b.string()
                    self.records[name] = b.string_map()
                elif op == K.OP_FOOTER:  # a footer without DataEnd: records are missing
                    self.corrupt.append(f"footer at byte {pos} without a DataEnd record")
                    self.warnings.append(f"footer at byte {pos} without a DataEnd record: the data section "
                                         "is damaged (records may be missing)")
                    self._footer(pos, body, None, 0)
                    return
            except _Malformed:
                new = self._resync(pos, f"record 0x{op:02x} at byte {pos} is malformed")
                if new is None:
                    return
                pos = new
                continue
            pos = end

    def _footer(self, pos: int, body: bytes, summary_start: int | None, summary_crc: int) -> None:
        if len(body) < 20:
            self._cut(pos, "summary")
            return
        start, _offsets, stored = struct.unpack_from("<QQI", body, 0)
        if stored != 0 and summary_start is not None and start == summary_start:
            crc = zlib.crc32(struct.pack("<BQQQ", K.OP_FOOTER, len(body), start, _offsets), summary_crc)
            if crc != stored:
                self.summary_ok = False
                self.warnings.append("summary-section CRC mismatch: the summary is ignored (it would only "
                                     "list topics without messages)")
        end = pos + 9 + len(body)
        tail = self._read(end, 8)
        if tail != MAGIC:
            if len(tail) < 8 and MAGIC.startswith(tail):
                self._cut(end, "end magic")
            else:
                self.truncated = f"the end magic is invalid at byte {end}"
                self.warnings.append(f"end magic invalid at byte {end}: treated as a truncated file"
                                     + ("; the data section was complete" if self.data_end else ""))
            return
        if end + 8 < self.size:
            self.warnings.append(f"{self.size - end - 8} bytes after the end magic ignored")

    def _cross_check(self, kind: str, ident: int, data_copy: Any, summary_copy: Any) -> None:
        """The summary repeats schema and channel records: a difference means damage."""
        if data_copy is not None and data_copy != summary_copy:
            self.corrupt.append(f"{kind} {ident} differs between data section and summary")
            self.warnings.append(f"the {kind} record of id {ident} differs between the data section and the "
                                 "summary section: one of them is damaged (the data-section copy was used)")

    def _cut(self, pos: int, where: str) -> None:
        """The file ends at ``pos`` before its end (a truncation)."""
        note = {"data": "", "summary": "; the data section was complete (DataEnd seen), only the summary/footer is missing",
                "end magic": "; the data section was complete, only the end magic is cut"}[where]
        if where == "data" and self.data_end:
            note = ""
        self.truncated = f"the file ends at byte {self.size} ({where} section)"
        inside = f", inside the record at byte {pos}" if pos < self.size else ""
        self.warnings.append(f"file truncated at byte {self.size}{inside}{note}")

    # -- chunks
    def _chunk(self, pos: int, body: memoryview, partial: bool, only_ids: set[int] | None = None) -> bool:
        """Decode one chunk (``partial``: the record is cut at the end of the file).

        Returns False if its header is malformed (the caller resynchronises).
        """
        try:
            hdr = _parse_chunk_header(body)
        except _Malformed:
            return False
        declared = hdr.data_start + hdr.data_len
        if not partial and declared > len(body):
            return False
        where = f"chunk at byte {pos}"
        data = body[hdr.data_start : min(declared, len(body))]
        raw: bytes | None
        error = ""
        if hdr.compression == "":
            raw = bytes(data)
        elif hdr.compression == "zstd":
            raw, error = _zstd(data, hdr.usize, partial)
        elif hdr.compression == "lz4":
            raw, error = _lz4(data, hdr.usize, partial)
        else:
            raw, error = None, f"unsupported compression {hdr.compression!r}"
        if raw is not None and not partial:
            if len(raw) != hdr.usize:
                raw, error = None, f"decompressed to {len(raw)} bytes, header says {hdr.usize}"
            elif hdr.crc == 0:
                self.unverified_chunks += 1
            elif zlib.crc32(raw) != hdr.crc:
                raw, error = None, "CRC mismatch"
        if raw is None:
            if only_ids is None:
                self.corrupt.append(f"{where}: {error}")
                self.segments.append(_Segment(False, hdr.start_ns, hdr.end_ns, f"{where}: {error}"))
                self.warnings.append(f"{where} skipped ({error}); header time range "
                                     f"{hdr.start_ns} .. {hdr.end_ns} ns")
            return True
        buf = np.frombuffer(raw, np.uint8)
        ops, offs, lens, stop, status = K.walk_records(buf, 0, buf.size, False)
        if status != K.WALK_END and not partial and only_ids is None:
            self.corrupt.append(f"{where}: records malformed after byte {stop} of its content")
            self.warnings.append(f"{where}: its content is malformed after byte {stop} "
                                 f"(CRC {'ok' if hdr.crc else 'not stored'}); the rest of the chunk is lost")
        t = self._unit(buf, ops, offs, lens, ("chunk", pos, 9 + len(body)), only_ids=only_ids)
        if status != K.WALK_END and not partial and only_ids is None:
            self.segments.append(_Segment(False, t[1] if t else hdr.start_ns, hdr.end_ns, f"{where}: malformed tail"))
        return True

    def _partial_chunk(self, pos: int, length: int) -> bool:
        """Salvage a chunk cut by the end of the file; False if it does not look like a cut chunk."""
        body = memoryview(self._read(pos + 9, length))
        try:
            hdr = _parse_chunk_header(body)
        except _Malformed:
            # the cut is inside the chunk header (40 + len(compression) + 8 bytes): nothing of it is readable
            if len(body) < 64:
                self._cut(pos, "data")
                self.segments.append(_Segment(False, None, None, f"chunk at byte {pos}: cut in its header", True))
                return True
            return False
        if hdr.data_start + hdr.data_len != length:
            return False  # the record length is damaged, not cut
        before = self.n_messages
        self._chunk(pos, body, partial=True)
        got = self.n_messages - before
        self._cut(pos, "data")
        self.warnings.append(f"chunk at byte {pos} is cut: {got} whole messages of it recovered "
                             f"(its header says messages up to {hdr.end_ns} ns)")
        self.segments.append(_Segment(False, None, hdr.end_ns, f"chunk at byte {pos}: cut by the end of the file", True))
        return True

    def _resync(self, pos: int, reason: str, truncation_if_none: bool = False) -> int | None:
        """Next plausible record start after damage at ``pos``; None if there is none.

        The next self-consistent Chunk record wins (its contents are then
        CRC-checked).  Only where no chunk follows is a chain of plain records
        accepted (an unchunked file, or the DataEnd/summary after the last
        chunk); in a file that has chunks, Message/Schema/Channel records
        found that way are skipped, because they may be the inside of a
        damaged uncompressed chunk, whose CRC can no longer be checked.
        """
        self.crc_chain = False
        start = pos + 1
        overlap = 64
        chain_at: int | None = None
        new: int | None = None
        while start < self.size:
            block = self._read(start, BLOCK_SIZE)
            if not block:
                break
            buf = np.frombuffer(block, np.uint8)
            after = self.size - (start + len(block))
            i = int(K.find_chunk_record(buf, 0, after))
            if i >= 0:
                new = start + i
                break
            if chain_at is None:
                j = int(K.find_record_chain(buf, 0, 8, after == 0))
                if j >= 0:
                    chain_at = start + j
            if after == 0:
                break
            start += len(block) - overlap
        if new is None and chain_at is not None:
            new = chain_at
            self.chain_resynced = True
        if new is not None:
            self.corrupt.append(reason)
            self.segments.append(_Segment(False, None, None, f"{reason}; bytes {pos}..{new} skipped"))
            self.warnings.append(f"{reason}: resynchronised at byte {new} ({new - pos} bytes skipped)")
            return new
        if truncation_if_none:
            self._cut(pos, "data")
            self.segments.append(_Segment(False, None, None, f"record at byte {pos} cut by the end of the file", True))
        else:
            self.corrupt.append(reason)
            self.segments.append(_Segment(False, None, None, f"{reason}; nothing readable after it"))
            self.warnings.append(f"{reason}: nothing readable after it ({self.size - pos} bytes lost)")
        return None

    # -- records of a chunk or a top-level run
    def _unit(self, buf: np.ndarray, ops: np.ndarray, offs: np.ndarray, lens: np.ndarray,
              origin: tuple[str, int, int], only_ids: set[int] | None = None) -> tuple[int, int] | None:
        if only_ids is None:
            for k in np.flatnonzero((ops == K.OP_SCHEMA) | (ops == K.OP_CHANNEL)).tolist():
                o, n = int(offs[k]) + 9, int(lens[k])
                body = memoryview(buf)[o : o + n]
                try:
                    if ops[k] == K.OP_SCHEMA:
                        sid, schema = _parse_schema(body)
                        self.schemas.setdefault(sid, schema)
                    else:
                        cid, ch = _parse_channel(body)
                        self.channels.setdefault(cid, ch)
                except _Malformed:
                    self.warnings.append(f"a schema/channel record in the {origin[0]} at byte {origin[1]} is malformed; ignored")
        chan, stamps, pay_off, pay_len, malformed = K.gather_messages(buf, ops, offs, lens)
        if only_ids is None:
            self.malformed_messages += int(malformed)
        if chan.size == 0:
            return None
        if origin[0] == "run" and only_ids is None:
            self.top_level_messages = True
            self.top_level_count += int(chan.size)
        single = chan.size == 1 or not np.any(chan[1:] != chan[:-1])
        if single:
            ids, bounds, order = np.array([chan[0]]), np.array([0, chan.size]), None
        else:
            order, ids, bounds = K.group_by_channel(chan)
        unknown = False
        prev_times: np.ndarray | None = None
        for k in range(ids.size):
            cid = int(ids[k])
            if only_ids is not None and cid not in only_ids:
                continue
            dec = self._decoder(cid)
            if dec is None:
                unknown = True
                self.pending_ids.add(cid)
                continue
            n = int(bounds[k + 1] - bounds[k])
            self.n_messages += n
            if dec is _SKIP:
                continue
            if order is None:
                dec.feed(Batch(buf, stamps, pay_off, pay_len))
            else:
                idx = order[bounds[k] : bounds[k + 1]]
                times = stamps[idx]
                # topics sampled at the same instants share one array (memory: the
                # decoders keep these until the end)
                if prev_times is not None and prev_times.size == times.size and np.array_equal(prev_times, times):
                    times = prev_times
                prev_times = times
                dec.feed(Batch(buf, times, pay_off[idx], pay_len[idx]))
        if unknown and only_ids is None:
            self.pending.append(origin)
        good = stamps[stamps >= 0]
        if good.size == 0:
            return None
        t = (int(good.min()), int(good.max()))
        if only_ids is None:
            self.segments.append(_Segment(True, t[0], t[1]))
        return t

    def _decoder(self, cid: int):
        if cid in self.decoders:
            return self.decoders[cid]
        ch = self.channels.get(cid)
        if ch is None:
            return None
        spec = self.mapping.spec(ch.topic)
        if self.mapping.only_listed and spec is None:
            self.decoders[cid] = _SKIP
            return _SKIP
        schema = self.schemas.get(ch.schema_id) if ch.schema_id else None
        enc = ch.message_encoding.lower()
        dec: Any
        if enc == "json" and spec is None and schema is not None and is_native_batch_schema(schema.name, schema.encoding):
            dec = NativeBatchDecoder(ch.topic, ch.metadata)  # our v2 layout: bulk path
        elif enc == "json":
            data = schema.data if schema is not None and schema.encoding.lower() == "jsonschema" else None
            dec = JsonDecoder(ch.topic, ch.metadata, spec, data)
        elif enc == "protobuf":
            if ch.schema_id and schema is None:
                return None  # the schema may come later (summary)
            if schema is None or schema.encoding.lower() != "protobuf":
                dec = _Unsupported(ch.topic, "protobuf channel without a protobuf schema", fatal=True)
            else:
                cls = self.pb_classes.get(ch.schema_id)
                if cls is None:
                    try:
                        cls = message_class_from_schema(schema.name, schema.data)
                    except ValueError as exc:
                        cls = exc
                    self.pb_classes[ch.schema_id] = cls
                if isinstance(cls, ValueError):
                    dec = _Unsupported(ch.topic, f"protobuf schema {schema.name!r} unusable: {cls}", fatal=True)
                else:
                    dec = ProtobufDecoder(ch.topic, ch.metadata, spec, cls, library_only=self.pb_library)
        elif enc in ("cdr", "ros1"):
            if ch.schema_id and schema is None:
                return None  # the schema may come later (summary)
            from pipeline.ingest.ros_mcap import ros_decoder

            dec = ros_decoder(ch.topic, enc, schema, ch.metadata, spec) or _Unsupported(
                ch.topic, "a ROS channel without a schema (message type unknown)", fatal=spec is not None)
            if isinstance(dec, str):
                dec = _Unsupported(ch.topic, dec, fatal=spec is not None)
        else:
            dec = _Unsupported(ch.topic, f"message encoding {ch.message_encoding!r} is not supported "
                               "(json, protobuf, cdr and ros1 are)", fatal=spec is not None)
        self.decoders[cid] = dec
        return dec

    def _resolve_pending(self) -> None:
        """Messages whose channel record was lost: use the summary's definitions and decode them now."""
        if not self.summary_ok:
            self.summary_channels, self.summary_schemas = {}, {}
        for cid, ch in self.summary_channels.items():
            self.channels.setdefault(cid, ch)
        for sid, schema in self.summary_schemas.items():
            self.schemas.setdefault(sid, schema)
        ids = {cid for cid in self.pending_ids if self._decoder(cid) is not None}
        if ids:
            for kind, pos, length in self.pending:
                record = self._read(pos, length)
                if kind == "chunk":
                    self._chunk(pos, memoryview(record)[9:], partial=len(record) < length, only_ids=ids)
                else:
                    buf = np.frombuffer(record, np.uint8)
                    ops, offs, lens, _stop, _st = K.walk_records(buf, 0, buf.size, True)
                    self._unit(buf, ops, offs, lens, (kind, pos, length), only_ids=ids)
            self.warnings.append(f"channel definitions of ids {sorted(ids)} were lost with damaged records; "
                                 "recovered from the summary section")
        lost = sorted(self.pending_ids - ids)
        if lost:
            self.warnings.append(f"messages on channel ids {lost} skipped: their channel records are lost")
            self.corrupt.append("messages on unknown channels")

    # -- result
    def _result(self) -> RawLog:
        metadata, native, written_completeness, written_warnings, origin = self._metadata()
        outs: list[SourceOut] = []
        shared_ns: dict[tuple[int, int, int], list[np.ndarray]] = {}
        decode_errors: list[DecodeError] = []
        decodable_topics = 0
        hint = origin if origin is not None else self._first_stamp()
        for cid, dec in self.decoders.items():
            if dec is _SKIP:
                continue
            try:
                got = dec.finish(hint)
            except DecodeError as exc:
                decode_errors.append(exc)
                continue
            if got:
                decodable_topics += 1
            for out in got:  # one array for sources sampled at the same instants
                key = (out.time_ns.size, int(out.time_ns[0]) if out.time_ns.size else 0,
                       int(out.time_ns[-1]) if out.time_ns.size else 0)
                for other in shared_ns.get(key, []):
                    if other is out.time_ns or np.array_equal(other, out.time_ns):
                        out.time_ns = other
                        break
                else:
                    shared_ns.setdefault(key, []).append(out.time_ns)
            outs.extend(got)
            del got
            self.warnings.extend(dec.warnings)
            if dec.counts.bad and not isinstance(dec, _Unsupported):
                self.corrupt.append(f"topic {dec.topic!r}: undecodable messages")
        if self.n_messages == 0:
            self._raise_no_messages()
        if decode_errors:
            first = decode_errors[0]
            raise DecodeError(self.path, str(first) + (f" (and {len(decode_errors) - 1} more topics)" if len(decode_errors) > 1 else ""))
        if not outs and not decodable_topics:
            raise DecodeError(self.path, "no topic could be decoded: " + "; ".join(self.warnings[-3:]))
        if origin is None:
            firsts = [int(o.time_ns.min()) for o in outs if o.time_ns.size]
            origin = min(firsts) if firsts else 0
        channels: dict[str, RawChannel] = {}
        sources: dict[str, SourceInfo] = {}
        keep_alive: list[np.ndarray] = []
        seconds: dict[int, np.ndarray] = {}  # id(ns array) -> seconds array
        shared_ns.clear()
        while outs:
            out = outs.pop(0)
            t = seconds.get(id(out.time_ns))
            if t is None:
                t = seconds[id(out.time_ns)] = _seconds(out.time_ns, origin)
                keep_alive.append(out.time_ns)  # ids stay unique while cached
            name = out.name
            if name in channels:
                name = f"{name} ({out.info.topic})" if f"{name} ({out.info.topic})" not in channels else f"{name} #{len(channels)}"
                self.warnings.append(f"source name {out.name!r} is produced twice; the second is named {name!r}")
            channels[name] = RawChannel(t, out.values, out.unit)
            sources[name] = out.info
            del out
        del keep_alive, seconds
        # registered topics without any message (native files keep them)
        decoded_topics = {dec.topic for dec in self.decoders.values() if dec is not _SKIP}
        for cid, ch in self.channels.items():
            if cid in self.decoders or (self.mapping.only_listed and self.mapping.spec(ch.topic) is None):
                continue
            if ch.topic not in channels and ch.topic not in decoded_topics:
                channels[ch.topic] = RawChannel(np.empty(0), np.empty(0), ch.metadata.get("unit"))
                sources[ch.topic] = SourceInfo(ch.topic, None, ch.message_encoding, "scalar")
        if self.malformed_messages:
            self.warnings.append(f"{self.malformed_messages} message records shorter than the message header skipped")
        if self.unverified_chunks:
            self.warnings.append(f"{self.unverified_chunks} chunks store no CRC: their contents are unverified")

        completeness = "complete"
        if self.truncated:
            completeness = "truncated"
        if self.corrupt:
            completeness = "corrupt"
        kept, gaps = self._ranges(origin)
        if kept:  # widen the outer ends to the samples (a batch's samples can follow its log_time)
            firsts = [float(c.time[0]) for c in channels.values() if c.time.size]
            lasts = [float(c.time[-1]) for c in channels.values() if c.time.size]
            if firsts:
                kept[0] = (min(kept[0][0], min(firsts)), kept[0][1])
                kept[-1] = (kept[-1][0], max(kept[-1][1], max(lasts)))
        if self.truncated and kept:
            self.warnings.append(f"truncated file: data kept from t = {kept[0][0]:.6f} s to t = {kept[-1][1]:.6f} s")
        if native:
            completeness = worst_completeness(completeness, written_completeness)
        return RawLog(
            path=self.path, channels=channels, metadata=metadata, completeness=completeness,
            warnings=list(written_warnings) + self.warnings, kept=kept, gaps=gaps,
            time_origin_ns=int(origin), native=native, sources=sources, records=self.records,
            header=self.header,
        )

    def _first_stamp(self) -> int:
        starts = [s.t0 for s in self.segments if s.kept and s.t0 is not None]
        return min(starts) if starts else 0

    def _raise_no_messages(self) -> None:
        topics = sorted({ch.topic for ch in self.channels.values()})
        if self.truncated or self.corrupt:
            why = self.truncated or self.corrupt[0]
            raise NoMessagesError(self.path, f"nothing recoverable: no complete message before the damage ({why})")
        raise NoMessagesError(self.path, f"no messages: the file registers {len(topics)} topics "
                              f"({', '.join(topics[:5])}{', ...' if len(topics) > 5 else ''}) but holds no message records")

    def _metadata(self) -> tuple[dict[str, Any], bool, str, list[str], int | None]:
        fmt = self.records.get(_NATIVE_FORMAT_RECORD, {})
        native = fmt.get("format") == _NATIVE_FORMAT
        rig = self.records.get(_NATIVE_RIG_RECORD, {})
        written_completeness, written_warnings = "complete", []
        if native:
            try:
                json_keys = set(json.loads(fmt.get("json_keys", "[]")))
                metadata = {k: json.loads(v) if k in json_keys else v for k, v in rig.items()}
            except (ValueError, TypeError):
                self.warnings.append("native metadata record 'rig' has malformed JSON values; kept as strings")
                metadata = dict(rig)
            try:
                written_warnings = [str(w) for w in json.loads(fmt.get("warnings", "[]"))]
            except (ValueError, TypeError):
                self.warnings.append("native metadata 'warnings' is malformed; ignored")
            written_completeness = fmt.get("completeness", "complete")
            if written_completeness not in ("complete", "truncated", "corrupt"):
                self.warnings.append(f"native metadata completeness {written_completeness!r} unknown; taken as corrupt")
                written_completeness = "corrupt"
        else:
            metadata = dict(rig)
            for name, record in self.records.items():
                if name != _NATIVE_RIG_RECORD:
                    for k, v in record.items():
                        metadata[f"{name}.{k}"] = v
        origin: int | None = None
        raw = metadata.get("start_time_ns")
        if raw is not None:
            try:
                value = int(raw) if not isinstance(raw, bool) else -1
            except (TypeError, ValueError):
                value = -1
            if value >= 0 and (not isinstance(raw, float) or raw == int(raw)):
                origin = value
            else:
                self.warnings.append(f"metadata start_time_ns {raw!r} is not an int >= 0; ignored")
        if native and origin is None:
            origin = 0  # the native layout: t = log_time / 1e9 when no start time is given
        return metadata, native, written_completeness, written_warnings, origin

    def _ranges(self, origin: int) -> tuple[list[tuple[float, float]], list[Gap]]:
        """Kept time ranges and gaps [s] from the segments in file order.

        Consecutive kept units merge into one range; a lost unit between kept
        ones splits the range and becomes a gap with its header times if they
        fit between the neighbours' times, else the neighbours' times.
        """
        kept: list[list[int]] = []
        gaps_ns: list[tuple[int | None, int | None, str]] = []
        prev_end: int | None = None
        lost: list[_Segment] = []
        for seg in self.segments:
            if seg.truncation:
                continue
            if not seg.kept:
                lost.append(seg)
                continue
            if lost or not kept:
                gaps_ns.extend(_fit_gap(x, prev_end, seg.t0) for x in lost)
                lost = []
                kept.append([seg.t0, seg.t1])
            else:
                kept[-1][0], kept[-1][1] = min(kept[-1][0], seg.t0), max(kept[-1][1], seg.t1)
            prev_end = seg.t1 if prev_end is None else max(prev_end, seg.t1)
        gaps_ns.extend(_fit_gap(x, prev_end, None) for x in lost)
        sec = lambda ns: None if ns is None else (ns - origin) / 1e9  # noqa: E731
        kept_s = [(sec(a), sec(b)) for a, b in kept]
        gaps = [Gap(sec(a) if a is not None else 0.0, sec(b), r) for a, b, r in gaps_ns]
        return kept_s, gaps


def _fit_gap(seg: _Segment, prev_end: int | None, next_start: int | None) -> tuple[int | None, int | None, str]:
    """A lost segment's time range: its header times if they fit between the neighbours."""
    a, b = seg.t0, seg.t1
    fits = (a is not None and b is not None and a <= b
            and (prev_end is None or a >= prev_end) and (next_start is None or b <= next_start))
    if fits:
        return a, b, seg.reason
    if prev_end is not None:
        return prev_end, next_start, seg.reason
    start = a if a is not None and (next_start is None or a <= next_start) else next_start
    return start, next_start, seg.reason


def _seconds(ns: np.ndarray, origin: int) -> np.ndarray:
    """(ns - origin) / 1e9 as float64 without an int64 temporary beyond the result."""
    out = np.subtract(ns, np.int64(origin)).astype(np.float64)
    out /= 1e9
    return out


#: Largest decompressed chunk accepted [bytes]: a damaged size field must not
#: make us allocate more (real chunks are ~1 MiB; the mcap default is 1 MiB).
MAX_CHUNK_BYTES = 1 << 31


def _zstd(data: memoryview, usize: int, partial: bool) -> tuple[bytes | None, str]:
    import zstandard

    try:
        declared = zstandard.frame_content_size(data) if len(data) >= 18 or not partial else -1
    except zstandard.ZstdError as exc:
        return (b"", "") if partial else (None, f"zstd: {exc}")
    if declared > MAX_CHUNK_BYTES or (declared >= 0 and declared != usize and not partial):
        return (b"", "") if partial else (None, f"zstd frame says {declared} bytes, chunk header {usize}")
    try:
        if not partial:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=min(max(usize, 1), MAX_CHUNK_BYTES)), ""
        dobj = zstandard.ZstdDecompressor().decompressobj()
        return dobj.decompress(bytes(data)), ""
    except (zstandard.ZstdError, MemoryError) as exc:
        if partial:
            return b"", ""
        return None, f"zstd: {exc or type(exc).__name__}"


def _lz4(data: memoryview, usize: int, partial: bool) -> tuple[bytes | None, str]:
    import lz4.frame

    limit = min(usize, MAX_CHUNK_BYTES) if 0 < usize else MAX_CHUNK_BYTES
    try:
        if not partial:
            info = lz4.frame.get_frame_info(bytes(data[:32]))
            if info.get("content_size", 0) > limit:
                return None, f"lz4 frame says {info['content_size']} bytes, chunk header {usize}"
            dec = lz4.frame.LZ4FrameDecompressor()
            out = dec.decompress(bytes(data), max_length=limit + 1)
            if not dec.eof:
                return None, "lz4: frame incomplete or longer than the chunk header says"
            return out, ""
        dec = lz4.frame.LZ4FrameDecompressor()
        return dec.decompress(bytes(data), max_length=limit), ""
    except (RuntimeError, MemoryError, ValueError) as exc:
        if partial:
            return b"", ""
        return None, f"lz4: {exc or type(exc).__name__}"
