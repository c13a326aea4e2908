"""Mergeable metric accumulators: the summary metrics of a log fed window by window.

Each class is fed consecutive windows of one series (``feed``) and gives the
whole-log metric at the end (``result``), with memory that does not grow with
the log.  Exact (up to float round-off of sums) unless noted:

- :class:`ErrorStats`: max |e|, RMS, most positive / negative e, count
  (:func:`pipeline.observe.audit.error_statistics`);
- :class:`PredictionStats`: NRMSE, max / RMS / mean error, range
  (:func:`pipeline.replay.models.prediction_metrics`);
- :class:`FirstEntry`: the first entry of |e| into a band that holds ``hold``
  seconds, crossing interpolated (:func:`pipeline.observe.audit.first_entry`);
- :class:`LagCorrelation`: the cross-correlation coefficient per lag
  |k| <= m of two mean-removed series over the samples both have
  (:func:`pipeline.observe.audit.phase_lag`), from six lagged sums per lag
  and a carry of m samples; the means are the whole series' (the lagged
  sums are of the raw values shifted by the first sample, so the cancellation
  of the mean removal loses ~1e-13 relative, measured in tests/test_streaming.py);
- :class:`SineFit`: the normal equations of offset + cos + sin at one
  frequency (:func:`pipeline.replay.tracking.sine_fit` solves the same least
  squares by ``lstsq``; the two agree to ~1e-12 relative on whole periods).
"""

from __future__ import annotations

import math
import numpy as np


def sum_of_squares(e: np.ndarray) -> float:
    """``sum(e**2)`` by numpy's own loop: ``np.dot`` goes to the threaded BLAS, whose ddot costs ~8 ms per
    60 000-sample call on this loaded 2-core machine (thread hand-off; measured) against ~0.15 ms here."""
    return float(np.einsum("i,i->", e, e))


class ErrorStats:
    """max |e|, RMS, max e, min e and count of the finite samples fed."""

    def __init__(self) -> None:
        self.count = 0
        self.sum_sq = 0.0
        self.max_abs = -math.inf
        self.max_pos = -math.inf
        self.min_neg = math.inf

    def feed(self, e: np.ndarray) -> None:
        if e.size == 0:
            return
        hi, lo = float(np.max(e)), float(np.min(e))  # NaN or inf in e: both non-finite
        if not (math.isfinite(hi) and math.isfinite(lo)):
            e = e[np.isfinite(e)]
            if e.size == 0:
                return
            hi, lo = float(np.max(e)), float(np.min(e))
        self.count += int(e.size)
        self.sum_sq += sum_of_squares(e)
        self.max_pos = max(self.max_pos, hi)
        self.min_neg = min(self.min_neg, lo)
        self.max_abs = max(self.max_abs, hi, -lo)

    def result(self) -> dict[str, float]:
        if self.count == 0:
            return {"max_abs": math.nan, "rms": math.nan, "max_positive": math.nan, "max_negative": math.nan,
                    "samples": 0}
        return {"max_abs": self.max_abs, "rms": math.sqrt(self.sum_sq / self.count), "max_positive": self.max_pos,
                "max_negative": self.min_neg, "samples": self.count}


class PredictionStats:
    """:func:`pipeline.replay.models.prediction_metrics` of (predicted, measured) fed window by window."""

    def __init__(self) -> None:
        self.count = 0
        self.sum = 0.0
        self.sum_sq = 0.0
        self.max_abs = -math.inf
        self.lo = math.inf
        self.hi = -math.inf

    def feed(self, predicted: np.ndarray, measured: np.ndarray) -> None:
        ok = np.isfinite(predicted) & np.isfinite(measured)
        if not ok.any():
            return
        m = measured[ok]
        e = predicted[ok] - m
        self.count += int(e.size)
        self.sum += float(np.sum(e))
        self.sum_sq += sum_of_squares(e)
        self.max_abs = max(self.max_abs, float(np.max(np.abs(e))))
        self.lo = min(self.lo, float(np.min(m)))
        self.hi = max(self.hi, float(np.max(m)))

    def result(self) -> dict[str, float]:
        if self.count == 0:
            return {"nrmse": math.nan, "max_error": math.nan, "rms_error": math.nan, "range": math.nan,
                    "mean_error": math.nan, "samples": 0}
        span = self.hi - self.lo
        rms = math.sqrt(self.sum_sq / self.count)
        return {"nrmse": rms / span if span > 0.0 else math.nan, "max_error": self.max_abs, "rms_error": rms,
                "range": span, "mean_error": self.sum / self.count, "samples": self.count}


