"""Checks on raw channels and canonical logs: values, timestamps, gaps, rates, required channels.

Two kinds of NaN (decided here, used by :mod:`pipeline.ingest.canonical`):

- a NaN *sample* in a source channel (``nan`` text in a CSV cell, ``NaN`` in a
  JSON message) is a sensor dropout: the value is unknown although a sample
  was taken.  :func:`dropouts` finds them (and infinities); ingest drops those
  samples, so they become gaps, with a warning naming the channel, the count
  and the first time; a channel with no finite sample at all is treated as
  absent, with a warning (issue 10).  :func:`check_finite` (the strict check,
  :class:`NonFiniteValueError`) is kept for callers that want a refusal.
- a NaN *cell* in the canonical DataFrame means "this channel has no sample at
  this instant": channels sampled at different instants share one union time
  axis (see ``canonical.py``).  :func:`validate_log` accepts it (and rejects inf).

Gaps are not errors: they are found per channel (on its own timestamps),
listed in the log's metadata and summarised in its warnings; the condition
stage must not bridge them.  Rule (:func:`gap_threshold`): an interval is a
gap when it is longer than ``max(GAP_FACTOR * median, median + GAP_SPREAD *
robust_sd)`` of the channel's sampling intervals, with ``robust_sd = 1.4826 *
MAD``.  On a regular grid (MAD = 0) that is 1.5 intervals, i.e. one missing
sample is a gap; on an irregularly sampled channel the threshold follows the
spread of its intervals, so ordinary jitter is not flagged.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest.errors import MissingChannelError, NonFiniteValueError, TimestampError
from pipeline.log import CHANNELS, Log

__all__ = [
    "GAP_FACTOR",
    "GAP_SPREAD",
    "MAX_LISTED_GAPS",
    "ChannelTiming",
    "channel_timing",
    "check_finite",
    "check_timestamps",
    "dropouts",
    "find_gaps",
    "gap_threshold",
    "require",
    "validate_log",
]

#: An interval longer than this many median intervals is a gap (regular sampling).
GAP_FACTOR = 1.5
#: ... or, for irregular sampling, longer than the median plus this many robust
#: standard deviations (1.4826 MAD) of the intervals, whichever is larger.
GAP_SPREAD = 6.0
#: Gaps listed per channel in the metadata (the count is always complete).
MAX_LISTED_GAPS = 100
#: A channel is "regular" when its intervals spread (5th to 95th percentile) by
#: less than this fraction of the median interval.
REGULAR_SPREAD = 0.01


def _where(path: str | os.PathLike[str] | None) -> Path | None:
    return None if path is None else Path(path)


def _label(channel: str, source: str | None) -> str:
    return f"channel {channel!r}" + (f" (source {source!r})" if source and source != channel else "")


def check_timestamps(
    time: np.ndarray,
    channel: str,
    path: str | os.PathLike[str] | None = None,
    *,
    source: str | None = None,
    intervals: np.ndarray | None = None,
) -> None:
    """Timestamps must be finite and strictly increasing.

    Raises:
        TimestampError: naming the channel, the first offending time and the
            one before it (``repeats`` or ``goes back``).
    """
    t = np.asarray(time, dtype=float)
    finite = np.isfinite(t)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise TimestampError(_where(path), f"{_label(channel, source)}: timestamp {t[k]!r} at sample {k} is not finite")
    if t.size < 2:
        return
    step = np.diff(t) if intervals is None else intervals
    if step.min() > 0.0:
        return
    bad = np.flatnonzero(step <= 0.0)
    if bad.size:
        k = int(bad[0])
        kind = "repeats" if step[k] == 0.0 else "goes back"
        raise TimestampError(
            _where(path),
            f"{_label(channel, source)}: timestamp {kind} at t = {float(t[k + 1])!r} s "
            f"(sample {k + 1}, after t = {float(t[k])!r} s); {bad.size} such sample(s)",
        )


def check_finite(
    time: np.ndarray,
    values: np.ndarray,
    channel: str,
    path: str | os.PathLike[str] | None = None,
    *,
    source: str | None = None,
) -> None:
    """Every sample of a source channel must be finite (NaN = sensor dropout, inf).

    Raises:
        NonFiniteValueError: naming the channel, the first time and how many.
    """
    v = np.asarray(values, dtype=float)
    bad = ~np.isfinite(v)
    if not bad.any():
        return
    k = int(np.flatnonzero(bad)[0])
    n = int(bad.sum())
    what = "NaN (sensor dropout?)" if np.isnan(v[k]) else repr(float(v[k]))
    raise NonFiniteValueError(
        _where(path),
        f"{_label(channel, source)}: value {what} at t = {float(time[k])!r} s; {n} non-finite sample(s) "
        "(an absent sample is an empty CSV field or no message, not NaN)",
    )


def dropouts(
    time: np.ndarray, values: np.ndarray, channel: str, *, source: str | None = None
) -> tuple[np.ndarray | None, str | None]:
    """Non-finite samples of a source channel (NaN: a sensor dropout; inf: out of range) become gaps.

    Returns ``(keep, warning)``: ``keep`` the boolean mask of the finite samples
    (None when all are finite) and a one-line warning naming the channel, the
    count and the first time; every sample non-finite gives an all-False mask
    (the caller treats the channel as absent).
    """
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if finite.all():
        return None, None
    bad = int((~finite).sum())
    k = int(np.flatnonzero(~finite)[0])
    label = _label(channel, source)
    if not finite.any():
        return finite, f"{label}: every one of its {v.size} samples is NaN/inf; treated as absent"
    return finite, (f"{label}: {bad} non-finite sample(s) (NaN/inf: sensor dropouts), the first at "
                    f"t = {float(time[k]):.6g} s; treated as gaps")


def _median(values: np.ndarray) -> float:
    return float(np.median(values))


def gap_threshold(intervals: np.ndarray, median: float | None = None) -> float:
    """Shortest interval counted as a gap (see the module docstring)."""
    d = np.asarray(intervals, dtype=float)
    mid = _median(d) if median is None else median
    robust_sd = 1.4826 * _median(np.abs(d - mid))
    return max(GAP_FACTOR * mid, mid + GAP_SPREAD * robust_sd)


def find_gaps(
    time: np.ndarray, threshold: float | None = None, *, intervals: np.ndarray | None = None,
    median: float | None = None,
) -> tuple[np.ndarray, float | None]:
    """Gaps of one channel: ``(k, 2)`` array of (last sample before, first after) times.

    ``threshold`` defaults to :func:`gap_threshold` of the channel's intervals;
    fewer than three samples have no gaps (no median to compare with).
    """
    t = np.asarray(time, dtype=float)
    if t.size < 3:
        return np.empty((0, 2)), None
    d = np.diff(t) if intervals is None else intervals
    limit = gap_threshold(d, median) if threshold is None else float(threshold)
    k = np.flatnonzero(d > limit)
    return np.column_stack([t[k], t[k + 1]]), limit


@dataclass(frozen=True)
class ChannelTiming:
    """Sampling of one channel on its own timestamps.

    Attributes:
        samples: number of samples.
        start, end: first and last time [s] (None if no samples).
        median_interval: median sampling interval [s] (None with < 2 samples).
        rate_hz: ``1 / median_interval``.
        regular: intervals within ``REGULAR_SPREAD`` of the median (gaps aside).
        gap_threshold: shortest interval counted as a gap [s].
        gaps: up to ``MAX_LISTED_GAPS`` (start, end) pairs [s].
        n_gaps: number of gaps (all of them).
        gap_time: total time inside gaps [s].
    """

    samples: int
    start: float | None
    end: float | None
    median_interval: float | None
    rate_hz: float | None
    regular: bool
    gap_threshold: float | None
    gaps: tuple[tuple[float, float], ...]
    n_gaps: int
    gap_time: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (metadata, ``inspect --json``)."""
        return {
            "samples": self.samples,
            "start": self.start,
            "end": self.end,
            "median_interval": self.median_interval,
            "rate_hz": self.rate_hz,
            "regular": self.regular,
            "gap_threshold": self.gap_threshold,
            "gaps": [list(g) for g in self.gaps],
            "n_gaps": self.n_gaps,
            "gap_time": self.gap_time,
        }


