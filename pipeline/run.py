"""``python -m pipeline run LOG -o OUT``: ingest -> :func:`pipeline.analyse.analyse` -> :func:`write_outputs`.

:func:`run_log` is the library entry point the CLI wraps: it reads the log
(:func:`pipeline.ingest.read_log`; the input file is only read), loads the rig,
runs the in-memory audit (:func:`pipeline.analyse.analyse`: condition, observe,
replay, tracking, criteria; docs/ARCHITECTURE.md) and writes its outputs
(:func:`write_outputs`) into a temporary folder next to ``OUT``, moved in file
by file (each rename atomic, ``summary.json`` last, so a complete summary means
complete outputs):

- ``summary.json``: versioned schema, ``docs/SUMMARY_SCHEMA.md``
  (:mod:`pipeline.summary_schema` checks it before it is written);
- ``derived.parquet``: the conditioned log (every channel on the uniform
  grid) plus ``observer/*`` and ``replay/*``, column ``time`` [s];
- ``derived.mcap``: the derived channels only (``condition/``,
  ``observer/``, ``replay/``) as JSON-schema topics ``/derived/<channel>``,
  to open in Foxglove beside the original log (whose topics are
  ``/<channel>``);
- ``report.html`` (:func:`pipeline.report.render_report`).

Options: :class:`pipeline.options.RunOptions` (``run_log(path, out, options)``
or ``run_log(path, out, name=value, ...)``).

Exit status (``RunResult.status``): 0 every evaluated criterion passed, 1 one
failed; bad input raises a :class:`pipeline.errors.PipelineError` (exit 2).

The derived MCAP is written by :func:`write_derived_mcap`, a vectorised writer
of the native layout (one ``{"value":x}`` message per sample, a JSON schema per
SI unit, chunk indexes, statistics, CRCs) with the topics under a prefix and
values in the layout's fixed-decimal form (``COMPACT_DECIMALS``: 1 mPa, 1 nm,
...).  ``pipeline.logformat.write_mcap`` builds each message in Python (about
4 us per message, 25 s for the ~6 M messages of a 10-minute log); this writer
packs the records in a numba kernel (~0.1 us per message).
"""

from __future__ import annotations

import os
import secrets
import shutil
import struct
import time as _time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numba import njit

from pipeline import __version__
from pipeline.analyse import Analysis, analyse, condition_log, load_rig_for, read_input, rig_info_for
from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.options import RunOptions
from pipeline.outputs import guarded_output, install_outputs
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.summary_schema import SCHEMA_VERSION, SUMMARY_KEYS, validate_summary
from pipeline.summary_schema import clean_json as _clean

SUMMARY_NAME = "summary.json"
PARQUET_NAME = "derived.parquet"
MCAP_NAME = "derived.mcap"
REPORT_NAME = "report.html"
#: Every file a run may write into OUT (a rerun removes those it does not rewrite).
RUN_OUTPUTS = (SUMMARY_NAME, PARQUET_NAME, MCAP_NAME, REPORT_NAME)
#: Topic prefix of the derived MCAP.
DERIVED_PREFIX = "/derived"
#: Channel groups written to the derived MCAP.
DERIVED_GROUPS = ("condition", "observer", "replay")
#: zstd level of the derived MCAP chunks.
ZSTD_LEVEL = 1


@dataclass
class RunResult:
    """``status`` (0 pass, 1 a criterion failed), the ``summary`` dict as written, and the output ``paths``."""

    status: int
    summary: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)
    #: wall seconds of the HTML report (kernel start included); None without a report.  Not in summary.json,
    #: which the report itself displays and which must not change when the report is re-rendered.
    report_seconds: float | None = None


# ------------------------------------------------------------------------------------------- derived MCAP

@njit(cache=True, nogil=True)
def _put_u(buf, pos, value, nbytes):
    for i in range(nbytes):
        buf[pos + i] = (value >> (8 * i)) & 0xFF
    return pos + nbytes


