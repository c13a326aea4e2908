"""Per-topic value ranges stored in a native v2 MCAP by its writer, so that ``inspect`` decodes no values.

``inspect`` reports the min and max of every channel; in a native v2 log
those are the only figures that need every value parsed (12.6 M numbers in a
10-minute log: seconds of CPU), while sample counts, times, rates and gaps
come from the ``t`` arrays, which all channels of a block share (parsed once
per block).  The writer (:func:`pipeline.logformat.mcap_v2.write_batched_mcap`)
therefore stores, for every topic, the sample count and the min / max of
the values **as a reader parses them back from the written texts** (not of
the float64 it was given: fixed decimals round them), in one Attachment
record after the chunks (``STATS_NAME``, JSON, indexed in the summary;
viewers and the ingest reader skip attachments).

What a reader may trust, and why (:mod:`pipeline.ingest.inspect_native`
checks all of it and otherwise decodes the values as before):

- the attachment's own CRC and the data-section CRC hold (no damage);
- ``chunk_crcs`` (CRC-32 of the chunks' uncompressed CRCs in file order) and
  ``chunks`` equal those of the chunks actually in the file, each chunk
  decompressed and checked against its CRC: stats copied into a file whose
  messages were changed, filtered, re-chunked or appended to by another tool
  no longer match, so they are ignored;
- ``samples`` of every topic equals the count of its ``t`` values decoded
  from the file.

Not protected: a deliberate forgery that recomputes all of these (CRC-32 is
no signature).  ``version`` changes whenever what is stored or how it is
computed changes; other versions are ignored.
"""

from __future__ import annotations

import json
import struct
import zlib
from typing import Any

import numpy as np

__all__ = ["STATS_MEDIA_TYPE", "STATS_NAME", "STATS_VERSION", "chunk_digest", "merge_stats", "number_stats",
           "stats_attachment", "value_range", "value_stats"]

#: Attachment name and media type of the stored statistics.
STATS_NAME = "pipeline.inspect_stats.json"
STATS_MEDIA_TYPE = "application/json"
#: Version of the stored statistics (see the module docstring).
STATS_VERSION = 1


def chunk_digest(crcs: list[int]) -> int:
    """CRC-32 of the chunks' uncompressed CRCs (little-endian uint32, file order): binds the stats to them."""
    return zlib.crc32(struct.pack(f"<{len(crcs)}I", *crcs))


def value_range(values: np.ndarray) -> tuple[float, float]:
    """``(min, max)`` of non-empty finite ``values``, a signed-zero tie resolved as ``min(-0.0, 0.0) = -0.0`` and
    ``max(-0.0, 0.0) = 0.0`` (numpy's reductions leave it to the order and the vector path), so that the whole
    array, any split of it (:func:`merge_stats`) and ``inspect``'s reader path all give the same bits."""
    low, high = float(values.min()), float(values.max())
    if low == 0.0 or high == 0.0:
        signs = np.signbit(values[values == 0.0])
        if low == 0.0:
            low = -0.0 if signs.any() else 0.0
        if high == 0.0:
            high = 0.0 if not signs.all() else -0.0
    return low, high


def _lower(a: float, b: float) -> float:
    return -0.0 if a == b == 0.0 and (np.signbit(a) or np.signbit(b)) else min(a, b)


def _upper(a: float, b: float) -> float:
    return 0.0 if a == b == 0.0 and not (np.signbit(a) and np.signbit(b)) else max(a, b)


def merge_stats(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The :func:`value_stats` of two runs of values joined (as of their concatenation)."""
    if not a["samples"]:
        return dict(b)
    if not b["samples"]:
        return dict(a)
    return {"samples": a["samples"] + b["samples"], "min": _lower(a["min"], b["min"]),
            "max": _upper(a["max"], b["max"])}


def value_stats(texts: np.ndarray) -> dict[str, Any]:
    """``{"samples", "min", "max"}`` of a comma-terminated number list ``"v0,v1,...,"`` (uint8 buffer),
    the values parsed as a reader does (correctly rounded, as ``float()``); min/max None when empty."""
    if texts.size == 0:
        return {"samples": 0, "min": None, "max": None}
    values = np.fromstring(texts[:-1].tobytes(), dtype=np.float64, sep=",")  # text mode: not deprecated
    if values.size != int(np.count_nonzero(texts == ord(","))):
        raise ValueError("number list did not parse back completely")
    low, high = value_range(values)
    return {"samples": int(values.size), "min": low, "max": high}


def number_stats(values: np.ndarray, decimals: int | None, texts: np.ndarray) -> dict[str, Any]:
    """:func:`value_stats` of ``texts`` = :func:`pipeline.logformat.texts.number_list` ``(values, decimals)``,
    the same bits, from the values instead of parsing the texts back (parsing cost ~0.7 us per value).

    Exact because of how the texts are made: shortest round-trip texts (``decimals`` None) parse back to
    the values themselves; a fixed-decimal text is the integer ``k = rint(v * 10**d)`` with the point put
    back, which a reader parses to the correctly rounded ``k / 10**d``, and that is what the IEEE division
    of the exact integer ``k`` by the exact ``10**d`` (d <= 22) gives; division by a positive number keeps
    the order, so min and max are those of ``k``.  ``"0.000"`` (k = 0, also for -0.0) parses to +0.0.
    Values whose scaled integers are not exact in float64 (the ``"%.nf"`` fallback of ``number_list``)
    are parsed back as before.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return {"samples": 0, "min": None, "max": None}
    if decimals is None:
        low, high = value_range(values)
        return {"samples": int(values.size), "min": low, "max": high}
    scale = 10.0 ** int(decimals)
    with np.errstate(over="ignore"):  # |v| * 10**d overflowing: the parsing path below
        scaled = values * scale
    if int(decimals) > 22 or not np.all(np.abs(scaled) < 2.0**53):
        return value_stats(texts)
    q = np.rint(scaled)
    return {"samples": int(values.size), "min": float(q.min()) / scale + 0.0, "max": float(q.max()) / scale + 0.0}


def stats_attachment(topics: dict[str, dict[str, Any]]):
    """The ``attachment`` callback of :func:`~pipeline.logformat.mcap_records.write_chunked_mcap`."""

    def make(crcs: list[int]) -> tuple[str, str, bytes]:
        doc = {"version": STATS_VERSION, "chunks": len(crcs), "chunk_crcs": chunk_digest(crcs), "topics": topics}
        return STATS_NAME, STATS_MEDIA_TYPE, json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()

    return make