def channel_timing(time: np.ndarray, intervals: np.ndarray | None = None) -> ChannelTiming:
    """Rate, regularity and gaps of one channel's (increasing) timestamps
    (``intervals = np.diff(time)`` if the caller has it)."""
    t = np.asarray(time, dtype=float)
    if t.size == 0:
        return ChannelTiming(0, None, None, None, None, False, None, (), 0, 0.0)
    start, end = float(t[0]), float(t[-1])
    if t.size < 2:
        return ChannelTiming(1, start, end, None, None, False, None, (), 0, 0.0)
    d = np.diff(t) if intervals is None else intervals
    median = _median(d)
    gaps, limit = find_gaps(t, intervals=d, median=median)
    inside = d if limit is None or not gaps.size else d[d <= limit]
    if inside.size:
        # 5th and 95th percentiles (nearest rank) in one partition
        low_k, high_k = int(0.05 * (inside.size - 1)), int(np.ceil(0.95 * (inside.size - 1)))
        part = np.partition(inside, (low_k, high_k))
        regular = bool(part[high_k] - part[low_k] <= REGULAR_SPREAD * median)
    else:
        regular = False
    listed = tuple((float(a), float(b)) for a, b in gaps[:MAX_LISTED_GAPS])
    gap_time = float(np.sum(gaps[:, 1] - gaps[:, 0])) if gaps.size else 0.0
    return ChannelTiming(
        int(t.size), start, end, median, (1.0 / median) if median > 0 else None, regular, limit, listed,
        int(gaps.shape[0]), gap_time,
    )