@njit(cache=True, nogil=True)
def _fill_records(q, present, decimals, stamps, seq, counts, row, col, buf, limit):
    """Message records from (row, col) on into ``buf`` until ``limit`` bytes; returns the new state.

    Message record: opcode 0x05, u64 length, u16 channel id (col + 1), u32
    sequence, u64 log_time, u64 publish_time, payload ``{"value":<fixed decimals>}``.
    """
    n, m = q.shape
    pos = 0
    first = -1
    last = -1
    digits = np.empty(24, dtype=np.uint8)
    prefix = np.array([123, 34, 118, 97, 108, 117, 101, 34, 58], dtype=np.uint8)  # {"value":
    count = 0
    while row < n and pos < limit:
        if present[row, col]:
            v = q[row, col]
            d = decimals[col]
            neg = v < 0
            a = -v if neg else v
            scale = 1
            for _ in range(d):
                scale *= 10
            ip = a // scale
            fp = a - ip * scale
            nd = 0
            # fraction digits, then the point, then the integer digits (reversed)
            for _ in range(d):
                digits[nd] = 48 + fp % 10
                fp //= 10
                nd += 1
            if d > 0:
                digits[nd] = 46
                nd += 1
            if ip == 0:
                digits[nd] = 48
                nd += 1
            while ip > 0:
                digits[nd] = 48 + ip % 10
                ip //= 10
                nd += 1
            if neg and a != 0:
                digits[nd] = 45
                nd += 1
            payload = 9 + nd + 1
            buf[pos] = 5
            pos = _put_u(buf, pos + 1, 22 + payload, 8)
            pos = _put_u(buf, pos, col + 1, 2)
            pos = _put_u(buf, pos, seq[col] & 0xFFFFFFFF, 4)
            pos = _put_u(buf, pos, stamps[row], 8)
            pos = _put_u(buf, pos, stamps[row], 8)
            for i in range(9):
                buf[pos + i] = prefix[i]
            pos += 9
            for i in range(nd):
                buf[pos + i] = digits[nd - 1 - i]
            pos += nd
            buf[pos] = 125
            pos += 1
            seq[col] += 1
            counts[col] += 1
            count += 1
            if first < 0:
                first = stamps[row]
            last = stamps[row]
        col += 1
        if col == m:
            col = 0
            row += 1
    return row, col, pos, first, last, count


