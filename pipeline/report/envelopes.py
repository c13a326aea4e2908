"""Min/max envelopes of a long run's plotted series: the report's figures from bounded data.

A run longer than one spectrum that streams (``run --chunk-seconds S``, :mod:`pipeline.streaming`)
writes ``envelopes.parquet`` beside ``derived.parquet``: for every plotted series, over
:data:`BINS` bins of equal sample count defined on the whole log (``size = ceil(n / BINS)``
samples, the bins of :func:`pipeline.report.plotting.envelope` with ``max_points = 2 * BINS``),
each bin's minimum and maximum sample with their times and the time of its first NaN.  The
series are every channel of derived.parquet and the differences the figures draw
(:func:`plotted_differences`: observer estimate - measured, else - truth; position - desired),
computed sample by sample before the binning, so their envelopes are exact too.

The file's size does not depend on the log's length (``BINS`` rows per series), and the report
reads it instead of derived.parquet (:func:`pipeline.report.figures.load_plot_data`), so the
report's memory does not grow with the log.  Short logs (the whole-log path) write no
envelopes and their report is drawn from derived.parquet as before.

Layout (one row per series and bin, in series then bin order): ``series`` (string), ``bin``
(int32), ``has`` (the bin holds a non-NaN sample), ``t_min``, ``y_min``, ``t_max``, ``y_max``,
``t_nan`` (NaN: no NaN sample in the bin); times [s], values SI.  Schema metadata:
``pipeline.envelopes`` (JSON: samples, bin_samples, bins, t_first, t_last, units per series)
and the run's tags (``pipeline.source_sha256`` ...).

This module holds the format and the series rule only (no matplotlib): the streaming run
imports it to accumulate the envelopes (:mod:`pipeline.streaming.envelopes`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The envelope file of a run folder.
ENVELOPES_NAME = "envelopes.parquet"
#: Bins per series: 2000 points, the report's default point budget per trace (more than the pixel columns
#: of any of its axes).
BINS = 1000
#: Observer name (summary metrics.observers) -> channel prefix of its chamber pressures in derived.parquet.
OBSERVER_CHANNELS: dict[str, str] = {
    "energy": "observer/energy/pressure_",
    "force_error": "observer/force_error/pressure_",
    "ukf": "observer/ukf/pressure_",
    "onboard": "estimate/pressure_",
}
#: Per-bin fields of the file, in column order after ``series`` and ``bin``.
FIELDS = ("has", "t_min", "y_min", "t_max", "y_max", "t_nan")


def difference_name(a: str, b: str) -> str:
    """The series name of ``a - b`` (sample by sample)."""
    return f"{a} - {b}"


def plotted_differences(columns: Iterable[str]) -> list[tuple[str, str]]:
    """The ``(a, b)`` pairs whose difference ``a - b`` the report's figures draw, for a table with ``columns``.

    The same rule as :mod:`pipeline.report.figures`: each observer chamber estimate against the measured
    pressure, else against truth (the audit's reference); the position against the desired position.
    """
    have = set(columns)
    pairs = []
    for prefix in OBSERVER_CHANNELS.values():
        for ch in "ab":
            est, meas, truth = prefix + ch, f"pressure_{ch}", f"truth/pressure_{ch}"
            ref = meas if meas in have else truth if truth in have else None
            if est in have and ref is not None:
                pairs.append((est, ref))
    if "position" in have and "position_desired" in have:
        pairs.append(("position", "position_desired"))
    return pairs


def bin_samples(n: int, bins: int = BINS) -> int:
    """Samples per bin of an ``n``-sample log (the last bin may be short): :func:`envelope`'s rule."""
    return max(-(-int(n) // int(bins)), 1)


@dataclass
class Envelopes:
    """The envelopes of one run (module docstring): per series, arrays over the bins."""

    samples: int
    bin_samples: int
    t_first: float
    t_last: float
    units: dict[str, str]
    series: dict[str, dict[str, np.ndarray]]
    tags: dict[str, str]

    @property
    def columns(self) -> list[str]:
        return list(self.series)

    def points(self, name: str, max_points: int) -> tuple[np.ndarray, np.ndarray]:
        """(t, y) of series ``name`` with at most ``max_points`` points (plus one per bin holding NaN).

        Groups of ``g = ceil(bins / (max_points // 2))`` consecutive bins are merged (min of the minima,
        max of the maxima, first NaN; ties to the earlier sample), so the result is the exact min/max
        envelope over bins of ``g * bin_samples`` samples; with ``g = 1`` it is
        :func:`pipeline.report.plotting.envelope` of the whole series with ``max_points = 2 * bins``.
        """
        if name not in self.series:
            raise KeyError(f"{ENVELOPES_NAME}: no envelope of {name!r} (series: {', '.join(self.series)})")
        s = self.series[name]
        nb = s["has"].size
        g = max(-(-nb // max(int(max_points) // 2, 1)), 1)
        groups = -(-nb // g)
        pad = groups * g - nb

        def grid(key: str, fill: Any) -> np.ndarray:
            return np.concatenate([s[key], np.full(pad, fill, dtype=s[key].dtype)]).reshape(groups, g)

        has = grid("has", False)
        lo = np.where(has, grid("y_min", np.inf), np.inf)
        hi = np.where(has, grid("y_max", -np.inf), -np.inf)
        rows = np.arange(groups)
        i_lo, i_hi = lo.argmin(axis=1), hi.argmax(axis=1)  # first (earliest) bin on ties
        t_min, y_min = grid("t_min", np.nan)[rows, i_lo], grid("y_min", np.nan)[rows, i_lo]
        t_max, y_max = grid("t_max", np.nan)[rows, i_hi], grid("y_max", np.nan)[rows, i_hi]
        t_nan = np.where(np.isnan(grid("t_nan", np.nan)), np.inf, grid("t_nan", np.nan)).min(axis=1)
        any_value = has.any(axis=1)
        # candidates per group: min, max (when another sample), first NaN; then time order, as envelope() does
        ct = np.stack([np.where(any_value, t_min, np.nan), np.where(any_value & (t_max != t_min), t_max, np.nan),
                       np.where(np.isfinite(t_nan), t_nan, np.nan)], axis=1)
        cy = np.stack([y_min, y_max, np.full(groups, np.nan)], axis=1)
        order = np.argsort(np.where(np.isnan(ct), np.inf, ct), axis=1, kind="stable")
        ct, cy = np.take_along_axis(ct, order, 1).ravel(), np.take_along_axis(cy, order, 1).ravel()
        keep = ~np.isnan(ct)
        return ct[keep], cy[keep]


def write_envelopes(path: Path, envelopes: Envelopes) -> Path:
    """Write ``envelopes`` to ``path`` (a temporary file beside it, then renamed: atomic)."""
    import os

    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(envelopes.series)
    nb = {k: envelopes.series[k]["has"].size for k in names}
    columns: dict[str, Any] = {
        "series": pa.array([k for k in names for _ in range(nb[k])], pa.string()).dictionary_encode(),
        "bin": pa.array(np.concatenate([np.arange(nb[k], dtype=np.int32) for k in names]) if names
                        else np.zeros(0, np.int32)),
    }
    for f in FIELDS:
        dtype = bool if f == "has" else float
        columns[f] = pa.array(np.concatenate([envelopes.series[k][f] for k in names]) if names
                              else np.zeros(0, dtype))
    info = {"samples": envelopes.samples, "bin_samples": envelopes.bin_samples, "bins": max(nb.values(), default=0),
            "t_first": envelopes.t_first, "t_last": envelopes.t_last, "units": envelopes.units}
    meta = {b"pipeline.envelopes": json.dumps(info, sort_keys=True).encode(),
            **{f"pipeline.{k}".encode(): str(v).encode() for k, v in envelopes.tags.items()}}
    table = pa.table(columns).replace_schema_metadata(meta)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_envelopes(run_dir: Path) -> Envelopes:
    """``run_dir/envelopes.parquet`` (module docstring); :class:`~pipeline.errors.BadInputError` if unreadable."""
    import pyarrow.parquet as pq

    from pipeline.errors import BadInputError

    path = Path(run_dir) / ENVELOPES_NAME
    try:
        table = pq.read_table(path)
        meta = table.schema.metadata or {}
        info = json.loads(meta[b"pipeline.envelopes"])
    except (OSError, KeyError, ValueError) as exc:
        raise BadInputError(f"{path}: not an envelope file of a run ({exc})") from None
    names = table.column("series").to_pylist()
    data = {f: table.column(f).to_numpy(zero_copy_only=False) for f in FIELDS}
    series: dict[str, dict[str, np.ndarray]] = {}
    bounds = [0] + [i for i in range(1, len(names)) if names[i] != names[i - 1]] + [len(names)]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b > a:
            series[names[a]] = {f: np.asarray(data[f][a:b], dtype=bool if f == "has" else float) for f in FIELDS}
    tags = {k.decode()[len("pipeline."):]: v.decode() for k, v in meta.items()
            if k.startswith(b"pipeline.") and k != b"pipeline.envelopes"}
    return Envelopes(int(info["samples"]), int(info["bin_samples"]), float(info["t_first"]), float(info["t_last"]),
                     dict(info.get("units") or {}), series, tags)


__all__ = ["BINS", "ENVELOPES_NAME", "Envelopes", "FIELDS", "OBSERVER_CHANNELS", "bin_samples", "difference_name",
           "load_envelopes", "plotted_differences", "write_envelopes"]