class FirstEntry:
    """Streaming :func:`pipeline.observe.audit.first_entry` (interpolated crossing, ``hold`` seconds).

    ``feed(t, excess)`` returns the crossing time [s, absolute] when the entry
    is confirmed in this window, else None; ``carried_from`` is then the index
    in the window where a run still inside at its end started (0 when it began
    earlier), None without one.  ``finish()`` confirms a run that reaches the
    end of the log (the whole-log rule: such a run holds whatever ``hold`` is).
    """

    def __init__(self, hold: float) -> None:
        self.hold = float(hold)
        self.crossing: float | None = None
        self.started = False  # a sample has been seen (the log's first sample is not interpolated)
        self.prev_excess = math.nan
        self.prev_time = math.nan
        self.run_time: float | None = None  # time of the first sample of a run still open
        self.run_cross: float | None = None
        self.carried_from: int | None = None

    def _cross(self, t: np.ndarray, excess: np.ndarray, s: int) -> float:
        if s == 0 and not self.started:
            return float(t[0])
        a, ta = (excess[s - 1], t[s - 1]) if s > 0 else (self.prev_excess, self.prev_time)
        b = excess[s]
        if np.isfinite(a) and a > b:
            return float(ta + (a / (a - b)) * (t[s] - ta))
        return float(t[s])

    def feed(self, t: np.ndarray, excess: np.ndarray) -> float | None:
        self.carried_from = None
        if self.crossing is not None or t.size == 0:
            return None
        inside = excess <= 0.0
        edges = np.diff(np.concatenate(([0], inside.view(np.int8), [0])))
        starts = np.flatnonzero(edges == 1)
        ends = np.flatnonzero(edges == -1)
        for s, e in zip(starts, ends):
            if s == 0 and self.run_time is not None:
                start_t, cross = self.run_time, self.run_cross  # the run continues from the last window
            else:
                start_t, cross = float(t[s]), self._cross(t, excess, int(s))
            if t[e - 1] - start_t >= self.hold:
                self.crossing = cross
                self.run_time = None
                return cross
            if e == inside.size:  # open at the window's end: decided by the next window
                self.run_time, self.run_cross = start_t, cross
                self.carried_from = int(s)
                break
        else:
            self.run_time = None
        if not (inside.size and inside[-1]):
            self.run_time = None
        self.started = True
        self.prev_excess, self.prev_time = float(excess[-1]), float(t[-1])
        return None

    def finish(self) -> float | None:
        """The crossing of a run open at the end of the log, if no earlier one held."""
        if self.crossing is None and self.run_time is not None:
            self.crossing = self.run_cross
        return self.crossing


def _lagged_many(pairs: tuple[tuple[np.ndarray, np.ndarray], ...], m: int) -> np.ndarray:
    """``sum_n a[n] b[n - k]`` for k = -m..m (zero outside the arrays) of each pair, by FFT (one per array)."""
    from scipy import fft as _fft

    n = pairs[0][0].size
    size = _fft.next_fast_len(n + m + 1, real=True)
    spectra: dict[int, np.ndarray] = {}

    def spec(a: np.ndarray) -> np.ndarray:
        if id(a) not in spectra:
            spectra[id(a)] = _fft.rfft(a, size)
        return spectra[id(a)]

    idx = np.arange(-m, m + 1) % size
    return np.stack([_fft.irfft(spec(a) * np.conj(spec(b)), size)[idx] for a, b in pairs])


