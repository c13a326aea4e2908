"""Native MCAP layout version 2: batched per-channel arrays (writer and round-trip reader).

One topic per channel (``prefix + "/" + name``) as in version 1, but one
message carries a run of up to ``samples_per_message`` samples of its
channel: ``{"t":[t0,t1,...],"value":[v0,v1,...]}`` (JSON; ``t`` in seconds on
the log's time axis, ``value`` in the channel's SI unit), ``log_time`` =
``start_time_ns + round(t0 * 1e9)`` of its first sample.  Compared with
version 1 (one ``{"value":x}`` message per sample, 31 bytes of record header
each) the same log is about 4x smaller and reads about 10x faster, and the
message indexes (16 bytes per message, uncompressed) that the indexed
readers (@mcap/core's ``McapIndexedReader``, Foxglove) need cost ~0.1 %.
See ``datasets/README.md``.

Written with the official ``mcap`` writer (all indexes, CRCs, summary);
payload texts come from :mod:`pipeline.logformat.texts` in bulk.  Every
file also carries each topic's sample count and value range in an
attachment (:mod:`pipeline.logformat.inspect_stats`), read by ``inspect``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS
from pipeline.logformat.atomic import atomic_output
from pipeline.logformat.inspect_stats import merge_stats, number_stats, stats_attachment
from pipeline.logformat.layout import MCAP_PROFILE, channel_metadata, mcap_library
from pipeline.logformat.texts import number_list

__all__ = ["DEFAULT_SAMPLES_PER_MESSAGE", "NATIVE_ZSTD_LEVEL", "batch_schema_name", "batch_schema_text", "decode_batches",
           "write_batched_mcap", "write_batched_mcap_blocks"]

#: Samples per message: 1 s at the rigs' 1 kHz; messages of ~10-20 kB.
DEFAULT_SAMPLES_PER_MESSAGE = 1000
#: zstd level of native v2 logs (written once, read often): 19 gives chunks
#: ~30 % smaller than the default 3 at ~1.3 MB/s of payload (measured, see
#: docs/LOGFORMAT.md); ``write_mcap(..., compression_level=3)`` for speed.
NATIVE_ZSTD_LEVEL = 19


def batch_schema_name(si_unit: str) -> str:
    """Schema name of a batch in ``si_unit``: ``"pipeline.Samples[Pa]"``."""
    return f"pipeline.Samples[{si_unit}]"


def batch_schema_text(si_unit: str) -> bytes:
    """JSON Schema (draft 2020-12) of one v2 message; compact, sorted keys (``unit`` is an annotation)."""
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": batch_schema_name(si_unit),
        "description": f"Consecutive samples of one canonical channel, SI unit {si_unit} (pressures absolute). "
        "The channel is the topic; t[i] is the time of value[i].",
        "type": "object",
        "properties": {
            "t": {"type": "array", "items": {"type": "number"}, "unit": "s",
                  "description": "sample times [s] on the log's time axis (t = 0 at start_time_ns)"},
            "value": {"type": "array", "items": {"type": "number"}, "unit": si_unit,
                      "description": f"sample values [{si_unit}]"},
        },
        "required": ["t", "value"],
        "additionalProperties": False,
    }
    return json.dumps(schema, sort_keys=True, separators=(",", ":")).encode()


def _plan_messages(present: np.ndarray, stamps: np.ndarray, per_message: int) -> list[tuple[int, int, int, int]]:
    """(log_time, channel index, first row, end row) of every message, in (time, channel) order.

    Rows are cut into blocks of ``per_message`` rows; a channel with no sample
    in a block has no message there.  Messages of later blocks start after
    every sample of earlier ones, so the order is log_time order.
    """
    n, m = present.shape
    plan: list[tuple[int, int, int, int]] = []
    for a in range(0, n, per_message):
        b = min(a + per_message, n)
        block = present[a:b]
        has = block.any(axis=0)
        first = np.argmax(block, axis=0)
        entries = [(int(stamps[a + first[j]]), j, a, b) for j in range(m) if has[j]]
        plan.extend(sorted(entries))
    return plan


def write_batched_mcap(path: str | os.PathLike[str], time: np.ndarray, values: np.ndarray, names: list[str],
                       stamps: np.ndarray, records: list[tuple[str, dict[str, str]]], *, prefix: str = "",
                       decimals: Mapping[str, int] | None = None, compression: str = "zstd",
                       level: int = NATIVE_ZSTD_LEVEL, chunk_size: int = 1 << 20,
                       samples_per_message: int = DEFAULT_SAMPLES_PER_MESSAGE) -> Path:
    """Write checked columns in the v2 layout, atomically and deterministically.

    Args:
        time: float64 times [s], strictly increasing; ``stamps`` their log_time [ns].
        values: (n, m) float64, NaN = absent (not written); columns ``names`` (canonical, table order).
        records: metadata records (name, flat string map) written first, in order.
        prefix: topic prefix (``""``: ``/position``; ``"/derived"``: ``/derived/position``).
        decimals: None (exact shortest texts) or SI unit -> fixed decimals (``"s"`` for ``t``).
        level: zstd level of the chunks.
    """
    # one block: the same messages, code and bytes as the block-by-block writer
    return write_batched_mcap_blocks(path, names, [(time, values, stamps)], records, prefix=prefix, decimals=decimals,
                                     compression=compression, level=level, chunk_size=chunk_size,
                                     samples_per_message=samples_per_message)


def _schemas_and_channels(names: list[str], prefix: str) -> tuple[list, list]:
    from pipeline.logformat.mcap_records import McapChannel, McapSchema

    schemas: dict[str, McapSchema] = {}
    channels: list[McapChannel] = []
    for j, name in enumerate(names):
        unit = CHANNELS[name].unit
        if unit not in schemas:
            schemas[unit] = McapSchema(len(schemas) + 1, batch_schema_name(unit), "jsonschema",
                                       batch_schema_text(unit))
        channels.append(McapChannel(j + 1, f"{prefix}/{name}", "json", schemas[unit].id,
                                    channel_metadata(CHANNELS[name])))
    return list(schemas.values()), channels


def write_batched_mcap_blocks(path: str | os.PathLike[str], names: list[str],
                              blocks: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
                              records: list[tuple[str, dict[str, str]]], *, prefix: str = "",
                              decimals: Mapping[str, int] | None = None, compression: str = "zstd",
                              level: int = NATIVE_ZSTD_LEVEL, chunk_size: int = 1 << 20,
                              samples_per_message: int = DEFAULT_SAMPLES_PER_MESSAGE) -> Path:
    """:func:`write_batched_mcap` fed block by block, never holding the whole log; the same bytes.

    ``blocks`` yields ``(time, values, stamps)`` of consecutive rows (as
    :func:`write_batched_mcap`'s arguments); every block but the last holds a
    multiple of ``samples_per_message`` rows, so the messages, and the file,
    are those of one call on the concatenated rows (tested).  Only one block's
    texts and the current chunk are in memory.
    """
    from pipeline.logformat.mcap_records import write_chunked_mcap

    if not isinstance(samples_per_message, int) or samples_per_message < 1:
        raise BadInputError(f"samples_per_message must be an int >= 1, got {samples_per_message!r}")
    if not isinstance(level, int) or not 1 <= level <= 22:
        raise BadInputError(f"zstd level must be an int 1..22, got {level!r}")
    digits = (lambda unit: None) if decimals is None else decimals.get
    units = [CHANNELS[name].unit for name in names]
    schemas, channels = _schemas_and_channels(names, prefix)
    sequence = [0] * len(names)
    stats: list[dict[str, Any]] = [{"samples": 0, "min": None, "max": None} for _ in names]

    def messages():
        last = None
        for time, values, stamps in blocks:
            if last is not None and last % samples_per_message:
                raise BadInputError(f"write_batched_mcap_blocks: a block of {last} rows before the last is not a "
                                    f"multiple of {samples_per_message}")
            last = len(time)
            yield from _block_messages(time, values, stamps, units, digits, sequence, samples_per_message, stats)

    def attachment(crcs: list[int]) -> tuple[str, str, bytes]:  # after the last block: the ranges are complete
        # the values' ranges as a reader parses them back, for `inspect` (pipeline.logformat.inspect_stats)
        return stats_attachment({c.topic: stats[j] for j, c in enumerate(channels)})(crcs)

    with atomic_output(path) as stream:
        write_chunked_mcap(stream, library=mcap_library(2), profile=MCAP_PROFILE, metadata=records,
                           schemas=schemas, channels=channels, messages=messages(),
                           compression=compression, level=level, chunk_size=chunk_size, attachment=attachment)
    return Path(path)


def _block_messages(time: np.ndarray, values: np.ndarray, stamps: np.ndarray, units: list[str], digits: Any,
                    sequence: list[int], per_message: int, stats: list[dict[str, Any]]):
    """The v2 messages of consecutive rows starting on a message boundary (sequences carried in ``sequence``,
    each channel's value range as parsed back merged into ``stats``, :mod:`pipeline.logformat.inspect_stats`)."""
    present = ~np.isnan(values)
    all_rows = present.all(axis=0)
    shared_t = number_list(time, digits("s"))
    texts = []
    for j, unit in enumerate(units):
        rows = np.flatnonzero(present[:, j])
        t_texts = shared_t if all_rows[j] else number_list(time[rows], digits("s"))
        column = values[rows, j]
        texts.append((t_texts, number_list(column, digits(unit)), rows))
        stats[j] = merge_stats(stats[j], number_stats(column, digits(unit), texts[-1][1][0]))
    for stamp, j, a, b in _plan_messages(present, stamps, per_message):
        (tbuf, tstart), (vbuf, vstart), rows = texts[j]
        lo, hi = np.searchsorted(rows, [a, b])  # this block's samples of channel j
        payload = b"".join((b'{"t":[', tbuf[tstart[lo]:tstart[hi] - 1].tobytes(), b'],"value":[',
                            vbuf[vstart[lo]:vstart[hi] - 1].tobytes(), b"]}"))
        yield j + 1, stamp, sequence[j], payload
        sequence[j] = (sequence[j] + 1) % 2**32


def decode_batches(payloads: list[bytes], where: Any) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and values of one channel's v2 messages (in file order), exact (``float()`` parsing)."""
    times: list[float] = []
    values: list[float] = []
    for payload in payloads:
        obj = json.loads(payload, parse_int=float)  # "-0" (shortest text of -0.0) keeps its sign
        t, v = obj["t"], obj["value"]
        if not (isinstance(t, list) and isinstance(v, list) and len(t) == len(v)):
            raise ValueError(f"{where}: a message's t and value arrays differ in length or are not arrays")
        times.extend(t)
        values.extend(v)
    return np.asarray(times, dtype=float), np.asarray(values, dtype=float)