def write_derived_mcap(columns: dict[str, np.ndarray], time: np.ndarray, path: str | os.PathLike,
                       metadata: dict[str, Any], *, prefix: str = DERIVED_PREFIX,
                       chunk_size: int = 1 << 20, format_name: str = "pipeline-derived-mcap",
                       warnings: list[str] | None = None, completeness: str | None = None) -> Path:
    """Write canonical channels as an MCAP with topics ``prefix + "/" + channel`` (module docstring).

    ``columns`` maps canonical channel names (``CHANNELS``) to arrays on
    ``time`` [s]; NaN samples are not written.  Values with COMPACT_DECIMALS
    fixed decimals per SI unit.  Metadata records: ``rig`` (the flat
    string map of ``metadata``, JSON for non-strings) and ``pipeline.logformat``
    (``format`` = ``format_name``, ``format_version`` 1, ``json_keys``,
    ``topic_prefix``, ``decimals``, and ``warnings`` / ``completeness`` when
    given).  Chunks of ``chunk_size`` uncompressed bytes, zstd level
    :data:`ZSTD_LEVEL`, no message indexes (as the native writer).
    With ``prefix=""`` and ``format_name="pipeline-native-mcap"`` the file
    is the native layout of ``datasets/README.md`` written with
    ``decimals=COMPACT_DECIMALS`` (what ``read_mcap_native`` reads; the
    benchmark writes its 10-minute input log this way), except that a value
    exactly halfway between two decimals may round the other way than
    ``"%.nf"`` and -0.000 is written 0.000.  Written atomically.
    """
    import json

    import zstandard
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                              Statistics, SummaryOffset)

    from pipeline.logformat import COMPACT_DECIMALS, atomic_output
    from pipeline.logformat.layout import MCAP_LIBRARY, channel_metadata, schema_name, schema_text

    names = [c for c in CHANNELS if c in columns]
    unknown = sorted(set(columns) - set(names))
    if unknown:
        raise BadInputError(f"write_derived_mcap: non-canonical channels {unknown}")
    t = np.asarray(time, dtype=float)
    n, m = t.size, len(names)
    stamps = np.rint(t * 1e9).astype(np.int64) + np.int64(int(metadata.get("start_time_ns", 0) or 0))
    if n > 1 and not np.all(np.diff(stamps) > 0):
        raise BadInputError("write_derived_mcap: time must increase by at least 1 ns per sample")
    decimals = np.array([COMPACT_DECIMALS[CHANNELS[c].unit] for c in names], dtype=np.int64)
    values = np.column_stack([np.asarray(columns[c], dtype=float) for c in names]) if m else np.zeros((n, 0))
    present = np.isfinite(values)
    scaled = np.where(present, values, 0.0) * (10.0 ** decimals)[None, :]
    if np.any(np.abs(scaled) >= 9.0e15):
        raise BadInputError("write_derived_mcap: a value is too large for its fixed-decimal format")
    q = np.ascontiguousarray(np.rint(scaled).astype(np.int64))
    present = np.ascontiguousarray(present)

    record, json_keys = {}, []
    for key in sorted(metadata):
        value = metadata[key]
        if isinstance(value, str):
            record[key] = value
        else:
            record[key] = json.dumps(_clean(value), sort_keys=True, ensure_ascii=False)
            json_keys.append(key)
    fmt = {"format": format_name, "format_version": "1", "json_keys": json.dumps(json_keys),
           "topic_prefix": prefix, "decimals": json.dumps(COMPACT_DECIMALS, sort_keys=True)}
    if warnings is not None:
        fmt["warnings"] = json.dumps(list(warnings), ensure_ascii=False)
    if completeness is not None:
        fmt["completeness"] = completeness

    schemas: dict[str, Schema] = {}
    channels: list[Channel] = []
    for j, name in enumerate(names, start=1):
        unit = CHANNELS[name].unit
        if unit not in schemas:
            schemas[unit] = Schema(id=len(schemas) + 1, name=schema_name(unit), encoding="jsonschema",
                                   data=schema_text(unit))
        channels.append(Channel(id=j, topic=f"{prefix}/{name}", message_encoding="json",
                                schema_id=schemas[unit].id, metadata=channel_metadata(CHANNELS[name])))

    magic = b"\x89MCAP0\r\n"
    with atomic_output(path) as stream:
        crc = 0
        offset = 0

        def emit(data: bytes) -> None:
            nonlocal crc, offset
            stream.write(data)
            crc = zlib.crc32(data, crc)
            offset += len(data)

        rb = RecordBuilder()
        Header(profile="", library=MCAP_LIBRARY).write(rb)
        emit(magic + rb.end())
        metadata_indexes = []
        for name, data in (("rig", record), ("pipeline.logformat", fmt)):
            Metadata(name=name, metadata=data).write(rb)
            blob = rb.end()
            metadata_indexes.append(MetadataIndex(offset=offset, length=len(blob), name=name))
            emit(blob)
        head = RecordBuilder()
        for s in schemas.values():
            s.write(head)
        for c in channels:
            c.write(head)
        head_bytes = head.end()
        buf = np.empty(chunk_size + 256, dtype=np.uint8)
        seq = np.zeros(m, dtype=np.int64)
        counts = np.zeros(m, dtype=np.int64)
        row = col = 0
        chunk_indexes = []
        total = 0
        t_first, t_last = None, None
        # level 1: twice as fast as the mcap default (3) and no larger on these payloads (measured)
        compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        first_chunk = True  # schemas and channels go at the start of the first chunk (as the mcap writer does)
        while row < n and m > 0:
            limit = max(chunk_size - (len(head_bytes) if first_chunk else 0), 1)
            row, col, pos, first, last, count = _fill_records(q, present, decimals, stamps, seq, counts, row, col,
                                                              buf, limit)
            if count == 0:
                break  # only absent samples left
            chunk_data = (head_bytes if first_chunk else b"") + buf[:pos].tobytes()
            first_chunk = False
            total += count
            t_first = first if t_first is None else t_first
            t_last = last
            compressed = compressor.compress(chunk_data)
            Chunk(compression="zstd", data=compressed, message_start_time=int(first), message_end_time=int(last),
                  uncompressed_crc=zlib.crc32(chunk_data), uncompressed_size=len(chunk_data)).write(rb)
            blob = rb.end()
            chunk_indexes.append(ChunkIndex(message_start_time=int(first), message_end_time=int(last),
                                            chunk_start_offset=offset, chunk_length=len(blob),
                                            message_index_offsets={}, message_index_length=0, compression="zstd",
                                            compressed_size=len(compressed), uncompressed_size=len(chunk_data)))
            emit(blob)
        DataEnd(data_section_crc=crc).write(rb)
        emit(rb.end())
        summary_start = offset
        sb = RecordBuilder()
        offsets = []

        def group(opcode, records):
            start = sb.count
            for r in records:
                r.write(sb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=sb.count - start))

        group(Opcode.SCHEMA, schemas.values())
        group(Opcode.CHANNEL, channels)
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=m,
            channel_message_counts={j + 1: int(counts[j]) for j in range(m)},
            chunk_count=len(chunk_indexes), message_count=int(total),
            message_end_time=int(t_last or 0), message_start_time=int(t_first or 0),
            metadata_count=len(metadata_indexes), schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, chunk_indexes)
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for o in offsets:
            o.write(sb)
        summary = sb.end()
        summary_crc = zlib.crc32(summary)
        summary_crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start),
                                 summary_crc)
        stream.write(summary)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=summary_crc).write(rb)
        stream.write(rb.end() + magic)
    return Path(path)


