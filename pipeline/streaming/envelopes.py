"""The report's min/max envelopes accumulated window by window (``envelopes.parquet``).

:class:`EnvelopeAccumulator` is fed the streaming run's output frames (the rows written to
derived.parquet, in order, each row once) and keeps, per series and per bin of the whole log
(:mod:`pipeline.report.envelopes`: ``BINS`` bins of ``ceil(n / BINS)`` samples, known from the
scan pass), the minimum and maximum sample with their times and the time of the first NaN.
A bin cut by a window edge is reduced piece by piece and merged (strictly smaller / larger
replaces, so ties keep the earlier sample, as ``numpy.argmin`` over the whole bin does): the
result is exactly the envelope of the whole series.  Its state is ``BINS x series`` numbers,
whatever the log's length.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.report.envelopes import (
    BINS,
    FIELDS,
    Envelopes,
    bin_samples,
    difference_name,
    plotted_differences,
    write_envelopes,
)


def _block_stats(block: np.ndarray) -> dict[str, np.ndarray]:
    """Per row of ``block`` (bins x samples): has, i_min, y_min, i_max, y_max, i_nan (-1: none); local indices.

    NaN handling as :func:`pipeline.report.plotting.envelope` (its ``_bin_picks``).
    """
    rows = np.arange(block.shape[0])
    nan = np.isnan(block)
    if not nan.any():
        i_min, i_max = block.argmin(axis=1), block.argmax(axis=1)
        has = np.ones(block.shape[0], bool)
        i_nan = np.full(block.shape[0], -1)
    else:
        i_min = np.where(nan, np.inf, block).argmin(axis=1)
        i_max = np.where(nan, -np.inf, block).argmax(axis=1)
        has = ~nan.all(axis=1)
        i_nan = np.where(nan.any(axis=1), nan.argmax(axis=1), -1)
    return {"has": has, "i_min": i_min, "y_min": block[rows, i_min], "i_max": i_max, "y_max": block[rows, i_max],
            "i_nan": i_nan}


class EnvelopeAccumulator:
    """Envelopes of every column of the fed frames and of the figures' differences (module docstring)."""

    def __init__(self, samples: int, bins: int = BINS) -> None:
        self.samples = int(samples)
        self.size = bin_samples(self.samples, bins)
        self.bins = -(-self.samples // self.size)
        self.row = 0  # global index of the next row fed
        self.names: list[str] | None = None
        self.pairs: list[tuple[str, str]] = []
        self.state: dict[str, dict[str, np.ndarray]] = {}
        self.t_first = self.t_last = float("nan")

    def _start(self, frame: pd.DataFrame) -> None:
        self.columns = [str(c) for c in frame.columns]
        self.pairs = plotted_differences(self.columns)
        self.names = self.columns + [difference_name(a, b) for a, b in self.pairs]
        nb = self.bins
        for name in self.names:
            self.state[name] = {"has": np.zeros(nb, bool), "t_min": np.full(nb, np.nan), "y_min": np.full(nb, np.nan),
                                "t_max": np.full(nb, np.nan), "y_max": np.full(nb, np.nan),
                                "t_nan": np.full(nb, np.nan)}
        self.t_first = float(frame.index[0])

    def feed(self, frame: pd.DataFrame) -> None:
        """The next rows of the log (index: time [s]; the same columns every window)."""
        if frame.shape[0] == 0:
            return
        if self.names is None:
            self._start(frame)
        elif [str(c) for c in frame.columns] != self.columns:
            raise ValueError("envelopes: the windows' columns differ")
        t = frame.index.to_numpy(dtype=float)
        r0, n = self.row, t.size
        if r0 + n > self.samples:
            raise ValueError(f"envelopes: more rows ({r0 + n}) than the scan counted ({self.samples})")
        for name in self.columns:
            self._series(name, frame[name].to_numpy(dtype=float), t, r0)
        for a, b in self.pairs:
            y = frame[a].to_numpy(dtype=float) - frame[b].to_numpy(dtype=float)
            self._series(difference_name(a, b), y, t, r0)
        self.row += n
        self.t_last = float(t[-1])

    def _series(self, name: str, y: np.ndarray, t: np.ndarray, r0: int) -> None:
        """Rows r0.. of one series: a head piece (a bin begun in an earlier window), whole bins, a tail piece."""
        size, n = self.size, y.size
        head = min((-r0) % size, n)
        whole = (n - head) // size * size
        cuts = [(0, head, head), (head, head + whole, size), (head + whole, n, n - head - whole)]
        for a, b, width in cuts:
            if b > a:
                self._merge(name, _block_stats(y[a:b].reshape(-1, width)), t[a:b].reshape(-1, width),
                            (r0 + a) // size)

    def _merge(self, name: str, st: dict[str, np.ndarray], t: np.ndarray, k0: int) -> None:
        s, rows = self.state[name], np.arange(st["has"].size)
        k = k0 + rows
        lower = st["has"] & (~s["has"][k] | (st["y_min"] < s["y_min"][k]))
        upper = st["has"] & (~s["has"][k] | (st["y_max"] > s["y_max"][k]))
        s["t_min"][k[lower]], s["y_min"][k[lower]] = t[rows, st["i_min"]][lower], st["y_min"][lower]
        s["t_max"][k[upper]], s["y_max"][k[upper]] = t[rows, st["i_max"]][upper], st["y_max"][upper]
        s["has"][k] |= st["has"]
        first_nan = (st["i_nan"] >= 0) & np.isnan(s["t_nan"][k])
        s["t_nan"][k[first_nan]] = t[rows, np.maximum(st["i_nan"], 0)][first_nan]

    def result(self, units: dict[str, str], tags: dict[str, str]) -> Envelopes:
        """The envelopes (every row of the log fed, else ValueError)."""
        if self.row != self.samples:
            raise ValueError(f"envelopes: {self.row} rows fed, the scan counted {self.samples}")
        names = self.names or []
        unit = {c: units.get(c, "") for c in self.columns} if self.names else {}
        unit.update({difference_name(a, b): units.get(a, "") for a, b in self.pairs})
        series = {k: {f: self.state[k][f] for f in FIELDS} for k in names}
        return Envelopes(self.samples, self.size, self.t_first, self.t_last, unit, series, dict(tags))

    def write(self, path: Path, units: dict[str, str], tags: dict[str, str]) -> Path:
        return write_envelopes(path, self.result(units, tags))


__all__ = ["EnvelopeAccumulator"]
