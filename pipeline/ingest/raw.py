"""What a file reader hands to the ingest dispatcher: source channels before mapping.

A :class:`RawLog` is the contract between the format readers
(:func:`pipeline.ingest.mcap_reader.read_mcap`, ...) and the step that turns
source channels into canonical channels (rig config, pint units, validation).
It holds, per **source channel** (an MCAP topic, or ``topic/field`` for a
message that carries several values), the sample times, the values as read
(no unit conversion, no calibration) and the unit the file states, if any.

Times are float seconds since :attr:`RawLog.time_origin_ns` (an int, ns on
the file's clock).  Readers keep the integer clock until the very end so that
no precision is lost on epoch timestamps (1.7e18 ns does not fit a float64's
53-bit mantissa; seconds since the origin do, to ~0.1 ns over a day).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

#: Allowed values of :attr:`RawLog.completeness`, least to most severe.
COMPLETENESS_LEVELS = ("complete", "truncated", "corrupt")


def worst_completeness(*levels: str) -> str:
    """The most severe of ``levels`` (``corrupt`` > ``truncated`` > ``complete``).

    ``corrupt`` wins over ``truncated`` because it says there are holes inside
    the kept range, not just a missing end; both are in the warnings.
    """
    rank = {name: k for k, name in enumerate(COMPLETENESS_LEVELS)}
    return max(levels, key=lambda level: rank.get(level, len(rank)), default="complete")


class RawChannel(NamedTuple):
    """One source channel: ``time`` [s since the origin] and ``values`` (float64
    arrays of equal length, in file order sorted by message time), and the unit
    string the file gives (``None`` when it gives none).

    Channels recorded at the same instants share one ``time`` array object
    (read-only views are not enforced; do not modify in place).
    """

    time: np.ndarray
    values: np.ndarray
    unit: str | None


@dataclass(frozen=True)
class Gap:
    """A time range with data missing: ``start`` .. ``end`` [s since the origin].

    ``end`` is ``None`` when nothing after the damage could be read (the data
    may run to an unknown end).  ``reason`` says what was lost, e.g.
    ``"chunk at byte 1234: CRC mismatch"``.
    """

    start: float
    end: float | None
    reason: str


@dataclass(frozen=True)
class SourceInfo:
    """Where a source channel comes from in the file."""

    topic: str
    field: str | None  # JSON / protobuf field path ("a.b"), None for the whole payload
    encoding: str  # "json", "protobuf", "cdr", "ros1", "mat", "tdms", "mdf"
    layout: str  # "scalar", "fields" or "batched"
    type: str | None = None  # message type (ROS) or the file's data type, for inspect


@dataclass
class RawLog:
    """A decoded log file before mapping to canonical channels.

    Attributes:
        path: the file read.
        channels: ``{source_name: RawChannel}``; source names are the topic for
            a message carrying one value (``"/position"``), ``topic + "/" +
            field`` for a message carrying several (``"/rig/pressure_a"``).
            Topics registered without messages appear with empty arrays.
        metadata: decoded metadata.  For our native layout exactly what
            ``pipeline.logformat`` wrote (the ``rig`` record, JSON values
            decoded per ``json_keys``); for other files the ``rig`` record's
            entries as strings, other records' entries as ``"<record>.<key>"``.
        completeness: ``complete``, ``truncated`` or ``corrupt`` (the worst of
            what the reader found and, for native files, what the writer
            recorded).
        warnings: human-readable notes (salvage, skipped messages, ...).
        kept: time ranges [s] of the data kept, in file order, ``(start, end)``:
            the message log_time ranges of consecutive kept chunks (a lost
            chunk splits a range), the outer ends widened to the first and
            last sample (a batch's samples can follow its log_time).
        gaps: ranges lost inside or after the kept data (CRC failures, damage).
        time_origin_ns: the file-clock instant [ns] of ``time == 0``:
            ``metadata["start_time_ns"]`` for native files (0 when absent),
            else the earliest message time in the file.
        native: True for our native layout (``pipeline.logformat`` record).
        sources: ``{source_name: SourceInfo}``.
        records: the raw MCAP metadata records ``{name: {key: value}}``.
        header: the MCAP header (``profile``, ``library``).
        format: ``"mcap"`` (a CSV reader would say ``"csv"``).
    """

    path: Path
    channels: dict[str, RawChannel]
    metadata: dict[str, Any] = field(default_factory=dict)
    completeness: str = "complete"
    warnings: list[str] = field(default_factory=list)
    kept: list[tuple[float, float]] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    time_origin_ns: int = 0
    native: bool = False
    sources: dict[str, SourceInfo] = field(default_factory=dict)
    records: dict[str, dict[str, str]] = field(default_factory=dict)
    header: dict[str, str] = field(default_factory=dict)
    format: str = "mcap"

    @property
    def n_samples(self) -> int:
        """Total number of samples over all source channels."""
        return sum(ch.values.size for ch in self.channels.values())
