"""``derived.mcap``: the channels a run derives (condition/, observer/, replay/) as native v2 MCAP.

Moved here from ``pipeline/run.py``.  The layout is the native v2 layout
(:mod:`pipeline.logformat.mcap_v2`: one ``{"t":[...],"value":[...]}``
message per channel per 1000 samples, message indexes, CRCs) with the topics
under a prefix (``/derived/observer/energy/pressure_a``), so that the file
opens in Foxglove beside the original log (topics ``/<channel>``) and in
@mcap/core's indexed reader.  Values with :data:`DERIVED_DECIMALS`, zstd
level :data:`DERIVED_ZSTD_LEVEL` for a run's file: smaller than the input log
(docs/LOGFORMAT.md, docs/LONG_LOGS.md have the figures).  derived.parquet's
table and options are here too (:func:`derived_parquet_table`), so that the
whole-log and the streaming writers share them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from collections.abc import Iterable
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS
from pipeline.logformat.layout import COMPACT_DECIMALS, FORMAT_RECORD, RIG_RECORD, plain, start_time_ns

__all__ = ["DERIVED_DECIMALS", "DERIVED_PREFIX", "DERIVED_ZSTD_LEVEL", "PARQUET_OPTIONS", "PARQUET_ROW_GROUP_ROWS", "WRITER_ZSTD_LEVEL",
           "derived_parquet_table", "rounded_as_written", "rounded_frame", "write_derived_mcap", "write_derived_mcap_blocks"]

#: Topic prefix of the derived MCAP.
DERIVED_PREFIX = "/derived"
#: Fixed decimals per SI unit: those of the shipped datasets (0.1 Pa, 1 nm,
#: 0.1 um/s, 10 um/s^2, 1 mK, 1e-12 m^2), far below every sensor's ADC step
#: and every error the audit reports; the rest as COMPACT_DECIMALS.
DERIVED_DECIMALS: dict[str, int] = {**COMPACT_DECIMALS, "Pa": 1, "m/s": 7, "m/s**2": 5, "K": 3, "m**2": 12}
#: zstd level of a run's derived.mcap chunks.  Measured on the 10-minute tiled benchmark log's derived
#: channels (docs/LONG_LOGS.md): level 3 27.1 MB in 3.4 CPU-s, 6 25.5 MB / 5.7 s, 9 24.9 MB / 6.2 s,
#: 19 20.2 MB / 66 s (texts and the rest of the writer included); the input log is 43.6 MB, so 3 keeps
#: derived.mcap at 0.62x the input for about half the writer's CPU of 9.
DERIVED_ZSTD_LEVEL = 3
#: Default level of :func:`write_derived_mcap` / :func:`write_derived_mcap_blocks` when the caller gives
#: none: 9, the level the benchmarks' native input logs have always been written with (kept, so that
#: their cached files and sizes stay what docs/LONG_LOGS.md measured).
WRITER_ZSTD_LEVEL = 9


#: derived.parquet's writer options (both writers): every float column BYTE_STREAM_SPLIT (the bytes of
#: each position of the float64s in their own stream, which zstd then finds smooth), no dictionary
#: (all-distinct float columns cost more with one: 9.4 against 6.3 bytes per value measured), zstd 3
#: (levels 1 / 3 / 9: 9.55 / 9.45 / 9.39 MB on 60 000 rows of the 10-minute log).  docs/LONG_LOGS.md.
PARQUET_OPTIONS: dict[str, Any] = {"compression": "zstd", "compression_level": 3, "use_dictionary": False,
                                   "use_byte_stream_split": True}
#: Rows per derived.parquet row group, the same in the whole-log and the streaming writer (same bytes).
PARQUET_ROW_GROUP_ROWS = 65536


def rounded_as_written(values: np.ndarray, unit: str) -> np.ndarray:
    """``values`` at the fixed decimals of ``unit`` in :data:`DERIVED_DECIMALS` (the unit's absent: as they are).

    Exactly the float64 a reader parses back from derived.mcap's texts
    (:mod:`pipeline.logformat.texts`: the integer ``k = rint(v * 10**d)`` with
    the point put back, parsed to the correctly rounded ``k / 10**d``, which
    is the IEEE division of the exact ``k`` by the exact ``10**d``); -0 as
    +0 (``"0.0"``); NaN and values too large for the integer path unchanged.
    """
    d = DERIVED_DECIMALS.get(unit)
    v = np.asarray(values, dtype=np.float64)
    if d is None or d > 22:
        return v
    scale = 10.0**d
    with np.errstate(over="ignore", invalid="ignore"):
        scaled = v * scale
        exact = np.abs(scaled) < 2.0**53
        return np.where(exact, np.rint(scaled) / scale + 0.0, v)


def rounded_frame(frame: Any, groups: Iterable[str]) -> tuple[Any, dict[str, int]]:
    """``frame`` with the columns of the channel ``groups`` :func:`rounded_as_written`, and their decimals.

    What derived.parquet holds (:func:`derived_parquet_table`), so that anything drawn beside it (the
    report's envelopes, :mod:`pipeline.streaming.envelopes`) is of the same values.
    """
    wanted = tuple(groups)
    decimals = {c: DERIVED_DECIMALS[CHANNELS[c].unit] for c in frame.columns
                if c in CHANNELS and c.split("/", 1)[0] in wanted and CHANNELS[c].unit in DERIVED_DECIMALS}
    if decimals:
        frame = frame.assign(**{c: rounded_as_written(frame[c].to_numpy(dtype=float), CHANNELS[c].unit)
                                for c in decimals})
    return frame, decimals


def derived_parquet_table(frame: Any, metadata: dict[str, str], groups: Iterable[str], schema: Any = None,
                          rounded: tuple[Any, dict[str, int]] | None = None) -> Any:
    """The ``pyarrow.Table`` of derived.parquet rows: ``frame`` (index = time [s]) with a ``time`` column.

    The columns of the channel ``groups`` (``condition``, ``observer``, ``replay``: what the run computed)
    are :func:`rounded_as_written` (the values derived.mcap holds; 0.1 Pa, 0.1 um/s, 10 um/s^2: far below
    every estimate's error and the sensors' steps), the conditioned input channels are kept bit for bit.
    Schema metadata: ``pipeline.units`` (channel -> SI unit), ``pipeline.decimals`` (rounded column ->
    decimals) and ``pipeline.<key>`` of ``metadata``; ``schema`` (a previous window's) is reused as is.
    ``rounded``: ``rounded_frame(frame, groups)`` when the caller has it already (the streaming run feeds the
    same rounded rows to the report's envelopes), so the columns are rounded once.
    """
    import pyarrow as pa

    frame, decimals = rounded_frame(frame, groups) if rounded is None else rounded
    flat = frame.reset_index(names="time")
    if schema is not None:
        return pa.Table.from_pandas(flat, schema=schema, preserve_index=False)
    table = pa.Table.from_pandas(flat, preserve_index=False)
    units = {"time": "s", **{c: CHANNELS[c].unit for c in frame.columns if c in CHANNELS}}
    meta = dict(table.schema.metadata or {})
    meta.update({b"pipeline.units": json.dumps(units, sort_keys=True).encode(),
                 b"pipeline.decimals": json.dumps(decimals, sort_keys=True).encode(),
                 **{f"pipeline.{k}".encode(): str(v).encode() for k, v in metadata.items()}})
    return table.replace_schema_metadata(meta)


def _flat_record(metadata: dict[str, Any]) -> tuple[dict[str, str], list[str]]:
    record: dict[str, str] = {}
    json_keys: list[str] = []
    for key in sorted(metadata):
        value = metadata[key]
        if isinstance(value, str):
            record[key] = value
        else:
            try:
                record[key] = json.dumps(plain(value, key), sort_keys=True, ensure_ascii=False, allow_nan=False)
            except BadInputError:  # NaN and other non-JSON values: kept readable, flagged as text
                record[key] = str(value)
                continue
            json_keys.append(key)
    return record, json_keys


def write_derived_mcap(columns: dict[str, np.ndarray], time: np.ndarray, path: str | os.PathLike,
                       metadata: dict[str, Any], *, prefix: str = DERIVED_PREFIX, chunk_size: int = 1 << 20,
                       format_name: str = "pipeline-derived-mcap", warnings: list[str] | None = None,
                       completeness: str | None = None, decimals: dict[str, int] | None = None,
                       level: int = WRITER_ZSTD_LEVEL) -> Path:
    """Write canonical channels as a v2 MCAP with topics ``prefix + "/" + channel``, atomically.

    ``columns`` maps canonical channel names (``CHANNELS``) to arrays on
    ``time`` [s]; NaN samples are not written.  Metadata records: ``rig``
    (the flat string map of ``metadata``, JSON for non-strings) and
    ``pipeline.logformat`` (``format`` = ``format_name``, ``format_version``
    2, ``json_keys``, ``topic_prefix``, ``decimals``, and ``warnings`` /
    ``completeness`` when given).  With ``prefix=""``,
    ``format_name="pipeline-native-mcap"`` and ``warnings`` given the file is
    a native v2 log (what ``read_mcap_native`` and the ingest stage read; the
    run benchmark writes its input log this way).
    """
    from pipeline.logformat.mcap_v2 import write_batched_mcap

    names = [c for c in CHANNELS if c in columns]
    unknown = sorted(set(columns) - set(names))
    if unknown:
        raise BadInputError(f"write_derived_mcap: non-canonical channels {unknown}")
    t = np.asarray(time, dtype=float)
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise BadInputError("write_derived_mcap: time must increase strictly")
    stamps = np.rint(t * 1e9).astype(np.int64) + np.int64(start_time_ns(metadata))
    if t.size > 1 and not np.all(np.diff(stamps) > 0):
        raise BadInputError("write_derived_mcap: time must increase by at least 1 ns per sample")
    values = np.column_stack([np.asarray(columns[c], dtype=float) for c in names]) if names else np.zeros((t.size, 0))
    values = np.where(np.isfinite(values), values, np.nan)  # an infinite estimate is an absent sample
    chosen = DERIVED_DECIMALS if decimals is None else decimals
    records = _records(metadata, prefix, format_name, warnings, completeness, chosen)
    return write_batched_mcap(path, t, values, names, stamps, records,
                              prefix=prefix, decimals=chosen, level=level, chunk_size=chunk_size)


def _records(metadata: dict[str, Any], prefix: str, format_name: str, warnings: list[str] | None,
             completeness: str | None, decimals: dict[str, int]) -> list[tuple[str, dict[str, str]]]:
    """The ``rig`` and ``pipeline.logformat`` metadata records (:func:`write_derived_mcap`'s docstring)."""
    record, json_keys = _flat_record(metadata)
    fmt = {"format": format_name, "format_version": "2", "json_keys": json.dumps(json_keys),
           "topic_prefix": prefix, "decimals": json.dumps(decimals, sort_keys=True)}
    if warnings is not None:
        fmt["warnings"] = json.dumps(list(warnings), ensure_ascii=False)
    if completeness is not None:
        fmt["completeness"] = completeness
    return [(RIG_RECORD, record), (FORMAT_RECORD, fmt)]


def write_derived_mcap_blocks(names: list[str], blocks: Iterable[tuple[np.ndarray, np.ndarray]],
                              path: str | os.PathLike, metadata: dict[str, Any], *, prefix: str = DERIVED_PREFIX,
                              format_name: str = "pipeline-derived-mcap", warnings: list[str] | None = None,
                              completeness: str | None = None, level: int = WRITER_ZSTD_LEVEL) -> Path:
    """:func:`write_derived_mcap` of consecutive row blocks ``(time [s], values (rows, len(names)))``.

    The same file as one call on the concatenated rows when every block but the
    last is a whole number of 1000-sample messages (``mcap_v2.write_batched_mcap_blocks``);
    for logs too long to hold (the 8-hour benchmark log).  ``names`` canonical, in ``CHANNELS`` order.
    """
    from pipeline.logformat.mcap_v2 import write_batched_mcap_blocks

    if names != [c for c in CHANNELS if c in names]:
        raise BadInputError(f"write_derived_mcap_blocks: channels {names} not canonical or not in table order")
    start = np.int64(start_time_ns(metadata))

    def checked():
        last = -np.inf
        for time, values in blocks:
            t = np.asarray(time, dtype=float)
            if t.size and not (t[0] > last and np.all(np.diff(t) > 0)):
                raise BadInputError("write_derived_mcap_blocks: time must increase strictly")
            last = t[-1] if t.size else last
            v = np.asarray(values, dtype=float)
            yield t, np.where(np.isfinite(v), v, np.nan), np.rint(t * 1e9).astype(np.int64) + start

    return write_batched_mcap_blocks(path, names, checked(),
                                     _records(metadata, prefix, format_name, warnings, completeness, DERIVED_DECIMALS),
                                     prefix=prefix, decimals=DERIVED_DECIMALS, level=level)
