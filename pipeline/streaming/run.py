"""``run --chunk-seconds S`` with bounded memory: the log read, analysed and written window by window.

:func:`stream_run` replaces ingest -> analyse -> write_outputs for a native
MCAP log (v1 or v2) on a uniform grid.  Two passes over the file, each
through its chunk index (:class:`pipeline.streaming.reader.NativeWindows`):

1. **scan** (position only): the sample count, the grid, and the Welch
   spectrum of the derivative tuning, accumulated 2**15-sample segment by
   segment exactly as :func:`pipeline.condition.spectrum.position_spectrum`
   averages them over the whole log;
2. **windows** of ``S`` seconds (rounded to whole 1000-sample messages), each
   read with the overlap its stages need: the derivative filters' reach each
   side (:func:`pipeline.chunked._overlap`) and one shared sample before for
   the causal stages.  Per window: plausibility screen, the zero-lag
   derivatives (tuning of pass 1), the analog-differentiator emulation
   (IIR state carried), the energy and force-error observers and the servo
   replay (chamber pressures carried), the metrics' accumulators
   (:mod:`pipeline.streaming.metrics`), a Parquet row group and the window's
   derived.mcap messages (:mod:`pipeline.streaming.writers`).

Peak memory is that of a window, whatever the log's length.  What does not
stream raises :class:`~pipeline.streaming.reader.NotStreamable` before any
output is installed, and :func:`pipeline.run.run_log` then runs the
whole-log (chunked) path with the reason in the summary's warnings: logs
that are not native MCAP, of at most 2**15 samples, with gaps, off-grid
samples or implausible samples, of a non-servo kind, with a ``force``
channel (friction map), a sweep reference (Welch frequency response) or a
sensors/observer partner that is not a native MCAP (a native one's tracking is
read window by window, :func:`pipeline.streaming.metrics.partner_pair`).
The UKF does not stream (its covariance state is not carried): skipped with
a reason.  The HTML report's figures are drawn from ``envelopes.parquet``
(per-bin minima and maxima of every plotted series over the whole log,
:mod:`pipeline.streaming.envelopes`), never from derived.parquet read whole.
"""

from __future__ import annotations

import math
import os
import secrets
import shutil
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.options import RunOptions
from pipeline.streaming.reader import NativeWindows, NotStreamable

#: Samples per derived.mcap message; windows are whole multiples of it.
MESSAGE_SAMPLES = 1000


@dataclass
class Scan:
    """Pass 1: the grid and the tuning's spectrum."""

    n: int
    t0: float
    t_end: float
    rate: float
    dt: float
    spectrum: Any


class WelchAccumulator:
    """:func:`pipeline.condition.spectrum._welch_power` of a series fed in windows (same segments, same sums)."""

    def __init__(self, length: int) -> None:
        self.length, self.step = int(length), int(length) // 2
        self.buf = np.empty(0)
        self.buf_start = 0  # index of buf[0] in the series
        self.next_start = 0
        self.total = np.zeros(self.length // 2 + 1)
        self.var = 0.0
        self.count = 0
        self.last = -1

    def _segment(self, a: int) -> None:
        from pipeline.condition.spectrum import _tapered_power

        p, d = _tapered_power(self.buf[a - self.buf_start:a - self.buf_start + self.length])
        self.total += p
        self.var += float(np.mean(d**2))
        self.count += 1
        self.last = a

    def feed(self, y: np.ndarray) -> None:
        self.buf = np.concatenate((self.buf, y))
        end = self.buf_start + self.buf.size
        while self.next_start + self.length <= end:
            self._segment(self.next_start)
            self.next_start += self.step
        keep = max(self.length, end - self.next_start)  # the last segment (at the end) needs `length` samples
        drop = max(self.buf.size - keep, 0)
        self.buf, self.buf_start = self.buf[drop:], self.buf_start + drop

    def spectrum(self, n: int, sample_time: float):
        from pipeline.condition.spectrum import spectrum_from_power, welch_median_per_mean

        if self.last + self.length < n:
            self._segment(n - self.length)
        return spectrum_from_power(self.total / self.count, self.var / self.count,
                                   welch_median_per_mean(self.count), self.length, sample_time)


def scan(reader: NativeWindows, seconds: float) -> Scan:
    """Pass 1 (module docstring): position only, window by window."""
    from pipeline.condition.resample import TIME_TOLERANCE, dominant_rate
    from pipeline.condition.spectrum import MAX_SPECTRUM_SAMPLES

    if "position" not in reader.columns:
        raise NotStreamable("the log has no position channel")
    welch = WelchAccumulator(MAX_SPECTRUM_SAMPLES)
    first, final = reader.message_times()
    n, t0, rate, worst, last = 0, None, None, 0.0, None
    t_a = first - 1e-6
    while t_a <= final + seconds:
        w = reader.window(t_a, t_a + seconds, ["position"])
        t_a += seconds
        if w.data.shape[0] == 0:
            continue
        t, x = w.time, w.channel("position")
        if t0 is None:
            t0, rate = float(t[0]), dominant_rate(w)
        if not np.all(np.isfinite(x)):
            raise NotStreamable("position has gaps (NaN samples)")
        worst = max(worst, float(np.max(np.abs(t - (t0 + np.arange(n, n + t.size) / rate)))))
        welch.feed(x)
        n += t.size
        last = float(t[-1])
    if t0 is None or n <= MAX_SPECTRUM_SAMPLES:
        raise NotStreamable(f"{n} position samples: not longer than one {MAX_SPECTRUM_SAMPLES}-sample spectrum")
    tol = TIME_TOLERANCE * max(1.0 / rate, abs(last), abs(t0))
    if worst > tol or n != int(math.floor((last - t0) * rate + 1e-6)) + 1:
        raise NotStreamable("the samples are not on one uniform grid (the condition stage would resample)")
    dt = float(np.median(np.diff(t0 + np.arange(min(n, 10_000)) / rate)))
    return Scan(n, t0, last, rate, dt, welch.spectrum(n, dt))


def stream_run(path: str | os.PathLike, outdir: str | os.PathLike, options: RunOptions, names: dict[str, Any]):
    """Run one log window by window and install its outputs (module docstring).

    ``names``: the output file names of :mod:`pipeline.run` (``summary``, ``parquet``, ``mcap``,
    ``report``, ``known`` = every output a run may leave, ``groups`` = the derived.mcap channel groups).
    Returns the fields of :class:`pipeline.run.RunResult` (status, summary, paths, report seconds).

    Raises:
        NotStreamable: before any output is installed, when some stage cannot run window by window.
    """
    from pipeline.streaming.windows import WindowRun

    src = Path(path)
    timings: dict[str, Any] = {}
    out = Path(outdir)
    with NativeWindows(src) as reader:
        started, started_cpu = _time.perf_counter(), _time.process_time()
        grid = scan(reader, float(options.chunk_seconds))
        timings["scan"] = _time.perf_counter() - started
        timings["cpu"] = {"scan": _time.process_time() - started_cpu}  # CPU seconds (process, threads count)
        job = WindowRun(reader, src, grid, options, timings)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out.parent / f".{out.name}.stream-{os.getpid()}-{secrets.token_hex(4)}"
        tmp.mkdir()
        try:
            return job.run(tmp, out, names)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


__all__ = ["stream_run", "scan", "Scan", "WelchAccumulator", "NotStreamable", "MESSAGE_SAMPLES"]