# ------------------------------------------------------------------------------------------- parquet

def write_derived_parquet(frame: pd.DataFrame, path: str | os.PathLike, metadata: dict[str, str]) -> Path:
    """``frame`` (index = time [s]) as Parquet with a ``time`` column; units and ``metadata`` in the schema metadata."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.logformat import atomic_output

    table = pa.Table.from_pandas(frame.reset_index(names="time"), preserve_index=False)
    units = {"time": "s", **{c: CHANNELS[c].unit for c in frame.columns if c in CHANNELS}}
    meta = dict(table.schema.metadata or {})
    meta.update({b"pipeline.units": json.dumps(units, sort_keys=True).encode(),
                 **{f"pipeline.{k}".encode(): str(v).encode() for k, v in metadata.items()}})
    table = table.replace_schema_metadata(meta)
    with atomic_output(path) as stream:
        pq.write_table(table, stream, compression="zstd")
    return Path(path)


# ------------------------------------------------------------------------------------------- outputs

def _write_data_files(analysis: Analysis, tmp: Path, tag: dict[str, str], timings: dict[str, float]) -> None:
    """derived.parquet and derived.mcap into ``tmp``, at the same time (pyarrow, zstd and the record kernel
    release the GIL)."""
    from concurrent.futures import ThreadPoolExecutor

    frame = analysis.frame()

    def parquet_job() -> float:
        start = _time.perf_counter()
        write_derived_parquet(frame, tmp / PARQUET_NAME, tag)
        return _time.perf_counter() - start

    with ThreadPoolExecutor(max_workers=1) as pool:
        job = pool.submit(parquet_job)
        if analysis.options.write_mcap:
            start = _time.perf_counter()
            mcap_cols = {c: frame[c].to_numpy(dtype=float) for c in frame.columns
                         if c.split("/", 1)[0] in DERIVED_GROUPS}
            write_derived_mcap(mcap_cols, analysis.log.time, tmp / MCAP_NAME,
                               {**tag, "rig": analysis.rig.name, "source_file": analysis.source.name})
            timings["write_mcap"] = _time.perf_counter() - start
        timings["write_parquet"] = job.result()


def write_outputs(analysis: Analysis, outdir: str | os.PathLike,
                  timings: dict[str, float] | None = None) -> RunResult:
    """Write ``analysis`` into ``outdir`` (module docstring): temporary folder, then file by file, summary last."""
    opts = analysis.options
    timings = dict(analysis.timings if timings is None else timings)
    out = Path(outdir)
    md = analysis.log.metadata
    tag = {"schema_version": SCHEMA_VERSION, "software_version": __version__,
           "source_sha256": str(md.get("sha256")), "experiment": str(md.get("experiment"))}
    outputs = {"summary": SUMMARY_NAME, "derived_parquet": PARQUET_NAME,
               "derived_mcap": MCAP_NAME if opts.write_mcap else None, "report": REPORT_NAME if opts.report else None}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.run-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    paths: dict[str, Path] = {}
    try:
        start = _time.perf_counter()
        _write_data_files(analysis, tmp, tag, timings)
        timings["write_outputs"] = _time.perf_counter() - start
        from pipeline.logformat import write_json_atomic

        summary = _clean(analysis.summary(outputs, dict(timings)))
        validate_summary(summary)
        write_json_atomic(summary, tmp / SUMMARY_NAME)
        report_seconds = None
        if opts.report:
            from pipeline.report import render_report

            start = _time.perf_counter()
            render_report(tmp, tmp / REPORT_NAME)
            report_seconds = _time.perf_counter() - start
        names = ([PARQUET_NAME] + ([MCAP_NAME] if opts.write_mcap else []) + ([REPORT_NAME] if opts.report else [])
                 + [SUMMARY_NAME])
        paths.update(install_outputs(tmp, out, names, RUN_OUTPUTS, SUMMARY_NAME))  # stale outputs removed
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return RunResult(analysis.status, summary, paths, report_seconds)


# ------------------------------------------------------------------------------------------- run_log

@guarded_output("outdir")  # OUT checked and locked before any work (pipeline/outputs.py)
def run_log(path: str | os.PathLike, outdir: str | os.PathLike, options: RunOptions | None = None,
            **overrides: Any) -> RunResult:
    """Audit one log end to end and write ``outdir/summary.json``, ``derived.parquet``, ``derived.mcap``, ``report.html``.

    Args:
        path: the log (any format the ingest stage reads).
        outdir: output folder (created; files in it are replaced, nothing else is touched).
        options: :class:`~pipeline.options.RunOptions` (its docstring lists every option).
        **overrides: options by name (``params=...``, ``report=False``, ...), replacing those of ``options``.

    Returns:
        :class:`RunResult`.

    Raises:
        PipelineError subclasses on bad input (missing file, unreadable log, bad parameter or
        criteria file, bad option).
    """
    opts = RunOptions.from_kwargs(options, **overrides)
    opts.check()
    from pipeline.criteria import load_criteria

    load_criteria(opts.criteria)  # a bad criteria file fails before the log is read
    timings: dict[str, float] = {}
    start = _time.perf_counter()
    src = Path(path)
    if opts.chunk_seconds is not None:
        from pipeline.chunked import analyse_chunked

        analysis = analyse_chunked(src, opts, timings)
    else:
        raw = read_input(src, opts.config)
        timings["ingest"] = _time.perf_counter() - start
        rig, rig_info = load_rig_for(raw, opts.params)
        analysis = analyse(raw, rig, opts, rig_info=rig_info, source=src, timings=timings)
        del raw
    return write_outputs(analysis, outdir)


__all__ = ["RunResult", "RunOptions", "Analysis", "SCHEMA_VERSION", "SUMMARY_KEYS", "run_log", "analyse",
           "write_outputs", "read_input", "condition_log", "load_rig_for", "validate_summary",
           "write_derived_mcap", "write_derived_parquet"]
