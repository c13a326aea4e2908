"""The emulator's native CSV layout: writer and a round-trip reader.

Leading ``# key: <JSON>`` comment lines (format, Log fields, ``meta.<key>``
for each metadata item), then a header ``time [s],position [m],...`` and one
row per time step.  Numbers are Python's shortest round-trip ``repr`` (exact
float64 round trip); an absent sample is an empty field.  See
``datasets/README.md``.

The reader understands exactly this layout; other CSV layouts are the ingest
stage's business.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.logformat.atomic import atomic_output
from pipeline.logformat.layout import (
    CSV_FORMAT_NAME,
    CSV_FORMAT_VERSION,
    TIME_HEADER,
    checked_columns,
    checked_log_fields,
    checked_metadata,
    checked_time,
    checked_values,
    empty_frame,
    json_text,
    number_texts,
)
from pipeline.units import format_unit, to_si

__all__ = ["META_PREFIX", "read_csv_native", "write_csv"]

#: Comment keys holding ``Log.metadata`` items start with this.
META_PREFIX = "meta."

_HEADER_FIELD = re.compile(r"^(?P<name>[^\[\]]+?) \[(?P<unit>[^\[\]]*)\]$")


def _comment(key: str, value: Any) -> str:
    if any(ch in key for ch in ":\n\r"):
        raise BadInputError(f"metadata key {key!r} cannot go in a CSV comment line (':' or newline)")
    return f"# {key}: {json_text(value, key)}\n"


def write_csv(log: Log, path: str | os.PathLike[str], *, decimals: Mapping[str, int] | None = None) -> Path:
    """Write ``log`` as a native CSV file (UTF-8, ``\\n`` line ends), atomically.

    Columns: ``time [s]`` then the log's channels in ``CHANNELS`` order with
    their SI unit in brackets.  Numbers are exact (shortest round-trip repr)
    unless ``decimals`` maps SI units to fixed decimals (e.g.
    ``COMPACT_DECIMALS``; ``"s"`` applies to the time column).  An absent (NaN)
    sample is an empty field.  Deterministic: the same Log gives the same bytes.

    Raises:
        BadInputError: unknown channel, bad time axis, infinite sample,
            metadata that is not JSON or a key with ':'/newline.
    """
    columns = checked_columns(log)
    time = checked_time(log)
    values = checked_values(log, columns)
    metadata = checked_metadata(log.metadata)
    warnings, completeness = checked_log_fields(log)

    lines = [
        _comment("format", CSV_FORMAT_NAME),
        _comment("format_version", CSV_FORMAT_VERSION),
        _comment("completeness", completeness),
        _comment("warnings", warnings),
    ]
    lines += [_comment(META_PREFIX + key, value) for key, value in metadata.items()]
    header = [TIME_HEADER] + [f"{name} [{format_unit(CHANNELS[name].unit)}]" for name in columns]
    lines.append(",".join(header) + "\n")
    text_columns = [number_texts(time, "s", decimals)] + [
        number_texts(values[:, j], CHANNELS[name].unit, decimals) for j, name in enumerate(columns)
    ]
    body = "\n".join(",".join(row) for row in zip(*text_columns))
    with atomic_output(path) as stream:
        stream.write("".join(lines).encode("utf-8"))
        if body:
            stream.write(body.encode("utf-8") + b"\n")
    return Path(path)


def _parse_rows(rows: list[str], width: int, path: Any) -> np.ndarray:
    # Python's float() is correctly rounded, so repr-written numbers come back
    # bit-exact (pandas' fast parser does not promise that).
    if rows and rows[-1] == "":
        rows = rows[:-1]
    table = np.empty((len(rows), width))
    for i, row in enumerate(rows):
        fields = row.split(",")
        if len(fields) != width:
            raise BadInputError(f"{path}: data row {i + 1} has {len(fields)} fields, the header {width}")
        try:
            table[i] = [float(f) if f else np.nan for f in fields]
        except ValueError as exc:
            raise BadInputError(f"{path}: data row {i + 1}: {exc}") from exc
    return table


def read_csv_native(path: str | os.PathLike[str]) -> Log:
    """Read a file written by :func:`write_csv` back into a :class:`Log`.

    Header units are converted to SI with :func:`pipeline.units.to_si`, so a
    hand-edited column in other units of the right dimension still reads.

    Raises:
        BadInputError: not this layout (format line, header, channel names).
    """
    with open(path, encoding="utf-8") as stream:
        text = stream.read()
    comments: dict[str, Any] = {}
    lines = text.split("\n")
    n_comments = 0
    for line in lines:
        if not line.startswith("# "):
            break
        key, sep, value = line[2:].partition(": ")
        try:
            comments[key] = json.loads(value)
        except ValueError as exc:
            raise BadInputError(f"{path}: comment line {line!r} is not '# key: <JSON>'") from exc
        if not sep:
            raise BadInputError(f"{path}: comment line {line!r} is not '# key: <JSON>'")
        n_comments += 1
    if comments.get("format") != CSV_FORMAT_NAME or comments.get("format_version") != CSV_FORMAT_VERSION:
        raise BadInputError(f"{path}: not a native CSV v{CSV_FORMAT_VERSION} (first line '# format: \"{CSV_FORMAT_NAME}\"')")
    if n_comments >= len(lines) or not lines[n_comments]:
        raise BadInputError(f"{path}: no header line")
    header = lines[n_comments].split(",")
    parsed = [_HEADER_FIELD.match(field) for field in header]
    if not all(parsed) or parsed[0].group("name") != "time":
        raise BadInputError(f"{path}: header must be 'time [s],<channel> [<unit>],...', got {lines[n_comments]!r}")
    names = [m.group("name") for m in parsed[1:]]
    unknown = [n for n in names if n not in CHANNELS]
    if unknown or len(set(names)) != len(names):
        raise BadInputError(f"{path}: unknown or repeated channels in the header: {unknown or names}")

    table = _parse_rows(lines[n_comments + 1 :], len(header), path)
    time = to_si(table[:, 0], parsed[0].group("unit"), expect="s")
    if np.isnan(time).any():
        raise BadInputError(f"{path}: a row has no time")
    columns = [n for n in CHANNELS if n in names]
    frame = empty_frame(time, columns)
    for j, match in enumerate(parsed[1:], start=1):
        name = match.group("name")
        frame[name] = to_si(table[:, j], match.group("unit"), expect=CHANNELS[name].unit)
    metadata = {k[len(META_PREFIX) :]: v for k, v in comments.items() if k.startswith(META_PREFIX)}
    return Log(frame, metadata, list(comments.get("warnings", [])), comments.get("completeness", "complete"))
