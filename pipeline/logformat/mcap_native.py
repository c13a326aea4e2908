"""The emulator's native MCAP layout: writer and a round-trip reader.

One topic per channel (``"/" + name``), one JSON message ``{"value": x}`` per
sample, a JSON Schema per SI unit, ``Log.metadata`` in the metadata record
``rig``.  See ``datasets/README.md`` for the full description.

The reader here understands exactly this layout (for round-trip tests and
tools); other MCAP layouts are the ingest stage's business.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.logformat.atomic import atomic_output
from pipeline.logformat.layout import (
    FORMAT_RECORD,
    FORMAT_VERSION,
    MCAP_FORMAT_NAME,
    MCAP_LIBRARY,
    MCAP_PROFILE,
    RIG_RECORD,
    channel_metadata,
    channel_of_topic,
    checked_columns,
    checked_log_fields,
    checked_metadata,
    checked_time,
    checked_values,
    empty_frame,
    json_text,
    number_texts,
    schema_name,
    schema_text,
    start_time_ns,
    topic_of,
)

__all__ = ["DEFAULT_CHUNK_SIZE", "read_mcap_native", "write_mcap"]

#: Uncompressed bytes per MCAP chunk (the mcap default).  4 and 16 MiB chunks
#: were measured to give no smaller files for a 20 s, 1 kHz, 20-channel log.
DEFAULT_CHUNK_SIZE = 1024 * 1024


def _compression(name: str):
    from mcap.writer import CompressionType

    table = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    key = (name or "none").lower()
    if key not in table:
        raise BadInputError(f"MCAP compression {name!r}: choose zstd, lz4 or none")
    return table[key]


def _message_times_ns(time: np.ndarray, start_ns: int) -> np.ndarray:
    """log_time per row: start epoch + t rounded to the nearest ns (int64)."""
    offsets = np.rint(time * 1e9)
    if offsets.size and (offsets.min() + start_ns < 0 or offsets.max() + start_ns >= 2**63):
        raise BadInputError("times (with start_time_ns) fall outside 0 .. 2**63 ns")
    stamps = offsets.astype(np.int64) + np.int64(start_ns)
    if stamps.size > 1 and not np.all(np.diff(stamps) > 0):
        raise BadInputError("two samples fall on the same nanosecond; the MCAP time base is 1 ns")
    return stamps


def _metadata_record(metadata: dict[str, Any]) -> tuple[dict[str, str], list[str]]:
    """Flat str->str map (strings as is, everything else JSON) and the JSON keys."""
    record: dict[str, str] = {}
    json_keys: list[str] = []
    for key, value in metadata.items():
        if isinstance(value, str):
            record[key] = value
        else:
            record[key] = json_text(value, key)
            json_keys.append(key)
    return record, json_keys


def write_mcap(
    log: Log,
    path: str | os.PathLike[str],
    *,
    compression: str = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    decimals: Mapping[str, int] | None = None,
) -> Path:
    """Write ``log`` as a native MCAP file, atomically and deterministically.

    Args:
        log: canonical log; columns must be names from ``CHANNELS``; NaN
            samples are not written; ``metadata["start_time_ns"]`` (optional
            int) is the Unix time of t = 0.
        path: target file (replaced atomically; the folder is created).
        compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        chunk_size: uncompressed bytes per chunk.
        decimals: None (default) writes each value as the shortest decimal
            that parses back to the same float64; a map SI unit -> n writes
            ``%.nf`` instead (e.g. ``COMPACT_DECIMALS``: 1 nm, 1 mPa, ...).

    Returns:
        The path written.  The same Log (and the same mcap/zstandard versions)
        gives byte-identical files.

    Raises:
        BadInputError: unknown channel, bad time axis, infinite sample,
            metadata that is not JSON.
    """
    from mcap.writer import IndexType, Writer

    columns = checked_columns(log)
    time = checked_time(log)
    values = checked_values(log, columns)
    metadata = checked_metadata(log.metadata)
    warnings, completeness = checked_log_fields(log)
    stamps = _message_times_ns(time, start_time_ns(metadata))
    rig_record, json_keys = _metadata_record(metadata)
    format_record = {
        "completeness": completeness,
        "format": MCAP_FORMAT_NAME,
        "format_version": str(FORMAT_VERSION),
        "json_keys": json.dumps(json_keys),
        "warnings": json.dumps(warnings, ensure_ascii=False),
    }

    # Messages in time order, channels in canonical order within one instant.
    present = ~np.isnan(values)
    rows, cols = np.nonzero(present)  # row-major: sorted by time, then channel
    sequence = (np.cumsum(present, axis=0) - 1)[rows, cols] % 2**32  # per-channel counter
    texts = np.empty(values.shape, dtype=object)
    for j, name in enumerate(columns):
        texts[:, j] = number_texts(values[:, j], CHANNELS[name].unit, decimals)
    payloads = [b'{"value":%s}' % text.encode() for text in texts[rows, cols].tolist()]
    message_times = stamps[rows].tolist()
    channel_ids_by_col = np.arange(1, len(columns) + 1)  # registered in this order below

    with atomic_output(path) as stream:
        writer = Writer(
            stream,
            chunk_size=chunk_size,
            compression=_compression(compression),
            # No message indexes: every chunk holds every channel, so they would
            # not let a reader skip chunks, and they are stored uncompressed
            # (16 B per message, half of a zstd file).  Chunk indexes remain.
            index_types=IndexType.CHUNK | IndexType.METADATA | IndexType.ATTACHMENT,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        writer.start(profile=MCAP_PROFILE, library=MCAP_LIBRARY)
        writer.add_metadata(RIG_RECORD, rig_record)
        writer.add_metadata(FORMAT_RECORD, format_record)
        schema_ids: dict[str, int] = {}
        for expected_id, name in enumerate(columns, start=1):
            unit = CHANNELS[name].unit
            if unit not in schema_ids:
                schema_ids[unit] = writer.register_schema(schema_name(unit), "jsonschema", schema_text(unit))
            channel_id = writer.register_channel(
                topic_of(name), "json", schema_ids[unit], channel_metadata(CHANNELS[name])
            )
            assert channel_id == expected_id  # mcap numbers channels 1, 2, ...
        add = writer.add_message
        for channel_id, stamp, seq, payload in zip(
            channel_ids_by_col[cols].tolist(), message_times, sequence.tolist(), payloads
        ):
            add(channel_id, stamp, payload, stamp, seq)
        writer.finish()
    return Path(path)


def read_mcap_native(path: str | os.PathLike[str]) -> Log:
    """Read a file written by :func:`write_mcap` back into a :class:`Log`.

    Validates the chunk and data-section CRCs.  Columns come back in
    ``CHANNELS`` order, times as ``(log_time - start_time_ns) / 1e9``, so they
    match the written times to 1 ns.

    Raises:
        BadInputError: not this layout, a CRC mismatch, or a malformed record.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Schema] = {}
    channels: dict[int, str] = {}
    records: dict[str, dict[str, str]] = {}
    samples: dict[int, tuple[list[int], list[float]]] = {}
    try:
        with open(path, "rb") as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    stamps, values = samples[record.channel_id]
                    stamps.append(record.log_time)
                    values.append(json.loads(record.data)["value"])
                elif isinstance(record, Channel):
                    # The summary section repeats the channel records.
                    channels[record.id] = _channel_name(record, schemas)
                    samples.setdefault(record.id, ([], []))
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Metadata):
                    records[record.name] = dict(record.metadata)
    except (McapError, KeyError, ValueError, TypeError) as exc:
        raise BadInputError(f"{path}: not a readable native MCAP ({type(exc).__name__}: {exc})") from exc

    metadata, warnings, completeness = _decode_metadata(records, path)
    start_ns = start_time_ns(metadata)
    columns = [name for name in CHANNELS if name in channels.values()]
    all_stamps = [np.asarray(s, dtype=np.int64) for s, _ in samples.values()]
    stamps = np.unique(np.concatenate(all_stamps)) if all_stamps else np.empty(0, np.int64)
    frame = empty_frame((stamps - start_ns) / 1e9, columns)
    for channel_id, (chan_stamps, chan_values) in samples.items():
        rows = np.searchsorted(stamps, np.asarray(chan_stamps, dtype=np.int64))
        frame.iloc[rows, columns.index(channels[channel_id])] = np.asarray(chan_values, dtype=float)
    return Log(frame, metadata, warnings, completeness)


