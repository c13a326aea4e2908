"""The run's summary metrics accumulated window by window (observer audit, replay, tracking, reservoir).

Each class mirrors one whole-log function and returns the same record:

- :class:`ChamberAudit` -- :func:`pipeline.observe.audit.audit_chamber`: the two
  convergence times (:class:`~pipeline.streaming.accumulators.FirstEntry`), the
  error statistics after convergence, at rest and moving, and the phase lag
  over the after-convergence samples.  Samples of a run inside the band that
  is not yet confirmed (at most ``hold`` seconds) wait in a buffer until it is;
- :class:`TrackingStream` -- :func:`pipeline.replay.tracking.tracking_metrics`
  (the fit window, the last whole periods before the log's end, is known
  beforehand from the log's end time);
- :class:`ReservoirStream` -- :func:`pipeline.analyse.reservoir_regulation`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.observe.audit import ABSOLUTE_BAND, DEFAULT_HOLD, DEFAULT_MAX_LAG, DEFAULT_REST_VELOCITY, RELATIVE_BAND
from pipeline.replay.tracking import _wrap_degrees
from pipeline.streaming.accumulators import ErrorStats, FirstEntry, LagCorrelation, SineFit, sum_of_squares


class ChamberAudit:
    """Streaming :func:`pipeline.observe.audit.audit_chamber` of one estimate against one reference."""

    def __init__(self, t0: float, dt: float, with_velocity: bool, max_lag: float = DEFAULT_MAX_LAG,
                 hold: float = DEFAULT_HOLD) -> None:
        self.t0, self.dt, self.hold, self.max_lag = float(t0), float(dt), float(hold), float(max_lag)
        self.with_velocity = with_velocity
        self.abs_entry = FirstEntry(hold)
        self.rel_entry = FirstEntry(hold)
        self.after, self.rest, self.moving = ErrorStats(), ErrorStats(), ErrorStats()
        self.lag = LagCorrelation(int(max(1, round(max_lag / dt))))
        self.threshold: float | None = None  # t0 + t_abs: the after-convergence samples are t >= it
        self.pending: list[tuple[np.ndarray, ...]] = []

    def _take(self, t: np.ndarray, est: np.ndarray, ref: np.ndarray, v: np.ndarray | None) -> None:
        sel = t >= self.threshold
        if not sel.any():
            return
        e = (est - ref)[sel]
        self.after.feed(e)
        if v is not None:
            vs = v[sel]
            rest = np.abs(vs) < DEFAULT_REST_VELOCITY
            self.rest.feed(e[rest])
            self.moving.feed(e[~rest & np.isfinite(vs)])
        self.lag.feed(est[sel], ref[sel])

    def feed(self, t: np.ndarray, est: np.ndarray, ref: np.ndarray, v: np.ndarray | None) -> None:
        err = np.abs(est - ref)
        self.rel_entry.feed(t, err - RELATIVE_BAND * np.abs(ref))
        if self.threshold is not None:
            self._take(t, est, ref, v)
            return
        crossing = self.abs_entry.feed(t, err - ABSOLUTE_BAND)
        if crossing is not None:
            self.threshold = self.t0 + (crossing - self.t0)  # audit_chamber's t[0] + t_abs
            for piece in self.pending:
                self._take(*piece)
            self.pending = []
            self._take(t, est, ref, v)
            return
        s = self.abs_entry.carried_from
        if s is None:
            self.pending = []
        else:
            piece = (t[s:], est[s:], ref[s:], None if v is None else v[s:])
            self.pending = (self.pending if s == 0 else []) + [piece]

    def result(self) -> dict[str, Any]:
        if self.threshold is None:
            crossing = self.abs_entry.finish()
            if crossing is not None:
                self.threshold = self.t0 + (crossing - self.t0)
                for piece in self.pending:
                    self._take(*piece)
        t_abs = self.abs_entry.crossing
        t_rel = self.rel_entry.finish()
        out: dict[str, Any] = {
            "convergence_time_absolute": t_abs - self.t0 if t_abs is not None else math.nan,
            "convergence_time_relative": t_rel - self.t0 if t_rel is not None else math.nan,
            "absolute_band": float(ABSOLUTE_BAND), "relative_band": float(RELATIVE_BAND), "hold": self.hold,
            "after_convergence": self.after.result(),
        }
        if self.with_velocity:
            out["at_rest"] = self.rest.result()
            out["moving"] = self.moving.result()
            out["rest_velocity"] = float(DEFAULT_REST_VELOCITY)
        out["phase_lag"] = self.lag.lag(self.dt) if self.after.count or self.lag.n else math.nan
        out["max_lag_searched"] = self.max_lag
        return out


class TrackingStream:
    """Streaming :func:`pipeline.replay.tracking.tracking_metrics` on a log ending at ``t_end``."""

    def __init__(self, start: float, t_end: float, frequency: float | None) -> None:
        self.start, self.t_end = float(start), float(t_end)
        self.count = 0
        self.sum = self.sum_sq = 0.0
        self.max_abs = -math.inf
        self.frequency = float(frequency) if frequency else None
        self.periods = 0
        if self.frequency:
            period = 1.0 / self.frequency
            self.periods = math.floor(float(self.t_end - self.start) / period + 1e-9)
            self.fit_start = self.t_end - self.periods * period - 1e-9
            self.fit_desired, self.fit_actual = SineFit(self.frequency), SineFit(self.frequency)

    def feed(self, t: np.ndarray, desired: np.ndarray, actual: np.ndarray) -> None:
        sel = (t >= self.start) & np.isfinite(desired) & np.isfinite(actual)
        if not sel.any():
            return
        e = actual[sel] - desired[sel]
        self.count += int(e.size)
        self.sum += float(np.sum(e))
        self.sum_sq += sum_of_squares(e)
        self.max_abs = max(self.max_abs, float(np.max(np.abs(e))))
        if self.frequency and self.periods >= 1:
            fit = sel & (t >= self.fit_start)
            self.fit_desired.feed(t[fit], desired[fit])
            self.fit_actual.feed(t[fit], actual[fit])

    def result(self) -> dict[str, Any]:
        out: dict[str, Any] = {"window_start": self.start, "window_end": self.t_end}
        if self.count < 2:
            out.update(rms_error=math.nan, max_error=math.nan, samples=self.count)
            return out
        out.update(rms_error=math.sqrt(self.sum_sq / self.count), max_error=self.max_abs,
                   mean_error=self.sum / self.count, samples=self.count)
        if self.frequency:
            f = self.frequency
            if self.periods < 1:
                out["excitation"] = {"frequency": f, "note": "window shorter than one period"}
                return out
            ad, pd_, _ = self.fit_desired.result()
            aa, pa, _ = self.fit_actual.result()
            phase = _wrap_degrees(math.degrees(pa - pd_))
            out["excitation"] = {"frequency": f, "periods": int(self.periods), "desired_amplitude": ad,
                                 "actual_amplitude": aa, "amplitude_ratio": aa / ad if ad > 0 else math.nan,
                                 "phase_deg": phase, "time_lag": -phase / (360.0 * f)}
        return out


class ReservoirStream:
    """Streaming :func:`pipeline.analyse.reservoir_regulation` (rise to 95%, then max / RMS / mean deviation)."""

    def __init__(self, t0: float) -> None:
        self.t0 = float(t0)
        self.rise: float | None = None
        self.stats = ErrorStats()
        self.sum = 0.0

    def feed(self, t: np.ndarray, p: np.ndarray, pd_: np.ndarray) -> None:
        ok = np.isfinite(p) & np.isfinite(pd_)
        k = 0
        if self.rise is None:
            reached = np.flatnonzero(ok & (p >= 0.95 * pd_))
            if reached.size == 0:
                return
            k = int(reached[0])
            self.rise = float(t[k] - self.t0)
        e = (p - pd_)[k:][ok[k:]]
        self.stats.feed(e)
        self.sum += float(np.sum(e))

    def result(self) -> dict[str, Any]:
        if self.rise is None:
            return {"rise_time": None, "note": "never reached 95% of the set point"}
        s = self.stats
        return {"rise_time": self.rise, "max_deviation": s.max_abs, "rms_deviation": math.sqrt(s.sum_sq / s.count),
                "mean_deviation": self.sum / s.count}


def partner_pair(other: Path, mode: str, tracking: dict[str, Any], settings: dict[str, Any], settle: float,
                 seconds: float) -> dict[str, Any]:
    """:func:`pipeline.analyse.pair_verdict` with the partner's tracking read window by window (two channels)."""
    from pipeline.analyse import experiment_settings
    from pipeline.logformat import file_sha256
    from pipeline.replay.tracking import compare_pair
    from pipeline.streaming.reader import NativeWindows

    with NativeWindows(other) as reader:
        pmode = str(reader.metadata.get("mode", ""))
        psettings = experiment_settings(reader.metadata) or settings
        if not {"position", "position_desired"} <= set(reader.columns):
            return {"reason": f"partner {other.name} has no position / position_desired", "partner_file": str(other)}
        first, final = reader.message_times()
        t0 = float(reader.window(first - 1e-6, first + seconds).time[0])
        t_end = float(reader.window(final - 1e-6, None).time[-1])
        start = t0 + settle + float(psettings.get("tracking_start", 0.0) or 0.0)
        freq = psettings.get("frequency") if psettings.get("reference") in ("sine", "square") else None
        acc = TrackingStream(start, t_end, freq)
        t_a = first - 1e-6
        while t_a <= t_end:
            w = reader.window(t_a, t_a + seconds, ["position", "position_desired"])
            if w.data.shape[0]:
                acc.feed(w.time, w.channel("position_desired"), w.channel("position"))
            t_a += seconds
        ptrack = acc.result()
    if {mode, pmode} != {"sensors", "observer"}:
        return {"reason": f"partner {other.name} has mode {pmode!r}; need one sensors and one observer run",
                "partner_file": str(other)}
    sens, obs = (tracking, ptrack) if mode == "sensors" else (ptrack, tracking)
    out = compare_pair(sens, obs)
    out.update(partner_file=str(other.resolve()), partner_sha256=file_sha256(other), partner_mode=pmode)
    return out


__all__ = ["ChamberAudit", "TrackingStream", "ReservoirStream", "partner_pair"]