def validate_log(log: Log, path: str | os.PathLike[str] | None = None) -> None:
    """Invariants of a canonical log: known channels, finite strictly increasing
    time, no infinite value (NaN = no sample at that instant is allowed).

    Raises:
        TimestampError, NonFiniteValueError, MissingChannelError (unknown column).
    """
    where = _where(path if path is not None else log.metadata.get("source_file"))
    unknown = [str(c) for c in log.data.columns if c not in CHANNELS]
    if unknown:
        raise MissingChannelError(where, f"columns {unknown} are not canonical channels")
    check_timestamps(log.time, "time", where)
    time = log.time
    if not log.data.shape[1] or not np.isinf(log.data.to_numpy(dtype=float)).any():
        return
    for name in log.data.columns:
        values = log.channel(name)
        inf = np.isinf(values)
        if inf.any():
            k = int(np.flatnonzero(inf)[0])
            raise NonFiniteValueError(
                where, f"channel {name!r}: value {float(values[k])!r} at t = {float(time[k])!r} s; {int(inf.sum())} infinite"
            )


def require(
    log: Log, channels: Iterable[str], stage: str, path: str | os.PathLike[str] | None = None
) -> None:
    """The log must carry samples of every channel ``stage`` needs.

    A column with no sample at all (all NaN) counts as missing.

    Raises:
        MissingChannelError: naming the stage, the missing channels and the
            channels the log has.
    """
    wanted = list(dict.fromkeys(channels))
    unknown = [c for c in wanted if c not in CHANNELS]
    where = _where(path if path is not None else log.metadata.get("source_file"))
    if unknown:
        raise MissingChannelError(where, f"stage {stage!r} asks for unknown channel(s) {unknown}")
    absent = [c for c in wanted if not log.has(c)]
    empty = [c for c in wanted if log.has(c) and not np.isfinite(log.channel(c)).any()]
    if absent or empty:
        parts = []
        if absent:
            parts.append(f"missing {', '.join(absent)}")
        if empty:
            parts.append(f"without samples {', '.join(empty)}")
        have = ", ".join(str(c) for c in log.data.columns) or "none"
        raise MissingChannelError(
            where, f"stage {stage!r} needs channel(s) the log lacks: {'; '.join(parts)} (the log has: {have})"
        )