def _lagged_six(x: np.ndarray, y: np.ndarray, w: np.ndarray, m: int) -> np.ndarray:
    """The six lagged sums of :class:`LagCorrelation` (XY', X, Y', XX, Y'Y', 1 over pairs both ok), k = -m..m.

    Where every sample is ok (``w`` all 1, the usual case) only XY' needs a
    correlation (one FFT product); the other five are sums of x, y, x**2,
    y**2 and 1 over each lag's overlap, differences of cumulative sums.
    Otherwise each sum is its own FFT correlation.
    """
    if not np.all(w == 1.0):
        return _lagged_many(((x, y), (x, w), (w, y), (x * x, w), (w, y * y), (w, w)), m)
    n = x.size
    lags = np.arange(-m, m + 1)
    # overlap of lag k: x[n] with y[n - k] for max(0, k) <= n < min(N, N + k)
    xa, xb = np.clip(lags, 0, n), np.clip(n + lags, 0, n)
    ya, yb = np.clip(-lags, 0, n), np.clip(n - lags, 0, n)
    xb, yb = np.maximum(xb, xa), np.maximum(yb, ya)

    def over(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return c[b] - c[a]

    cx, cy = np.concatenate(([0.0], np.cumsum(x))), np.concatenate(([0.0], np.cumsum(y)))
    cxx, cyy = np.concatenate(([0.0], np.cumsum(x * x))), np.concatenate(([0.0], np.cumsum(y * y)))
    return np.stack([_lagged_many(((x, y),), m)[0], over(cx, xa, xb), over(cy, ya, yb), over(cxx, xa, xb),
                     over(cyy, ya, yb), (xb - xa).astype(float)])


class LagCorrelation:
    """The per-lag Pearson coefficients of :func:`pipeline.observe.audit.phase_lag`, fed window by window."""

    def __init__(self, max_lag_samples: int) -> None:
        self.m = int(max_lag_samples)
        self.sums = np.zeros((6, 2 * self.m + 1))  # XY', X, Y', XX, Y'Y', 1 over pairs both ok
        self.tail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.shift: tuple[float, float] | None = None
        self.n = 0
        self.ok = 0
        self.sx = self.sy = 0.0
        self.x_varies = self.y_varies = False
        self.first: tuple[float, float] | None = None

    def feed(self, est: np.ndarray, ref: np.ndarray) -> None:
        if est.size == 0:
            return
        ok = np.isfinite(est) & np.isfinite(ref)
        if self.shift is None:
            k = np.flatnonzero(ok)
            self.shift = (float(est[k[0]]), float(ref[k[0]])) if k.size else (0.0, 0.0)
        x = np.where(ok, est - self.shift[0], 0.0)
        y = np.where(ok, ref - self.shift[1], 0.0)
        w = ok.astype(float)
        self.n += est.size
        self.ok += int(ok.sum())
        self.sx += float(x.sum())
        self.sy += float(y.sum())
        if ok.any():  # "constant" as the whole-log test: every ok sample equal
            fx, fy = float(x[ok][0]), float(y[ok][0])
            if self.first is None:
                self.first = (fx, fy)
            self.x_varies |= bool(np.any(x[ok] != self.first[0]))
            self.y_varies |= bool(np.any(y[ok] != self.first[1]))
        c = 0 if self.tail is None else self.tail[0].size
        if self.tail is not None:
            x = np.concatenate((self.tail[0], x))
            y = np.concatenate((self.tail[1], y))
            w = np.concatenate((self.tail[2], w))
        m = self.m
        # every pair (n, n - k) of the extended window, minus the pairs inside the carry (counted last time)
        self.sums += _lagged_six(x, y, w, m)
        if c:
            self.sums -= _lagged_six(x[:c], y[:c], w[:c], m)
        keep = min(m, x.size)
        self.tail = (x[-keep:], y[-keep:], w[-keep:])

    def coefficients(self) -> np.ndarray | None:
        """c(k) for k = -m..m (``-inf`` where undefined), or None when ``phase_lag`` returns NaN before the peak."""
        m = self.m
        if self.ok < 4 * m or self.n < 4 * m:
            return None
        mx, my = self.sx / self.ok, self.sy / self.ok
        sxy, sx, sy, sxx, syy, cnt = self.sums
        corr = sxy - my * sx - mx * sy + mx * my * cnt
        ex = sxx - 2.0 * mx * sx + mx * mx * cnt
        ey = syy - 2.0 * my * sy + my * my * cnt
        if not (self.x_varies and self.y_varies):
            return None
        denom = np.sqrt(np.clip(ex, 0.0, None) * np.clip(ey, 0.0, None))
        return np.where(denom > 0.0, corr / np.where(denom > 0.0, denom, 1.0), -np.inf)

    def lag(self, dt: float) -> float:
        """The refined lag [s] (:func:`pipeline.observe.audit.phase_lag`'s peak rule)."""
        c = self.coefficients()
        if c is None:
            return math.nan
        k = int(np.argmax(c))
        if k == 0 or k == c.size - 1:
            return math.nan
        c0, c1, c2 = c[k - 1], c[k], c[k + 1]
        denom = c0 - 2.0 * c1 + c2
        shift = 0.5 * (c0 - c2) / denom if denom < 0.0 else 0.0
        return float((k - self.m + shift) * dt)


class SineFit:
    """Least squares offset + b cos(wt) + c sin(wt) by accumulated normal equations (:func:`tracking.sine_fit`)."""

    def __init__(self, frequency: float) -> None:
        self.w = 2.0 * math.pi * float(frequency)
        self.ata = np.zeros((3, 3))
        self.aty = np.zeros(3)
        self.count = 0

    def feed(self, t: np.ndarray, y: np.ndarray) -> None:
        ok = np.isfinite(y)
        if not ok.any():
            return
        basis = np.column_stack([np.ones(int(ok.sum())), np.cos(self.w * t[ok]), np.sin(self.w * t[ok])])
        self.ata += basis.T @ basis
        self.aty += basis.T @ y[ok]
        self.count += int(ok.sum())

    def result(self) -> tuple[float, float, float]:
        if self.count < 4 or not self.w > 0.0:
            return math.nan, math.nan, math.nan
        a, b, c = np.linalg.solve(self.ata, self.aty)
        return float(math.hypot(b, c)), float(math.atan2(-c, b)), float(a)


def merged_ranges(ranges: list[list[float]], dt: float) -> list[list[float]]:
    """Touching [start, end] ranges (gap <= 1.5 dt, e.g. split at a window edge) joined."""
    out: list[list[float]] = []
    for a, b in sorted(ranges):
        if out and a - out[-1][1] <= 1.5 * dt:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


__all__ = ["sum_of_squares", "ErrorStats", "PredictionStats", "FirstEntry", "LagCorrelation", "SineFit", "merged_ranges"]
