"""What the native layout is made of: names, schema text, metadata encoding.

Shared by the MCAP and CSV writers and their round-trip readers; the layout
itself is documented in ``datasets/README.md`` (keep the two in step, and bump
:data:`FORMAT_VERSION` when the bytes a writer produces change meaning).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Channel, Log
from pipeline.units import format_unit

#: Version of the native MCAP layout written by default (1: one message per
#: sample; 2: batched per-channel arrays).  Part of the MCAP header's library
#: string, so it must change only when the layout does.  Both are read.
FORMAT_VERSION = 2
#: MCAP layout versions :func:`pipeline.logformat.read_mcap_native` reads.
MCAP_FORMAT_VERSIONS = (1, 2)
#: Version of the native CSV layout (unchanged since 1).
CSV_FORMAT_VERSION = 1


def mcap_library(version: int) -> str:
    """MCAP header ``library`` field of layout ``version``: fixed, so that files do
    not change when the mcap package is upgraded (the default would embed its version)."""
    return f"pipeline-logformat/{version}"


#: Header ``library`` of the default version.
MCAP_LIBRARY = mcap_library(FORMAT_VERSION)
#: MCAP header ``profile``: none of the well-known (ROS) profiles applies.
MCAP_PROFILE = ""
#: Value of ``format`` in the ``pipeline.logformat`` metadata record.
MCAP_FORMAT_NAME = "pipeline-native-mcap"
#: Value of ``format`` in the CSV's first comment line.
CSV_FORMAT_NAME = "pipeline-native-csv"

#: Name of the MCAP metadata record holding ``Log.metadata``.
RIG_RECORD = "rig"
#: Name of the MCAP metadata record describing the file itself.
FORMAT_RECORD = "pipeline.logformat"

#: Metadata key (int, ns since the Unix epoch, UTC) of the instant t = 0.
START_TIME_KEY = "start_time_ns"

#: CSV/MCAP name of the time axis.
TIME_HEADER = "time [s]"


def topic_of(channel: str) -> str:
    """MCAP topic of a canonical channel: ``"/position"``, ``"/truth/pressure_a"``."""
    return "/" + channel


def channel_of_topic(topic: str) -> str:
    """Inverse of :func:`topic_of`."""
    if not topic.startswith("/"):
        raise BadInputError(f"MCAP topic {topic!r} does not start with '/'")
    return topic[1:]


def schema_name(si_unit: str) -> str:
    """Schema name for samples in ``si_unit``: ``"pipeline.Sample[Pa]"``."""
    return f"pipeline.Sample[{si_unit}]"


def schema_text(si_unit: str) -> bytes:
    """JSON Schema (draft 2020-12) of one sample message; compact, sorted keys.

    ``unit`` is an annotation keyword (unknown keywords are allowed by JSON
    Schema and ignored by validators).
    """
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": schema_name(si_unit),
        "description": f"One sample of one canonical channel, SI unit {si_unit} "
        "(pressures absolute). The channel is the topic.",
        "type": "object",
        "properties": {
            "value": {"type": "number", "unit": si_unit, "description": f"sample value [{si_unit}]"}
        },
        "required": ["value"],
        "additionalProperties": False,
    }
    return json.dumps(schema, sort_keys=True, separators=(",", ":")).encode()


def channel_metadata(channel: Channel) -> dict[str, str]:
    """MCAP channel-record metadata: ``{"description": ..., "unit": "Pa"}``."""
    return {"description": channel.description, "unit": channel.unit}


# ------------------------------------------------------------ number format

#: Optional fixed decimals per SI unit (``decimals=COMPACT_DECIMALS`` in the
#: writers): 1 nm, 1 mPa, 1 ns, ... -- finer than any sensor of the rigs, and
#: files ~30 % smaller than the exact default.
COMPACT_DECIMALS: dict[str, int] = {
    "s": 9,
    "m": 9,
    "m/s": 9,
    "m/s**2": 6,
    "Pa": 3,
    "m**2": 15,
    "kg/s": 12,
    "K": 6,
    "N": 6,
    "dimensionless": 9,
}


def number_texts(values: np.ndarray, unit: str, decimals: Mapping[str, int] | None) -> list[str]:
    """Decimal text of each value: shortest round-trip ``repr`` (exact), or
    ``%.<n>f`` with ``n = decimals[unit]`` when given.  NaN -> ``""``."""
    n = None if decimals is None else decimals.get(unit)
    if n is None:
        texts = map(repr, values.tolist())
    else:
        if not isinstance(n, int) or not 0 <= n <= 20:
            raise BadInputError(f"decimals for unit {unit!r} must be an int 0..20, got {n!r}")
        texts = (f"%.{n}f" % v for v in values.tolist())
    return ["" if text == "nan" else text for text in texts]


# ---------------------------------------------------------------- validation


def checked_columns(log: Log) -> list[str]:
    """The log's channels in canonical (``CHANNELS``) order; unknown names are an error."""
    unknown = [str(c) for c in log.data.columns if c not in CHANNELS]
    if unknown:
        raise BadInputError(
            f"columns not in pipeline.log.CHANNELS: {', '.join(unknown)} "
            "(add them to the registry before writing)"
        )
    if log.data.columns.has_duplicates:
        raise BadInputError("duplicate column names in the log")
    present = set(log.data.columns)
    return [name for name in CHANNELS if name in present]