def _channel_name(record: Any, schemas: dict[int, Any]) -> str:
    name = channel_of_topic(record.topic)
    if name not in CHANNELS:
        raise ValueError(f"topic {record.topic!r} is not a canonical channel")
    unit = CHANNELS[name].unit
    schema = schemas.get(record.schema_id)
    if (
        record.message_encoding != "json"
        or schema is None
        or schema.encoding != "jsonschema"
        or schema.name != schema_name(unit)
        or record.metadata.get("unit") != unit
    ):
        raise ValueError(f"channel {record.topic!r} is not in the native layout (unit {unit})")
    return name


def _decode_metadata(records: dict[str, dict[str, str]], path: Any) -> tuple[dict[str, Any], list[str], str]:
    fmt = records.get(FORMAT_RECORD, {})
    if fmt.get("format") != MCAP_FORMAT_NAME or fmt.get("format_version") != str(FORMAT_VERSION):
        raise BadInputError(
            f"{path}: no {FORMAT_RECORD!r} record with format {MCAP_FORMAT_NAME} v{FORMAT_VERSION}; "
            "not a native file (use the ingest stage)"
        )
    try:
        json_keys = set(json.loads(fmt["json_keys"]))
        warnings = list(json.loads(fmt["warnings"]))
        metadata = {
            key: json.loads(value) if key in json_keys else value
            for key, value in records.get(RIG_RECORD, {}).items()
        }
    except (KeyError, ValueError) as exc:
        raise BadInputError(f"{path}: malformed metadata record ({exc})") from exc
    return metadata, warnings, fmt.get("completeness", "complete")
