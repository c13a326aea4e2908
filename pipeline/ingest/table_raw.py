"""Shared by the MATLAB, TDMS and MDF readers: source channels (time, values, unit) -> a RawLog.

Those formats hand over whole arrays (no messages), each with its own time
vector in seconds (relative, or absolute with an epoch origin in ns).  This
module checks the shapes, puts every channel on one origin (the earliest
absolute start, else 0) and builds the :class:`~pipeline.ingest.raw.RawLog`
the canonical step maps with the rig config.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest.errors import NoMessagesError
from pipeline.ingest.raw import RawChannel, RawLog, SourceInfo

__all__ = ["ArraySource", "TIME_NAMES", "raw_from_sources"]

#: Names taken as a time vector (case-insensitive) when the config names none.
TIME_NAMES = ("t", "time", "tout", "times", "time_s", "t_s", "timestamp", "timestamps")


@dataclass
class ArraySource:
    """One source channel of an array format."""

    name: str
    time: np.ndarray  # float seconds (relative to start_ns when given)
    values: np.ndarray
    unit: str | None
    group: str  # MAT variable / TDMS group / MDF channel group, for SourceInfo.topic
    field: str | None
    start_ns: int | None = None  # absolute epoch of time == 0 [ns], if the file says


def raw_from_sources(path: Path, sources: list[ArraySource], fmt: str, metadata: dict[str, Any],
                     warnings: list[str]) -> RawLog:
    if not sources:
        raise NoMessagesError(path, "the file holds no numeric channel with a time vector")
    starts = [s.start_ns for s in sources if s.start_ns is not None]
    origin = min(starts) if starts else 0
    channels: dict[str, RawChannel] = {}
    infos: dict[str, SourceInfo] = {}
    shared: dict[tuple[int, int], np.ndarray] = {}
    for s in sources:
        t = np.asarray(s.time, dtype=np.float64).reshape(-1)
        if s.start_ns is not None and s.start_ns != origin:
            t = t + (s.start_ns - origin) / 1e9
        key = (id(s.time), s.start_ns or 0)
        t = shared.setdefault(key, t)
        name = s.name if s.name not in channels else f"{s.name}#{len(channels)}"
        if name != s.name:
            warnings.append(f"source name {s.name!r} appears twice; the second is named {name!r}")
        channels[name] = RawChannel(t, np.asarray(s.values, dtype=np.float64).reshape(-1), s.unit)
        infos[name] = SourceInfo(s.group, s.field, fmt, "fields")
    return RawLog(path=path, channels=channels, metadata=metadata, warnings=warnings,
                  time_origin_ns=int(origin), sources=infos, format=fmt)