def checked_time(log: Log) -> np.ndarray:
    """The time axis [s] as float64; finite and strictly increasing."""
    try:
        time = log.data.index.to_numpy(dtype=float)
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"the log's index is not a float time axis: {exc}") from exc
    if not np.all(np.isfinite(time)):
        raise BadInputError("the log's time axis has non-finite values")
    if time.size > 1 and not np.all(np.diff(time) > 0.0):
        raise BadInputError("the log's time axis is not strictly increasing")
    return time


def checked_values(log: Log, columns: list[str]) -> np.ndarray:
    """Samples as a float64 (n_time, n_channel) array; NaN = absent, inf is an error."""
    values = np.empty((len(log.data.index), len(columns)), dtype=float)
    for j, name in enumerate(columns):
        try:
            values[:, j] = log.data[name].to_numpy(dtype=float)
        except (TypeError, ValueError) as exc:
            raise BadInputError(f"channel {name!r} is not numeric: {exc}") from exc
    bad = np.isinf(values)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise BadInputError(
            f"channel {columns[j]!r} is infinite at t = {log.data.index[i]!r} s "
            "(NaN marks an absent sample; infinities cannot be written)"
        )
    return values


def start_time_ns(metadata: Mapping[str, Any]) -> int:
    """``metadata["start_time_ns"]`` as an int >= 0 (0 when absent)."""
    value = metadata.get(START_TIME_KEY, 0)
    if isinstance(value, np.integer):
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise BadInputError(f"metadata {START_TIME_KEY!r} must be an int >= 0 (ns since the Unix epoch), got {value!r}")
    return value


# ------------------------------------------------------------ metadata values


def plain(value: Any, key: str) -> Any:
    """``value`` as JSON-ready Python (numpy scalars and arrays, tuples, paths-as-error)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if value is None or isinstance(value, (str, bool, int)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise BadInputError(f"metadata {key!r} is {value!r}; use None for unknown")
        return value
    if isinstance(value, (list, tuple)):
        return [plain(v, key) for v in value]
    if isinstance(value, Mapping):
        if not all(isinstance(k, str) for k in value):
            raise BadInputError(f"metadata {key!r} has a non-string key")
        return {k: plain(v, key) for k, v in value.items()}
    raise BadInputError(f"metadata {key!r} has a value of type {type(value).__name__} that is not JSON")


def json_text(value: Any, key: str) -> str:
    """Deterministic JSON of a metadata value (sorted keys, no NaN, UTF-8 kept)."""
    return json.dumps(plain(value, key), sort_keys=True, ensure_ascii=False, allow_nan=False)


def checked_metadata(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """Metadata sorted by key, values JSON-ready; keys must be strings."""
    bad = [k for k in metadata if not isinstance(k, str)]
    if bad:
        raise BadInputError(f"metadata keys must be strings, got {bad!r}")
    return {key: plain(metadata[key], key) for key in sorted(metadata)}


def checked_log_fields(log: Log) -> tuple[list[str], str]:
    """``Log.warnings`` and ``Log.completeness``, checked."""
    if not all(isinstance(w, str) for w in log.warnings):
        raise BadInputError("Log.warnings must be strings")
    if log.completeness not in ("complete", "truncated", "corrupt"):
        raise BadInputError(f"Log.completeness {log.completeness!r} is not complete/truncated/corrupt")
    return list(log.warnings), log.completeness


def empty_frame(time: np.ndarray, columns: list[str]) -> pd.DataFrame:
    """All-NaN frame on ``time`` (float index named ``time``) with ``columns``."""
    index = pd.Index(np.asarray(time, dtype=float), name="time")
    return pd.DataFrame(np.full((time.size, len(columns)), np.nan), index=index, columns=columns)


# ------------------------------------------------------------------ documents


def channel_table_markdown() -> str:
    """Markdown table of every canonical channel (for ``datasets/README.md``)."""
    rows = [
        "| channel | group | SI unit | CSV header | MCAP topic | description |",
        "|---|---|---|---|---|---|",
    ]
    for ch in CHANNELS.values():
        header = f"{ch.name} [{format_unit(ch.unit)}]"
        rows.append(
            f"| `{ch.name}` | {ch.group} | `{ch.unit}` | `{header}` | `{topic_of(ch.name)}` | {ch.description} |"
        )
    return "\n".join(rows) + "\n"
